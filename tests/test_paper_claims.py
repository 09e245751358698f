"""Issue 5, "Checks, as tests", asserted on the FMU co-simulation: the project's plant and
controller FMUs (built once per session by tests/conftest.py) run through ``robotfmu.master``
(via ``robotfmu.experiments.engine.simulate_fmu``, which sets every parameter of both FMUs from
the robot descriptions), over README's 3 s at T_s = 0.01 s: the whole 2 s move of the paper's
trajectory (every joint 0 -> 1 rad, rest to rest) plus 1 s of hold. The runs README's results
table reports are the session's ``paper_runs`` (tests/conftest.py), shared with
tests/test_readme_claims.py, which holds README's numbers to them.

In these loops plant and controller share the C model (fmu_src/robot): a bug in it cancels in
the loop. What sees it: the comparison with the monolithic simulation ``robotfmu.sampled``
(numpy/scipy, (a)), and (a2), the numpy-model controller on the plant FMU.

``robotfmu.sampled`` (numpy/scipy) is used only as the independent reference and for its
signal-analysis helpers (``alternating_component``, ``z_minus_one_mode``: the one z = -1 growth
estimate every report states); the analog loop is ``robotfmu.sampled.simulate_analog`` (the
continuous FL law integrated with the plant by scipy, the project's analog reference of Figs.
3-5).

Run with ``pytest -s`` to see the measured numbers; every assertion message carries them too.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import PAPER_CHECK, PAPER_T_END
from doc_claims import RESULTS_MD, check_digits

from robotfmu import load_robot
from robotfmu.analysis import (
    ALTERNATING_FLOOR_V,
    ALTERNATING_MIN_WINDOWS,
    alternating_component,
    z_minus_one_mode,
)
from robotfmu.closed_loop import controller_start_values, fmu_status, plant_start_values
from robotfmu.control import ControllerConfig
from robotfmu.experiments.engine import simulate_fmu
from robotfmu.experiments.results import row_from_result, write_results_table
from robotfmu.sampled import DiscreteController, simulate_analog

pytestmark = pytest.mark.skipif(not fmu_status()[0], reason="FMU sources/master not available")

TS = 0.01  # s, the paper's sampling period
T_END = PAPER_T_END  # s: the 2 s move + 1 s hold, README's horizon
T_CHECK = PAPER_CHECK  # s: the monolithic reference (slow: ~3 s of CPU per simulated second)
SPEC = 0.008  # rad, the paper's digital tracking error ("under about 0.008 rad")


def _mrad(x) -> str:
    return "[" + ", ".join(f"{1e3 * v:.3g}" for v in np.ravel(x)) + "] mrad"


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


@pytest.fixture(scope="module")
def runs(paper_runs, paper_fmu_dir, puma):
    """FMU co-simulation runs (FMI 3 unless named _fmi2) over [0, T_END] at T_s = 0.01."""
    heavy = puma.replace(mass=puma.mass * 1.2)

    def fmu(plant, cfg, version="3.0"):
        return simulate_fmu(plant, cfg, TS, T_END, fmu_dir=paper_fmu_dir, fmi_version=version)

    return {
        "default": paper_runs["backward"],  # backward difference, full plant
        "default_fmi2": fmu(puma, ControllerConfig(), "2.0"),
        "tustin": paper_runs["tustin"],  # full back-EMF plant
        "tustin_kb0": paper_runs["tustin_kb0"],  # plant AND nominal Kb = 0
        "mismatch": fmu(puma, ControllerConfig(nominal=heavy)),  # nominal links 20 % heavier
    }


@pytest.fixture(scope="module")
def analog(paper_runs, puma):
    """The analog loop (continuous FL law, scipy) on the tick grid: perfect model, and the
    controller's model with 20 % heavier links (as runs["mismatch"])."""
    heavy = puma.replace(mass=puma.mass * 1.2)
    return {
        "perfect": paper_runs["analog"],
        # reading 2 compares millirad: rtol 1e-8 is plenty (and 2x faster than 1e-10)
        "mismatch": simulate_analog(
            puma, T_END, nominal=heavy, output_step=TS, rtol=1e-8, atol=1e-10
        ),
    }


