"""The monolithic sampled-data reference (robotfmu.sampled): trajectory, controller semantics,
the two engines against each other, and the paper's claims on the PUMA 560 at T_s = 0.01."""

from __future__ import annotations

import math

import numpy as np
import pytest
from doc_claims import RESULTS_MD, check_digits

from robotfmu import dynamics, load_robot
from robotfmu.analysis import (
    ALTERNATING_FLOOR_V,
    alternating_component,
    tracking_metrics,
    z_minus_one_mode,
)
from robotfmu.control import ControllerConfig, QuinticTrajectory
from robotfmu.design.discretize import pd_coefficients, pd_difference_equation
from robotfmu.sampled import DiscreteController, simulate_analog, simulate_batch, simulate_sampled

TS = 0.01
KD = math.sqrt(2000.0)  # the exact LQR gain (eq. 22 prints 44.7)


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


@pytest.fixture(scope="module")
def claim_runs(puma):
    """Tustin (full plant), Tustin (Kb = 0), backward (full plant) over README's 3 s."""
    plants = [puma, puma.replace(back_emf_constant=0.0), puma]
    cfgs = [ControllerConfig(method=m) for m in ("tustin", "tustin", "backward")]
    return simulate_batch(plants, cfgs, TS, 3.0, max_step=0.005)


# -- trajectory --
def test_quintic_endpoints_and_derivatives():
    tr = QuinticTrajectory.make(2, start=[0.0, 1.0], goal=[1.0, -0.5], t_start=0.5, duration=2.0)
    q, qd, qdd = tr(0.0)
    assert np.allclose(q, [0.0, 1.0]) and not qd.any() and not qdd.any()
    q, qd, qdd = tr(2.5)
    assert np.allclose(q, [1.0, -0.5]) and np.allclose(qd, 0) and np.allclose(qdd, 0)
    assert np.allclose(tr(10.0)[0], [1.0, -0.5])  # held after
    assert np.allclose(tr(1.5)[0], [0.5, 0.25])  # midpoint by symmetry
    # peak velocity of the quintic: 15/8 * delta / duration
    assert tr(1.5)[1][0] == pytest.approx(15 / 8 * 1.0 / 2.0)
    eps = 1e-6
    for t in (0.7, 1.2, 2.3):
        assert np.allclose((tr(t + eps)[0] - tr(t - eps)[0]) / (2 * eps), tr(t)[1], atol=1e-7)
        assert np.allclose((tr(t + eps)[1] - tr(t - eps)[1]) / (2 * eps), tr(t)[2], atol=1e-6)


def test_default_trajectory_and_bad_duration():
    q, _, _ = QuinticTrajectory.default(6)(2.0)
    assert np.allclose(q, 1.0)
    with pytest.raises(ValueError, match="duration"):
        QuinticTrajectory.make(6, duration=0.0)


# -- controller semantics --
def test_compensator_recursion_matches_design_toolkit(puma):
    """w_k of the controller equals the toolkit's difference equation for every method (a
    consistency check: both from PD_FORMULAS; the reference is test_design's table-free one)."""
    rng = np.random.default_rng(1)
    qs = rng.normal(scale=0.01, size=(12, puma.n))
    for method in ("tustin", "prewarp", "backward", "matched"):
        cfg = ControllerConfig(method=method, trajectory=QuinticTrajectory.make(puma.n, goal=0.0))
        ctrl = DiscreteController(cfg, puma, TS)
        w = np.array([ctrl.tick(k * TS, q)["w"] for k, q in enumerate(qs)])
        coeffs = pd_coefficients(1000.0, KD, TS, method, 20.0 if method == "prewarp" else None)
        for j in range(puma.n):
            assert np.allclose(w[:, j], pd_difference_equation(coeffs, -qs[:, j]), rtol=1e-13)


def test_feedback_linearization_law(puma):
    """u = D(q) (qdd_ref + w) + h(q, qd_hat), V = u R/(G Km); qd_hat by backward difference."""
    cfg = ControllerConfig(method="backward", saturate=False)
    ctrl = DiscreteController(cfg, puma, TS)
    q0 = np.full(puma.n, 0.0)
    out0 = ctrl.tick(0.0, q0)
    assert np.allclose(out0["qd_hat"], 0.0)
    assert np.allclose(out0["V"], dynamics.bias(puma, q0, np.zeros(6)) / puma.input_gain)
    q1 = np.full(puma.n, 2e-4)
    out1 = ctrl.tick(TS, q1)
    qd_hat = (q1 - q0) / TS
    assert np.allclose(out1["qd_hat"], qd_hat)
    b0, b1, _ = pd_coefficients(1000.0, KD, TS, "backward")
    w = b0 * out1["e"] + b1 * out0["e"]
    u = dynamics.mass_matrix(puma, q1) @ (out1["qdd_ref"] + w) + dynamics.bias(puma, q1, qd_hat)
    assert np.allclose(out1["V"], u / puma.input_gain, rtol=1e-12)


