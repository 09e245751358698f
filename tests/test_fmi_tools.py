"""docs/using-the-fmus.md, "Which build with which importer": each row run on the FMUs.

The importers are third-party tools, optional here: a test whose tool is not installed skips
with what to install (fmu-manipulation-toolbox and libcosimpy are in the ``test`` extra;
cofmupy needs its own environment, see tests/fmi_tools.py; fmusim has no package). The
reference for every run is the robotfmu master -- its same-step exchange, or its Jacobi
exchange with or without the initial exchange (``exchange="jacobi"``, asserted equal to an
explicit Jacobi loop in tests/test_interop.py) -- and, for the container's sequential mode, the
explicit Gauss-Seidel loop of tests/fmi_tools.py. PUMA 560, default reference, T_s = 0.01
s, 2 s, controller delay 0 unless a test says otherwise.
"""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest
from doc_claims import DOCS, ROOT, check_digits, table_rows
from fmi_tools import (
    COFMUPY_SCRIPT,
    ECOS_PARAMETER_SCRIPT,
    LIBCOSIM_SCRIPT,
    N_JOINTS,
    N_STEPS,
    TS,
    build_container,
    cofmupy_python,
    connections,
    gauss_seidel,
    master_run,
    require,
    run_container,
    run_script,
)

from robotfmu import ssp
from robotfmu.master import cosimulate

TOOLBOX = "pip install fmu-manipulation-toolbox (in the test extra)"
LIBCOSIM = "pip install libcosimpy (in the test extra)"


@pytest.fixture(scope="module")
def fmus(built_fmus) -> dict[str, str]:
    """The puma560 FMUs by name: plant2, controller2, plant3, controller3, noclock3."""
    return {
        "plant2": built_fmus.kind("puma560", "plant")[2],
        "plant3": built_fmus.kind("puma560", "plant")[3],
        "controller2": built_fmus.kind("puma560", "controller")[2],
        "controller3": built_fmus.kind("puma560", "controller")[3],
        "noclock3": built_fmus.kind("puma560", "controller_noclock")[3],
    }


@pytest.fixture(scope="module")
def reference(fmus) -> dict:
    """The master's runs on the FMI 2 pair: {(exchange, initial_exchange, delay): run}."""
    p, c = fmus["plant2"], fmus["controller2"]
    return {
        (ex, ie, d): master_run(p, c, exchange=ex, initial_exchange=ie, delay=d)
        for ex, ie in (("same-step", True), ("jacobi", True), ("jacobi", False))
        for d in (0, 1)
    }


def _dev(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max())


# --------------------------------------------------------------------------------------------
# fmu-manipulation-toolbox's FMU container
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("pair", [("plant2", "controller2"), ("plant3", "noclock3")])
def test_container_is_the_jacobi_exchange(fmus, reference, pair, tmp_path):
    """The container's default (parallel) mode, FMI 2 pair and FMI 3 plant with the clock-free
    controller: the master's Jacobi exchange with the initial exchange (delay 0), and its
    same-step run with delay 1 -- to 1e-12 and 1e-13 (measured: bit for bit)."""
    require("fmu_manipulation_toolbox", TOOLBOX)
    p, c = fmus[pair[0]], fmus[pair[1]]
    q = {}
    for delay, key in ((0, ("jacobi", True, 0)), (1, ("same-step", True, 1))):
        path = build_container(tmp_path / f"d{delay}", p, c, controller_params={"delay": delay})
        q[delay] = run_container(path)
        assert q[delay].shape == (N_STEPS + 1, N_JOINTS)
        assert _dev(q[delay], reference[key]["q"]) < (1e-12 if delay == 0 else 1e-13)
    assert _dev(q[0], reference[("same-step", True, 0)]["q"]) > 0.01  # not the same-step run


def test_container_sequential_is_gauss_seidel(fmus, reference, tmp_path):
    """``-sequential``: the plant steps first and the controller gets q(t_{k+1}) before its own
    step -- the Gauss-Seidel loop, a third scheme: with delay 0 it is neither the master's
    same-step nor its Jacobi run; its tracking errors are what the docs print."""
    require("fmu_manipulation_toolbox", TOOLBOX)
    p, c = fmus["plant2"], fmus["controller2"]
    track = {}
    for delay in (0, 1):
        path = build_container(
            tmp_path / f"d{delay}", p, c, sequential=True, controller_params={"delay": delay}
        )
        q = run_container(path)
        np.testing.assert_allclose(q, gauss_seidel(p, c, delay=delay), rtol=0, atol=1e-12)
        ref = reference[("same-step", True, delay)]
        track[delay] = _dev(q, ref["q_ref"])
        assert _dev(q, ref["q"]) > 1e-3 and _dev(q, reference[("jacobi", True, delay)]["q"]) > 1e-3
    check_digits(
        DOCS,
        "Gauss-Seidel (max tracking error {} rad with delay 0, {} rad with delay 1",
        *track.values(),
    )