# -- (a) the exchange adds no error ------------------------------------------------------------
@pytest.mark.parametrize("name", ["default", "tustin"])
def test_cosimulation_equals_monolithic_over_the_whole_move(runs, paper_monolithic, name):
    """Co-simulation == monolithic sampled-data simulation (numpy model, scipy DOP853 at
    rtol 1e-10, same ZOH, same controller) to 1e-6 rad over the whole move and 0.5 s of hold --
    also for Tustin, whose growing z = -1 mode and saturation would amplify any exchange error.
    A reference for the C dynamics (numpy here); for C(z) a consistency check (PD_FORMULAS on
    both sides). (test_master/test_experiments check this over 0.5 s / 0.3 s only.)"""
    ref = paper_monolithic[name]
    n = round(T_CHECK / TS) + 1
    cosim_q, cosim_v = runs[name].q[:n], runs[name].V[:n]
    assert cosim_q.shape == ref.q.shape == (n, 6)
    dq = float(np.max(np.abs(cosim_q - ref.q)))
    dv = float(np.max(np.abs(cosim_v - ref.V)))
    print(f"\n(a) {name}: max |q_cosim - q_monolithic| = {dq:.2e} rad, max |dV| = {dv:.2e} V")
    assert dq < 1e-6, f"{name}: max |dq| = {dq:.3e} rad over {T_CHECK} s"
    assert dv < 1e-4, f"{name}: max |dV| = {dv:.3e} V"
    assert np.ptp(ref.q, axis=0).min() > 0.5  # every joint really moves


def test_numpy_controller_on_the_plant_fmu_equals_monolithic(
    plant_fmu_paths, paper_monolithic, puma
):
    """(a2) The closed loop whose controller's nominal model is the numpy reference
    (robotfmu.sampled.DiscreteController), not the C code: the plant FMU (FMI 3, rtol 1e-10)
    driven tick by tick by it equals the all-numpy monolithic run to 1e-7 rad over 1 s. A bug
    in the C model no longer cancels here (plant and controller do not share it)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    path = plant_fmu_paths[3]
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    start = plant_start_values(puma, np.zeros(6), np.zeros(6))
    start = {k: v for k, v in start.items() if k in vr}
    plant = FMU3Slave(
        guid=md.guid,
        unzipDirectory=extract(path),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="plant",
    )
    ctrl = DiscreteController(ControllerConfig(), puma, TS)
    n_ticks = 101  # 1 s
    q_rec = np.zeros((n_ticks, 6))
    q_vr = [vr[f"q{j}"] for j in range(1, 7)]
    v_vr = [vr[f"V{j}"] for j in range(1, 7)]
    plant.instantiate()
    try:
        plant.enterInitializationMode(startTime=0.0)
        for name, value in start.items():
            if isinstance(value, bool):
                plant.setBoolean([vr[name]], [value])
            else:
                plant.setFloat64([vr[name]], [float(value)])
        plant.exitInitializationMode()
        for k in range(n_ticks):
            q = np.array(plant.getFloat64(q_vr))
            q_rec[k] = q
            v = np.clip(ctrl.tick(k * TS, q)["V"], -puma.voltage_limit, puma.voltage_limit)
            plant.setFloat64(v_vr, list(v))
            plant.doStep(k * TS, TS)
    finally:
        plant.terminate()
        plant.freeInstance()
    ref = paper_monolithic["default"].q[:n_ticks]
    dq = float(np.max(np.abs(q_rec - ref)))
    print(f"\n(a2) numpy controller on the plant FMU vs monolithic: {dq:.2e} rad")
    assert dq < 1e-7, dq
    assert np.ptp(q_rec, axis=0).min() > 0.3  # the arm moves: half way by 1 s


# -- (b) tick count and FMI 2 == FMI 3 ---------------------------------------------------------
def test_tick_count_and_fmi2_equals_fmi3_over_the_move(runs):
    """N = stop / T_s + 1 exchanges for both pairs; the FMI 2 pair (internal sampling) gives
    the FMI 3 pair's (clock ticked by the master in Event Mode) result over the whole run."""
    r3, r2 = runs["default"], runs["default_fmi2"]
    n = round(T_END / TS) + 1
    assert r3.info["n_ticks"] == r2.info["n_ticks"] == len(r3.t) == n == 301
    np.testing.assert_array_equal(r3.t, np.arange(n) * TS)
    for key in ("q", "qd", "V", "e", "i", "tau"):
        np.testing.assert_allclose(getattr(r2, key), getattr(r3, key), rtol=0, atol=1e-12)
    assert "FMI 2" in r2.info["engine"] and "FMI 3" in r3.info["engine"]


