"""Design toolkit (robotfmu.design): the paper's numbers (eq. 20-32) and the sampled-data check."""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from robotfmu import load_robot
from robotfmu.design import (
    METHODS,
    CancellationWarning,
    closed_loop_bandwidth,
    design_report,
    discretize_pd,
    format_report,
    idealized_loop,
    implemented_loop_matrix,
    implemented_loop_poles,
    implemented_loop_system,
    joint_inertia_samples,
    jury_test,
    lqr_double_integrator,
    lqr_gain,
    paper_weights_check,
    pd_closed_loop,
    pd_coefficients,
    pd_difference_equation,
    sampled_data_check,
    sampling_period_range,
    sampling_ratio,
    verdict_from_poles,
    zoh_damped_plant,
    zoh_double_integrator,
)

KP, KD = 1000.0, math.sqrt(2000.0)  # eq. (22) exactly: Q = diag(1e4, 0), R = 0.01
TS = 0.01  # the paper's sampling period [s]


@pytest.fixture(scope="module")
def puma():
    return load_robot("puma560")


@pytest.fixture(scope="module")
def puma_inertia(puma):
    return joint_inertia_samples(puma, n_poses=60, seed=1)


# -- LQR, eq. (20)-(22) ---------------------------------------------------------------------------
def test_lqr_gives_paper_gain():
    d = lqr_double_integrator(q_pos=1e4, q_vel=0.0, r=0.01)
    assert round(d.kp, 2) == 1000.00
    assert round(d.kd, 2) == 44.72
    assert d.kd == pytest.approx(44.7214, abs=5e-5)
    # closed form Kp = sqrt(q_pos/r), Kd = sqrt(q_vel/r + 2 Kp)
    d2 = lqr_double_integrator(q_pos=3.0, q_vel=2.0, r=0.5)
    assert d2.gain == pytest.approx([math.sqrt(6.0), math.sqrt(4.0 + 2 * math.sqrt(6.0))])
    # closed-loop poles of A - bK: s^2 + Kd s + Kp
    assert np.sort_complex(d.poles) == pytest.approx(np.sort_complex(np.roots([1, d.kd, d.kp])))


def test_paper_weights_cannot_give_paper_gain():
    chk = paper_weights_check(6)
    assert chk.r_shape == (12, 12) and chk.inputs == 6 and chk.r_rank == 6
    assert "R has shape (12, 12)" in chk.lqr_error
    assert chk.k_nonzero_block == pytest.approx([10.0, math.sqrt(120.0)])
    assert chk.k_fixed == pytest.approx([1000.0, math.sqrt(2000.0)])
    assert "singular" in chk.explanation and "Q = diag(1e4, 0), R = 0.01" in chk.explanation
    # the printed R, taken per joint as its 2x2 analogue, is singular: refused with a reason
    a, b = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(ValueError, match="not positive definite"):
        lqr_gain(a, b, 1e4 * np.eye(2), 100.0 * np.diag([0.0, 1.0]))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"r": 0.0}, r"r \(LQR weight on v; R must be positive definite\) = 0.0: must be > 0"),
        ({"r": -1.0}, "must be > 0"),
        ({"r": float("nan")}, "NaN or Inf"),
        ({"q_pos": float("nan")}, r"q_pos .* NaN or Inf"),
        ({"q_vel": -1.0}, "must be >= 0"),
        ({"q_pos": 0.0}, "Kp = 0"),
    ],
)
def test_lqr_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        lqr_double_integrator(**kwargs)


def test_lqr_gain_bad_matrices():
    a, b = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])
    with pytest.raises(ValueError, match=r"R = \[\[-1.0\]\] is not positive definite"):
        lqr_gain(a, b, np.eye(2), [[-1.0]])
    with pytest.raises(ValueError, match="Q has shape"):
        lqr_gain(a, b, np.eye(3), [[1.0]])
    with pytest.raises(ValueError, match="Q = .* contains NaN"):
        lqr_gain(a, b, [[np.nan, 0], [0, 1]], [[1.0]])
    with pytest.raises(ValueError, match="not symmetric"):
        lqr_gain(a, b, [[1.0, 1.0], [0.0, 1.0]], [[1.0]])


