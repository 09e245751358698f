"""Shared pytest fixtures: the FMUs, built once per test session into a temporary directory.

- ``built_fmus(robot="puma560")`` -> ``{(kind, fmi_version): path}`` with kind ``"plant"`` /
  ``"controller"`` and fmi_version the int 2 or 3; paths are ``str`` (what fmpy wants). Cached
  per robot name for the session; the controller is absent until its sources exist.
  ``built_fmus.kind("planar2", "plant")`` -> ``{2: path, 3: path}`` builds only that kind
  (``"controller_noclock"``: ``{3: path}``, its only FMI version).
- ``plant_fmu_paths`` / ``controller_fmu_paths``: ``{2: path, 3: path}`` for puma560 (the
  controller fixture skips the test when the controller cannot be built yet).
- ``clocked_test_fmu_paths``: ``{2: path, 3: path}`` of the tiny clocked test model in
  tests/fmu_models/clocked (exercises the layer's clock code independently of the controller).
- ``pd_fmu_paths``: ``{2: path, 3: path}`` of the independent-joint PD test controller in
  tests/fmu_models/pd_joint (puma560), a genuinely different controller with our names.

With ``ROBOTFMU_TEST_SANITIZE=1`` (set by tests/test_sanitizers.py for its child run) every FMU
is built with ``sanitize=True`` (AddressSanitizer + UBSan).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
#: set by tests/test_sanitizers.py for its child pytest: build every FMU with the sanitizers
SANITIZE = os.environ.get("ROBOTFMU_TEST_SANITIZE") == "1"


class _FmuCache:
    """Builds FMUs on first request, once per (robot, kind) for the whole session."""

    def __init__(self, tmp_path_factory):
        self._tmp = tmp_path_factory
        self._paths: dict[tuple[str, str], dict[int, str]] = {}

    def kind(self, robot: str, kind: str) -> dict[int, str]:
        from robotfmu.builder.compile import build_fmu, known_specs
        from robotfmu.description import load_robot

        key = (robot, kind)
        if key not in self._paths:
            specs = known_specs()
            if kind not in specs:
                raise KeyError(kind)
            desc = load_robot(robot)
            out = self._tmp.mktemp(f"fmus_{desc.name}_{kind}")
            self._paths[key] = {
                int(v[0]): str(build_fmu(specs[kind], desc, v, out, sanitize=SANITIZE))
                for v in specs[kind].fmi_versions
            }
        return self._paths[key]

    def __call__(self, robot: str = "puma560") -> dict[tuple[str, int], str]:
        from robotfmu.builder.compile import known_specs

        out: dict[tuple[str, int], str] = {}
        for kind in known_specs():
            for v, path in self.kind(robot, kind).items():
                out[(kind, v)] = path
        return out


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    """``built_fmus(robot="puma560") -> {(kind, fmi_version): path}`` (all known kinds);
    ``built_fmus.kind(robot, kind) -> {2: path, 3: path}`` builds one kind only."""
    return _FmuCache(tmp_path_factory)


@pytest.fixture(scope="session")
def plant_fmu_paths(built_fmus) -> dict[int, str]:
    return built_fmus.kind("puma560", "plant")


@pytest.fixture(scope="session")
def controller_fmu_paths(built_fmus) -> dict[int, str]:
    try:
        return built_fmus.kind("puma560", "controller")
    except KeyError:
        pytest.skip("the controller FMU cannot be built yet (no controller_table.py / sources)")


@pytest.fixture(scope="session")
def clocked_test_fmu_paths(tmp_path_factory) -> dict[int, str]:
    from robotfmu.builder.compile import build_fmu
    from robotfmu.description import load_robot

    sys.path.insert(0, str(TESTS / "fmu_models" / "clocked"))
    try:
        from table import SPEC  # tests/fmu_models/clocked/table.py
    finally:
        sys.path.pop(0)
    out = tmp_path_factory.mktemp("fmus_clocked")
    robot = load_robot("planar2")
    return {
        int(v[0]): str(build_fmu(SPEC, robot, v, out, sanitize=SANITIZE)) for v in ("2.0", "3.0")
    }


@pytest.fixture(scope="session")
def pd_fmu_paths(tmp_path_factory) -> dict[int, str]:
    """The independent-joint PD test controller (tests/fmu_models/pd_joint), built by the
    project's builder: a separate model file and variable table, not a parameter of ours."""
    import importlib.util

    from robotfmu.builder.compile import build_fmu
    from robotfmu.description import load_robot

    path = TESTS / "fmu_models" / "pd_joint" / "pd_table.py"
    spec = importlib.util.spec_from_file_location("pd_joint_table", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path_factory.mktemp("fmus_pd_joint")
    robot = load_robot("puma560")
    return {
        int(v[0]): str(build_fmu(mod.SPEC, robot, v, out, sanitize=SANITIZE))
        for v in ("2.0", "3.0")
    }