# -- (c) the paper's claim where its idealization holds -----------------------------------------
def test_tustin_with_kb0_tracks_below_the_paper_spec(runs, puma):
    """Tustin at T_s = 0.01 on the torque-source drive (Kb = 0 in the plant FMU AND in the
    controller FMU's nominal model): max tracking error below 0.008 rad on every joint. (Plant
    and controller share the C model: see the module docstring.)"""
    kb0 = puma.replace(back_emf_constant=0.0)
    cv = controller_start_values(ControllerConfig(method="tustin"), kb0, TS)
    pv = plant_start_values(kb0, np.zeros(6), np.zeros(6))
    assert all(cv[f"Kb{j}"] == 0.0 == pv[f"Kb{j}"] for j in range(1, 7))
    r = runs["tustin_kb0"]
    # the plant FMU really ran without back-EMF: i = V / R at every tick (with Kb: V - Kb G qd)
    np.testing.assert_allclose(r.i, r.V / puma.resistance, rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(runs["tustin"].i - runs["tustin"].V / puma.resistance)) > 1.0
    m = r.metrics()
    print(f"\n(c) Tustin, Kb = 0: max |e| = {_mrad(m['max_error'])}, peak V {m['peak_voltage']}")
    assert np.all(m["max_error"] < SPEC), f"max |e| per joint = {_mrad(m['max_error'])}"
    assert np.all(m["max_error"] < 2e-4), _mrad(m["max_error"])  # README: 0.066 mrad
    assert np.all(m["saturation_time"] == 0.0)


def test_default_controller_on_full_plant_tracks_without_saturation(runs, puma):
    """The project's default controller (backward difference) on the default full back-EMF
    plant: below 0.008 rad on every joint, never at the voltage limit. (Plant and controller
    share the C model: see the module docstring.)"""
    m = runs["default"].metrics()
    print(
        f"\n(c) default (backward), full plant: max |e| = {_mrad(m['max_error'])}, "
        f"peak |V| = {np.round(m['peak_voltage'], 2)} V (limit {puma.voltage_limit[0]:g} V)"
    )
    assert np.all(m["max_error"] < SPEC), f"max |e| per joint = {_mrad(m['max_error'])}"
    assert np.all(m["saturation_time"] == 0.0), m["saturation_time"]
    assert np.all(m["peak_voltage"] < 0.9 * puma.voltage_limit), m["peak_voltage"]
    assert m["max_error"].max() > 1e-4  # not trivially zero: docs/results.md says 1.23 mrad


def test_results_table_reports_the_fmu_numbers(runs, tmp_path):
    """The experiments' results table (Markdown + CSV) written from these FMU runs reports the
    same per-joint maxima, all below the spec for the two claim scenarios."""
    rows = [
        row_from_result("backward (default), full plant", runs["default"], "FMU"),
        row_from_result("Tustin, Kb = 0", runs["tustin_kb0"], "FMU"),
        row_from_result("Tustin, full plant", runs["tustin"], "FMU"),
    ]
    md, csv_path = write_results_table(rows, tmp_path, "claims", "Paper claims on the FMUs")
    text = md.read_text()
    print("\n" + text)
    import csv

    with csv_path.open() as fh:
        data = list(csv.DictReader(fh))
    assert len(data) == 18
    for row, key in zip(rows, ("default", "tustin_kb0", "tustin"), strict=True):
        got = np.array([float(d["max_error_rad"]) for d in data if d["scenario"] == row.scenario])
        np.testing.assert_allclose(got, runs[key].metrics()["max_error"], rtol=1e-12)
        assert f"| {row.scenario} | FMU |" in text
        assert (got < SPEC).all() == (key != "tustin"), (key, got)