# -- bandwidth (Fig. 6) and sampling rule (eq. 11-12, 23-24) -------------------------------------
def test_bandwidth():
    wb = closed_loop_bandwidth(KP, KD)
    assert round(wb, 1) == 65.0
    t = pd_closed_loop(KP, KD)
    assert abs(t(1j * wb)) == pytest.approx(10 ** (-3 / 20), rel=1e-6)  # 3 dB below DC (= 1)
    # half-power: with Kd^2 = 2 Kp (zeta = 1/sqrt 2), |T|^2 = 1/2 at w = wn sqrt(2 + sqrt 5)
    hp = closed_loop_bandwidth(KP, KD, "half-power")
    assert hp == pytest.approx(math.sqrt(KP) * math.sqrt(2 + math.sqrt(5)), rel=1e-10)
    assert round(hp, 2) == 65.09
    with pytest.raises(ValueError, match="bandwidth definition 'x' unknown"):
        closed_loop_bandwidth(KP, KD, "x")


def test_sampling_rule():
    lo, hi = sampling_period_range(closed_loop_bandwidth(KP, KD))
    assert (round(lo, 5), round(hi, 5)) == (0.00483, 0.00967)
    assert sampling_ratio(closed_loop_bandwidth(KP, KD), TS) == pytest.approx(9.665, abs=1e-3)
    with pytest.raises(ValueError, match=r"omega_b .* must be > 0"):
        sampling_period_range(0.0)
    with pytest.raises(ValueError, match=r"T_s \(sampling period\) = -0.01: must be > 0"):
        sampling_ratio(65.0, -0.01)


# -- discretization (eq. 25-26, Fig. 11) ----------------------------------------------------------
def test_tustin_eq26():
    b0, b1, a1 = pd_coefficients(KP, KD, TS, "tustin")
    assert (round(b0, 2), round(b1, 2), a1) == (9944.27, -7944.27, 1.0)
    c = discretize_pd(KP, KD, TS, "tustin")
    assert c.tf.dt == TS
    assert np.asarray(c.tf.num[0][0]) == pytest.approx([b0, b1])
    assert np.asarray(c.tf.den[0][0]) == pytest.approx([1.0, 1.0])
    assert c.describe() == "(9944.27 z - 7944.27) / (z + 1)"


def test_methods_frequency_response():
    w = 3.0  # rad/s, well below Nyquist (314 rad/s)
    z = np.exp(1j * w * TS)
    for method in METHODS:
        b0, b1, a1 = pd_coefficients(KP, KD, TS, method, 20.0)
        cz = (b0 * z + b1) / (z + a1)
        assert cz == pytest.approx(KP + 1j * KD * w, rel=2e-2), method
        assert (b0 + b1) / (1 + a1) == pytest.approx(KP, rel=1e-12), method  # DC gain Kp
    # Tustin: C(e^{jwT}) = Kp + Kd (2/T) j tan(wT/2) exactly; prewarp: exact at w0
    b0, b1, a1 = pd_coefficients(KP, KD, TS, "tustin")
    assert (b0 * z + b1) / (z + a1) == pytest.approx(KP + 1j * KD * 2 / TS * math.tan(w * TS / 2))
    z0 = np.exp(1j * 20.0 * TS)
    b0, b1, a1 = pd_coefficients(KP, KD, TS, "prewarp", 20.0)
    assert (b0 * z0 + b1) / (z0 + a1) == pytest.approx(KP + 1j * KD * 20.0, rel=1e-12)
    # backward difference: (Kp + Kd/T) - (Kd/T) z^-1; matched: zero at exp(-(Kp/Kd) T)
    assert pd_coefficients(KP, KD, TS, "backward") == pytest.approx(
        (KP + KD / TS, -KD / TS, 0.0), rel=1e-14
    )
    b0, b1, a1 = pd_coefficients(KP, KD, TS, "matched")
    assert (-b1 / b0, a1) == pytest.approx((math.exp(-KP / KD * TS), 0.0), rel=1e-14)


