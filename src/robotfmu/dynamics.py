"""Reference dynamics of an electrically driven serial revolute arm, in numpy.

This is the independent model the C plant and controller FMUs are tested against. It covers

* the rigid arm of the paper's eq. (2), ``A(q) q'' + B(q)[q'q'] + C(q)[q'^2] + g(q) = tau``, by
  recursive Newton-Euler (:func:`rne`), with :func:`inertia_matrix` A(q), :func:`coriolis`
  (the vector B[q'q'] + C[q'^2]), :func:`coriolis_matrix` (a Christoffel-symbol matrix C(q, q')
  with C(q, q') q' equal to that vector) and :func:`gravity_torque` g(q);
* the motor-augmented model of eq. (13)-(15), ``D(q) q'' + h(q, q') = u``:
  :func:`mass_matrix` D(q) = A(q) + diag(G^2 Jm), :func:`bias` h(q, q'), :func:`input_torque`
  u = diag(G Km / R) V, :func:`forward_dynamics`, :func:`inverse_dynamics_voltage`,
  :func:`motor_current`, :func:`load_torque`;
* energies, forward kinematics, a state-space right-hand side and a scipy simulation
  (:func:`rhs`, :func:`simulate`, :func:`simulate_zoh`); a standard-DH table rewritten in
  modified DH: :func:`robotfmu.importers.dh.standard_to_modified`.

Conventions (see :mod:`robotfmu.description`, :mod:`robotfmu.joint_model`)
---------------------------------------------------------------------------
* One kinematic model for every joint: frame j = frame j-1 * Trans(xyz_j) Rot_rpy(rpy_j)
  Rot(axis_j, q_j) (a URDF joint); DH tables are converted into it when a description is
  loaded.  Link j's COM ``com[j]`` and its inertia about the COM are given in link frame j.
* One Newton-Euler (:func:`_rne_core`, base-frame coordinates) gives every torque; the mass
  matrix is the composite-rigid-body algorithm (:func:`_crba`).
* Gear ratio G is motor:link (theta_m = G q); the paper's r is 1/G.  Motor-side Jm, Bm, Tc+/Tc-.
* ``robot.gravity`` is the gravitational acceleration vector in the base frame, e.g. [0, 0, -9.81].
* Coulomb friction (off by default, so the default model is exactly eq. (13)): the friction torque
  on motor shaft j is Tc+_j for positive motor velocity G_j q'_j, Tc-_j (<= 0) for negative and 0
  at exactly zero; the link side sees it multiplied by G_j (see :func:`coulomb_torque`).
* Voltages are saturated at +/-V_max by default (``saturate=True``): the amplifier of the plant
  limits them.  :func:`inverse_dynamics_voltage` returns the unsaturated voltage.

Every function accepts a single state (arrays of length n) and, unless noted, a batch of states
(arrays of shape (..., n)); bad input raises ValueError naming the argument.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.integrate
import scipy.linalg

from robotfmu.description import RobotDescription, require_robot
from robotfmu.joint_model import axis_rotation, rpy_to_matrix

__all__ = [
    "link_transforms",
    "fkine",
    "rne",
    "inertia_matrix",
    "mass_matrix",
    "mass_matrix_derivatives",
    "coriolis",
    "coriolis_matrix",
    "gravity_torque",
    "coulomb_torque",
    "bias",
    "applied_voltage",
    "input_torque",
    "forward_dynamics",
    "inverse_dynamics_voltage",
    "motor_current",
    "load_torque",
    "kinetic_energy",
    "potential_energy",
    "rhs",
    "state_derivative",
    "simulate",
    "simulate_zoh",
]

VoltageInput = np.ndarray | Callable[[float, np.ndarray], np.ndarray]


# -- input checking -------------------------------------------------------------------------------


def _joint_array(robot: RobotDescription, name: str, value, batch: bool = True) -> np.ndarray:
    """``value`` as a float array of shape (..., n); ValueError naming ``name`` otherwise."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} = {value!r}: expected {robot.n} numbers (one per joint)"
        ) from None
    n = robot.n
    if arr.ndim == 0 or arr.shape[-1] != n or (not batch and arr.ndim != 1):
        want = f"({n},)" if not batch else f"({n},) or (..., {n})"
        raise ValueError(
            f"{name} has shape {arr.shape}, expected {want}: robot {robot.name!r} has {n} joints"
        )
    if not np.all(np.isfinite(arr)):
        idx = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ValueError(f"{name}{list(idx)} = {arr[idx]}: not finite (NaN or Inf)")
    return arr


