"""Helpers of tests/test_fmi_tools.py: the third-party importers run on the project's FMUs.

Each tool that may crash (libcosim's SIGSEGV on FMI 3, ecos' abort when it frees a model with a
``<Clock>``) or that cannot share this interpreter (cofmupy pins an older fmpy) runs in a
subprocess: :func:`run_script` runs one of the scripts below with a JSON config and returns the
finished process and the JSON it wrote. The references are the robotfmu master
(:func:`master_run`) and an explicit Gauss-Seidel loop on fmpy's low-level API
(:func:`gauss_seidel`).
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from robotfmu.ssp import robot_connections

N_JOINTS = 6
TS = 0.01
N_STEPS = 200  # 2 s, as tests/test_interop.py: the default reference moves 0 -> 1 rad in 2 s

#: an interpreter with cofmupy installed (it cannot share robotfmu's environment, see below)
COFMUPY_PYTHON_ENV = "ROBOTFMU_COFMUPY_PYTHON"
COFMUPY_SKIP = (
    "cofmupy 1.0.0 (what cofmpy 0.2.0 installs) pins fmpy==0.3.20 (robotfmu needs fmpy>=0.3.27) "
    "and installs top-level packages 'tests' and 'docs', so it is no test dependency: install it "
    f"into a venv of its own (python -m venv V && V/bin/pip install cofmupy) and set "
    f"{COFMUPY_PYTHON_ENV}=V/bin/python"
)


def require(module: str, why: str):
    """``module`` imported, or the test skipped with ``why`` (what to install)."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        pytest.skip(f"{module} is not installed ({exc}): {why}")


def cofmupy_python() -> str:
    """The interpreter of ``$ROBOTFMU_COFMUPY_PYTHON``, checked to import cofmupy; else skip."""
    python = os.environ.get(COFMUPY_PYTHON_ENV)
    if not python:
        pytest.skip(COFMUPY_SKIP)
    proc = subprocess.run([python, "-c", "import cofmupy"], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"{COFMUPY_PYTHON_ENV}={python} cannot import cofmupy: {proc.stderr[-300:]}")
    return python


