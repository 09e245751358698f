"""Where the FMUs' C sources and variable tables are (``fmu_src/``, inside the package as
``robotfmu/_fmu_src``) and the numbers Python reads from their headers."""

from __future__ import annotations

import re
from pathlib import Path

import robotfmu

__all__ = ["BuildError", "fmu_src_dir", "header_define"]


class BuildError(RuntimeError):
    """The FMU could not be built (missing sources, compiler error); the message says why."""


def fmu_src_dir() -> Path:
    """The C sources: ``robotfmu/_fmu_src`` inside an installed package, else the repo's
    top-level ``fmu_src/`` (editable install / source tree)."""
    pkg = Path(robotfmu.__file__).resolve().parent
    candidates = [pkg / "_fmu_src", pkg.parent.parent / "fmu_src"]
    for c in candidates:
        if (c / "fmi" / "fmu.h").is_file():
            return c
    raise BuildError(
        "cannot find the FMU C sources (fmi/fmu.h) in " + ", ".join(str(c) for c in candidates)
    )


def header_define(header: str, name: str) -> int:
    """The integer of ``#define NAME <int>`` in ``fmu_src/<header>`` (one source for a number
    that C and Python both need, e.g. ``RB_MAX_JOINTS``)."""
    path = fmu_src_dir() / header
    m = re.search(rf"^#define {re.escape(name)} (\d+)\b", path.read_text(), re.MULTILINE)
    if m is None:
        raise BuildError(f"{path}: no '#define {name} <integer>'")
    return int(m.group(1))