def _c_of_z_without_the_table(method: str, ts: float, w0: float = 20.0) -> np.ndarray:
    """(b0, b1, a1) of C(z) = (b0 z + b1) / (z + a1) for C(s) = Kd s + Kp from the textbook
    maps, not from PD_FORMULAS: Tustin and prewarping by scipy.signal.bilinear (s = 2 fs
    (z - 1)/(z + 1), prewarped: 2 fs = w0 / tan(w0 T/2)), backward difference s = (z - 1)/(T z),
    matched pole-zero: the zero -Kp/Kd mapped by z = exp(s T), the pole at infinity to z = 0
    (a causal C(z)), the DC gain kept at Kp."""
    if method in ("tustin", "prewarp"):
        fs = 1.0 / ts if method == "tustin" else w0 / (2.0 * math.tan(w0 * ts / 2.0))
        num, den = scipy.signal.bilinear([KD, KP], [1.0], fs=fs)
        num, den = np.atleast_1d(num) / den[0], np.atleast_1d(den) / den[0]
        return np.array([num[0], num[1], den[1]])
    if method == "backward":  # Kp + Kd (z - 1)/(T z) = ((Kp + Kd/T) z - Kd/T) / z
        return np.array([KP + KD / ts, -KD / ts, 0.0])
    zero = math.exp(-KP / KD * ts)  # b0 (z - zero) / z with b0 (1 - zero) = Kp
    b0 = KP / (1.0 - zero)
    return np.array([b0, -b0 * zero, 0.0])


@pytest.mark.parametrize("method", METHODS)
def test_c_of_z_without_the_table(method):
    """The table-free reference of C(z), one per method (the other C(z) tests -- the generated
    C, the controller FMU against dlsim, co-simulation against sampled.py -- take the
    coefficients from PD_FORMULAS on both sides and are consistency checks): the toolkit's
    coefficients equal the textbook maps at several T_s, and python-control's frequency
    response of the result equals C(s) at low frequency (and exactly at w0 when prewarped)."""
    for ts in (0.001, 0.005, 0.01, 0.02):
        mine = np.array(pd_coefficients(KP, KD, ts, method, 20.0))
        ref = _c_of_z_without_the_table(method, ts)
        assert mine == pytest.approx(ref, rel=1e-12, abs=1e-9), (method, ts)
        tf = control.tf([ref[0], ref[1]], [1.0, ref[2]], ts)
        w = 2.0
        assert complex(tf(np.exp(1j * w * ts))) == pytest.approx(KP + 1j * KD * w, rel=2e-2)
        if method == "prewarp":
            z0 = np.exp(1j * 20.0 * ts)
            assert complex(tf(z0)) == pytest.approx(KP + 1j * KD * 20.0, rel=1e-12)


@pytest.mark.parametrize("method", METHODS)
def test_step_response_matches_dlsim(method):
    """Consistency check: the toolkit's difference equation equals dlsim and python-control's
    forced response of the toolkit's own C(z) (both from PD_FORMULAS)."""
    c = discretize_pd(KP, KD, TS, method, 20.0)
    e = np.ones(30)
    u = pd_difference_equation(c.coefficients, e)
    _, y = scipy.signal.dlsim((c.tf.num[0][0], c.tf.den[0][0], TS), e)
    assert u == pytest.approx(y.ravel(), rel=1e-12, abs=1e-9)
    resp = control.forced_response(c.tf, T=np.arange(30) * TS, U=e)
    assert u == pytest.approx(np.asarray(resp.outputs).ravel(), rel=1e-10, abs=1e-8)
    assert u[0] == pytest.approx(c.b0)  # first sample: b0 e_0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((KP, KD, 0.0, "tustin"), r"T_s \(sampling period\) = 0.0: must be > 0"),
        ((KP, KD, -1e-3, "backward"), r"T_s .* must be > 0"),
        ((float("nan"), KD, TS, "tustin"), r"Kp \(proportional gain\) = nan: must be a finite"),
        ((KP, float("inf"), TS, "tustin"), r"Kd .* must be a finite"),
        ((KP, KD, TS, "euler"), "method 'euler' unknown"),
        ((KP, KD, TS, "prewarp"), "needs prewarp_omega"),
        ((KP, KD, TS, "prewarp", 400.0), "must be below pi"),
        ((KP, KD, TS, "prewarp", float("nan")), "prewarp_omega .* finite"),
    ],
)
def test_discretize_bad_input(args, message):
    with pytest.raises(ValueError, match=message):
        pd_coefficients(*args)