def _gravity_vector(robot: RobotDescription, gravity) -> np.ndarray:
    if gravity is None or isinstance(gravity, bool | np.bool_):
        return robot.gravity.astype(float) if gravity else np.zeros(3)
    g = np.asarray(gravity, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)):
        raise ValueError(f"gravity = {gravity!r}: expected True, False or 3 finite numbers [m/s^2]")
    return g


# -- kinematics -----------------------------------------------------------------------------------
def _link_frames(robot: RobotDescription, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (..., n+1, 3, 3) and origins (..., n+1, 3) of the link frames 0..n in the base
    frame: frame j = frame j-1 * Trans(xyz_j) Rot_rpy(rpy_j) Rot(axis_j, q_j)
    (:mod:`robotfmu.joint_model`). Works for complex q too (complex-step derivatives,
    :func:`mass_matrix_derivatives`)."""
    n = robot.n
    batch = q.shape[:-1]
    dtype = np.result_type(q, float)
    R = np.empty((*batch, n + 1, 3, 3), dtype=dtype)
    p = np.empty((*batch, n + 1, 3), dtype=dtype)
    R[..., 0, :, :] = np.eye(3)
    p[..., 0, :] = 0.0
    for j in range(n):
        E = rpy_to_matrix(robot.joint_rpy[j])
        p[..., j + 1, :] = p[..., j, :] + R[..., j, :, :] @ robot.joint_xyz[j]
        R[..., j + 1, :, :] = (R[..., j, :, :] @ E) @ axis_rotation(robot.joint_axis[j], q[..., j])
    return R, p


def link_transforms(robot: RobotDescription, q) -> np.ndarray:
    """Homogeneous transforms (..., n+1, 4, 4) of the frames of links 0..n in the base frame
    (T[0] = I, the base). Link j's frame is the frame its COM and inertia are given in (joint j's
    frame after its motion, a URDF child link's frame), moved by ``robot.frame_offsets[j]``: for
    a description written in standard DH these are its DH frames (frame n at the end of the
    arm), as before the general joint model.

    q: joint angles [rad], shape (n,) or (..., n).
    """
    robot = require_robot(robot)
    q = _joint_array(robot, "q", q)
    R, p = _link_frames(robot, q)
    T = np.zeros((*R.shape[:-2], 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    T[..., 1:, :, :] = T[..., 1:, :, :] @ robot.frame_offsets
    return T


def fkine(robot: RobotDescription, q) -> np.ndarray:
    """Pose (..., 4, 4) of the tool frame in the base frame: the last frame of
    :func:`link_transforms` times ``robot.tool`` (identity unless the description has one)."""
    return link_transforms(robot, q)[..., -1, :, :] @ robot.tool


def _kinematics(robot: RobotDescription, q: np.ndarray) -> dict[str, np.ndarray]:
    """Per-link geometry in the base frame, shapes (..., n, 3) / (..., n, 3, 3):

    k: joint-axis unit vector; o: origin of link j's frame, on joint j's axis (fixed in link j-1
    and in link j); c: centre of mass; I: inertia about the COM (base-frame axes).
    """
    R, p = _link_frames(robot, q)
    Rl = R[..., 1:, :, :]
    k = np.einsum("...jik,jk->...ji", Rl, robot.joint_axis)
    o = p[..., 1:, :]
    c = o + np.einsum("...jik,jk->...ji", Rl, robot.com)
    Ic = np.array([robot.inertia_matrix(j) for j in range(robot.n)])
    Iw = np.einsum("...jik,jkl,...jml->...jim", Rl, Ic, Rl)
    return {"k": k, "o": o, "c": c, "I": Iw}


_I1 = [1, 2, 0]
_I2 = [2, 0, 1]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product on the last axis with broadcasting (also for complex arrays)."""
    return a[..., _I1] * b[..., _I2] - a[..., _I2] * b[..., _I1]


def _shift(x: np.ndarray) -> np.ndarray:
    """Values of the previous link along axis -2 (zero for the base): x_{j-1}."""
    pad = np.zeros_like(x[..., :1, :])
    return np.concatenate([pad, x[..., :-1, :]], axis=-2)


def _revcumsum(x: np.ndarray) -> np.ndarray:
    """sum_{i >= j} x_i along axis -2 (outward-to-inward accumulation)."""
    return np.flip(np.cumsum(np.flip(x, -2), axis=-2), -2)


def _rne_core(
    robot: RobotDescription, kin: dict, qd: np.ndarray, qdd: np.ndarray, g: np.ndarray
) -> np.ndarray:
    """Newton-Euler in base-frame coordinates; kin arrays broadcast against qd, qdd (..., n).

    All vectors are in base-frame coordinates, so both recursions are cumulative sums over the
    links (no Python loop over joints).  Forward: angular velocity w_j, angular acceleration wd_j,
    acceleration of the joint point o_j (fixed in link j-1) and of the COM c_j, with the base
    accelerating at -g (gravity).  Backward: the force and the moment about o_j that link j-1
    exerts on link j balance the inertial wrenches of links j..n:
    n_j = sum_{i>=j} [I_i wd_i + w_i x I_i w_i + (c_i - o_j) x m_i a_ci];  tau_j = k_j . n_j.
    g has shape (3,) or (..., 3) (a per-batch gravity).
    """
    k, o, c, Iw = kin["k"], kin["o"], kin["c"], kin["I"]
    qd_k = qd[..., None] * k
    w = np.cumsum(qd_k, axis=-2)
    w_prev = w - qd_k
    wd = np.cumsum(qdd[..., None] * k + _cross(w_prev, qd_k), axis=-2)
    wd_prev = _shift(wd)
    r = o - _shift(o)  # o_j - o_{j-1}, with o_0 = base origin
    acc_o = np.cumsum(_cross(wd_prev, r) + _cross(w_prev, _cross(w_prev, r)), axis=-2)
    acc_o = acc_o - np.asarray(g)[..., None, :]
    s = c - o
    ac = acc_o + _cross(wd, s) + _cross(w, _cross(w, s))
    F = robot.mass[:, None] * ac
    Iw_w = np.einsum("...ik,...k->...i", Iw, w)
    N = np.einsum("...ik,...k->...i", Iw, wd) + _cross(w, Iw_w)
    f_out = _revcumsum(F)
    n_c = _revcumsum(N + _cross(c, F))  # moments about the base origin
    mom = n_c - _cross(o, f_out)  # ... moved to o_j
    return np.sum(k * mom, axis=-1)


def rne(robot: RobotDescription, q, qd, qdd, gravity: bool | np.ndarray = True) -> np.ndarray:
    """Rigid-arm joint torques tau [N.m] of eq. (2), by recursive Newton-Euler.

    tau = A(q) qdd + B(q)[qd qd] + C(q)[qd^2] + g(q); no motor inertia, friction or damping.
    q [rad], qd [rad/s], qdd [rad/s^2]: shape (n,) or broadcastable (..., n).
    gravity: True (``robot.gravity``), False (none) or a 3-vector [m/s^2] in the base frame.
    """
    robot = require_robot(robot)
    q = _joint_array(robot, "q", q)
    qd = _joint_array(robot, "qd", qd)
    qdd = _joint_array(robot, "qdd", qdd)
    g = _gravity_vector(robot, gravity)
    return _rne_core(robot, _kinematics(robot, q), qd, qdd, g)


# -- matrices of eq. (2) and (15) -----------------------------------------------------------------
def _crba(robot: RobotDescription, kin: dict[str, np.ndarray]) -> np.ndarray:
    """A(q) by the composite-rigid-body algorithm in base-frame coordinates, (..., n, n).

    Spatial inertias about the base origin are additive, so the composite of links j..n is a
    reverse cumulative sum: mass M_j, first moment h_j = sum m_i c_i and rotational inertia
    J_j = sum [I_i + m_i (|c_i|^2 1 - c_i c_i^T)]. A unit acceleration of joint j (axis k_j
    through o_j; origin acceleration a_j = o_j x k_j) needs the wrench F_j = M_j a_j + k_j x h_j,
    N_j = J_j k_j + h_j x a_j (about the origin) from joint j; A_ij = k_i . N_j + a_i . F_j
    (i <= j) is its power on joint i's motion. Exactly symmetric; real or complex q.
    """
    k, o, c, Iw = kin["k"], kin["o"], kin["c"], kin["I"]
    m = robot.mass
    cc = np.sum(c * c, axis=-1)
    J = Iw + m[:, None, None] * (
        cc[..., None, None] * np.eye(3) - c[..., :, None] * c[..., None, :]
    )
    Mc = np.flip(np.cumsum(np.flip(m)))  # (n,)
    hc = _revcumsum(m[:, None] * c)
    Jc = np.flip(np.cumsum(np.flip(J, -3), axis=-3), -3)
    v = _cross(o, k)  # origin velocity of a unit rotation about joint j's axis
    F = Mc[:, None] * v + _cross(k, hc)
    N = np.einsum("...jab,...jb->...ja", Jc, k) + _cross(hc, v)
    A = np.einsum("...ia,...ja->...ij", k, N) + np.einsum("...ia,...ja->...ij", v, F)
    upper = np.triu(A)  # A_ij for i <= j (joint i on the path of joint j's composite)
    return upper + np.swapaxes(np.triu(A, 1), -1, -2)


def _inertia(robot: RobotDescription, q: np.ndarray) -> np.ndarray:
    """A(q) for real or complex q (..., n): :func:`_crba` on the kinematics at q."""
    return _crba(robot, _kinematics(robot, q))


def inertia_matrix(robot: RobotDescription, q) -> np.ndarray:
    """Rigid-arm inertia matrix A(q) of eq. (2) [kg.m^2], shape (..., n, n), symmetric.

    By the composite-rigid-body algorithm (:func:`_crba`).
    """
    robot = require_robot(robot)
    return _inertia(robot, _joint_array(robot, "q", q))


def mass_matrix(robot: RobotDescription, q) -> np.ndarray:
    """D(q) = A(q) + diag(G^2 Jm) of eq. (15) (paper: A + r^-1 Jm r^-1) [kg.m^2], (..., n, n)."""
    robot = require_robot(robot)
    return _inertia(robot, _joint_array(robot, "q", q)) + np.diag(robot.reflected_motor_inertia)


def mass_matrix_derivatives(robot: RobotDescription, q) -> np.ndarray:
    """dD/dq_i, shape (..., n, n, n) with [..., i, k, j] = dD_kj/dq_i (equal to dA/dq_i).

    Computed by the complex-step method, D(q + i h e_i) with h = 1e-30: exact to rounding (no
    truncation error, no subtractive cancellation), since the Newton-Euler code is analytic in q.
    """
    robot = require_robot(robot)
    q = _joint_array(robot, "q", q)
    h = 1e-30
    qc = q[..., None, :] + 1j * h * np.eye(robot.n)  # (..., i, n)
    return _inertia(robot, qc).imag / h


def coriolis_matrix(robot: RobotDescription, q, qd) -> np.ndarray:
    """Coriolis/centrifugal matrix C(q, qd) from the Christoffel symbols of D(q), (..., n, n).

    C_kj = sum_i c_ijk qd_i, c_ijk = (dD_kj/dq_i + dD_ki/dq_j - dD_ij/dq_k) / 2, with the
    derivatives from :func:`mass_matrix_derivatives` (complex step, exact to rounding).  Then
    C qd equals :func:`coriolis` (the term B(q)[qd qd] + C(q)[qd^2] of eq. (2)) and
    dD/dt - 2C is skew-symmetric.
    """
    robot = require_robot(robot)
    qd = _joint_array(robot, "qd", qd)
    dD = mass_matrix_derivatives(robot, q)
    t1 = np.einsum("...ikj,...i->...kj", dD, qd)
    t2 = np.einsum("...jki,...i->...kj", dD, qd)
    t3 = np.einsum("...kij,...i->...kj", dD, qd)
    return 0.5 * (t1 + t2 - t3)


def coriolis(robot: RobotDescription, q, qd) -> np.ndarray:
    """Coriolis/centrifugal torques B(q)[qd qd] + C(q)[qd^2] of eq. (2) [N.m].

    RNE with qdd = 0 and gravity off.
    """
    robot = require_robot(robot)
    qd = _joint_array(robot, "qd", qd)
    return rne(robot, q, qd, np.zeros(robot.n), gravity=False)


def gravity_torque(robot: RobotDescription, q) -> np.ndarray:
    """Gravity torques g(q) of eq. (2) (G(q) in eq. (13)) [N.m]: RNE with qd = qdd = 0."""
    robot = require_robot(robot)
    z = np.zeros(robot.n)
    return rne(robot, q, z, z, gravity=True)


def coulomb_torque(robot: RobotDescription, qd) -> np.ndarray:
    """Link-side Coulomb friction torque G * Tc(G qd) [N.m] (optional term of h, eq. (15)).

    Tc(w_m) is the motor-shaft friction: Tc+ for w_m > 0, Tc- (<= 0) for w_m < 0, 0 at w_m = 0,
    with w_m = G qd the motor velocity; it always opposes the motion.
    """
    robot = require_robot(robot)
    qd = _joint_array(robot, "qd", qd)
    wm = robot.gear_ratio * qd
    tc = np.where(
        wm > 0, robot.coulomb_friction_pos, np.where(wm < 0, robot.coulomb_friction_neg, 0.0)
    )
    return robot.gear_ratio * tc


def bias(robot: RobotDescription, q, qd, coulomb: bool = False) -> np.ndarray:
    """h(q, qd) of eq. (15) [N.m]: Coriolis/centrifugal + gravity + diag(G^2 (Bm + Km Kb/R)) qd,

    plus the link-side Coulomb friction :func:`coulomb_torque` if ``coulomb`` (default off, so
    the default is exactly eq. (13)).
    """
    robot = require_robot(robot)
    qd = _joint_array(robot, "qd", qd)
    h = rne(robot, q, qd, np.zeros(robot.n), gravity=True) + robot.electrical_damping * qd
    if coulomb:
        h = h + coulomb_torque(robot, qd)
    return h


# -- the motor (eq. 1, 13-15) ---------------------------------------------------------------------
def applied_voltage(robot: RobotDescription, V, saturate: bool = True) -> np.ndarray:
    """Motor voltages [V] after the amplifier: clipped to +/-V_max if ``saturate``."""
    robot = require_robot(robot)
    V = _joint_array(robot, "V", V)
    return np.clip(V, -robot.voltage_limit, robot.voltage_limit) if saturate else V


def input_torque(robot: RobotDescription, V, saturate: bool = True) -> np.ndarray:
    """u = diag(G Km / R) V of eq. (15) (paper: r^-1 Km R^-1 V) [N.m]; V [V] saturated if asked."""
    V = applied_voltage(robot, V, saturate)
    return robot.input_gain * V


def forward_dynamics(
    robot: RobotDescription, q, qd, V, coulomb: bool = False, saturate: bool = True
) -> np.ndarray:
    """Joint accelerations qdd = D(q)^-1 (u - h(q, qd)) [rad/s^2] (eq. (14), (17)), by Cholesky.

    Single state only: q, qd, V of shape (n,).  Raises ValueError if D(q) is not positive
    definite (impossible for a valid description).
    """
    robot = require_robot(robot)
    q = _joint_array(robot, "q", q, batch=False)
    qd = _joint_array(robot, "qd", qd, batch=False)
    u = input_torque(robot, _joint_array(robot, "V", V, batch=False), saturate)
    return _forward(robot, q, qd, u, coulomb)


def _forward(robot, q, qd, u, coulomb):
    """qdd = D^-1 (u - h): D by the composite-rigid-body algorithm, h by one Newton-Euler pass
    with qdd = 0, both on the same kinematics, then Cholesky."""
    kin = _kinematics(robot, q)
    D = _crba(robot, kin) + np.diag(robot.reflected_motor_inertia)
    h = _rne_core(robot, kin, qd, np.zeros(robot.n), robot.gravity)
    h = h + robot.electrical_damping * qd
    if coulomb:
        h = h + coulomb_torque(robot, qd)
    try:
        factor = scipy.linalg.cho_factor(D)
    except np.linalg.LinAlgError:
        raise ValueError(
            f"mass matrix D(q) of robot {robot.name!r} is not positive definite at q = {q.tolist()}"
        ) from None
    return scipy.linalg.cho_solve(factor, u - h)


def inverse_dynamics_voltage(
    robot: RobotDescription, q, qd, qdd, coulomb: bool = False
) -> np.ndarray:
    """Voltages V [V] that produce qdd (computed torque): V = (D qdd + h) R / (G Km), eq. (14)-(15).

    Not saturated: compare with ``robot.voltage_limit`` yourself.
    """
    robot = require_robot(robot)
    qd = _joint_array(robot, "qd", qd)
    qdd = _joint_array(robot, "qdd", qdd)
    tau = (
        rne(robot, q, qd, qdd, gravity=True)
        + robot.reflected_motor_inertia * qdd
        + robot.electrical_damping * qd
    )
    if coulomb:
        tau = tau + coulomb_torque(robot, qd)
    return tau / robot.input_gain


def motor_current(robot: RobotDescription, qd, V, saturate: bool = True) -> np.ndarray:
    """Armature current i = (V - Kb G qd) / R [A] (inductance neglected, as in the paper)."""
    robot = require_robot(robot)
    qd = _joint_array(robot, "qd", qd)
    V = applied_voltage(robot, V, saturate)
    return (V - robot.back_emf_constant * robot.gear_ratio * qd) / robot.resistance


def load_torque(
    robot: RobotDescription, qd, qdd, V, coulomb: bool = False, saturate: bool = True
) -> np.ndarray:
    """Link-side load torque tau_l = G Km i - G^2 (Jm qdd + Bm qd) [- G Tc] [N.m], per joint.

    This is eq. (1) solved for tau_l and referred to the link (r = 1/G): the torque the gear
    delivers to the arm; along a solution it equals :func:`rne` (the rigid-arm torque of eq. (2)).
    """
    robot = require_robot(robot)
    qd = _joint_array(robot, "qd", qd)
    qdd = _joint_array(robot, "qdd", qdd)
    G = robot.gear_ratio
    tau = G * robot.torque_constant * motor_current(robot, qd, V, saturate) - G**2 * (
        robot.motor_inertia * qdd + robot.viscous_friction * qd
    )
    if coulomb:
        tau = tau - coulomb_torque(robot, qd)
    return tau


# -- energies -------------------------------------------------------------------------------------
def kinetic_energy(robot: RobotDescription, q, qd) -> np.ndarray:
    """Kinetic energy [J] of links and rotors: sum of m v_c^2/2 + w^T I w/2 + G^2 Jm qd^2/2.

    Computed from the link velocities (independently of the mass matrix); equals qd^T D qd / 2.
    Rotor spin is taken about the joint axis only (the model of eq. (13)).
    """
    robot = require_robot(robot)
    q = _joint_array(robot, "q", q)
    qd = _joint_array(robot, "qd", qd)
    kin = _kinematics(robot, q)
    k, o, c, Iw = kin["k"], kin["o"], kin["c"], kin["I"]
    shape = np.broadcast_shapes(q.shape[:-1], qd.shape[:-1])
    w = np.zeros((*shape, 3))
    v = np.zeros((*shape, 3))  # velocity of o_prev
    o_prev = np.zeros((*q.shape[:-1], 3))
    ke = 0.5 * np.sum(robot.reflected_motor_inertia * qd**2, axis=-1)
    for j in range(robot.n):
        v = v + _cross(w, o[..., j, :] - o_prev)
        w = w + qd[..., j, None] * k[..., j, :]
        vc = v + _cross(w, c[..., j, :] - o[..., j, :])
        Iww = np.einsum("...ik,...k->...i", Iw[..., j, :, :], w)
        ke = ke + 0.5 * robot.mass[j] * np.sum(vc**2, -1) + 0.5 * np.sum(w * Iww, -1)
        o_prev = o[..., j, :]
    return ke


def potential_energy(robot: RobotDescription, q) -> np.ndarray:
    """Gravitational potential energy [J]: -sum_j m_j gravity . c_j (zero at the base origin)."""
    robot = require_robot(robot)
    c = _kinematics(robot, _joint_array(robot, "q", q))["c"]
    return -np.einsum("j,...ji,i->...", robot.mass, c, robot.gravity)


# -- state space and simulation (eq. 16-17) -------------------------------------------------------
def rhs(
    t: float,
    x,
    robot: RobotDescription,
    V: VoltageInput,
    coulomb: bool = False,
    saturate: bool = True,
) -> np.ndarray:
    """State derivative [qd, qdd] for x = [q, qd] (eq. (16)-(17)); signature for solve_ivp.

    V: voltages [V], an array (n,) (held constant) or a callable ``V(t, x) -> (n,)``.
    """
    n = require_robot(robot).n
    x = np.asarray(x, dtype=float)
    if x.shape != (2 * n,):
        raise ValueError(f"x has shape {x.shape}, expected ({2 * n},) = [q, qd]")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"x = {x.tolist()}: not finite (NaN or Inf) at t = {t}")
    Vt = V(t, x) if callable(V) else V
    u = input_torque(robot, Vt, saturate)
    return np.concatenate([x[n:], _forward(robot, x[:n], x[n:], u, coulomb)])


