"""setuptools hook: ship the top-level fmu_src/ (the FMUs' C sources) inside the wheel as
robotfmu/_fmu_src/, so the FMU builder works from a non-editable install. Everything else is in
pyproject.toml."""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class build_py_with_fmu_src(build_py):
    def run(self):
        super().run()
        src = Path(__file__).resolve().parent / "fmu_src"
        if src.is_dir() and not self.editable_mode:
            dst = Path(self.build_lib) / "robotfmu" / "_fmu_src"
            if dst.exists():
                shutil.rmtree(dst)
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("*.o", "*.so", "__pycache__"))


setup(cmdclass={"build_py": build_py_with_fmu_src})
