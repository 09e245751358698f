"""The FMUs in importers nobody here wrote (fmpy.simulate_fmu, fmpy.ssp, ecos), the SSP archive,
and a source-only FMU rebuilt by `fmpy compile`.

Reference: the robotfmu master (robotfmu.master.cosimulate). It reads q(t_k), ticks the controller
with it, writes V(t_k) to the plant, then steps both ("same-step"). fmpy.ssp and ecos are Jacobi
masters: they step every FMU, read every output, then pass the outputs on, so the controller's
V(t_k) is read *before* q(t_k) reaches it. Consequences, asserted below:

- controller delay = 1 (the exported SSP's default): V(t_k) is the command computed at t_{k-1}
  from q(t_{k-1}), independent of q(t_k), so every engine computes the same run as the master
  (to rounding);
- delay = 0: each engine equals an explicit Jacobi loop written here on fmpy's low-level API
  (`_jacobi`), which differs from the master's same-step run by a few hundredths of a radian,
  and the master's own Jacobi exchange (``exchange="jacobi"``; ``initial_exchange=False`` for
  fmpy.ssp, which starts every connected input at 0.0) equals them to 1e-12 -- the explicit
  loop bit for bit, on both stepping engines, FMI 2 and the FMI 3 clock ticked in Event Mode.

Where a test here bounds a tracking error, plant and controller share the C model, so a bug in
it would cancel in the loop: the references for the model are the numpy ones of
tests/test_paper_claims.py. The numbers docs/using-the-fmus.md prints are held to these runs
(test_docs_jacobi_table, test_docs_limits_arithmetic, the snippets' SNIPPET_CHECKS).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from doc_claims import (
    DOCS,
    README,
    check_digits,
    check_order,
    printed,
    same_digits,
    table_rows,
    to_float,
)
from fmi_helpers import require_ecospy
from lxml import etree

from robotfmu import ssp

N_JOINTS = 6
TS = 0.01
N_STEPS = 200  # 2 s: the default reference moves every joint 0 -> 1 rad in 2 s
STOP = N_STEPS * TS
DOC = DOCS


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _q_columns(get, names=("q",)) -> np.ndarray:
    return np.array([[get(f"{n}{j}") for n in names for j in range(1, N_JOINTS + 1)]]).ravel()


def _master(
    plant: str,
    controller: str,
    *,
    stop=STOP,
    measured=False,
    exchange="same-step",
    initial_exchange=True,
    engine="auto",
    **controller_params,
):
    """The robotfmu master (``exchange="jacobi"``: ecos' scheme; with ``initial_exchange=False``
    fmpy.ssp's). Returns (q, e), rows t_0 .. t_N."""
    from robotfmu.master import cosimulate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # unconnected external-reference inputs
        r = cosimulate(
            {"plant": plant, "controller": controller},
            ssp.robot_connections(N_JOINTS, measured_velocity=measured),
            step_size=TS,
            stop_time=stop,
            start_values={"controller": controller_params},
            exchange=exchange,
            initial_exchange=initial_exchange,
            engine=engine,
        )
    q = np.array([r[f"plant.q{j}"] for j in range(1, N_JOINTS + 1)]).T
    e = np.array([r[f"controller.e{j}"] for j in range(1, N_JOINTS + 1)]).T
    return q, e


def _jacobi(plant: str, controller: str, *, initial_exchange: bool, **controller_params):
    """The Jacobi exchange written out on fmpy's FMI 2 API: per step, for each FMU: set its
    inputs, doStep, get its outputs; then pass every output to the connected inputs.
    ``initial_exchange``: pass the outputs once after initialization (ecos) or start every
    connected input at 0.0 (fmpy.ssp). Returns q(t_k), k = 0..N_STEPS (row 0: q(t_0))."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    conns = ssp.robot_connections(N_JOINTS)
    fmus, vrs, dirs = {}, {}, []
    for name, path in (("plant", plant), ("controller", controller)):
        md = read_model_description(path)
        d = extract(path)
        dirs.append(d)
        f = FMU2Slave(
            guid=md.guid,
            unzipDirectory=d,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        vrs[name] = {v.name: v.valueReference for v in md.modelVariables}
        for k, val in (controller_params if name == "controller" else {}).items():
            f.setInteger([vrs[name][k]], [int(val)])
        f.enterInitializationMode()
        f.exitInitializationMode()
        fmus[name] = f

    def get(q):
        c, v = q.split(".")
        return fmus[c].getReal([vrs[c][v]])[0]

    def set_(q, x):
        c, v = q.split(".")
        fmus[c].setReal([vrs[c][v]], [x])

    inputs = {dst: (get(src) if initial_exchange else 0.0) for src, dst in conns}
    rows = [[get(f"plant.q{j}") for j in range(1, N_JOINTS + 1)]]
    try:
        for k in range(N_STEPS):
            outputs = {}
            for name in ("plant", "controller"):
                for dst, x in inputs.items():
                    if dst.startswith(name + "."):
                        set_(dst, x)
                fmus[name].doStep(currentCommunicationPoint=k * TS, communicationStepSize=TS)
                for src, _ in conns:
                    if src.startswith(name + "."):
                        outputs[src] = get(src)
            inputs = {dst: outputs[src] for src, dst in conns}
            rows.append([outputs[f"plant.q{j}"] for j in range(1, N_JOINTS + 1)])
    finally:
        for f in fmus.values():
            f.terminate()
            f.freeInstance()
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)
    return np.array(rows)


def _fmpy_ssp(path) -> tuple[np.ndarray, np.ndarray]:
    """fmpy.ssp.simulate_ssp with the archive's experiment and parameters. fmpy labels the
    values after the step [t, t + h] with t: row i holds q(t_{i+1}). Returns (q, e) with
    q(t_1) .. q(t_N) (rows)."""
    from fmpy.ssp.simulation import simulate_ssp

    ex = ssp.read_experiment(path)
    r = simulate_ssp(
        str(path),
        stop_time=ex.stop_time,
        step_size=ex.step_size,
        parameter_set=ssp.fmpy_parameter_set(path),
    )
    q = np.array([r[f"plant.q{j}"] for j in range(1, N_JOINTS + 1)]).T
    e = np.array([r[f"controller.e{j}"] for j in range(1, N_JOINTS + 1)]).T
    return q, e


_ECOS_SCRIPT = textwrap.dedent(
    """
    import json, os, sys
    from ecospy import EcosSimulation, EcosSimulationStructure
    cfg = json.loads(sys.argv[1])
    n, steps = cfg["n"], cfg["steps"]
    if cfg.get("ssp"):
        sim = EcosSimulation(ssp_path=cfg["ssp"], step_size=cfg["step"])
        sim.init(parameter_set=cfg["parameter_set"])
    else:
        ss = EcosSimulationStructure()
        ss.add_model("plant", cfg["plant"])
        ss.add_model("controller", cfg["controller"])
        for src, dst in cfg["connections"]:
            ss.make_real_connection(src.replace(".", "::"), dst.replace(".", "::"))
        params = {"controller::" + k: v for k, v in cfg["controller_params"].items()}
        if params:
            ss.add_parameter_set("p", params)
        sim = EcosSimulation(structure=ss, step_size=cfg["step"])
        sim.init(parameter_set="p" if params else None)
    rows = []
    def record():
        rows.append([sim.get_real(f"plant::q{j}") for j in range(1, n + 1)])
    record()
    for _ in range(steps):
        sim.step()
        record()
    sim.terminate()
    with open(cfg["out"], "w") as f:
        json.dump({"q": rows, "time": sim.get_time()}, f)
    if cfg.get("free"):  # free the models and exit normally
        del sim
        sys.exit(0)
    # ecospy 0.7.2 aborts ("double free or corruption") when it frees a model whose FMI 3
    # modelDescription declares a <Clock>: leave without freeing (the results are written).
    sys.stdout.flush()
    os._exit(0)
    """
)


def _ecos(tmp_path, **cfg) -> np.ndarray:
    """Run ecos in a subprocess (see _ECOS_SCRIPT) and return q(t_k), k = 0..N_STEPS."""
    require_ecospy()
    out = tmp_path / f"ecos_{len(list(tmp_path.glob('ecos_*')))}.json"
    cfg = {"n": N_JOINTS, "steps": N_STEPS, "step": TS, "out": str(out), **cfg}
    cfg.setdefault("connections", ssp.robot_connections(N_JOINTS))
    cfg.setdefault("controller_params", {})
    proc = subprocess.run(
        [sys.executable, "-c", _ECOS_SCRIPT, json.dumps(cfg)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0 and out.exists(), f"ecos failed:\n{proc.stdout}\n{proc.stderr}"
    data = json.loads(out.read_text())
    assert data["time"] == pytest.approx(STOP, abs=1e-9)
    return np.array(data["q"])


# --------------------------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmus(request, tmp_path_factory):
    """{(kind, fmi_version): path} of the puma560 FMUs: from the session fixture
    ``built_fmus`` (tests/conftest.py) when there is one, else built here."""
    try:
        cache = request.getfixturevalue("built_fmus")
        if hasattr(cache, "kind"):
            return {
                (kind, v): str(path)
                for kind in ("plant", "controller", "controller_noclock")
                for v, path in cache.kind("puma560", kind).items()
            }
        return {key: str(path) for key, path in cache("puma560").items()}
    except pytest.FixtureLookupError:
        from robotfmu.builder import build_fmus

        out = tmp_path_factory.mktemp("interop_fmus")
        paths = build_fmus("puma560", out_dir=out)
        found = {
            (kind, int(p.stem[-1])): str(p)
            for p in paths
            for kind in ("plant", "controller")
            if f"_{kind}_fmi" in p.name
        }
        if ("controller", 2) not in found:
            pytest.skip("the controller FMU cannot be built in this installation")
        return found


@pytest.fixture(scope="module")
def ssp_fmi2(fmus, tmp_path_factory):
    """The default export: FMI 2.0, delay = 1, velocity by backward difference."""
    out = tmp_path_factory.mktemp("ssp") / "puma560_fmi2.ssp"
    return ssp.export_ssp(out, fmus[("plant", 2)], fmus[("controller", 2)], stop_time=STOP)


@pytest.fixture(scope="module")
def ssp_fmi2_delay0(fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("ssp") / "puma560_fmi2_delay0.ssp"
    return ssp.export_ssp(out, fmus[("plant", 2)], fmus[("controller", 2)], stop_time=STOP, delay=0)


@pytest.fixture(scope="module")
def master_runs(fmus):
    """robotfmu master, FMI 2: {delay: (q, e)}; q rows are t_0 .. t_N."""
    p, c = fmus[("plant", 2)], fmus[("controller", 2)]
    return {d: _master(p, c, delay=d) for d in (0, 1)}


@pytest.fixture(scope="module")
def jacobi_runs(fmus):
    """robotfmu master with the Jacobi exchange, FMI 2: {(delay, initial_exchange): q}."""
    p, c = fmus[("plant", 2)], fmus[("controller", 2)]
    return {
        (d, ie): _master(p, c, delay=d, exchange="jacobi", initial_exchange=ie)[0]
        for d in (0, 1)
        for ie in (True, False)
    }


@pytest.mark.parametrize("delay", [0, 1])
def test_master_jacobi_is_the_explicit_jacobi_loop(fmus, jacobi_runs, delay):
    """The master's Jacobi exchange is the explicit loop `_jacobi` bit for bit: with and
    without the initial exchange, python and native engine, and with the FMI 3 pair (clock
    ticked in Event Mode: the clocked outputs are read before the clocked inputs are set)."""
    p2, c2, p3, c3 = (
        fmus[("plant", 2)],
        fmus[("controller", 2)],
        fmus[("plant", 3)],
        fmus[("controller", 3)],
    )
    for ie in (True, False):
        ref = _jacobi(p2, c2, initial_exchange=ie, delay=delay)
        np.testing.assert_array_equal(jacobi_runs[(delay, ie)], ref)
        py = _master(p2, c2, delay=delay, exchange="jacobi", initial_exchange=ie, engine="python")
        np.testing.assert_array_equal(py[0], ref)
        q3, _ = _master(p3, c3, delay=delay, exchange="jacobi", initial_exchange=ie)
        np.testing.assert_array_equal(q3, ref)
    assert np.abs(ref[-1] - 1.0).max() < 0.01  # the arm reached the goal


# --------------------------------------------------------------------------------------------
# the SSP archive
# --------------------------------------------------------------------------------------------
def _schema(name: str) -> etree.XMLSchema:
    import fmpy

    return etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "ssp" / "schema" / name)))


def test_ssp_archive_is_valid_ssp_1_0(ssp_fmi2, fmus):
    ssd_schema = _schema("SystemStructureDescription.xsd")
    ssv_schema = _schema("SystemStructureParameterValues.xsd")
    with zipfile.ZipFile(ssp_fmi2) as zf:
        names = set(zf.namelist())
        ssd = etree.fromstring(zf.read("SystemStructure.ssd"))
        assert ssd_schema.validate(ssd), ssd_schema.error_log
        ssvs = {n: etree.fromstring(zf.read(n)) for n in names if n.endswith(".ssv")}
    assert set(ssvs) == {"resources/plant.ssv", "resources/controller.ssv"}
    for doc in ssvs.values():
        assert ssv_schema.validate(doc), ssv_schema.error_log
    assert {Path(fmus[("plant", 2)]).name, Path(fmus[("controller", 2)]).name} <= {
        Path(n).name for n in names if n.startswith("resources/")
    }
    assert ssp.validate_ssp(ssp_fmi2) == []

    ns = ssp.NS
    comps = ssd.findall("ssd:System/ssd:Elements/ssd:Component", ns)
    assert [c.get("name") for c in comps] == ["plant", "controller"]
    conns = {
        (
            c.get("startElement") + "." + c.get("startConnector"),
            c.get("endElement") + "." + c.get("endConnector"),
        )
        for c in ssd.findall("ssd:System/ssd:Connections/ssd:Connection", ns)
    }
    assert conns == set(ssp.robot_connections(N_JOINTS))
    assert len(conns) == 2 * N_JOINTS  # V and q; qd only with measured velocity
    ex = ssp.read_experiment(ssp_fmi2)
    assert (ex.start_time, ex.stop_time, ex.step_size) == (0.0, STOP, TS)

    # the parameter values: the controller's delay = 1 and T_s; no robot-description values
    pset = {p.name: p.value for p in ssp.fmpy_parameter_set(ssp_fmi2).parameters}
    assert pset["controller.delay"] == 1 and pset["controller.Ts"] == TS
    assert pset["controller.Kp"] == 1000.0 and pset["plant.q_start2"] == 0.0
    assert not any(re.fullmatch(r"\w+\.(m|R|Km|dh_a)\d", n) for n in pset)


def test_ssp_measured_velocity_and_all_parameters(fmus, tmp_path):
    out = ssp.export_ssp(
        tmp_path / "mv.ssp",
        fmus[("plant", 2)],
        fmus[("controller", 2)],
        measured_velocity=True,
        all_parameters=True,
        plant_parameters={"q_start2": 0.25, "m3": 4.9},
    )
    assert ssp.validate_ssp(out) == []
    ssd = etree.fromstring(zipfile.ZipFile(out).read("SystemStructure.ssd"))
    n_conn = len(ssd.findall("ssd:System/ssd:Connections/ssd:Connection", ssp.NS))
    assert n_conn == 3 * N_JOINTS
    pset = {p.name: (p.type, p.value) for p in ssp.fmpy_parameter_set(out).parameters}
    assert pset["controller.velocity_source"] == ("Integer", 1)
    assert pset["plant.q_start2"] == ("Real", 0.25) and pset["plant.m3"] == ("Real", 4.9)
    # Booleans are passed to fmpy as 0.0/1.0 (fmpy sets `value != 0.0`)
    assert pset["plant.coulomb_friction"] == ("Boolean", 0.0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"step_size": 0.0}, "step_size = 0.0 s: must be finite and > 0"),
        ({"stop_time": -1.0}, "need start < stop"),
        ({"controller_parameters": {"Kq": 1.0}}, "unknown variable 'Kq' in controller"),
        ({"controller_parameters": {"Kp": "fast"}}, "controller.Kp = 'fast': expected a number"),
        ({"controller_parameters": {"delay": 0.5}}, "controller.delay = 0.5: expected an integer"),
        ({"plant_parameters": {"q1": 0.0}}, "plant.q1: causality 'output' cannot be"),
    ],
)
def test_ssp_export_bad_input(fmus, tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        ssp.export_ssp(tmp_path / "x.ssp", fmus[("plant", 2)], fmus[("controller", 2)], **kwargs)
    assert not (tmp_path / "x.ssp").exists()


def test_write_ssp_bad_connections(fmus, tmp_path):
    comps = [
        ssp.Component("plant", fmus[("plant", 2)]),
        ssp.Component("ctl", fmus[("controller", 2)]),
    ]
    cases = [
        (("plant.q1", "ctl.V1"), "ctl.V1 is not an input (output)"),
        (("ctl.V1", "plant.V9"), "unknown variable 'V9' in plant"),
        (("robot.V1", "plant.V1"), "no component 'robot'"),
        (("ctlV1", "plant.V1"), "expected '<component>.<variable>'"),
    ]
    for conn, message in cases:
        with pytest.raises(ValueError, match=re.escape(message)):
            ssp.write_ssp(tmp_path / "x.ssp", comps, [conn], step_size=TS, stop_time=1.0)
    with pytest.raises(ValueError, match="is connected twice"):
        ssp.write_ssp(
            tmp_path / "x.ssp", comps, [("ctl.V1", "plant.V1")] * 2, step_size=TS, stop_time=1.0
        )
    with pytest.raises(FileNotFoundError, match="does not exist"):
        ssp.write_ssp(
            tmp_path / "x.ssp",
            [ssp.Component("a", tmp_path / "none.fmu")],
            [],
            step_size=TS,
            stop_time=1.0,
        )


def test_cli_export_ssp(fmus, tmp_path, capsys):
    from robotfmu import cli

    out = tmp_path / "cli.ssp"
    argv = [
        "export-ssp",
        "--plant",
        fmus[("plant", 2)],
        "--controller",
        fmus[("controller", 2)],
        "--out",
        str(out),
        "--stop-time",
        "1.5",
        "--set",
        "controller.Kp=900",
        "--set",
        "plant.q_start1=0.1",
    ]
    assert cli.main(argv) == 0
    assert capsys.readouterr().out.strip() == str(out)
    assert ssp.validate_ssp(out) == []
    pset = {p.name: p.value for p in ssp.fmpy_parameter_set(out).parameters}
    assert pset["controller.Kp"] == 900.0 and pset["plant.q_start1"] == 0.1
    assert pset["controller.delay"] == 1
    assert ssp.read_experiment(out).stop_time == 1.5
    assert cli.main([*argv, "--set", "Kp=900"]) == 2
    assert "expected plant.<variable>=<value>" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# fmpy.simulate_fmu on each FMU alone
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_simulate_fmu_each_fmu_alone(fmus, version):
    """fmpy's own simulator runs each FMU standalone and gets what the robotfmu master gets:
    the plant with constant voltages, the controller on a constant measurement q = 0 (its
    internal clock samples every T_s inside doStep)."""
    import fmpy

    from robotfmu.master import cosimulate

    cases = {
        "plant": ({"V1": 2.0, "V2": -5.0, "V3": 3.0}, ["q1", "q2", "q3", "qd2", "i2", "tau2"]),
        "controller": ({}, ["V1", "V2", "V3", "e2", "q_ref2", "qdd_ref2"]),
    }
    for kind, (start, outputs) in cases.items():
        path = fmus[(kind, version)]
        r = fmpy.simulate_fmu(
            path, stop_time=1.0, output_interval=TS, start_values=start, output=outputs
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = cosimulate(
                {kind: path}, [], step_size=TS, stop_time=1.0, start_values={kind: start}
            )
        assert len(r) == 101 and np.allclose(r["time"], np.arange(101) * TS, atol=1e-12)
        for name in outputs:
            np.testing.assert_allclose(r[name], m[f"{kind}.{name}"], rtol=0, atol=1e-12)
    # and the numbers are not trivial: the arm moves, the controller commands
    assert abs(r["V2"][0]) > 1.0 and r["q_ref2"][-1] == pytest.approx(0.5, abs=1e-12)


def test_fmpy_simulate_fmu_event_mode_never_ticks_the_clock(fmus):
    """fmpy.simulate_fmu(use_event_mode=True) instantiates the FMI 3 controller with event mode
    but never calls fmi3SetClock: the clocked outputs cannot be read (FMI 3.0: only while the
    clock is active), an error status, not a crash. The default (no event mode) runs."""
    import fmpy
    from fmpy.fmi1 import FMICallException

    with pytest.raises(FMICallException, match="fmi3GetFloat64 failed"):
        fmpy.simulate_fmu(
            fmus[("controller", 3)],
            stop_time=0.05,
            output_interval=TS,
            output=["V2"],
            use_event_mode=True,
        )


# --------------------------------------------------------------------------------------------
# fmpy.ssp.simulate_ssp
# --------------------------------------------------------------------------------------------
def test_fmpy_simulate_ssp_equals_master_with_delay(ssp_fmi2, master_runs, jacobi_runs):
    q_master, e_master = master_runs[1]
    q, e = _fmpy_ssp(ssp_fmi2)
    assert q.shape == (N_STEPS, N_JOINTS)
    np.testing.assert_allclose(q, q_master[1:], rtol=0, atol=1e-13)
    dev = float(np.abs(q - q_master[1:]).max())
    if dev > 0:  # docs: round-off (x2); bit for bit is as good
        check_order(DOC, "(own API and SSP; FMI 2 and 3) | 1 | {} rad (round-off;", dev)
    np.testing.assert_allclose(q, jacobi_runs[(1, False)][1:], rtol=0, atol=1e-12)
    assert np.abs(q[-1] - 1.0).max() < 1e-3  # the arm reached the goal
    assert np.abs(e_master).max() < 0.008  # within the paper's digital tracking spec
    # The e{j} a Jacobi master records is read after doStep, before q(t_{k+1}) arrives: the
    # tick t_{k+1} evaluated with the held q(t_k), i.e. q_ref(t_{k+1}) - q(t_k).
    q_ref = e_master + q_master  # the master's e = q_ref - q at each tick
    np.testing.assert_allclose(e, q_ref[1:] - q_master[:-1], rtol=0, atol=1e-9)
    assert np.abs(e).max() > 0.008  # ~ q_ref' T_s = 0.9375 rad/s * 0.01 s at mid-move


def test_fmpy_simulate_ssp_delay0_is_the_jacobi_exchange(
    ssp_fmi2_delay0, fmus, master_runs, jacobi_runs
):
    """delay = 0 under fmpy.ssp: V(t_k) is read before q(t_k) arrives (and every connected
    input starts at 0.0). That run equals the explicit Jacobi loop and the master's Jacobi
    exchange without the initial exchange, and is NOT the master's same-step run."""
    q, _ = _fmpy_ssp(ssp_fmi2_delay0)
    ref = _jacobi(fmus[("plant", 2)], fmus[("controller", 2)], initial_exchange=False, delay=0)
    np.testing.assert_allclose(q, ref[1:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(q, jacobi_runs[(0, False)][1:], rtol=0, atol=1e-12)
    dev = np.abs(q - master_runs[0][0][1:]).max()
    assert 0.01 < dev < 0.1, dev  # 0.031 rad measured


def test_docs_jacobi_table(master_runs, jacobi_runs):
    """docs/using-the-fmus.md, "Same-step and one-step-delayed masters": the max tracking error
    of the master with delay 0 and 1 and of the Jacobi exchange (fmpy.ssp's and ecos' scheme:
    the master's Jacobi runs, which the tests here equal to fmpy.ssp and ecos to 1e-12) with
    delay 0 and 1, the Jacobi run's deviation from the same-step run, and the q_ref' T_s it
    is compared with (digits)."""
    from robotfmu import load_robot
    from robotfmu.control import QuinticTrajectory

    traj = QuinticTrajectory.for_robot(load_robot("puma560"))
    t = np.arange(N_STEPS + 1) * TS
    q_ref, qd_ref, _ = traj.sample(t)
    same = {d: float(np.abs(master_runs[d][1]).max()) for d in (0, 1)}  # the controller's e
    track = {k: float(np.abs(q_ref - q).max()) for k, q in jacobi_runs.items()}
    dev = {k: float(np.abs(q - master_runs[k[0]][0]).max()) for k, q in jacobi_runs.items()}
    rows = table_rows(DOC, "| engine | delay |")
    assert [r[:2] for r in rows] == [
        ["robotfmu master", "0"],
        ["robotfmu master", "1"],
        [
            "fmpy.ssp (FMI 2), libcosim (FMI 2), container, cofmupy (FMI 3), "
            "ecos (own API and SSP; FMI 2 and 3)",
            "1",
        ],
        ["fmpy.ssp, ecos, libcosim, container, cofmupy", "0"],
    ]
    bad = []
    for (_, delay, vs, err), ref in zip(rows, (same[0], same[1], None, None), strict=True):
        jac = [track[(int(delay), ie)] for ie in (True, False)] if ref is None else [ref]
        if not all(same_digits(x, err.split()[0]) for x in jac):
            bad.append(f"delay {delay}: prints {err}, computed {jac}")
        if vs.startswith("0.0"):  # the Jacobi run against the same-step run
            d = [dev[(int(delay), ie)] for ie in (True, False)]
            if not all(same_digits(x, vs.split()[0]) for x in d):
                bad.append(f"delay {delay}: prints {vs}, computed {d}")
    assert not bad, "\n".join(bad)
    assert dev[(1, True)] == dev[(1, False)] == 0.0  # delay 1: the same run, bit for bit
    check_digits(DOC, "the tracking error grows to {} rad (paper's spec", track[(0, True)])
    check_digits(DOC, "up to q̇_ref·T_s ≈ {} rad larger", float(np.max(qd_ref)) * TS)


def test_docs_limits_arithmetic():
    """The limits table's derived numbers: the longest doStep max_steps allows at the default
    h_max (the plant table's start values), and the resolution of t at the largest time."""
    from robotfmu import load_robot
    from robotfmu._fmu_src.plant.variables import plant_table

    start = {v.name: v.start for v in plant_table(load_robot("puma560"))}
    h_max, _ = printed(DOC, "(at the default h_max = {} s: a `doStep` longer than {} s)")
    assert to_float(h_max) == start["h_max"]
    check_digits(DOC, "a `doStep` longer than {} s)", start["max_steps"] * start["h_max"])
    limit = to_float(printed(DOC, "| \\|t\\| ≤ {} s | keeps t resolved to")[0])
    check_digits(DOC, "keeps t resolved to {} s", float(np.spacing(limit)))


def test_ssp_of_another_robot_planar2(tmp_path):
    """The export is generic over the number of joints: the 2-joint arm through the CLI's
    build path, run by fmpy.ssp, equals the robotfmu master with delay = 1."""
    from fmpy.ssp.simulation import simulate_ssp

    from robotfmu import cli
    from robotfmu.master import cosimulate

    out = tmp_path / "planar2.ssp"
    assert cli.main(["export-ssp", "--robot", "planar2", "--out", str(out)]) == 0
    assert ssp.validate_ssp(out) == []
    ex = ssp.read_experiment(out)
    r = simulate_ssp(
        str(out), stop_time=STOP, step_size=ex.step_size, parameter_set=ssp.fmpy_parameter_set(out)
    )
    assert "plant.q2" in r.dtype.names and "plant.q3" not in r.dtype.names
    tmp = tmp_path / "x"
    with zipfile.ZipFile(out) as zf:
        zf.extractall(tmp)
    fmu = {
        k: str(next((tmp / "resources").glob(f"planar2_{k}_fmi2.fmu")))
        for k in ("plant", "controller")
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = cosimulate(
            fmu,
            ssp.robot_connections(2),
            step_size=TS,
            stop_time=STOP,
            start_values={"controller": {"delay": 1}},
        )
    for j in (1, 2):
        np.testing.assert_allclose(r[f"plant.q{j}"], m[f"plant.q{j}"][1:], rtol=0, atol=1e-9)
        assert abs(r[f"plant.q{j}"][-1] - 1.0) < 1e-2


def test_fmpy_simulate_ssp_runs_fmi2_only(fmus, tmp_path):
    """fmpy.ssp instantiates every component as FMI 1.0 or FMU2Slave: an FMI 3.0 archive (valid
    SSP, run by ecos below) fails there -- hence the FMI 2.0 default of export-ssp."""
    from fmpy.ssp.simulation import simulate_ssp

    out = ssp.export_ssp(tmp_path / "fmi3.ssp", fmus[("plant", 3)], fmus[("controller", 3)])
    assert ssp.validate_ssp(out) == []
    with pytest.raises(Exception, match=r"binaries/linux64/puma560_\w+\.so"):
        simulate_ssp(str(out), stop_time=0.05, step_size=TS)


# --------------------------------------------------------------------------------------------
# ecos
# --------------------------------------------------------------------------------------------
def test_ecos_own_api_fmi2(fmus, master_runs, jacobi_runs, tmp_path):
    p, c = fmus[("plant", 2)], fmus[("controller", 2)]
    q1 = _ecos(tmp_path, plant=p, controller=c, controller_params={"delay": 1})
    np.testing.assert_allclose(q1, master_runs[1][0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(q1, jacobi_runs[(1, True)], rtol=0, atol=1e-12)
    q0 = _ecos(tmp_path, plant=p, controller=c)
    ref = _jacobi(p, c, initial_exchange=True, delay=0)
    np.testing.assert_allclose(q0, ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(q0, jacobi_runs[(0, True)], rtol=0, atol=1e-12)
    dev = np.abs(q0 - master_runs[0][0]).max()
    assert 0.01 < dev < 0.1, dev  # 0.031 rad measured


def test_ecos_own_api_fmi3(fmus, tmp_path):
    """FMI 3.0 in ecos: instantiated without event mode, the controller samples itself."""
    p, c = fmus[("plant", 3)], fmus[("controller", 3)]
    q = _ecos(tmp_path, plant=p, controller=c, controller_params={"delay": 1})
    q_master, _ = _master(p, c, delay=1)  # the master ticks the FMI 3 clock
    np.testing.assert_allclose(q, q_master, rtol=0, atol=1e-13)
    q_jacobi, _ = _master(p, c, delay=1, exchange="jacobi")
    np.testing.assert_allclose(q, q_jacobi, rtol=0, atol=1e-12)


def test_ecos_runs_and_frees_the_controller_without_clock(fmus, built_fmus, tmp_path):
    """The FMI 3.0 controller build without the clock: ecos loads it, computes exactly what it
    computes with the clocked build (both sample themselves: ecos never uses event mode) and,
    unlike with the clocked build, frees it and exits normally."""
    p = fmus[("plant", 3)]
    noclock = built_fmus.kind("puma560", "controller_noclock")[3]
    q = _ecos(tmp_path, plant=p, controller=noclock, controller_params={"delay": 1}, free=True)
    q_clocked = _ecos(
        tmp_path, plant=p, controller=fmus[("controller", 3)], controller_params={"delay": 1}
    )
    assert np.array_equal(q, q_clocked)
    assert np.abs(q[-1] - 1.0).max() < 1e-2  # the arm reached the goal


def test_ecos_loads_the_ssp_archive(ssp_fmi2, master_runs, jacobi_runs, tmp_path):
    q = _ecos(tmp_path, ssp=str(ssp_fmi2), parameter_set=ssp.PARAMETER_SET_NAME)
    np.testing.assert_allclose(q, master_runs[1][0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(q, jacobi_runs[(1, True)], rtol=0, atol=1e-12)


def test_ecos_loads_the_fmi3_ssp_archive(fmus, tmp_path):
    out = ssp.export_ssp(
        tmp_path / "fmi3.ssp",
        fmus[("plant", 3)],
        fmus[("controller", 3)],
        stop_time=STOP,
        measured_velocity=True,
    )
    assert ssp.validate_ssp(out) == []
    q = _ecos(tmp_path, ssp=str(out), parameter_set=ssp.PARAMETER_SET_NAME)
    q_master, _ = _master(
        fmus[("plant", 3)], fmus[("controller", 3)], measured=True, delay=1, velocity_source=1
    )
    np.testing.assert_allclose(q, q_master, rtol=0, atol=1e-9)


# --------------------------------------------------------------------------------------------
# a source-only FMU rebuilt by `fmpy compile`
# --------------------------------------------------------------------------------------------
def test_source_only_controller_rebuilt_by_fmpy_compile(fmus, master_runs, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("fmpy compile needs cmake")
    src = tmp_path / "controller_source_only.fmu"
    with zipfile.ZipFile(fmus[("controller", 2)]) as zin, zipfile.ZipFile(src, "w") as zout:
        for item in zin.infolist():
            if not item.filename.startswith("binaries/"):
                zout.writestr(item, zin.read(item.filename))
    assert not any(n.startswith("binaries/") for n in zipfile.ZipFile(src).namelist())
    proc = subprocess.run(
        [sys.executable, "-m", "fmpy", "compile", str(src)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "binaries/linux64/puma560_controller.so" in zipfile.ZipFile(src).namelist()
    q, _ = _master(fmus[("plant", 2)], str(src), delay=1)
    np.testing.assert_allclose(q, master_runs[1][0], rtol=0, atol=1e-12)


# --------------------------------------------------------------------------------------------
# the snippets of docs/using-the-fmus.md run
# --------------------------------------------------------------------------------------------
def _doc_snippets() -> list[tuple[str, str]]:
    text = DOC.read_text()
    blocks = re.findall(r"<!-- snippet: (\S+) -->\s*```python\n(.*?)```", text, flags=re.S)
    return blocks


def test_docs_snippets_are_tested():
    names = [n for n, _ in _doc_snippets()]
    assert {
        "fmpy-simulate-fmu",
        "fmi3-clock-sequence",
        "robotfmu-master",
        "fmpy-ssp",
        "ecos-api",
        "ecos-ssp",
    } <= set(names), names


def _check_clock_sequence(ns: dict, out: str) -> None:
    """First tick: gravity compensation (q = 0, reference at rest: V = g(0) R / (G Km)); last:
    every joint saturated at +-V_max (q held at 0 while the reference moved away)."""
    from robotfmu import dynamics, load_robot

    puma = load_robot("puma560")
    V = np.array(ns["V"])
    g = dynamics.gravity_torque(puma, np.zeros(6)) / puma.input_gain
    np.testing.assert_allclose(V[0], g, rtol=1e-9, atol=1e-12)
    assert abs(V[0][1]) > 1.0  # the shoulder holds the arm
    np.testing.assert_array_equal(np.abs(V[-1]), puma.voltage_limit)
    check_digits(DOC, "last: saturated at +-{} V", float(puma.voltage_limit.max()))


def _check_master(ns: dict, out: str) -> None:
    check_digits(DOC, "for j in range(1, 7))) # {} rad", float(out.split()[-1]))


def _check_session(ns: dict, out: str) -> None:
    errors, engine = ns["errors"], ns["r"].engine
    texts = printed(DOC, "print(r.engine, errors) # native {{}: {}, {}: {}}")
    assert engine == "native", engine  # the comment says so (gcc is there: the tests build)
    assert [to_float(t) for t in texts[0::2]] == list(errors)
    check_digits(DOC, "# native {{}: {}, {}: {}}", *[x for kp in errors for x in (kp, errors[kp])])


def _check_simulate_fmu(ns: dict, out: str) -> None:
    check_digits(DOC, "# q_ref2(1 s) = {} rad: half way", float(ns["ctl"]["q_ref2"][-1]))


def _check_fmpy_ssp(ns: dict, out: str) -> None:
    """fmpy.ssp's 301 rows for 3 s: the last labelled 3.0 s holds the step that ends at 3.01 s."""
    r, ex = ns["result"], ns["ex"]
    texts = printed(DOC, "{} steps for {} s (the last one ends at {} s)")
    n, stop, end = (to_float(t) for t in texts)
    assert len(r) == n and (ex.start_time, ex.stop_time, ex.step_size) == (0.0, stop, TS)
    assert float(r["time"][-1]) + ex.step_size == pytest.approx(end, abs=1e-9)


#: what each snippet's printed comment says, checked (the ecos snippets print positions only)
SNIPPET_CHECKS = {
    "fmi3-clock-sequence": _check_clock_sequence,
    "robotfmu-master": _check_master,
    "robotfmu-session": _check_session,
    "fmpy-simulate-fmu": _check_simulate_fmu,
    "fmpy-ssp": _check_fmpy_ssp,
}


@pytest.mark.parametrize("name", [n for n, _ in (_doc_snippets() if DOC.exists() else [])])
def test_docs_snippet_runs(name, fmus, tmp_path, monkeypatch, capsys):
    """Each snippet runs, and what its comments say it prints is what it prints
    (SNIPPET_CHECKS: the numbers parsed from the comments, to their printed digits)."""
    code = dict(_doc_snippets())[name]
    if "ecospy" in code:
        require_ecospy()
    dist = tmp_path / "dist"
    dist.mkdir()
    for path in fmus.values():
        shutil.copy(path, dist / Path(path).name)
    ssp.export_ssp(dist / "puma560_fmi2.ssp", fmus[("plant", 2)], fmus[("controller", 2)])
    monkeypatch.chdir(tmp_path)
    if "ecospy" in code:  # ecos in a subprocess (see _ECOS_SCRIPT for why)
        script = code + "\nimport os, sys\nsys.stdout.flush()\nos._exit(0)\n"
        proc = subprocess.run(
            [sys.executable, "-c", script],
            capture_output=True,
            text=True,
            timeout=120,
            env={**os.environ, "PYTHONWARNINGS": "ignore"},
        )
        assert proc.returncode == 0, proc.stdout + proc.stderr
        return
    ns = {"__name__": "__snippet__"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exec(compile(code, f"{DOC.name}:{name}", "exec"), ns)
    out = capsys.readouterr().out
    SNIPPET_CHECKS[name](ns, out)


def test_readme_snippet_runs_clean(fmus, tmp_path, monkeypatch, capsys):
    """README's co-simulation snippet names the method and prints no warning (it printed the
    master's 18-unconnected-inputs warning, for the external-reference inputs)."""
    blocks = dict(
        re.findall(r"<!-- snippet: (\S+) -->\s*```python\n(.*?)```", README.read_text(), re.S)
    )
    code = blocks["readme-cosimulation"]
    assert '"method": "backward"' in code
    (tmp_path / "dist").mkdir()
    for kind in ("plant", "controller"):
        shutil.copy(fmus[(kind, 3)], tmp_path / "dist")
    monkeypatch.chdir(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        exec(compile(code, "README.md:readme-cosimulation", "exec"), {"__name__": "__snippet__"})
    value = float(capsys.readouterr().out.strip())
    check_digits(README, 'print(abs(result["controller.e2"]).max()) # {} rad', value)


@pytest.mark.parametrize(
    "failure, reason",
    [
        (
            "raise OSError('libtbb.so.12: cannot open shared object file')",
            "apt-get install libtbb12",
        ),
        ("raise ImportError('No module named ecospy._native')", "pip install -e '.[test]'"),
    ],
)
def test_ecos_tests_skip_with_the_reason(tmp_path, monkeypatch, failure, reason):
    """Without Debian's libtbb12, `import ecospy` raises OSError: the ecos tests skip and say
    what to install (they failed: pytest.importorskip catches ImportError only)."""
    pkg = tmp_path / "ecospy"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(failure + "\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in [m for m in sys.modules if m == "ecospy" or m.startswith("ecospy.")]:
        monkeypatch.delitem(sys.modules, name)
    with pytest.raises(pytest.skip.Exception, match=re.escape(reason)):
        require_ecospy()
