"""Shared pytest fixtures: the FMUs, built once per test session into a temporary directory.

- ``built_fmus(robot="puma560")`` -> ``{(kind, fmi_version): path}`` with kind ``"plant"`` /
  ``"controller"`` and fmi_version the int 2 or 3; paths are ``str`` (what fmpy wants). Cached
  per robot name for the session; the controller is absent until its sources exist.
  ``built_fmus.kind("planar2", "plant")`` -> ``{2: path, 3: path}`` builds only that kind
  (``"controller_noclock"``: ``{3: path}``, its only FMI version);
  ``built_fmus.kind("planar2", "plant", (3,))`` -> ``{3: path}`` only that FMI version.
- ``plant_fmu_paths`` / ``controller_fmu_paths``: ``{2: path, 3: path}`` for puma560 (the
  controller fixture skips the test when the controller cannot be built yet).
- ``clocked_test_fmu_paths``: ``{2: path, 3: path}`` of the tiny clocked test model in
  tests/fmu_models/clocked (exercises the layer's clock code independently of the controller).
- ``pd_fmu_paths``: ``{2: path, 3: path}`` of the independent-joint PD test controller in
  tests/fmu_models/pd_joint (puma560), a genuinely different controller with our names.

With ``ROBOTFMU_TEST_SANITIZE=1`` (set by tests/test_sanitizers.py for its child run) every FMU
is built with ``sanitize=True`` (AddressSanitizer + UBSan), at -O0 (:data:`SANITIZE_OPT`).

Under pytest-xdist (pyproject's addopts) the expensive session fixtures (the FMU builds, the
paper's runs, the design report) are computed once per test run, not once per worker:
:func:`_once_per_run` serializes the workers on an ``flock`` in the run's shared temporary
folder; the first computes, the others read its pickle. The sanitizer child pytest
(tests/test_sanitizers.py) is handed that folder in :data:`SHARED_ENV`: what does not depend on
the sanitizer build (a numpy reference, via the ``once_per_run`` fixture) is computed once for
both runs; its FMU builds are its own (their names say ``sanitize``). The user cache
(``~/.cache/robotfmu``) is shared by the workers as by any processes: its entries are written
by atomic renames and held by ``flock`` (robotfmu.master.unzip, cachedir). The sanitizer test
is collected first, so that its child pytest runs beside the rest rather than after it.
"""

from __future__ import annotations

import fcntl
import os
import pickle
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import pytest

TESTS = Path(__file__).resolve().parent
#: set by tests/test_sanitizers.py for its child pytest: build every FMU with the sanitizers
SANITIZE = os.environ.get("ROBOTFMU_TEST_SANITIZE") == "1"
#: ... and the names of its FMU builds in :func:`_once_per_run` say so
_SAN = "_sanitize" if SANITIZE else ""
#: test files whose tests are collected first (their child process runs beside the others)
FIRST = ("test_sanitizers.py",)
#: then the files whose tests cost most (measured with --durations and per-test CPU time), so
#: that pytest-xdist's last files are short ones: the run ends with both workers busy, not one
#: of them on a long file alone. (loadfile hands each worker a file and the next one: the
#: second of these waits behind the sanitizer test, so it is one that may start late.)
HEAVY = (
    "test_platforms.py",
    "test_experiments.py",
    "test_study.py",
    "test_paper_claims.py",
    "test_margin.py",
    "test_plant_fmu.py",
    "test_main_job.py",
    "test_fmu_hardening.py",
    "test_urdf.py",
    "test_controller_fmu.py",
    "test_cli_imports.py",
    "test_build.py",
)
#: the run's shared folder of :func:`_once_per_run`, handed by tests/test_sanitizers.py to its
#: child pytest
SHARED_ENV = "ROBOTFMU_TEST_SHARED"

T = TypeVar("T")


def pytest_collection_modifyitems(config, items) -> None:
    """The tests of :data:`FIRST` to the front, then those of :data:`HEAVY` in its order, then
    the files with the most tests (what pytest-xdist's own reordering does, which pyproject's
    ``--no-loadscope-reorder`` turns off because it would put :data:`FIRST` last); a stable
    sort: a file's tests keep their order."""
    count: dict[str, int] = {}
    for item in items:
        count[item.path.name] = count.get(item.path.name, 0) + 1
    rank = {name: k for k, name in enumerate((*FIRST, *HEAVY))}
    items.sort(key=lambda item: (rank.get(item.path.name, len(rank)), -count[item.path.name]))