def state_derivative(
    robot: RobotDescription, V: VoltageInput, coulomb: bool = False, saturate: bool = True
) -> Callable[[float, np.ndarray], np.ndarray]:
    """``f(t, x)`` = :func:`rhs` with the robot and voltages bound (for scipy's solve_ivp)."""
    robot = require_robot(robot)
    if not callable(V):
        V = _joint_array(robot, "V", V, batch=False)

    def f(t: float, x: np.ndarray) -> np.ndarray:
        return rhs(t, x, robot, V, coulomb, saturate)

    return f


def _x0(robot: RobotDescription, x0) -> np.ndarray:
    n = robot.n
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (2 * n,):
        raise ValueError(f"x0 has shape {x0.shape}, expected ({2 * n},) = [q, qd] of {n} joints")
    if not np.all(np.isfinite(x0)):
        raise ValueError(f"x0 = {x0.tolist()}: not finite (NaN or Inf)")
    return x0


def simulate(
    robot: RobotDescription,
    t_span: tuple[float, float],
    x0,
    V: VoltageInput,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    t_eval=None,
    coulomb: bool = False,
    saturate: bool = True,
    method: str = "DOP853",
    max_step: float = np.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate eq. (17) with scipy's solve_ivp (DOP853 by default) from x0 = [q0, qd0].

    V: constant voltages (n,) [V] or a callable ``V(t, x)``.  Returns ``(t, x)`` with t of shape
    (N,) and x of shape (N, 2n) (time along the first axis).  Raises RuntimeError if the
    integrator fails.
    """
    robot = require_robot(robot)
    x0 = _x0(robot, x0)
    f = state_derivative(robot, V, coulomb, saturate)
    sol = scipy.integrate.solve_ivp(
        f, t_span, x0, method=method, rtol=rtol, atol=atol, t_eval=t_eval, max_step=max_step
    )
    if not sol.success:
        raise RuntimeError(f"simulate: solve_ivp failed: {sol.message}")
    return sol.t, sol.y.T


def simulate_zoh(
    robot: RobotDescription,
    t_points,
    x0,
    V_steps,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    coulomb: bool = False,
    saturate: bool = True,
    method: str = "DOP853",
) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold run: V_steps[k] (shape (K-1, n)) held on [t_points[k], t_points[k+1]].

    The integrator restarts at every communication point (like a co-simulation master stepping
    the plant FMU).  Returns ``(t_points, x)`` with x of shape (K, 2n): the state at each point.
    """
    robot = require_robot(robot)
    t_points = np.asarray(t_points, dtype=float)
    if t_points.ndim != 1 or t_points.size < 2 or np.any(np.diff(t_points) <= 0):
        raise ValueError("t_points must be an increasing 1-D array with at least 2 entries")
    V_steps = np.asarray(V_steps, dtype=float)
    if V_steps.shape != (t_points.size - 1, robot.n):
        raise ValueError(
            f"V_steps has shape {V_steps.shape}, expected ({t_points.size - 1}, {robot.n})"
        )
    x = np.empty((t_points.size, 2 * robot.n))
    x[0] = _x0(robot, x0)
    for k in range(t_points.size - 1):
        _, xs = simulate(
            robot,
            (t_points[k], t_points[k + 1]),
            x[k],
            V_steps[k],
            rtol=rtol,
            atol=atol,
            coulomb=coulomb,
            saturate=saturate,
            method=method,
        )
        x[k + 1] = xs[-1]
    return t_points, x