def test_container_drops_the_clocked_links(fmus, tmp_path, caplog):
    """With the clocked FMI 3 controller the container builds and runs without an error, but it
    cannot expose clocked variables: the V and q links are dropped (a warning each) and the
    plant runs open loop -- exactly the plant alone at V = 0."""
    require("fmu_manipulation_toolbox", TOOLBOX)
    with caplog.at_level("WARNING"):
        path = build_container(tmp_path, fmus["plant3"], fmus["controller3"])
    assert (
        "Cannot expose clocked output" in caplog.text
        and "puma560_controller_fmi3.fmu/V1" in caplog.text
    )
    steps = 300  # 3 s, the main job's run
    q = run_container(path, steps=steps)
    zero = {f"V{j}": 0.0 for j in range(1, N_JOINTS + 1)}
    r = cosimulate(
        {"plant": fmus["plant3"]},
        [],
        step_size=TS,
        stop_time=steps * TS,
        start_values={"plant": zero},
    )
    open_loop = np.array([r[f"plant.q{j}"] for j in range(1, N_JOINTS + 1)]).T
    np.testing.assert_allclose(q, open_loop, rtol=0, atol=1e-12)
    q_ref = master_run(fmus["plant3"], fmus["noclock3"], steps=steps)["q_ref"]
    check_digits(DOCS, "the plant runs open loop, {} rad from the reference", _dev(q, q_ref))


# --------------------------------------------------------------------------------------------
# libcosim (libcosimpy)
# --------------------------------------------------------------------------------------------
def _libcosim(tmp_path, fmus: dict, integers: dict, conns=None):
    require("libcosimpy", LIBCOSIM)
    cfg = {
        "fmus": fmus,
        "connections": connections() if conns is None else conns,
        "integers": integers,
        "step": TS,
        "steps": N_STEPS,
        "n": N_JOINTS,
    }
    return run_script(LIBCOSIM_SCRIPT, cfg, tmp_path)


def test_libcosim_fmi2_is_the_jacobi_exchange_with_initial_exchange(fmus, reference, tmp_path):
    """libcosim's fixed-step algorithm: Jacobi with the initial exchange (delay 0: the master's
    ``exchange="jacobi"`` to 1e-12), and with delay 1 the master's same-step run."""
    pair = {"plant": fmus["plant2"], "controller": fmus["controller2"]}
    for delay, key in ((0, ("jacobi", True, 0)), (1, ("same-step", True, 1))):
        proc, data = _libcosim(tmp_path, pair, {"controller.delay": delay})
        assert proc.returncode == 0 and data, proc.stderr[-2000:]
        q = np.array(data["q"])  # rows after each step: q(t_1) .. q(t_N)
        assert q.shape == (N_STEPS, N_JOINTS)
        assert _dev(q, reference[key]["q"][1:]) < (1e-12 if delay == 0 else 1e-13)
    assert _dev(q, reference[("jacobi", False, 1)]["q"][1:]) < 1e-13


@pytest.mark.parametrize("fmu", ["plant3", "noclock3"])
def test_libcosim_crashes_on_fmi3(fmus, fmu, tmp_path):
    """libcosimpy 0.0.6 dies with SIGSEGV as soon as it loads an FMI 3.0 FMU (ours or any)."""
    proc, data = _libcosim(tmp_path, {"plant": fmus[fmu]}, {}, conns=[])
    assert proc.returncode == -11 and data is None, (proc.returncode, proc.stderr[-2000:])