def test_saturation_and_delay(puma):
    big = QuinticTrajectory.make(puma.n, goal=0.0)
    cfg = ControllerConfig(method="backward", trajectory=big, delay=1)
    ctrl = DiscreteController(cfg, puma, TS)
    first = ctrl.tick(0.0, np.full(puma.n, -0.5))  # 0.5 rad error: saturates
    assert np.all(first["V"] == 0.0)  # one-sample delay: nothing computed before t_0
    assert np.allclose(np.abs(first["V_computed"]), puma.voltage_limit)
    second = ctrl.tick(TS, np.full(puma.n, -0.5))
    assert np.allclose(second["V"], first["V_computed"])


def test_pid_baseline_law(puma):
    cfg = ControllerConfig(
        law="pid",
        pid_kp=100.0,
        pid_ki=10.0,
        pid_kd=5.0,
        trajectory=QuinticTrajectory.make(puma.n, goal=0.0),
    )
    ctrl = DiscreteController(cfg, puma, TS)
    e0, e1 = 0.01, 0.02
    ctrl.tick(0.0, np.full(puma.n, -e0))
    out = ctrl.tick(TS, np.full(puma.n, -e1))
    u = 100.0 * e1 + 10.0 * TS * (e0 + e1) + 5.0 * (e1 - e0) / TS
    assert np.allclose(out["V"], u / puma.input_gain)


def test_bad_input_messages(puma):
    with pytest.raises(ValueError, match="method = 'euler'"):
        ControllerConfig(method="euler")
    with pytest.raises(ValueError, match="delay"):
        ControllerConfig(delay=2)
    with pytest.raises(ValueError, match="kp = nan"):
        ControllerConfig(kp=float("nan"))
    with pytest.raises(ValueError, match="ts = 0"):
        simulate_sampled(puma, ControllerConfig(), 0.0, 1.0)
    with pytest.raises(ValueError, match="not an integer multiple"):
        simulate_sampled(puma, ControllerConfig(), 0.01, 0.015)
    ctrl = DiscreteController(ControllerConfig(), puma, TS)
    with pytest.raises(ValueError, match="not finite"):
        ctrl.tick(0.0, np.full(puma.n, np.nan))
    with pytest.raises(ValueError, match="rigid-body"):
        simulate_batch([puma, puma.replace(mass=1.0)], [ControllerConfig()] * 2, TS, 0.1)


# -- engines --
def test_tick_grid_and_engines_agree(puma):
    """simulate_sampled (DOP853, rtol 1e-10) and simulate_batch (RK4) agree; N = t_end/Ts + 1."""
    cfg = ControllerConfig(method="tustin")
    ref = simulate_sampled(puma, cfg, TS, 0.2, dense=True)
    assert ref.t.shape == (21,) and ref.q.shape == (21, 6)
    assert ref.t[-1] == pytest.approx(0.2)
    (fast,) = simulate_batch(puma, [cfg], TS, 0.2)
    assert np.max(np.abs(ref.q - fast.q)) < 1e-7
    assert np.max(np.abs(ref.V - fast.V)) < 1e-3
    # dense output passes through the tick samples
    assert np.allclose(ref.q_dense[::5][:-1], ref.q[:-1], atol=1e-12)
    # load torque at a tick equals the rigid-arm torque of eq. (2) along the solution
    qdd = dynamics.forward_dynamics(puma, ref.q[10], ref.qd[10], ref.V[10])
    assert np.allclose(ref.tau[10], dynamics.rne(puma, ref.q[10], ref.qd[10], qdd), atol=1e-9)


def test_batch_with_mixed_sampling_periods(puma):
    cfg = ControllerConfig(method="backward")
    a, b = simulate_batch(puma, [cfg, cfg], [0.01, 0.005], 0.1)
    assert a.t.shape == (11,) and b.t.shape == (21,)
    (b_alone,) = simulate_batch(puma, [cfg], 0.005, 0.1)
    assert np.array_equal(b.q, b_alone.q)