# -- idealized sampled loop, eq. (28)-(32) ---------------------------------------------------------
def test_zoh_double_integrator_eq28():
    g = zoh_double_integrator(TS)
    num, den = np.trim_zeros(g.num[0][0], "f"), g.den[0][0]
    assert num / den[0] == pytest.approx([TS**2 / 2, TS**2 / 2], rel=1e-9)
    assert den / den[0] == pytest.approx([1.0, -2.0, 1.0])


def test_idealized_tustin_loop_eq31_32():
    loop = idealized_loop(KP, KD, TS, "tustin")
    assert np.round(loop.reduced_polynomial, 4) == pytest.approx([1.0, -1.5028, 0.6028])
    poles = sorted(loop.poles, key=lambda z: z.imag)
    assert (round(poles[1].real, 4), round(poles[1].imag, 4)) == (0.7514, 0.1954)
    assert (round(poles[0].real, 4), round(poles[0].imag, 4)) == (0.7514, -0.1954)
    # eq. (30): G(z) = T^2 (4972 z - 3972) / (z - 1)^2 after the cancellation
    assert np.round(np.array([loop.controller.b0, loop.controller.b1]) / 2, 0) == pytest.approx(
        [4972.0, -3972.0]
    )
    assert loop.jury.verdict == "stable"
    # the cancelled factor: the full polynomial is (z + 1)(eq. 31) and |z| = 1 exactly
    assert loop.cancelled == [pytest.approx(-1.0)]
    assert loop.full_polynomial == pytest.approx(np.polymul([1.0, 1.0], loop.reduced_polynomial))
    assert abs(loop.max_abs_pole - 1.0) < 1e-9
    assert loop.jury_full.verdict == "marginal" and loop.jury_full.unit_circle_roots == [-1.0]
    assert len(loop.warnings) == 1
    assert "cancels the ZOH plant's zero at z = -1" in loop.warnings[0]
    assert "unit circle" in loop.warnings[0]
    with pytest.warns(CancellationWarning, match="z = -1"):
        idealized_loop(KP, KD, TS, "tustin", warn=True)


def test_idealized_backward_loop_has_no_cancellation():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loop = idealized_loop(KP, KD, TS, "backward", warn=True)
    assert loop.cancelled == [] and loop.warnings == []
    assert loop.jury.verdict == "stable" and loop.max_abs_pole < 0.7


# -- Jury test -------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "poly",
    [
        [1.0, -1.5028, 0.6028],  # eq. (31): stable
        [1.0, -2.5, 1.0],  # roots 2 and 0.5: unstable
        [1.0, 0.5, -0.5, 0.1],
        np.poly([0.9, -0.95, 0.5 + 0.5j, 0.5 - 0.5j]),  # stable, degree 4
        np.poly([1.05, 0.2, -0.3]),  # one root just outside
        np.poly([-1.2 + 0.1j, -1.2 - 0.1j, 0.1]),  # unstable complex pair
        -3.0 * np.poly([0.99, -0.99, 0.7j, -0.7j, 0.3]),  # negative leading coefficient
    ],
)
def test_jury_agrees_with_roots(poly):
    res = jury_test(poly)
    assert res.stable == bool(np.max(np.abs(np.roots(poly))) < 1.0)
    assert res.verdict in ("stable", "unstable")