# -- (d) the predicted failure is real -----------------------------------------------------------
def test_tustin_on_full_plant_grows_the_alternating_mode(runs):
    """The design toolkit puts a Tustin closed-loop pole outside the unit circle near z = -1 on
    the full back-EMF plant (|z| about 1.06): the FMU run's alternating voltage component grows
    per tick -- by README's factor, measured with the one estimate every report uses
    (robotfmu.analysis.z_minus_one_mode: the whole run, saturated windows left out) -- and ends
    in saturation with centiradian errors on joints 2-3; the default (backward) loop's
    component stays below the estimate's floor, and with Kb = 0 the Tustin mode is marginal
    (|z| = 1 up to the viscous friction's 1.004)."""
    tustin, dflt, kb0 = runs["tustin"], runs["default"], runs["tustin_kb0"]
    a = np.max(np.abs(alternating_component(tustin.V)), axis=1)
    early, late = a[5:15].max(), a[40:51].max()  # [0.05, 0.15] s and [0.4, 0.5] s
    mode = z_minus_one_mode(tustin.V, TS, v_max=tustin.voltage_limit)
    mode_d = z_minus_one_mode(dflt.V, TS, v_max=dflt.voltage_limit)
    mode_0 = z_minus_one_mode(kb0.V, TS, v_max=kb0.voltage_limit)
    m = tustin.metrics()
    print(
        f"\n(d) z = -1 envelope, Tustin full plant: {early:.3g} V -> {late:.3g} V; growth per "
        f"tick: Tustin {mode.growth:.4f} ({mode.windows} windows), backward {mode_d.verdict}, "
        f"Tustin Kb = 0 {mode_0.growth:.4f} ({mode_0.verdict}); Tustin first saturates at "
        f"{m['first_saturation']:.2f} s, max |e| = {_mrad(m['max_error'])}"
    )
    assert late > 4.0 * early, (early, late)  # measured 0.0021 -> 0.0104 V
    assert mode.verdict == "unstable"
    check_digits(RESULTS_MD, "grows by a factor {} per tick and the voltages saturate", mode.growth)
    # the default loop has no mode to measure: its alternating component stays below the
    # estimate's floor (where it says nothing)
    assert mode_d.verdict == "below floor" and mode_d.windows < ALTERNATING_MIN_WINDOWS
    assert np.abs(alternating_component(dflt.V))[:51].max() < ALTERNATING_FLOOR_V  # 0 to 0.5 s
    assert abs(mode_0.growth - 1.0) < 0.01, mode_0
    assert m["first_saturation"] < 2.2 and m["saturation_time"].max() > 0.1
    assert np.max(m["max_error"][1:3]) > 0.01, _mrad(m["max_error"])


# -- (e) analog vs digital -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def convergence(paper_runs, paper_fmu_dir, puma):
    """The default digital loop at T_s = 10, 5 and 2.5 ms (FMU co-simulation) and the analog
    loop on the 2.5 ms grid, over the whole run."""
    dig = {
        ts: simulate_fmu(puma, ControllerConfig(), ts, T_END, fmu_dir=paper_fmu_dir)
        for ts in (0.005, 0.0025)
    }
    return paper_runs["analog_fine"], {0.01: paper_runs["backward"], **dig}