# -- the paper's claims (issue 5) --
def test_tustin_with_torque_source_drive_tracks(claim_runs):
    """Kb = 0 (the paper's idealization): Tustin at T_s = 0.01 tracks below 0.008 rad."""
    m = claim_runs[1].metrics()
    assert np.all(m["max_error"] < 0.008), m["max_error"]
    assert np.all(m["max_error"] < 2e-4)  # measured about 6e-5 rad


def test_backward_difference_on_full_plant_tracks_without_saturation(claim_runs):
    m = claim_runs[2].metrics()
    assert np.all(m["max_error"] < 0.008), m["max_error"]
    assert np.all(m["saturation_time"] == 0.0)
    assert 20.0 < m["peak_voltage"].max() < 30.0  # about 26 V on joint 2


def test_tustin_on_full_plant_grows_the_alternating_mode(claim_runs):
    """The z = -1 mode the design toolkit predicts outside the unit circle grows per tick: by
    docs/results.md's factor, measured with the one estimate every report states
    (z_minus_one_mode: the whole run, saturated windows left out) on sampled.py's batched
    engine, which the FMU runs of test_paper_claims equal."""
    tustin, backward = claim_runs[0], claim_runs[2]
    a = np.max(np.abs(alternating_component(tustin.V)), axis=1)
    early, late = a[5:15].max(), a[40:51].max()  # [0.05, 0.15] s and [0.4, 0.5] s
    assert late > 4.0 * early, (early, late)  # measured: 0.0021 -> 0.0104 V
    mode = z_minus_one_mode(tustin.V, TS, v_max=tustin.voltage_limit)
    check_digits(RESULTS_MD, "grows by a factor {} per tick and the voltages saturate", mode.growth)
    # backward difference: no mode to measure -- the alternating component stays below the
    # estimate's floor in all but one window (the jerk step at the end of the move)
    assert np.abs(alternating_component(backward.V))[:51].max() < ALTERNATING_FLOOR_V
    assert z_minus_one_mode(backward.V, TS, v_max=backward.voltage_limit).verdict == "below floor"
    # Kb = 0: the Tustin pole at z = -1 is the marginal mode hidden by the cancellation
    kb0 = claim_runs[1]
    assert abs(z_minus_one_mode(kb0.V, TS, v_max=kb0.voltage_limit).growth - 1.0) < 0.01
    # ... and it ends in saturation with centiradian errors on joints 2-3
    m = tustin.metrics()
    assert m["first_saturation"] < 2.2
    assert np.max(m["max_error"][1:3]) > 0.01


def test_alternating_component_of_a_pure_nyquist_signal():
    k = np.arange(40)
    v = 3.0 * (-1.0) ** k + 0.5 * k * 0.01 + 0.2 * (k * 0.01) ** 3  # alternating + cubic
    a = alternating_component(v)
    assert np.allclose(a[4:], 3.0) and np.all(a[:4] == 0.0)


def test_tracking_metrics_counts_saturation_and_divergence():
    e = np.array([[0.0, 0.1], [0.2, np.nan]])
    V = np.array([[40.0, 0.0], [-40.0, 1.0]])
    m = tracking_metrics(np.array([0.0, 0.01]), e, V, np.array([40.0, 40.0]), 0.01)
    assert m["diverged"] and m["max_error"][1] == np.inf
    assert np.allclose(m["saturation_time"], [0.02, 0.0])
    assert m["first_saturation"] == 0.0


def test_analog_reference_tracks(puma):
    """The continuous design (Figs. 3-5) with a perfect model is the double integrator with the
    LQR gains: from rest on the trajectory the error stays (numerically) zero."""
    res = simulate_analog(puma, 0.5, output_step=0.05)
    assert np.max(np.abs(res.e)) < 1e-7
    bumped = simulate_analog(puma, 0.3, q0=np.full(6, 0.001), output_step=0.01)
    # e'' + Kd e' + 1000 e = 0 from e(0) = -0.001, e'(0) = 0: compare with the closed form
    lam = np.roots([1.0, KD, 1000.0])
    c = np.linalg.solve(np.array([[1, 1], [lam[0], lam[1]]]), [-0.001, 0.0])
    e_exact = np.real(c[0] * np.exp(lam[0] * bumped.t) + c[1] * np.exp(lam[1] * bumped.t))
    assert np.allclose(bumped.e[:, 1], e_exact, atol=1e-9)