def test_jury_random_polynomials_and_marginal_cases():
    rng = np.random.default_rng(7)
    for _ in range(300):
        roots = rng.uniform(0.1, 1.4, 5) * np.exp(1j * rng.uniform(-np.pi, np.pi, 5))
        poly = np.real(np.poly(np.concatenate([roots, roots.conj()])))
        radius = np.max(np.abs(np.roots(poly)))
        if abs(radius - 1.0) > 1e-6:
            assert jury_test(poly).stable == (radius < 1.0)
    assert jury_test(np.poly([-1.0, 0.5, 0.2])).verdict == "marginal"
    assert jury_test(np.poly([1.0, 0.3])).verdict == "marginal"
    assert jury_test(np.poly([1.0, 1.0])).verdict == "unstable"  # double root on the circle
    assert jury_test([1.0, 0.0, 1.0]).verdict == "singular"  # +-i
    with pytest.raises(ValueError, match="NaN or Inf"):
        jury_test([1.0, np.nan])
    assert verdict_from_poles([1.0 + 1e-12]) == "marginal"
    assert verdict_from_poles([0.5, -1.01]) == "unstable"


# -- the implemented loop --------------------------------------------------------------------------
def test_zoh_damped_plant_matches_control_c2d():
    for d, b, ts in [(4.41, 297.2, 0.01), (0.17, 3.9, 0.001), (1.0, 0.0, 0.02), (2.0, 1e-7, 0.01)]:
        ad, bd = zoh_damped_plant(d, b, ts)
        ref = control.c2d(control.ss([[0, 1], [0, -b / d]], [[0], [1 / d]], np.eye(2), 0), ts)
        assert ad == pytest.approx(ref.A, rel=1e-12, abs=1e-15)
        assert bd == pytest.approx(ref.B, rel=1e-12, abs=1e-18)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("velocity", ["difference", "measured", "none"])
def test_implemented_loop_matches_python_control_feedback(method, velocity):
    coeffs = pd_coefficients(KP, KD, TS, method, 20.0)
    mine = np.sort_complex(implemented_loop_poles(4.41, 297.24, TS, coeffs, velocity))
    cl = implemented_loop_system(4.41, 297.24, TS, coeffs, velocity)
    assert mine == pytest.approx(np.sort_complex(cl.poles()), rel=1e-8, abs=1e-10)


def test_implemented_loop_against_time_domain_simulation():
    """Integrate the continuous plant between samples (scipy) with the controller's difference
    equations in the loop; the samples must follow x_{k+1} = A_cl x_k."""
    d, b = 4.41, 297.24
    for method in ("tustin", "backward"):
        b0, b1, a1 = pd_coefficients(KP, KD, TS, method)
        acl = implemented_loop_matrix(d, b, TS, (b0, b1, a1))
        x = np.array([0.01, -0.2, 0.012, 3.0])  # q_k, qd_k, q_{k-1}, v_{k-1}
        q, qd, q_prev, v_prev = x
        pred = x.copy()
        for _ in range(40):
            v = b0 * (-q) + b1 * (-q_prev) - a1 * v_prev
            u = d * v + b * (q - q_prev) / TS
            sol = scipy.integrate.solve_ivp(
                lambda t, s, u=u: [s[1], (u - b * s[1]) / d],
                (0.0, TS),
                [q, qd],
                rtol=1e-12,
                atol=1e-14,
            )
            q_prev, v_prev = q, v
            q, qd = sol.y[:, -1]
            pred = acl @ pred
            assert [q, qd, q_prev, v_prev] == pytest.approx(pred, rel=1e-7, abs=1e-9)


def test_undamped_loop_is_idealized_loop_plus_origin():
    for method in METHODS:
        coeffs = pd_coefficients(KP, KD, TS, method, 20.0)
        mine = implemented_loop_poles(2.7, 0.0, TS, coeffs)
        ideal = idealized_loop(KP, KD, TS, method, 20.0).full_poles
        expected = np.sort_complex(np.concatenate([ideal, [0.0]]))
        assert np.sort_complex(mine) == pytest.approx(expected, abs=1e-7)
    # b = 0, Tustin: marginal, |z| = 1 to 1e-9 at any D_jj and T_s
    for d, ts in [(4.41, 0.01), (0.19, 0.002)]:
        poles = implemented_loop_poles(d, 0.0, ts, pd_coefficients(KP, KD, ts, "tustin"))
        assert abs(np.max(np.abs(poles)) - 1.0) < 1e-9
        assert verdict_from_poles(poles) == "marginal"


