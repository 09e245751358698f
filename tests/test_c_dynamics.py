"""The C robot dynamics and DOPRI5 integrator (fmu_src/robot, fmu_src/solver) called through ctypes.

Checked against closed forms (planar2), against the same arm written in the other DH convention,
against the numpy reference model (robotfmu.dynamics) at random states, and against scipy.
"""

from __future__ import annotations

import numpy as np
import pytest
from _reference_dynamics import dh_rne, dh_table
from _robot_clib import build_clib, params_from_description
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from robotfmu.description import load_robot
from robotfmu.joint_model import rpy_to_matrix

ROBOTS = ("puma560", "puma560_akb", "planar2")


@pytest.fixture(scope="module")
def clib(tmp_path_factory):
    return build_clib(tmp_path_factory.mktemp("c_dynamics"))


def random_states(n: int, count: int, seed: int):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield rng.uniform(-np.pi, np.pi, n), rng.uniform(-2, 2, n), rng.uniform(-5, 5, n)


# -- closed form: planar2 ---------------------------------------------------------------------
def test_planar2_closed_form(clib):
    """Two-link planar arm: M, Coriolis and gravity in closed form (link masses at the tips)."""
    r = load_robot("planar2")
    p = params_from_description(r)
    m1, m2 = r.mass
    l1, l2 = r.dh.a
    iz1, iz2 = r.inertia[:, 2]
    g = 9.81
    for q, qd, qdd in random_states(2, 20, seed=1):
        c2, s2 = np.cos(q[1]), np.sin(q[1])
        A = np.array(
            [
                [m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2) + iz1 + iz2,
                 m2 * (l2**2 + l1 * l2 * c2) + iz2],
                [m2 * (l2**2 + l1 * l2 * c2) + iz2, m2 * l2**2 + iz2],
            ]
        )  # fmt: skip
        grav = np.array(
            [
                (m1 + m2) * g * l1 * np.cos(q[0]) + m2 * g * l2 * np.cos(q[0] + q[1]),
                m2 * g * l2 * np.cos(q[0] + q[1]),
            ]
        )
        cor = m2 * l1 * l2 * s2 * np.array([-(2 * qd[0] * qd[1] + qd[1] ** 2), qd[0] ** 2])
        D = A + np.diag(r.reflected_motor_inertia)
        np.testing.assert_allclose(clib.mass_matrix(p, q), D, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(clib.rne(p, q, qd, qdd), A @ qdd + cor + grav, atol=1e-12)
        h = cor + grav + r.electrical_damping * qd
        np.testing.assert_allclose(clib.bias(p, q, qd), h, atol=1e-12)
        u = clib.inverse_dynamics(p, q, qd, qdd)
        np.testing.assert_allclose(u, D @ qdd + h, atol=1e-12)
        np.testing.assert_allclose(clib.forward_dynamics(p, q, qd, u), qdd, atol=1e-11)


# -- the general joint model: DH descriptions, rb_params_prepare ------------------------------
@pytest.mark.parametrize("name", ["puma560", "puma560_akb"])
def test_dh_descriptions_equal_dh_path(clib, name):
    """The C dynamics of a DH description in general form (placements + axes) equal the DH
    chain's own Newton-Euler (tests/_reference_dynamics.py) to 1e-12, torques and mass matrix."""
    r = load_robot(name)
    p = params_from_description(r)
    tab = dh_table(name)
    for q, qd, qdd in random_states(6, 30, seed=2):
        ref = dh_rne(tab, q, qd, qdd)
        np.testing.assert_allclose(clib.rne(p, q, qd, qdd), ref, atol=1e-12 * np.abs(ref).max())
        A = np.column_stack([dh_rne(tab, q, 0 * q, e, gravity=False) for e in np.eye(6)])
        D = A + np.diag(r.reflected_motor_inertia)
        np.testing.assert_allclose(clib.mass_matrix(p, q), D, atol=1e-12 * np.abs(D).max())


def test_params_prepare_matches_numpy(clib):
    """rb_params_prepare: placement rotations Rz(yaw) Ry(pitch) Rx(roll) and unit axes equal
    the numpy model's; a non-unit axis is normalized, a zero or NaN axis is reported."""
    r = load_robot("puma560")
    p = params_from_description(r)
    rng = np.random.default_rng(31)
    for j in range(6):
        p.rpy[j][:] = rng.uniform(-np.pi, np.pi, 3)
        p.axis[j][:] = rng.normal(size=3) * 3.0
    assert clib.prepare(p) == 0
    for j in range(6):
        E = np.array(p.E[j][:]).reshape(3, 3)
        np.testing.assert_allclose(E, rpy_to_matrix(list(p.rpy[j])), atol=2e-16)
        a = np.array(p.axis[j][:])
        np.testing.assert_allclose(p.ax[j][:], a / np.linalg.norm(a), atol=2e-16)
    p.axis[3][:] = [0.0, 0.0, 0.0]
    assert clib.prepare(p) == 4
    p.axis[3][:] = [np.nan, 0.0, 1.0]
    assert clib.prepare(p) == 4


# -- structure ---------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ROBOTS)
def test_mass_matrix_symmetric_positive_definite_and_inverse(clib, name):
    r = load_robot(name)
    p = params_from_description(r)
    for q, qd, qdd in random_states(r.n, 50, seed=3):
        D = clib.mass_matrix(p, q)
        np.testing.assert_array_equal(D, D.T)
        assert np.linalg.eigvalsh(D).min() > 0
        # D qdd = rne(qdd) - rne(0): the composite-rigid-body mass matrix against Newton-Euler
        a = clib.rne(p, q, qd, qdd) - clib.rne(p, q, qd, None)
        np.testing.assert_allclose(D @ qdd - np.diag(r.reflected_motor_inertia) @ qdd, a,
                                   atol=1e-12 * (1 + np.abs(a).max()))  # fmt: skip
        # and column by column (qd = 0, no gravity): the n-column Newton-Euler mass matrix
        p0 = params_from_description(r.replace(gravity=[0.0, 0.0, 0.0]))
        cols = np.column_stack([clib.rne(p0, q, None, e) for e in np.eye(r.n)])
        A = D - np.diag(r.reflected_motor_inertia)
        np.testing.assert_allclose(A, cols, rtol=0, atol=1e-12 * np.abs(cols).max())
        u = clib.inverse_dynamics(p, q, qd, qdd)
        np.testing.assert_allclose(clib.forward_dynamics(p, q, qd, u), qdd, rtol=1e-10, atol=1e-10)


def test_joint1_gravity_vanishes(clib):
    """Gravity is parallel to joint 1's axis on the PUMA: no gravity torque on joint 1."""
    for name in ("puma560", "puma560_akb"):
        p = params_from_description(load_robot(name))
        for q, _, _ in random_states(6, 20, seed=4):
            assert abs(clib.rne(p, q)[0]) < 1e-13


def test_motor_terms_and_coulomb_sign(clib):
    """eq. (13)-(15): u = G Km/R V, i = (V - Kb G qd)/R, tau_l = G Km i - G^2 (Jm qdd + Bm qd),
    Coulomb: motor-side Tc+ for G qd > 0, Tc- for G qd < 0, reflected times G."""
    r = load_robot("puma560")
    p = params_from_description(r)
    V = np.array([10.0, -20.0, 5.0, 1.0, -3.0, 40.0])
    qd = np.array([0.3, -0.2, 0.0, 1.0, -1.0, 0.5])
    qdd = np.array([1.0, 2.0, -3.0, 0.5, 0.0, -1.0])
    G, Km, Kb, R = r.gear_ratio, r.torque_constant, r.back_emf_constant, r.resistance
    np.testing.assert_allclose(clib.input_torque(p, V), G * Km / R * V, rtol=1e-15)
    i = clib.motor_current(p, V, qd)
    np.testing.assert_allclose(i, (V - Kb * G * qd) / R, rtol=1e-15)
    tau = clib.load_torque(p, i, qd, qdd)
    Jm, Bm = r.motor_inertia, r.viscous_friction
    np.testing.assert_allclose(tau, G * Km * i - G**2 * (Jm * qdd + Bm * qd), rtol=1e-14)
    q = r.pose("qn")
    h0 = clib.bias(p, q, qd)
    pc = params_from_description(r, coulomb=True)
    dh = clib.bias(pc, q, qd) - h0
    wm = G * qd
    tc = np.where(wm > 0, r.coulomb_friction_pos, np.where(wm < 0, r.coulomb_friction_neg, 0.0))
    np.testing.assert_allclose(dh, G * tc, atol=1e-12)
    # friction opposes the joint motion, and is zero at rest (joint 3 here)
    assert np.all(dh * qd >= 0) and dh[2] == 0
    tau_c = clib.load_torque(pc, i, qd, qdd)
    np.testing.assert_allclose(tau - tau_c, G * tc, atol=1e-12)


def test_stick_slip_forward_dynamics(clib):
    """rb_forward_dynamics_stick: outside the stick band the plain Coulomb model; inside, a
    joint is held (qdd_j = 0) by a friction within G [Tc-, Tc+] if that suffices, else it breaks
    away with the limit friction; always D qdd + h0 + f = u."""
    r = load_robot("puma560")
    pc = params_from_description(r, coulomb=True)
    p0 = params_from_description(r)
    G = r.gear_ratio
    lo = np.minimum(G * r.coulomb_friction_neg, G * r.coulomb_friction_pos)
    hi = np.maximum(G * r.coulomb_friction_neg, G * r.coulomb_friction_pos)
    q = r.pose("qn")
    qd = np.array([0.3, -0.2, 0.1, 1.0, -1.0, 0.5])
    u = r.input_gain * np.array([5.0, -3.0, 2.0, 1.0, -1.0, 0.5])
    qdd, f = clib.forward_dynamics_stick(pc, q, qd, u, 1e-8)
    # no joint in the band: the plain Coulomb model
    np.testing.assert_allclose(qdd, clib.forward_dynamics(pc, q, qd, u), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(f, clib.bias(pc, q, qd) - clib.bias(p0, q, qd), atol=1e-12)
    # the arm at rest in the ready pose (little gravity load), only joint 1 driven: held by any
    # motor torque below breakaway, Km V / R < Tc+ = 0.395 N.m (V < 3.638 V), Tc- (V > -4.007 V)
    q, qd1 = r.pose("qr"), np.zeros(6)
    for V1, held in ((3.60, True), (3.68, False), (-3.95, True), (-4.05, False)):
        uu = np.zeros(6)
        uu[0] = r.input_gain[0] * V1
        qdd, f = clib.forward_dynamics_stick(pc, q, qd1, uu, 1e-8)
        h0 = clib.bias(p0, q, qd1)
        D = clib.mass_matrix(p0, q)
        np.testing.assert_allclose(D @ qdd + h0 + f, uu, rtol=1e-12, atol=1e-10)
        assert lo[0] - 1e-12 <= f[0] <= hi[0] + 1e-12
        if held:
            assert qdd[0] == 0.0
        else:
            # slides, with the limit friction opposing the motion (f enters like h: f qdd > 0)
            assert f[0] in (lo[0], hi[0]) and qdd[0] * f[0] > 0
    # without Coulomb friction: exactly the plain forward dynamics, f = 0
    qdd, f = clib.forward_dynamics_stick(p0, q, qd, u, 1e-8)
    np.testing.assert_array_equal(qdd, clib.forward_dynamics(p0, q, qd, u))
    np.testing.assert_array_equal(f, np.zeros(6))


def test_forward_dynamics_reports_singular_mass_matrix(clib):
    r = load_robot("planar2").replace(mass=0.0, inertia=0.0, motor_inertia=0.0)
    p = params_from_description(r)
    with pytest.raises(ArithmeticError, match="pivot 1"):
        clib.forward_dynamics(p, np.zeros(2), np.zeros(2), np.zeros(2))


# -- against the numpy reference model ----------------------------------------------------------
@pytest.mark.parametrize("name", ROBOTS)
def test_against_numpy_reference(clib, name):
    """C and numpy (robotfmu.dynamics, A's independent reference) agree to 1e-12 relative."""
    from robotfmu import dynamics as dyn

    r = load_robot(name)
    p = params_from_description(r)
    pc = params_from_description(r, coulomb=True)
    rng = np.random.default_rng(6)

    def close(actual, desired):
        np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-12 * np.abs(desired).max())

    for q, qd, qdd in random_states(r.n, 30, seed=5):
        close(clib.mass_matrix(p, q), dyn.mass_matrix(r, q))
        close(clib.bias(p, q, qd), dyn.bias(r, q, qd))
        close(clib.bias(pc, q, qd), dyn.bias(r, q, qd, coulomb=True))
        close(clib.rne(p, q, qd, qdd), dyn.rne(r, q, qd, qdd))
        V = rng.uniform(-60, 60, r.n)  # beyond V_max: saturation is the plant's job, not C's
        qdd_ref = dyn.forward_dynamics(r, q, qd, V, saturate=False)
        close(clib.forward_dynamics(p, q, qd, r.input_gain * V), qdd_ref)
        close(clib.forward_dynamics(pc, q, qd, r.input_gain * V),
              dyn.forward_dynamics(r, q, qd, V, coulomb=True, saturate=False))  # fmt: skip
        i = clib.motor_current(p, V, qd)
        close(i, dyn.motor_current(r, qd, V, saturate=False))
        close(clib.load_torque(pc, i, qd, qdd),
              dyn.load_torque(r, qd, qdd, V, coulomb=True, saturate=False))  # fmt: skip


# -- DOPRI5 --------------------------------------------------------------------------------------
OSC = np.array([[0.0, 1.0], [-4.0, -0.4]])  # damped oscillator


def test_dopri5_accuracy_and_exact_landing(clib):
    x0 = np.array([1.0, 0.0])
    exact = expm(OSC * 3.0) @ x0
    errs = []
    for rtol in (1e-4, 1e-7, 1e-10):
        st, x, h, stats = clib.dp5_linear(OSC, x0, 0.0, 3.0, rtol, rtol * 1e-2, 1.0)
        assert st == 0 and h > 0
        errs.append(np.abs(x - exact).max())
        assert stats[2] == 1 + 1 + 6 * (stats[0] + stats[1])  # f0, initial-step probe, 6/step
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-9 and errs[0] < 1e-2


def test_dopri5_h_max_and_step_memory(clib):
    x0 = np.array([1.0, 0.0])
    st, x, h, stats = clib.dp5_linear(OSC, x0, 0.0, 2.0, 1e-3, 1e-5, 0.01)
    assert st == 0 and stats[0] >= 200 and h <= 0.01
    # a communication step shorter than the natural step: one step, the step size kept
    st, x, h2, stats = clib.dp5_linear(OSC, x0, 0.0, 1e-4, 1e-3, 1e-5, 1.0, h0=0.05)
    assert st == 0 and stats[0] == 1 and h2 == 0.05
    np.testing.assert_allclose(x, expm(OSC * 1e-4) @ x0, atol=1e-12)


def test_dopri5_errors(clib):
    x0 = np.array([1.0, 0.0])
    assert clib.dp5_linear(OSC, x0, 0.0, 1.0, 0.0, 1e-6, 1.0)[0] == 2  # DP5_ERR_OPTIONS
    assert clib.dp5_linear(OSC, x0, 0.0, 1.0, 1e-6, -1.0, 1.0)[0] == 2
    assert clib.dp5_linear(OSC, x0, 0.0, 1.0, 1e-6, 1e-6, 0.0)[0] == 2
    assert clib.dp5_linear(OSC, x0, 1.0, 0.0, 1e-6, 1e-6, 1.0)[0] == 2  # backwards
    assert clib.dp5_linear(OSC, x0, 0.0, 1.0, 1e-6, 1e-6, 1e-3, max_steps=10)[0] == 6
    # finite-time blow-up: x' = x^2 is not linear; use a violently unstable system instead
    st = clib.dp5_linear(np.array([[800.0, 0], [0, 800.0]]), x0, 0.0, 10.0, 1e-6, 1e-6, 1.0)[0]
    assert st in (4, 5, 6)  # non-finite, underflow or too many steps: an error, not garbage


def test_robot_simulation_matches_scipy(clib):
    """C forward dynamics + DOPRI5 vs scipy (DOP853, rtol 1e-12) on the PUMA 560 at constant V."""
    r = load_robot("puma560")
    p = params_from_description(r)
    V = np.array([2.0, -5.0, 3.0, 1.0, -1.0, 0.5])
    x0 = np.concatenate([r.pose("qn"), np.zeros(6)])
    out, stats = clib.simulate(p, x0, V, 2.0, 20, rtol=1e-10, atol=1e-12)
    u = r.input_gain * V

    def f(t, x):
        return np.concatenate([x[6:], clib.forward_dynamics(p, x[:6], x[6:], u)])

    ref = solve_ivp(f, (0, 2.0), x0, method="DOP853", rtol=1e-12, atol=1e-13,
                    t_eval=np.linspace(0, 2.0, 21))  # fmt: skip
    np.testing.assert_allclose(out, ref.y.T, atol=2e-8)
    assert stats[0] > 10


# -- issue 19: full inertia tensors, general placements and axes, against numpy ----------------
def _random_link_inertias(rng, n: int) -> np.ndarray:
    """n physical inertia tensors about the COM with nonzero products of inertia: each the
    tensor of 4 random point masses around the COM, sum m (|p|^2 1 - p p^T), rotated at random
    (so the principal axes are nowhere near the link frame's)."""
    from robotfmu.joint_model import inertia_vector

    out = []
    for _ in range(n):
        J = np.zeros((3, 3))
        for _ in range(4):
            m, p = rng.uniform(0.1, 2.0), rng.normal(scale=0.2, size=3)
            J += m * (p @ p * np.eye(3) - np.outer(p, p))
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        out.append(inertia_vector(Q @ J @ Q.T))
    return np.array(out)


@pytest.mark.parametrize("name", ["puma560", "planar2"])
def test_full_inertia_tensors_against_numpy_reference(clib, name):
    """Random full inertia tensors (every product of inertia nonzero), centres of mass,
    placements and unit axes: C and numpy (robotfmu.dynamics) agree to 1e-12 relative in the
    mass matrix, bias, Newton-Euler torques and forward dynamics. The products of inertia do
    matter: the same tensors with Iyz and Ixz swapped give another mass matrix."""
    from robotfmu import dynamics as dyn

    base = load_robot(name)
    n = base.n
    rng = np.random.default_rng(19)

    def close(actual, desired):
        np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-12 * np.abs(desired).max())

    for trial in range(5):
        axes = rng.normal(size=(n, 3))
        r = base.replace(
            inertia=_random_link_inertias(rng, n),
            com=rng.uniform(-0.3, 0.3, (n, 3)),
            joint_rpy=rng.uniform(-np.pi, np.pi, (n, 3)),
            joint_axis=axes / np.linalg.norm(axes, axis=1, keepdims=True),
        )
        assert np.abs(r.inertia[:, 3:]).min() > 1e-6  # off-diagonal terms present
        p = params_from_description(r)
        assert clib.prepare(p) == 0
        swapped = params_from_description(r.replace(inertia=r.inertia[:, [0, 1, 2, 3, 5, 4]]))
        for q, qd, qdd in random_states(n, 10, seed=50 + trial):
            D = clib.mass_matrix(p, q)
            close(D, dyn.mass_matrix(r, q))
            close(clib.bias(p, q, qd), dyn.bias(r, q, qd))
            close(clib.rne(p, q, qd, qdd), dyn.rne(r, q, qd, qdd))
            V = rng.uniform(-20, 20, n)
            close(clib.forward_dynamics(p, q, qd, r.input_gain * V),
                  dyn.forward_dynamics(r, q, qd, V, saturate=False))  # fmt: skip
            assert np.abs(clib.mass_matrix(swapped, q) - D).max() > 1e-6 * np.abs(D).max()