def test_analog_and_default_digital_do_not_differ_significantly(runs, analog, convergence):
    """Issue 5: "the analog and the default digital runs differ by less than the digital error
    itself". Taken literally this is ill-posed for the paper's setting: with a perfect model the
    analog loop tracks exactly (max |e_a| = 4e-9 rad here), so q_a = q_ref and |q_a - q_d| =
    |e_d - e_a| is the digital error to within e_a (the triangle inequality: nothing to test).
    Two readings that say something and could fail:

    1. The paper's own claim ("there is not significant difference between the performance of
       analog and discontinuous feedback linearization"), as the digital loop converging to the
       analog one: on the same plant and trajectory, max |q_a - q_d| falls with T_s at first
       order (the ZOH and the backward-difference velocity both err by O(T_s)): halving T_s
       from 10 to 5 to 2.5 ms halves it (ratio 0.45 to 0.55 each time). A digital loop that tended
       to anything but the analog design (a wrong C(z) gain, a lag) would stall or diverge. It
       fails for the paper's Tustin controller on the full plant (centiradians on joints 2-3
       at 10 ms, asserted as the contrast).
    2. The literal inequality where it is not degenerate: the controller's model is wrong (links
       20 % heavier), so the analog loop has an error of its own (~2 mrad on joints 2-3) and the
       digital run shares it: the digital run is closer to the analog run than to the reference,
       max |q_a - q_d| < 0.8 max |e_d| (over all joints, and on joints 2-3 where the model error
       acts). It would fail if sampling added an error comparable to or opposite in sign to the
       analog loop's.
    """
    ana, dig = analog["perfect"], runs["default"]
    np.testing.assert_allclose(ana.t, dig.t, rtol=0, atol=1e-12)
    e_a = np.max(np.abs(ana.e), axis=0)
    tus = np.max(np.abs(ana.q - runs["tustin"].q), axis=0)
    assert e_a.max() < 1e-7  # the analog loop tracks exactly: the degenerate case above

    # reading 1: the digital loop converges to the analog one at first order in T_s
    ana_fine, digs = convergence
    diffs = {}
    for ts, d in digs.items():
        step = round(ts / 0.0025)
        np.testing.assert_allclose(ana_fine.t[::step], d.t, rtol=0, atol=1e-12)
        diffs[ts] = float(np.max(np.abs(ana_fine.q[::step] - d.q)))
    r1, r2 = diffs[0.005] / diffs[0.01], diffs[0.0025] / diffs[0.005]
    print(
        "\n(e) perfect model: max |q_a - q_d| = "
        + ", ".join(f"{1e3 * v:.3g} mrad at {1e3 * t:g} ms" for t, v in diffs.items())
        + f" (ratios {r1:.3f}, {r2:.3f}); Tustin full plant vs analog: {_mrad(tus)}"
    )
    assert 0.45 < r1 < 0.55 and 0.45 < r2 < 0.55, (diffs, r1, r2)  # measured 0.499, 0.499
    assert np.all(tus[1:3] > SPEC), f"Tustin full plant vs analog: {_mrad(tus)}"

    # reading 2: with a model error the analog loop errs too, and the digital run shares it
    ana_m, dig_m = analog["mismatch"], runs["mismatch"]
    diff_m = np.max(np.abs(ana_m.q - dig_m.q), axis=0)
    e_dm = np.max(np.abs(dig_m.e), axis=0)
    e_am = np.max(np.abs(ana_m.e), axis=0)
    print(
        f"(e) 20 % heavier nominal links: max |e_a| = {_mrad(e_am)}; max |e_d| = {_mrad(e_dm)}; "
        f"max |q_a - q_d| = {_mrad(diff_m)}"
    )
    assert e_am[1:3].min() > 1e-3, _mrad(e_am)  # the analog loop has its own error
    assert diff_m.max() < 0.8 * e_dm.max(), (_mrad(diff_m), _mrad(e_dm))
    assert np.all(diff_m[1:3] < 0.8 * e_dm[1:3]), (_mrad(diff_m), _mrad(e_dm))
    assert np.all(diff_m < SPEC / 4), _mrad(diff_m)