# --------------------------------------------------------------------------------------------
# ecos: a value name for an Integer parameter
# --------------------------------------------------------------------------------------------
def test_ecos_ignores_a_value_name_for_an_integer_parameter(fmus, tmp_path):
    """ecos takes ``"tustin"`` for the Int32 ``method``, warns that no String variable has the
    name and keeps the default (backward difference): the run is the default run bit for bit,
    not the Tustin run. So does a float (0.0). Give the numbers."""
    from fmi_helpers import require_ecospy

    require_ecospy()
    runs = {}
    for value in ("tustin", 0.0, 0, 2):
        cfg = {
            "plant": fmus["plant2"],
            "controller": fmus["controller2"],
            "connections": connections(),
            "params": {"method": value},
            "step": TS,
            "steps": N_STEPS,
            "n": N_JOINTS,
        }
        proc, data = run_script(ECOS_PARAMETER_SCRIPT, cfg, tmp_path)
        assert proc.returncode == 0 and data, proc.stderr[-2000:]
        runs[repr(value)] = (data, proc.stdout + proc.stderr)
    default, tustin = runs["2"][0], runs["0"][0]
    assert tustin["method"] == 0 and default["method"] == 2
    assert _dev(np.array(tustin["q"]), np.array(default["q"])) > 0.01
    for value, kind in (("'tustin'", "string"), ("0.0", "real")):
        data, log = runs[value]
        assert data == default, value
        assert f"No variable named 'method' of type {kind} registered" in log


# --------------------------------------------------------------------------------------------
# cofmupy (cofmpy): in its own environment
# --------------------------------------------------------------------------------------------
def _cofmupy(tmp_path, plant, controller, params):
    cfg = {
        "plant": plant,
        "controller": controller,
        "params": params,
        "connections": connections(),
        "step": TS,
        "steps": N_STEPS,
        "n": N_JOINTS,
    }
    return run_script(COFMUPY_SCRIPT, cfg, tmp_path, python=cofmupy_python(), timeout=300)


def test_cofmupy_fmi3_without_clock(fmus, reference, tmp_path):
    """cofmupy with the FMI 3 plant and the clock-free controller: Integer parameters are set
    (delay = 1: the master's run to 1e-13); its scheme is Jacobi without the initial exchange
    (delay 0)."""
    for delay, key in ((1, ("same-step", True, 1)), (0, ("jacobi", False, 0))):
        proc, data = _cofmupy(tmp_path, fmus["plant3"], fmus["noclock3"], {"delay": delay})
        assert proc.returncode == 0 and data, proc.stderr[-2000:]
        q = np.array(data["q"]).T  # rows after each step: q(t_1) .. q(t_N)
        assert q.shape == (N_STEPS, N_JOINTS)
        assert _dev(q, reference[key]["q"][1:]) < (1e-13 if delay == 1 else 1e-12)


def test_cofmupy_cannot_set_integers_on_fmi2_nor_load_a_clock(fmus, tmp_path):
    """FMI 2: cofmupy sets every variable with fmi2SetReal, which the controller refuses for
    the Integer ``delay`` (an FMI error, not a wrong run); FMI 3 with the clock: it rejects
    the Clock type."""
    proc, _ = _cofmupy(tmp_path, fmus["plant2"], fmus["controller2"], {"delay": 1})
    assert proc.returncode != 0 and "fmi2SetReal failed with status 3" in proc.stderr
    proc, _ = _cofmupy(tmp_path, fmus["plant3"], fmus["controller3"], {"delay": 1})
    assert proc.returncode != 0 and "Variable type Clock not supported" in proc.stderr


# --------------------------------------------------------------------------------------------
# fmpy.simulate_fmu: what it records of a controller
# --------------------------------------------------------------------------------------------
def _q_signal(t: np.ndarray, q: np.ndarray):
    dt = [("time", float)] + [(f"q{j}", float) for j in range(1, N_JOINTS + 1)]
    return np.array([(ti, *qi) for ti, qi in zip(t, q, strict=True)], dtype=dt)