def run_script(
    script: str, cfg: dict, tmp_path: Path, python: str = sys.executable, timeout: float = 120
) -> tuple[subprocess.CompletedProcess, dict | None]:
    """Run ``script`` with ``cfg`` (plus ``"out"``, the JSON file it writes) in a subprocess:
    (the finished process, the JSON it wrote or None)."""
    out = tmp_path / f"run_{len(list(tmp_path.glob('run_*.json')))}.json"
    cfg = {"out": str(out), **cfg}
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    if python != sys.executable:  # another environment: none of ours on its path
        env.pop("PYTHONPATH", None)
    proc = subprocess.run(
        [python, "-c", script, json.dumps(cfg)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )
    return proc, (json.loads(out.read_text()) if out.exists() else None)


def connections() -> list[tuple[str, str]]:
    """controller.V{j} -> plant.V{j}, plant.q{j} -> controller.q{j}."""
    return [tuple(c) for c in robot_connections(N_JOINTS)]


def master_run(
    plant: str,
    controller: str,
    *,
    steps: int = N_STEPS,
    exchange: str = "same-step",
    initial_exchange: bool = True,
    **controller_params,
) -> dict[str, np.ndarray]:
    """The robotfmu master's run: ``"q"``, ``"q_ref"``, ``"V"``, ``"e"`` as (steps + 1, joints)
    arrays, rows t_0 .. t_N."""
    from robotfmu.master import cosimulate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unconnected external-reference inputs
        r = cosimulate(
            {"plant": plant, "controller": controller},
            robot_connections(N_JOINTS),
            step_size=TS,
            stop_time=steps * TS,
            start_values={"controller": controller_params},
            exchange=exchange,
            initial_exchange=initial_exchange,
        )
    cols = {"q": "plant.q", "q_ref": "controller.q_ref", "V": "controller.V", "e": "controller.e"}
    return {k: np.array([r[f"{p}{j}"] for j in range(1, N_JOINTS + 1)]).T for k, p in cols.items()}


def gauss_seidel(plant: str, controller: str, *, steps: int = N_STEPS, **controller_params):
    """The Gauss-Seidel exchange written out (fmpy's low-level API, tests/fmi_helpers.py): per
    step, the plant first -- set its V, doStep, get q -- then the controller with that q(t_{k+1})
    already set -- doStep, get V. Connected inputs start at the outputs after initialization.
    Returns q(t_k), k = 0..steps."""
    from fmi_helpers import LowLevelFmu

    p, c = LowLevelFmu(plant, "plant"), LowLevelFmu(controller, "controller")
    p.initialize()
    c.initialize(**controller_params)
    qn = [f"q{j}" for j in range(1, N_JOINTS + 1)]
    vn = [f"V{j}" for j in range(1, N_JOINTS + 1)]
    try:
        V = c.get_many(vn)
        rows = [p.get_many(qn)]
        for k in range(steps):
            for n, x in zip(vn, V, strict=True):
                p.set(n, x)
            p.do_step(k * TS, TS)
            q = p.get_many(qn)
            for n, x in zip(qn, q, strict=True):
                c.set(n, x)
            c.do_step(k * TS, TS)
            V = c.get_many(vn)
            rows.append(q)
    finally:
        for f in (p, c):
            f.fmu.terminate()
            f.free()
    return np.array(rows)


def build_container(
    out_dir: Path,
    plant: str,
    controller: str,
    *,
    sequential: bool = False,
    controller_params: dict | None = None,
) -> Path:
    """fmu-manipulation-toolbox's FMU container (FMI 2 interface, step T_s) of plant and
    controller, linked by name, exposing the plant's q{j}; built in ``out_dir``."""
    import shutil

    from fmu_manipulation_toolbox.assembly import AssemblyNode

    out_dir.mkdir(parents=True, exist_ok=True)
    names = {}
    for kind, path in (("plant", plant), ("controller", controller)):
        names[kind] = Path(path).name
        shutil.copy(path, out_dir / names[kind])
    node = AssemblyNode(
        "container.fmu",
        step_size=TS,
        sequential=sequential,
        auto_link=False,
        auto_input=False,
        auto_output=False,
    )
    node.add_fmu(names["plant"])  # the order of the sequential (Gauss-Seidel) mode
    node.add_fmu(names["controller"])
    for src, dst in connections():
        (a, x), (b, y) = src.split("."), dst.split(".")
        node.add_link(names[a], x, names[b], y)
    for j in range(1, N_JOINTS + 1):
        node.add_output(names["plant"], f"q{j}", f"q{j}")
    for k, v in (controller_params or {}).items():
        node.add_start_value(names["controller"], k, str(v))
    node.make_fmu(out_dir, fmi_version=2)
    return out_dir / "container.fmu"


def run_container(path: Path, steps: int = N_STEPS) -> np.ndarray:
    """The container run by fmpy.simulate_fmu: q(t_k), k = 0..steps."""
    import fmpy

    r = fmpy.simulate_fmu(
        str(path),
        stop_time=steps * TS,
        output_interval=TS,
        output=[f"q{j}" for j in range(1, N_JOINTS + 1)],
    )
    return np.array([r[f"q{j}"] for j in range(1, N_JOINTS + 1)]).T


# --------------------------------------------------------------------------------------------
# the subprocess scripts: argv[1] is the JSON config, cfg["out"] the JSON file they write
# --------------------------------------------------------------------------------------------
#: libcosim (libcosimpy): its own fixed-step algorithm; records q after each step
LIBCOSIM_SCRIPT = textwrap.dedent(
    """
    import json, sys
    from fmpy import read_model_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    cfg = json.loads(sys.argv[1])
    ex = CosimExecution.from_step_size(step_size=round(cfg["step"] * 1e9))  # ns
    idx, vrs = {}, {}
    for name, path in cfg["fmus"].items():
        slave = CosimLocalSlave(fmu_path=path, instance_name=name)
        idx[name] = ex.add_local_slave(local_slave=slave)
        vrs[name] = {v.name: v.valueReference for v in read_model_description(path).modelVariables}
    for src, dst in cfg["connections"]:
        (a, x), (b, y) = src.split("."), dst.split(".")
        ex.connect_real_variables(idx[a], vrs[a][x], idx[b], vrs[b][y])
    for name, value in cfg["integers"].items():
        c, v = name.split(".")
        assert ex.integer_initial_value(idx[c], vrs[c][v], int(value))
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    rec = [vrs["plant"][f"q{j}"] for j in range(1, cfg["n"] + 1)]
    rows = []
    for _ in range(cfg["steps"]):
        ex.step()
        rows.append(obs.last_real_values(slave_index=idx["plant"], variable_references=rec))
    with open(cfg["out"], "w") as f:
        json.dump({"q": rows}, f)
    """
)

#: ecos with one parameter set given as is (a value name, a float, ...)
ECOS_PARAMETER_SCRIPT = textwrap.dedent(
    """
    import json, os, sys
    from ecospy import EcosSimulation, EcosSimulationStructure
    cfg = json.loads(sys.argv[1])
    ss = EcosSimulationStructure()
    ss.add_model("plant", cfg["plant"])
    ss.add_model("controller", cfg["controller"])
    for src, dst in cfg["connections"]:
        ss.make_real_connection(src.replace(".", "::"), dst.replace(".", "::"))
    ss.add_parameter_set("run", {"controller::" + k: v for k, v in cfg["params"].items()})
    sim = EcosSimulation(structure=ss, step_size=cfg["step"])
    sim.init(parameter_set="run")
    sim.step(cfg["steps"])
    q = [sim.get_real(f"plant::q{j}") for j in range(1, cfg["n"] + 1)]
    with open(cfg["out"], "w") as f:
        json.dump({"q": q, "method": sim.get_integer("controller::method")}, f)
    sim.terminate()
    sys.stdout.flush()
    os._exit(0)  # no freeing: see tests/test_interop.py (ecos and a <Clock>)
    """
)

#: cofmupy's Coordinator, Jacobi (its default), the controller's parameters as "initialization"
COFMUPY_SCRIPT = textwrap.dedent(
    """
    import json, sys, warnings
    warnings.simplefilter("ignore")
    from cofmupy import Coordinator
    cfg = json.loads(sys.argv[1])
    conf = {
        "root": "",
        "edge_sep": " -> ",
        "cosim_method": "jacobi",
        "iterative": False,
        "fmus": [
            {"id": "plant", "path": cfg["plant"]},
            {"id": "controller", "path": cfg["controller"], "initialization": cfg["params"]},
        ],
        "connections": [
            {
                "source": {"id": s.split(".")[0], "variable": s.split(".")[1]},
                "target": [{"id": t.split(".")[0], "variable": t.split(".")[1]}],
            }
            for s, t in cfg["connections"]
        ],
        "data_storages": [],
    }
    c = Coordinator()
    c.start(conf)
    for _ in range(cfg["steps"]):
        c.do_step(cfg["step"])
    res = c.get_results()
    q = [list(res[("plant", f"q{j}")]) for j in range(1, cfg["n"] + 1)]
    with open(cfg["out"], "w") as f:
        json.dump({"q": q, "time": c.master.current_time}, f)
    """
)