# -- (f) a swapped controller -----------------------------------------------------------------
def _pd_reference(robot, goal, kp, kd, n_ticks):
    """Independent closed loop: the PD law in numpy, the plant by robotfmu.dynamics + scipy
    DOP853 over each ZOH interval."""
    from scipy.integrate import solve_ivp

    from robotfmu import dynamics

    kv = 1.0 / robot.input_gain
    x = np.zeros(2 * robot.n)
    qs, vs = [], []
    for k in range(n_ticks):
        q, qd = x[: robot.n], x[robot.n :]
        v = np.clip(kv * (kp * (goal - q) - kd * qd), -robot.voltage_limit, robot.voltage_limit)
        qs.append(q.copy())
        vs.append(v)
        if k == n_ticks - 1:
            break
        sol = solve_ivp(
            lambda t, y, v=v: np.concatenate(
                [y[robot.n :], dynamics.forward_dynamics(robot, y[: robot.n], y[robot.n :], v)]
            ),
            (0.0, TS),
            x,
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
        )
        x = sol.y[:, -1]
    return np.array(qs), np.array(vs)


def test_swapped_pd_controller_runs_through_the_same_master(built_fmus, pd_fmu_paths, puma):
    """A genuinely different controller FMU (tests/fmu_models/pd_joint: independent-joint PD,
    no model, its own C file and table) with the controller's variable names replaces ours:
    the same master code, wired by name (connect_by_name, no name map), strict (no input left
    unconnected), FMI 3 (clock ticked by the master) and FMI 2. Its closed loop equals an
    independent numpy/scipy simulation of the same PD law on the same plant."""
    from robotfmu.master import CoSimulation

    goal = np.array([0.3, -0.2, 0.25, 0.4, -0.3, 0.5])
    kp, kd, stop = 300.0, 10.0, 1.0
    n = round(stop / TS) + 1
    q_ref, v_ref = _pd_reference(puma, goal, kp, kd, n)
    plants = built_fmus.kind("puma560", "plant")
    for version in (3, 2):
        sim = CoSimulation(step_size=TS, stop_time=stop)
        sim.add_fmu("plant", plants[version], start_values={"rtol": 1e-10, "atol": 1e-12})
        sim.add_fmu(
            "controller",
            pd_fmu_paths[version],
            start_values={"Kp": kp, "Kd": kd} | {f"q_goal{j}": goal[j - 1] for j in range(1, 7)},
        )
        to_ctrl = sim.connect_by_name("plant", "controller")
        to_plant = sim.connect_by_name("controller", "plant")
        assert sorted(to_ctrl) == sorted(
            [(f"plant.{f}{j}", f"controller.{f}{j}") for f in ("q", "qd") for j in range(1, 7)]
        )
        assert sorted(to_plant) == sorted((f"controller.V{j}", f"plant.V{j}") for j in range(1, 7))
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # strict: nothing unconnected, no warning at all
            r = sim.run(strict=True)
        q = np.column_stack([r[f"plant.q{j}"] for j in range(1, 7)])
        v = np.column_stack([r[f"controller.V{j}"] for j in range(1, 7)])
        e = np.column_stack([r[f"controller.e{j}"] for j in range(1, 7)])
        dq = float(np.max(np.abs(q - q_ref)))
        print(f"\n(f) PD test FMU, FMI {version}: max |q - q_numpy| = {dq:.2e} rad")
        ticks = {"controller.sample": n} if version == 3 else {}
        assert r.n_ticks == n and r.clock_ticks == ticks
        assert dq < 1e-8, f"FMI {version}: max |q - q_numpy| = {dq:.3e} rad"
        np.testing.assert_allclose(v, v_ref, rtol=0, atol=1e-6)
        np.testing.assert_allclose(e, goal - q, rtol=0, atol=1e-15)  # e_k from q_k, same tick
        assert np.any(np.abs(v) == 40.0)  # the wrist commands saturate at first
        assert np.all(np.abs(q[-1] - goal) < 0.03), q[-1] - goal  # it regulates