def shared_root(config, tmp_path_factory) -> Path:
    """The folder of :func:`_once_per_run`'s results: :data:`SHARED_ENV` in the sanitizer
    child, else the run's temporary folder (under pytest-xdist the workers' common parent)."""
    if os.environ.get(SHARED_ENV):
        return Path(os.environ[SHARED_ENV])
    base = tmp_path_factory.getbasetemp()
    return (base.parent if hasattr(config, "workerinput") else base) / "once_per_run"


def _once_per_run(config, tmp_path_factory, name: str, make: Callable[[Path], T]) -> T:
    """``make(folder)`` in a fresh folder, once per test run: the processes of the run (the
    pytest-xdist workers, the sanitizer child) share its (pickled) result through
    :func:`shared_root`, one at a time under an ``flock``; a process that failed leaves no
    result, and the next one computes it again."""
    root = shared_root(config, tmp_path_factory)
    root.mkdir(exist_ok=True)
    done = root / f"{name}.pickle"
    with open(root / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if done.exists():
            return pickle.loads(done.read_bytes())
        folder = root / name
        shutil.rmtree(folder, ignore_errors=True)  # what a failed worker left behind
        folder.mkdir()
        value = make(folder)
        done.write_bytes(pickle.dumps(value))
        return value


#: the sanitizer child's FMU builds at -O0 (after the shipped -O3: gcc takes the last): what
#: ASan and UBSan check is the same at any level (the -O3 build is the parent run's), and an
#: instrumented -O3 build costs four times the compile (puma560's plant: 5.8 s of compiler CPU
#: at -O3, 1.4 s at -O0, measured), while the child's runs are short
SANITIZE_OPT = ("-O0",) if SANITIZE else ()


class _FmuCache:
    """Builds FMUs on first request, once per (robot, kind, FMI version) for the whole run."""

    def __init__(self, config, tmp_path_factory):
        self._config = config
        self._tmp = tmp_path_factory
        self._paths: dict[tuple[str, str, int], str] = {}

    def kind(
        self, robot: str, kind: str, versions: tuple[int, ...] | None = None
    ) -> dict[int, str]:
        """``{fmi_version: path}`` of ``robot``'s ``kind``: the FMI versions in ``versions``
        (default: every one the kind is built for); each is built once per run."""
        from robotfmu.builder.compile import build_fmu, known_specs
        from robotfmu.description import load_robot

        specs = known_specs()
        if kind not in specs:
            raise KeyError(kind)
        spec = specs[kind]
        built = {int(v[0]): v for v in spec.fmi_versions}
        if versions is not None and not set(versions) <= set(built):
            raise ValueError(f"{kind}: FMI {versions} asked, built for {sorted(built)}")
        out: dict[int, str] = {}
        for v in sorted(built) if versions is None else versions:
            key = (robot, kind, v)
            if key not in self._paths:
                desc = load_robot(robot)
                self._paths[key] = _once_per_run(
                    self._config,
                    self._tmp,
                    f"fmus_{desc.name}_{kind}_fmi{v}{_SAN}",
                    lambda out_dir, v=v, desc=desc: str(
                        build_fmu(
                            spec,
                            desc,
                            built[v],
                            out_dir,
                            sanitize=SANITIZE,
                            extra_cflags=SANITIZE_OPT,
                        )
                    ),
                )
            out[v] = self._paths[key]
        return out

    def __call__(self, robot: str = "puma560") -> dict[tuple[str, int], str]:
        from robotfmu.builder.compile import known_specs

        out: dict[tuple[str, int], str] = {}
        for kind in known_specs():
            for v, path in self.kind(robot, kind).items():
                out[(kind, v)] = path
        return out


@pytest.fixture(scope="session")
def once_per_run(pytestconfig, tmp_path_factory) -> Callable[[str, Callable[[], T]], T]:
    """``once_per_run(name, make) -> make()``, computed once for the whole test run (the
    workers and the sanitizer child, :func:`_once_per_run`); for what does not depend on the
    FMU build, e.g. a numpy reference: ``name`` must say everything the value depends on."""
    return lambda name, make: _once_per_run(pytestconfig, tmp_path_factory, name, lambda _: make())


@pytest.fixture(scope="session")
def built_fmus(pytestconfig, tmp_path_factory):
    """``built_fmus(robot="puma560") -> {(kind, fmi_version): path}`` (all known kinds);
    ``built_fmus.kind(robot, kind) -> {2: path, 3: path}`` builds one kind only."""
    return _FmuCache(pytestconfig, tmp_path_factory)


@pytest.fixture(scope="session")
def plant_fmu_paths(built_fmus) -> dict[int, str]:
    return built_fmus.kind("puma560", "plant")


@pytest.fixture(scope="session")
def controller_fmu_paths(built_fmus) -> dict[int, str]:
    try:
        return built_fmus.kind("puma560", "controller")
    except KeyError:
        pytest.skip("the controller FMU cannot be built yet (no fmu_src/controller/ sources)")


@pytest.fixture(scope="session")
def clocked_test_fmu_paths(pytestconfig, tmp_path_factory) -> dict[int, str]:
    from robotfmu.builder.compile import build_fmu
    from robotfmu.description import load_robot

    sys.path.insert(0, str(TESTS / "fmu_models" / "clocked"))
    try:
        from table import SPEC  # tests/fmu_models/clocked/table.py
    finally:
        sys.path.pop(0)
    robot = load_robot("planar2")
    return _once_per_run(
        pytestconfig,
        tmp_path_factory,
        f"fmus_clocked{_SAN}",
        lambda out: {
            int(v[0]): str(
                build_fmu(SPEC, robot, v, out, sanitize=SANITIZE, extra_cflags=SANITIZE_OPT)
            )
            for v in ("2.0", "3.0")
        },
    )


@pytest.fixture(scope="session")
def pd_fmu_paths(pytestconfig, tmp_path_factory) -> dict[int, str]:
    """The independent-joint PD test controller (tests/fmu_models/pd_joint), built by the
    project's builder: a separate model file and variable table, not a parameter of ours."""
    import importlib.util

    from robotfmu.builder.compile import build_fmu
    from robotfmu.description import load_robot

    path = TESTS / "fmu_models" / "pd_joint" / "pd_table.py"
    spec = importlib.util.spec_from_file_location("pd_joint_table", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    robot = load_robot("puma560")
    return _once_per_run(
        pytestconfig,
        tmp_path_factory,
        f"fmus_pd_joint{_SAN}",
        lambda out: {
            int(v[0]): str(
                build_fmu(mod.SPEC, robot, v, out, sanitize=SANITIZE, extra_cflags=SANITIZE_OPT)
            )
            for v in ("2.0", "3.0")
        },
    )


# -- the runs README's numbers come from (shared by test_paper_claims and test_readme_claims) --
#: the paper's scenario as README states it: T_s = 0.01 s over 3 s (every joint 0 -> 1 rad in 2 s)
PAPER_TS, PAPER_T_END = 0.01, 3.0
#: ... and the horizon of their monolithic references (slow: ~3 s of CPU per simulated second)
PAPER_CHECK = 2.5


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory, built_fmus) -> Path:
    """The session's puma560 FMI 3 pair copied into a folder of this test module's own (what
    robotfmu.study builds into --fmu-dir; a test may add to it)."""
    d = tmp_path_factory.mktemp("study_fmus")
    for kind in ("plant", "controller"):
        src = Path(built_fmus.kind("puma560", kind)[3])
        shutil.copy(src, d / src.name)
    return d


@pytest.fixture(scope="session")
def paper_fmu_dir(built_fmus, tmp_path_factory) -> Path:
    """The session's puma560 FMUs linked into one folder under the names
    ``robotfmu.closed_loop.ensure_fmus`` looks for, so nothing is rebuilt."""
    d = tmp_path_factory.mktemp("paper_fmus")
    for path in built_fmus("puma560").values():
        os.symlink(path, d / Path(path).name)
    return d


@pytest.fixture(scope="session")
def paper_runs(pytestconfig, tmp_path_factory, paper_fmu_dir) -> dict:
    """What ``robotfmu run`` computes for README's results table, by figure tag: the FMU
    co-simulations (robotfmu.master, FMI 3.0) of ``robotfmu.experiments.paper._scenarios`` --
    "tustin", "prewarp20", "backward", "tustin_kb0", "matched" -- over 3 s at T_s = 0.01 s, and
    "analog", the continuous loop (scipy), on the same tick grid, sampled from "analog_fine",
    the same solution on a T_s / 4 grid (one solve: ``solve_ivp`` steps the same whatever the
    output grid)."""
    from robotfmu import load_robot
    from robotfmu.experiments.engine import simulate_fmu
    from robotfmu.experiments.paper import _scenarios
    from robotfmu.sampled import simulate_analog

    puma = load_robot("puma560")

    def make(_) -> dict:
        out: dict = {}
        for _, tag, _, plant, cfg in _scenarios(puma, PAPER_TS):
            out[tag] = simulate_fmu(plant, cfg, PAPER_TS, PAPER_T_END, fmu_dir=paper_fmu_dir)
        fine = simulate_analog(puma, PAPER_T_END, output_step=PAPER_TS / 4)
        out["analog_fine"] = fine
        out["analog"] = _every(fine, 4, PAPER_TS)
        return out

    return _once_per_run(pytestconfig, tmp_path_factory, f"paper_runs{_SAN}", make)


def _every(res, k: int, ts: float):
    """``res`` (a robotfmu.sampled.SampledResult) on every ``k``-th sample, step ``ts``."""
    import dataclasses

    arrays = ("t", "q", "qd", "V", "e", "q_ref", "qd_ref", "qdd_ref", "i", "tau")
    return dataclasses.replace(res, ts=ts, **{a: getattr(res, a)[::k] for a in arrays})


@pytest.fixture(scope="session")
def paper_monolithic(pytestconfig, tmp_path_factory) -> dict:
    """robotfmu.sampled's monolithic runs (numpy model, scipy DOP853 at rtol 1e-10, same ZOH,
    same controller) of the default ("default") and the Tustin ("tustin") scenario over
    [0, PAPER_CHECK]: the references the co-simulations of ``paper_runs`` are checked against."""
    from robotfmu import load_robot
    from robotfmu.control import ControllerConfig
    from robotfmu.sampled import simulate_sampled

    puma = load_robot("puma560")
    cfgs = {"default": ControllerConfig(), "tustin": ControllerConfig(method="tustin")}
    return _once_per_run(
        pytestconfig,
        tmp_path_factory,
        "paper_monolithic",
        lambda _: {n: simulate_sampled(puma, c, PAPER_TS, PAPER_CHECK) for n, c in cfgs.items()},
    )


@pytest.fixture(scope="session")
def puma_design(pytestconfig, tmp_path_factory):
    """``robotfmu.design.design_report("puma560")`` with its defaults (what `robotfmu design`
    prints and README quotes: 203 poses, 23 swept T_s)."""
    from robotfmu.design import design_report

    return _once_per_run(
        pytestconfig, tmp_path_factory, "puma_design", lambda _: design_report("puma560")
    )


#: the URDF arms of README's "Other arms"
ARMS = ("ur5", "panda")


@pytest.fixture(scope="session")
def arm_fmu_dirs(pytestconfig, tmp_path_factory) -> dict[str, Path]:
    """Per arm of :data:`ARMS`, a folder with its FMI 3.0 plant and controller, what
    `robotfmu run --robot NAME` builds (``robotfmu.closed_loop.ensure_fmus``), once per run."""
    from robotfmu import load_robot
    from robotfmu.closed_loop import ensure_fmus

    def make(name: str, d: Path) -> Path:
        ensure_fmus(load_robot(name), d, "3.0")
        return d

    return {
        name: _once_per_run(
            pytestconfig, tmp_path_factory, f"fmus_{name}", lambda d, n=name: make(n, d)
        )
        for name in ARMS
    }


@pytest.fixture(scope="session")
def arm_runs(pytestconfig, tmp_path_factory, arm_fmu_dirs) -> dict:
    """Per arm of :data:`ARMS`: "fmu_dir" (:func:`arm_fmu_dirs`), the co-simulated 3 s
    scenario with "backward" (the default) and "tustin", and "monolithic": robotfmu.sampled's run
    of the default controller over the first second (scipy DOP853, rtol 1e-10)."""
    from robotfmu import load_robot
    from robotfmu.control import ControllerConfig
    from robotfmu.experiments.engine import simulate_fmu
    from robotfmu.sampled import simulate_sampled

    def runs_of(name: str) -> dict:
        robot = load_robot(name)
        d = arm_fmu_dirs[name]
        runs: dict = {"fmu_dir": d}
        for m in ("backward", "tustin"):
            cfg = ControllerConfig(method=m)
            runs[m] = simulate_fmu(robot, cfg, PAPER_TS, PAPER_T_END, fmu_dir=d)
        runs["monolithic"] = simulate_sampled(robot, ControllerConfig(), PAPER_TS, 1.0)
        return runs

    return {
        name: _once_per_run(
            pytestconfig, tmp_path_factory, f"arm_runs_{name}", lambda _, n=name: runs_of(n)
        )
        for name in ARMS
    }