def test_joint2_preliminary_numbers(puma):
    """Joint 2 alone, at one pose: D_22 = 4.41 kg m^2 (its value at the pose qn, computed by
    test_dynamics' Pinocchio model) and b = G^2 (Bm + Km Kb / R). Its implemented loop has
    max |z| 1.057 (Tustin) and 0.853 (backward) at T_s = 0.01 -- not README's 1.065 and 0.866,
    which are the maxima over all six joints and the 203 poses of the design check
    (tests/test_readme_claims.py holds README to those)."""
    from robotfmu.dynamics import mass_matrix

    assert mass_matrix(puma, puma.pose("qn"))[1, 1] == pytest.approx(4.41, abs=5e-3)
    b = float(puma.electrical_damping[1])
    assert b == pytest.approx(107.815**2 * (0.817e-3 + 0.228**2 / 2.1))
    tustin = implemented_loop_poles(4.41, b, TS, pd_coefficients(KP, KD, TS, "tustin"))
    backward = implemented_loop_poles(4.41, b, TS, pd_coefficients(KP, KD, TS, "backward"))
    assert round(np.max(np.abs(tustin)), 3) == 1.057
    assert round(np.max(np.abs(backward)), 3) == 0.853
    t2 = implemented_loop_poles(4.41, b, 0.002, pd_coefficients(KP, KD, 0.002, "tustin"))
    assert np.max(np.abs(t2)) > 1.0


def test_joint_inertia_samples(puma, puma_inertia):
    assert puma_inertia.shape[1] == 6 and puma_inertia.shape[0] >= 60
    assert np.all(puma_inertia >= puma.reflected_motor_inertia - 1e-12)  # D_jj >= G^2 Jm
    assert puma_inertia[:, 1].min() < 4.41 < puma_inertia[:, 1].max()


def test_sampled_data_verdicts_default_puma(puma, puma_inertia):
    chk = sampled_data_check(puma, KP, KD, TS, inertia=puma_inertia, ts_grid=[0.001, 0.01, 0.02])
    for jc in chk.joints:
        for m in METHODS:
            poles_radius = float(np.max(np.abs(jc.worst_poles[m])))
            assert poles_radius == pytest.approx(jc.max_abs_z[m])
        assert jc.max_abs_z["tustin"] > 1.0 + 1e-3 and jc.verdict["tustin"] == "unstable"
        assert jc.max_abs_z["prewarp"] > 1.0 + 1e-3 and jc.verdict["prewarp"] == "unstable"
        assert jc.max_abs_z["backward"] < 0.9 and jc.verdict["backward"] == "stable"
        assert jc.max_abs_z["matched"] < 0.9 and jc.verdict["matched"] == "stable"
    assert np.all(chk.sweep["tustin"] > 1.0)  # no swept T_s makes Tustin stable
    assert np.all(chk.sweep["backward"] < 1.0)
    assert chk.stable_ts("tustin", 2).size == 0 and chk.stable_ts("backward", 2).size == 3


def test_sampled_data_without_damping_is_marginal(puma, puma_inertia):
    undamped = puma.replace(viscous_friction=0.0, back_emf_constant=0.0)
    assert np.all(undamped.electrical_damping == 0.0)
    chk = sampled_data_check(undamped, KP, KD, TS, inertia=puma_inertia, ts_grid=[TS])
    for jc in chk.joints:
        assert abs(jc.max_abs_z["tustin"] - 1.0) < 1e-9 and jc.verdict["tustin"] == "marginal"
        assert jc.verdict["backward"] == "stable"