@pytest.mark.parametrize("version", [2, 3])
def test_fmpy_records_the_provisional_command(fmus, reference, version):
    """The controller alone in fmpy.simulate_fmu, fed the master's q(t_k) (input signal): fmpy
    records the outputs after doStep, before it sets the next inputs, so with delay 0 the V it
    records at t_{k+1} is evaluated with q(t_k) (the e it records is q_ref(t_{k+1}) - q(t_k)).
    The half-step input trick (each change of q moved to t_k + T_s/2) and delay 1 record the
    master's V exactly (delay 1 records at t_{k+1} the command committed at t_k: what fmpy runs
    with is right)."""
    import fmpy

    c = fmus["controller2" if version == 2 else "controller3"]
    t = np.arange(N_STEPS + 1) * TS
    outputs = [f"{n}{j}" for n in ("V", "e") for j in range(1, N_JOINTS + 1)]

    def run(signal, delay):
        r = fmpy.simulate_fmu(
            c,
            stop_time=N_STEPS * TS,
            output_interval=TS,
            start_values={"delay": delay},
            input=signal,
            output=outputs,
        )
        grid = np.isclose(r["time"] / TS, np.round(r["time"] / TS), rtol=0, atol=1e-9)
        return {n: np.array([r[f"{n}{j}"][grid] for j in range(1, N_JOINTS + 1)]).T for n in "Ve"}

    for delay in (0, 1):
        ref = reference[("same-step", True, delay)]
        q = ref["q"]
        plain = run(_q_signal(t, q), delay)
        # q(t_k) until t_k + T_s/2, then q(t_{k+1}): a jump there (fmpy steps to it)
        half_t, half_q = [0.0], [q[0]]
        for k in range(N_STEPS):
            half_t += [t[k] + TS / 2] * 2
            half_q += [q[k], q[k + 1]]
        half = run(_q_signal(np.array(half_t + [t[-1]]), np.array(half_q + [q[-1]])), delay)
        assert _dev(half["V"], ref["V"]) == 0.0, delay
        if delay == 1:
            assert _dev(plain["V"], ref["V"]) == 0.0
            continue
        np.testing.assert_allclose(plain["e"][1:], ref["q_ref"][1:] - q[:-1], rtol=0, atol=1e-12)
        check_digits(DOCS, "the recorded V is up to {} V off", _dev(plain["V"], ref["V"]))


# --------------------------------------------------------------------------------------------
# fmpy.ssp: without its arguments
# --------------------------------------------------------------------------------------------
def test_fmpy_simulate_ssp_without_arguments(fmus, tmp_path):
    """``simulate_ssp(path)`` ignores the archive's experiment and parameter values: it runs
    1 s (its default stop time, step 1 % of it) with the FMUs' start values, i.e. delay 0 --
    the master's Jacobi exchange without the initial exchange, not the archive's delay-1 run."""
    from fmpy.ssp.simulation import simulate_ssp

    out = ssp.export_ssp(
        tmp_path / "a.ssp", fmus["plant2"], fmus["controller2"], stop_time=N_STEPS * TS
    )
    assert ssp.read_experiment(out).stop_time == N_STEPS * TS
    r = simulate_ssp(str(out))
    steps = 100
    assert len(r) == steps and r["time"][-1] == pytest.approx(1.0 - TS, abs=1e-9)
    q = np.array([r[f"plant.q{j}"] for j in range(1, N_JOINTS + 1)]).T
    ref = master_run(
        fmus["plant2"], fmus["controller2"], steps=steps, exchange="jacobi", initial_exchange=False
    )
    np.testing.assert_allclose(q, ref["q"][1:], rtol=0, atol=1e-12)
    delay1 = master_run(
        fmus["plant2"], fmus["controller2"], steps=steps, exchange="jacobi", delay=1
    )
    assert _dev(q, delay1["q"][1:]) > 1e-3


# --------------------------------------------------------------------------------------------
# fmusim (Reference FMUs): no package; runs where it is on PATH
# --------------------------------------------------------------------------------------------
def test_fmusim_clocked_controller(fmus, tmp_path):
    """fmusim runs the clocked controller without event mode (the controller samples itself);
    with ``--event-mode-used`` it fails at t = 0, reading a clocked variable."""
    fmusim = shutil.which("fmusim")
    if fmusim is None:
        pytest.skip("fmusim (the Reference FMUs' simulator) has no PyPI or Debian package here")
    base = [fmusim, "--interface-type", "cs", "--stop-time", "0.1", "--output-interval", str(TS)]
    ok = subprocess.run(
        [*base, "--output-file", str(tmp_path / "a.csv"), fmus["controller3"]],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert ok.returncode == 0, ok.stdout + ok.stderr
    failed = subprocess.run(
        [*base, "--event-mode-used", "--output-file", str(tmp_path / "b.csv"), fmus["controller3"]],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert failed.returncode != 0


# --------------------------------------------------------------------------------------------
# the table itself
# --------------------------------------------------------------------------------------------
def test_docs_importer_table_names_its_tests():
    """Every row of the importer table names the test that backs it, and each named test
    exists; the docs cite no file outside the repository."""
    rows = table_rows(DOCS, "| importer | plant | controller |")
    assert len(rows) >= 9
    for row in rows:
        cited = re.findall(r"`(tests/\w+\.py)::(\w+)`", row[-1])
        assert cited or "not run here" in row[-1], row[0]
        for path, name in cited:
            assert re.search(rf"^def {name}\(", (ROOT / path).read_text(), re.M), (row[0], name)
    assert "shared/reference" not in DOCS.read_text()