def test_sampled_data_check_bad_input(puma, puma_inertia):
    with pytest.raises(ValueError, match=r"T_s \(sampling period\) = 0.0"):
        sampled_data_check(puma, KP, KD, 0.0, inertia=puma_inertia)
    with pytest.raises(ValueError, match="velocity estimate 'x' unknown"):
        sampled_data_check(puma, KP, KD, TS, velocity="x", inertia=puma_inertia)
    with pytest.raises(ValueError, match="inertia samples must be positive"):
        sampled_data_check(puma, KP, KD, TS, inertia=np.zeros((2, 6)))
    with pytest.raises(ValueError, match=r"D_jj \(joint inertia\) = -1.0"):
        zoh_damped_plant(-1.0, 1.0, TS)


# -- the report and the CLI ------------------------------------------------------------------------
def test_design_report_and_text(puma):
    rep = design_report(puma, n_poses=20)
    assert (round(rep.kp, 2), round(rep.kd, 2)) == (1000.0, 44.72)
    assert round(rep.bandwidth, 1) == 65.0
    text = format_report(rep)
    for piece in (
        "K = [Kp, Kd] = [1000.0000, 44.7214]",
        "omega_b = 65.0 rad/s",
        "T_s in [0.00483, 0.00967] s",
        "(9944.27 z - 7944.27) / (z + 1)",
        "z^2 - 1.5028 z + 0.6028",
        "0.7514 ± 0.1954i",
        "cancels the ZOH plant's zero at z = -1",
        "ASSUMED",
        "unstable",
        "singular",
    ):
        assert piece in text, piece
    assert any("tustin: the implemented loop" in w for w in rep.warnings)
    assert rep.recommended == "backward"
    # with the sampled true velocity instead of the estimate, Tustin is still unstable
    assert all(jc.verdict["tustin"] == "unstable" for jc in rep.sampled_measured.joints)
    assert all(jc.verdict["backward"] == "stable" for jc in rep.sampled_measured.joints)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"ts": 0.0}, r"T_s \(sampling period\) = 0.0: must be > 0"),
        ({"kp": float("nan"), "kd": 40.0}, r"Kp \(proportional gain\) = nan"),
        ({"kp": 1000.0}, "give both Kp and Kd"),
        ({"r": -0.01}, "R must be positive definite"),
        ({"method": "zoh"}, "method 'zoh' unknown"),
    ],
)
def test_design_report_bad_input(puma, kwargs, message):
    with pytest.raises(ValueError, match=message):
        design_report(puma, n_poses=0, **kwargs)


def test_cli_design_writes_report_and_pngs(tmp_path, capsys):
    from robotfmu.cli import main

    out = tmp_path / "design"
    assert main(["design", "--out", str(out), "--poses", "10"]) == 0
    text = capsys.readouterr().out
    assert "(9944.27 z - 7944.27) / (z + 1)" in text and "ASSUMED" in text
    for name in ("bode.png", "zplane.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_cli_design_lqr_weights(tmp_path, capsys):
    from robotfmu.cli import main

    argv = ["design", "--out", str(tmp_path), "--poses", "0", "--q-pos", "1e4", "--q-vel", "1e4"]
    assert main([*argv, "--r", "100", "--method", "backward", "--step-size", "0.005"]) == 0
    text = capsys.readouterr().out
    assert f"K = [Kp, Kd] = [10.0000, {math.sqrt(120.0):.4f}]" in text
    assert "T_s = 0.005 s" in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--step-size", "0"], "--step-size 0.0: must be a finite number > 0 [s]"),
        (["--step-size", "-0.01"], "--step-size -0.01: must be a finite number > 0 [s]"),
        (["--kp", "nan", "--kd", "44"], "--kp nan: must be a finite number > 0 [1/s^2]"),
        (["--r", "0"], "--r 0.0: must be a finite number > 0"),
        (["--kp", "1000", "--kd", "44", "--r", "1"], "not both"),
    ],
)
def test_cli_design_bad_input(tmp_path, capsys, argv, message):
    from robotfmu.cli import main

    assert main(["design", "--out", str(tmp_path), "--poses", "0", *argv]) == 2
    err = capsys.readouterr().err
    assert "robotfmu design: error:" in err and message in err
