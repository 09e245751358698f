"""Sampled-data closed loops: the paper's idealized loop (eq. 27-32) and the loop as implemented.

**Idealized loop (eq. 28-32).** After feedback linearization each joint is q'' = v (eq. 27); with a
zero-order hold, G(z) = Z{(1 - e^{-sT})/s * 1/s^2} = T^2/2 (z + 1)/(z - 1)^2 (eq. 28). In unity
feedback with C(z) = (b0 z + b1)/(z + a1) the full characteristic polynomial is

    (z + a1)(z - 1)^2 + T^2/2 (z + 1)(b0 z + b1).

For Tustin (a1 = 1) the factor (z + 1) is common to both terms: it is the compensator pole at
z = -1 cancelling the ZOH plant's zero at z = -1. The paper's eq. (31), z^2 - 1.5028 z + 0.6028,
is what is left after cancelling it; the cancelled factor is a closed-loop mode exactly on the
unit circle (z = -1), hidden from the reference-to-output transfer function but not from
disturbances, initial conditions or any model error.

**Implemented loop.** With voltage-driven motors the plant of joint j is (eq. 13-15, diagonal
part, D_jj frozen at a pose)

    D_jj q'' + b q' = u,   b = G^2 (Bm + Km Kb / R)   (``robot.electrical_damping``),

u held by a ZOH over each period. The controller computes u_k = D_jj v_k + b w_k with
v_k = C(z) e_k (reference 0: e_k = -q_k) and w_k the velocity it can see: the backward-difference
estimate (q_k - q_{k-1})/T (default, as implemented), the sampled true velocity q'_k
(``velocity="measured"``), or none (``"none"``). The exact discrete closed loop has the state
x_k = [q_k, q'_k, q_{k-1}, v_{k-1}]; its poles are computed over the range of D_jj(q) (poses within
the joint limits, :func:`robotfmu.dynamics.mass_matrix`) and of T_s. With b = 0 and exact D it
reduces to the idealized loop plus a pole at z = 0 (the unused q_{k-1} state).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import control
import numpy as np

from robotfmu.control import DEFAULTS, VELOCITIES
from robotfmu.description import RobotDescription
from robotfmu.design.discretize import METHODS, DiscretePD, discretize_pd, pd_coefficients
from robotfmu.design.jury import JuryResult, jury_test, verdict_from_poles
from robotfmu.validators import finite, nonnegative, positive

__all__ = [
    "VELOCITY_ESTIMATES",
    "CancellationWarning",
    "IdealizedLoop",
    "zoh_double_integrator",
    "idealized_loop",
    "zoh_damped_plant",
    "implemented_loop_matrix",
    "implemented_loop_poles",
    "implemented_loop_system",
    "joint_inertia_samples",
    "JointCheck",
    "SampledDataCheck",
    "sampled_data_check",
]

#: the velocity the controller sees: robotfmu.control.VELOCITIES, or none (the model's b unused)
VELOCITY_ESTIMATES = (*VELOCITIES, "none")


class CancellationWarning(UserWarning):
    """C(z) cancels a plant zero or pole on or outside the unit circle (hidden mode)."""


# -- idealized loop, eq. (28)-(32) ----------------------------------------------------------------
def zoh_double_integrator(ts: float) -> control.TransferFunction:
    """ZOH equivalent of 1/s^2 (eq. 28) with :func:`control.c2d`: T^2/2 (z + 1)/(z - 1)^2."""
    ts = positive("T_s (sampling period)", ts, "s")
    return control.c2d(control.tf([1.0], [1.0, 0.0, 0.0]), ts, method="zoh")


@dataclass(frozen=True)
class IdealizedLoop:
    """Unity-feedback loop of C(z) and the ZOH double integrator (eq. 29-32)."""

    controller: DiscretePD
    plant: control.TransferFunction  # eq. (28)
    open_loop: control.TransferFunction  # G(z) = C(z) G_hG_p(z) (eq. 30), uncancelled
    full_polynomial: np.ndarray  # den_C den_G + num_C num_G, highest power first
    full_poles: np.ndarray
    cancelled: list[complex]  # roots common to C(z) and the plant (cancelled factors)
    reduced_polynomial: np.ndarray  # full polynomial with the cancelled factors divided out
    poles: np.ndarray  # roots of the reduced polynomial (eq. 32)
    jury: JuryResult  # of the reduced polynomial (the paper's test)
    jury_full: JuryResult  # of the full polynomial (what the loop really has)
    warnings: list[str] = field(default_factory=list)

    @property
    def max_abs_pole(self) -> float:
        """Largest |z| of the full (uncancelled) closed loop."""
        return float(np.max(np.abs(self.full_poles)))


def _trim(p: np.ndarray, rel: float = 1e-13) -> np.ndarray:
    p = np.asarray(p, dtype=float).ravel()
    scale = float(np.abs(p).max()) if p.size else 0.0
    k = 0
    while k < p.size - 1 and abs(p[k]) <= rel * scale:
        k += 1
    return p[k:]


def idealized_loop(
    kp: float,
    kd: float,
    ts: float,
    method: str = "tustin",
    prewarp_omega: float | None = None,
    warn: bool = False,
    tol: float = 1e-9,
) -> IdealizedLoop:
    """Closed loop of eq. (29): 1 + C(z) G(z) = 0 with the ZOH double integrator (eq. 28).

    Detects factors common to C(z) and the plant (within ``tol``), divides them out to give the
    polynomial the paper solves (eq. 31 for Tustin at T_s = 0.01), and returns a warning text for
    each cancelled factor on or outside the unit circle (also issued as a
    :class:`CancellationWarning` if ``warn``).
    """
    c = discretize_pd(kp, kd, ts, method, prewarp_omega)
    g = zoh_double_integrator(ts)
    num_g, den_g = _trim(g.num[0][0]), _trim(g.den[0][0])
    num_c, den_c = np.array([c.b0, c.b1]), np.array([1.0, c.a1])
    full = np.polyadd(np.polymul(den_c, den_g), np.polymul(num_c, num_g))
    full_poles = np.roots(full)
    cancelled: list[complex] = []
    for p_c in np.roots(den_c):  # compensator poles vs plant zeros
        for z_g in np.roots(num_g):
            if abs(p_c - z_g) <= tol * max(1.0, abs(p_c)):
                cancelled.append(complex(p_c))
    for z_c in np.roots(num_c):  # compensator zeros vs plant poles
        for p_g in np.roots(den_g):
            if abs(z_c - p_g) <= tol * max(1.0, abs(z_c)):
                cancelled.append(complex(z_c))
    reduced = full.copy()
    for root in cancelled:
        reduced, _ = np.polydiv(reduced, np.real_if_close(np.poly([root])))
    reduced = np.real_if_close(reduced)
    texts = []
    for root in cancelled:
        if abs(root) >= 1.0 - tol:
            texts.append(
                f"C(z) ({method}) has a {'pole' if abs(root + c.a1) < tol else 'zero'} at "
                f"z = {root.real:.6g} that cancels the ZOH plant's "
                f"{'zero' if abs(root + c.a1) < tol else 'pole'} at z = {root.real:.6g}: the "
                f"closed loop keeps a mode at |z| = {abs(root):.6g} (on the unit circle), hidden "
                "from the reference-to-output transfer function of eq. (31)-(32); the full "
                f"characteristic polynomial is (z {'+' if root.real < 0 else '-'} "
                f"{abs(root.real):.6g}) x (eq. 31). Any damping compensated from sampled data "
                "or any model error moves it (see the sampled-data check)."
            )
    if warn:
        for text in texts:
            warnings.warn(text, CancellationWarning, stacklevel=2)
    open_loop = control.tf(np.polymul(num_c, num_g), np.polymul(den_c, den_g), ts)
    return IdealizedLoop(
        controller=c,
        plant=g,
        open_loop=open_loop,
        full_polynomial=full,
        full_poles=full_poles,
        cancelled=cancelled,
        reduced_polynomial=np.asarray(reduced, dtype=float),
        poles=np.roots(reduced),
        jury=jury_test(reduced),
        jury_full=jury_test(full),
        warnings=texts,
    )


# -- implemented loop -----------------------------------------------------------------------------
def zoh_damped_plant(d_jj: float, b: float, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretization of D_jj q'' + b q' = u, state [q, q']: returns (Ad, Bd) with
    x_{k+1} = Ad x_k + Bd u_k. d_jj [kg.m2], b [N.m.s/rad], ts [s].

    Closed form of the matrix exponential (a = b / D_jj, e = exp(-a T)):
    Ad = [[1, (1 - e)/a], [0, e]], Bd = [(T - (1 - e)/a)/a, (1 - e)/a] / D_jj, with the Taylor
    series for a T < 1e-3 (b = 0: the double integrator, Bd = [T^2/2, T] / D_jj).
    """
    d = positive("D_jj (joint inertia)", d_jj, "kg.m2")
    b = nonnegative("b (electrical damping)", b, "N.m.s/rad")
    ts = positive("T_s (sampling period)", ts, "s")
    ad, bd = _zoh_damped(np.array([d]), b, ts)
    return ad[0], bd[0]


def _zoh_damped(d: np.ndarray, b: float, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Vectorized :func:`zoh_damped_plant` over inertias d (k,): Ad (k, 2, 2), Bd (k, 2, 1)."""
    a = b / d
    x = a * ts
    small = x < 1e-3
    xs = np.where(small, 0.0, x)
    with np.errstate(divide="ignore", invalid="ignore"):
        phi1 = np.where(small, ts * (1 - x / 2 + x**2 / 6 - x**3 / 24), -np.expm1(-xs) / a)
        phi2 = np.where(
            small,
            ts**2 * (0.5 - x / 6 + x**2 / 24 - x**3 / 120),
            (ts - phi1) / np.where(small, 1, a),
        )
    ad = np.zeros((d.size, 2, 2))
    ad[:, 0, 0] = 1.0
    ad[:, 0, 1] = phi1
    ad[:, 1, 1] = np.exp(-x)
    bd = np.stack([phi2 / d, phi1 / d], axis=-1)[:, :, None]
    return ad, bd


def _velocity_row(velocity: str, ts: float) -> np.ndarray:
    if velocity == "difference":
        return np.array([1.0 / ts, 0.0, -1.0 / ts, 0.0])
    if velocity == "measured":
        return np.array([0.0, 1.0, 0.0, 0.0])
    if velocity == "none":
        return np.zeros(4)
    raise ValueError(f"velocity estimate {velocity!r} unknown: choose one of {VELOCITY_ESTIMATES}")


def implemented_loop_matrix(
    d_jj: float,
    b: float,
    ts: float,
    coefficients: tuple[float, float, float],
    velocity: str = DEFAULTS["velocity"],
    d_hat: float | None = None,
    b_hat: float | None = None,
) -> np.ndarray:
    """Closed-loop state matrix (4x4) of one joint as implemented, state
    x_k = [q_k, q'_k, q_{k-1}, v_{k-1}]:

    plant D_jj q'' + b q' = u (ZOH), controller u_k = d_hat v_k + b_hat w_k,
    v_k = b0 e_k + b1 e_{k-1} - a1 v_{k-1}, e = -q, w_k per ``velocity`` (see module docstring).
    d_hat, b_hat: the controller's nominal model (default: exact, d_hat = d_jj, b_hat = b).
    """
    coefficients = tuple(
        finite(n, c) for n, c in zip(("b0", "b1", "a1"), coefficients, strict=True)
    )
    d = positive("D_jj (joint inertia)", d_jj, "kg.m2")
    b = nonnegative("b (electrical damping)", b, "N.m.s/rad")
    ts = positive("T_s (sampling period)", ts, "s")
    dh = d if d_hat is None else positive("d_hat (nominal inertia)", d_hat, "kg.m2")
    bh = b if b_hat is None else nonnegative("b_hat (nominal damping)", b_hat, "N.m.s/rad")
    return _loop_matrices(np.array([d]), b, ts, coefficients, velocity, np.array([dh]), bh)[0]


def _loop_matrices(
    d: np.ndarray,
    b: float,
    ts: float,
    coefficients: tuple[float, float, float],
    velocity: str,
    d_hat: np.ndarray,
    b_hat: float,
) -> np.ndarray:
    """Vectorized :func:`implemented_loop_matrix` over inertias d (k,): (k, 4, 4)."""
    b0, b1, a1 = coefficients
    ad, bd = _zoh_damped(d, b, ts)
    v_row = np.array([-b0, 0.0, -b1, -a1])
    u_rows = d_hat[:, None] * v_row[None, :] + b_hat * _velocity_row(velocity, ts)[None, :]
    a = np.zeros((d.size, 4, 4))
    a[:, :2, :2] = ad
    a[:, :2, :] += bd * u_rows[:, None, :]
    a[:, 2, 0] = 1.0
    a[:, 3, :] = v_row
    return a


def implemented_loop_poles(
    d_jj: float,
    b: float,
    ts: float,
    coefficients: tuple[float, float, float],
    velocity: str = DEFAULTS["velocity"],
    d_hat: float | None = None,
    b_hat: float | None = None,
) -> np.ndarray:
    """Closed-loop poles (eigenvalues of :func:`implemented_loop_matrix`)."""
    return np.linalg.eigvals(
        implemented_loop_matrix(d_jj, b, ts, coefficients, velocity, d_hat, b_hat)
    )


def implemented_loop_system(
    d_jj: float,
    b: float,
    ts: float,
    coefficients: tuple[float, float, float],
    velocity: str = DEFAULTS["velocity"],
) -> control.StateSpace:
    """The same loop built with python-control: :func:`control.c2d` (ZOH) of the damped plant
    (outputs q, q') and :func:`control.feedback` with the controller as a discrete state-space
    system (inputs q, q'; state [q_{k-1}, v_{k-1}]; output u). Closed-loop input: a torque
    disturbance added to u; output: [q, q']."""
    d = positive("D_jj (joint inertia)", d_jj, "kg.m2")
    b = nonnegative("b (electrical damping)", b, "N.m.s/rad")
    ts = positive("T_s (sampling period)", ts, "s")
    b0, b1, a1 = coefficients
    plant = control.ss([[0.0, 1.0], [0.0, -b / d]], [[0.0], [1.0 / d]], np.eye(2), np.zeros((2, 1)))
    plant_d = control.c2d(plant, ts, method="zoh")
    w = _velocity_row(velocity, ts)  # on [q, q', q_{k-1}, v_{k-1}]
    ac = np.array([[0.0, 0.0], [-b1, -a1]])
    bc = np.array([[1.0, 0.0], [-b0, 0.0]])
    cc = np.array([[-d * b1 + b * w[2], -d * a1]])
    dc = np.array([[-d * b0 + b * w[0], b * w[1]]])
    ctrl = control.ss(ac, bc, cc, dc, ts)
    return control.feedback(plant_d, ctrl, sign=1)


# -- range of D_jj(q) -----------------------------------------------------------------------------
def joint_inertia_samples(robot: RobotDescription, n_poses: int = 200, seed: int = 0) -> np.ndarray:
    """Diagonal D_jj(q) of D(q) = A(q) + diag(G^2 Jm) (eq. 13) at the robot's named poses that lie
    within the joint limits plus ``n_poses`` poses drawn uniformly within the limits (seeded).
    Returns an array (poses, n) [kg.m2]. Needs :func:`robotfmu.dynamics.mass_matrix`."""
    try:
        from robotfmu.dynamics import mass_matrix
    except ImportError as exc:
        raise RuntimeError(
            f"the D_jj(q) range needs robotfmu.dynamics.mass_matrix, which is unavailable ({exc})"
        ) from exc
    if int(n_poses) < 0:
        raise ValueError(f"n_poses = {n_poses}: must be >= 0")
    rng = np.random.default_rng(seed)
    poses = [
        q
        for q in robot.poses.values()
        if np.all(q >= robot.q_min - 1e-12) and np.all(q <= robot.q_max + 1e-12)
    ]
    lo, hi = robot.sampling_limits()  # [-pi, pi] for a joint without limits (continuous)
    poses += list(rng.uniform(lo, hi, size=(int(n_poses), robot.n)))
    if not poses:
        raise ValueError("no pose to sample: give n_poses > 0")
    qs = np.array(poses)
    d = np.asarray(mass_matrix(robot, qs))  # batched: (poses, n, n)
    if d.shape != (qs.shape[0], robot.n, robot.n):
        d = np.array([np.asarray(mass_matrix(robot, q)) for q in qs])
    return np.diagonal(d, axis1=-2, axis2=-1).copy()


# -- the per-joint check --------------------------------------------------------------------------
@dataclass(frozen=True)
class JointCheck:
    """Sampled-data check of one joint at the nominal T_s over the sampled D_jj values."""

    joint: int  # 1-based
    d_min: float  # [kg.m2]
    d_max: float
    b: float  # electrical damping [N.m.s/rad]
    max_abs_z: dict[str, float]  # per method, over the D_jj samples
    worst_d: dict[str, float]  # D_jj at which max |z| occurs
    worst_poles: dict[str, np.ndarray]
    verdict: dict[str, str]  # "stable" | "marginal" | "unstable"


@dataclass(frozen=True)
class SampledDataCheck:
    """Per-joint closed-loop pole moduli of the implemented loop (see module docstring)."""

    kp: float
    kd: float
    ts: float
    methods: tuple[str, ...]
    prewarp_omega: float
    velocity: str
    joints: list[JointCheck]
    ts_grid: np.ndarray  # sweep of T_s [s]
    sweep: dict[str, np.ndarray]  # per method: (n joints, len(ts_grid)) max |z| over D_jj
    inertia_source: str  # how D_jj was obtained

    def stable_ts(self, method: str, joint: int) -> np.ndarray:
        """The swept T_s values [s] at which ``joint`` (1-based) is stable with ``method``."""
        return self.ts_grid[self.sweep[method][joint - 1] < 1.0 - 1e-9]

    def max_abs_z(self, method: str, ts: float) -> float:
        """max |z| of the implemented loop over every joint and D_jj sample at the swept
        ``ts`` [s] (ValueError if ``ts`` is not in :attr:`ts_grid`)."""
        i = np.flatnonzero(np.isclose(self.ts_grid, ts, rtol=1e-9, atol=0.0))
        if i.size == 0:
            raise ValueError(f"T_s = {ts!r} s is not in the swept T_s {self.ts_grid.tolist()}")
        return float(np.max(self.sweep[method][:, i[0]]))

    def verdict(self, method: str, ts: float) -> str:
        """The verdict on ``method`` at ``ts``: "stable", "marginal" or "unstable" (every joint,
        every D_jj sample; :func:`robotfmu.design.jury.verdict_from_poles`). The one verdict per
        method and T_s that the design report, the T_s sweep and README state."""
        return verdict_from_poles([self.max_abs_z(method, ts)])


def _max_over(
    ds: np.ndarray, b: float, ts: float, coeffs: tuple[float, float, float], velocity: str
) -> tuple[float, float, np.ndarray]:
    """(max |z| over the inertias ds, the D_jj where it occurs, the poles there)."""
    poles = np.linalg.eigvals(_loop_matrices(ds, b, ts, coeffs, velocity, ds, b))
    radius = np.max(np.abs(poles), axis=1)
    i = int(np.argmax(radius))
    return float(radius[i]), float(ds[i]), poles[i]


def sampled_data_check(
    robot: RobotDescription,
    kp: float,
    kd: float,
    ts: float = 0.01,
    methods: tuple[str, ...] = METHODS,
    prewarp_omega: float = 20.0,
    velocity: str = DEFAULTS["velocity"],
    inertia: np.ndarray | None = None,
    n_poses: int = 200,
    seed: int = 0,
    ts_grid: np.ndarray | None = None,
    inertia_source: str | None = None,
) -> SampledDataCheck:
    """Closed-loop poles of every joint's implemented loop over D_jj(q) and T_s.

    ``inertia``: D_jj samples (poses, n) [kg.m2]; default :func:`joint_inertia_samples`.
    ``inertia_source``: how ``inertia`` was obtained (for the report).
    ``ts_grid``: T_s values [s] of the sweep (default 0.1, 0.2, 0.5 ms, 1 to 20 ms by 1 ms, and ts);
    the sweep uses every D_jj sample, so at ``ts`` it equals the per-joint check. Verdicts come
    from pole moduli (:func:`robotfmu.design.jury.verdict_from_poles`); one per method and T_s:
    :meth:`SampledDataCheck.verdict`.
    """
    kp = positive("Kp (proportional gain)", kp, "1/s^2")
    kd = positive("Kd (derivative gain)", kd, "1/s")
    ts = positive("T_s (sampling period)", ts, "s")
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"discretization method {m!r} unknown: choose one of {METHODS}")
    _velocity_row(velocity, ts)
    if inertia is None:
        inertia = joint_inertia_samples(robot, n_poses=n_poses, seed=seed)
        source = f"robotfmu.dynamics.mass_matrix at {inertia.shape[0]} poses within the limits"
    else:
        source = "given"
    if inertia_source is not None:
        source = inertia_source
    inertia = np.atleast_2d(np.asarray(inertia, dtype=float))
    if inertia.shape[1] != robot.n or not np.all(np.isfinite(inertia)) or np.any(inertia <= 0):
        raise ValueError(f"inertia samples must be positive, finite, shape (poses, {robot.n})")
    if ts_grid is None:
        grid = np.concatenate([[1e-4, 2e-4, 5e-4], np.arange(1, 21) * 1e-3])
        if not np.any(np.isclose(grid, ts, rtol=1e-12, atol=0.0)):
            grid = np.sort(np.append(grid, ts))
    else:
        grid = np.atleast_1d(np.asarray(ts_grid, dtype=float))
    for t in grid:
        positive("T_s in ts_grid", t, "s")
    damping = np.asarray(robot.electrical_damping, dtype=float)
    joints: list[JointCheck] = []
    sweep = {m: np.zeros((robot.n, grid.size)) for m in methods}
    for j in range(robot.n):
        ds = inertia[:, j]
        mx, wd, wp, vd = {}, {}, {}, {}
        for m in methods:
            coeffs = pd_coefficients(kp, kd, ts, m, prewarp_omega)
            mx[m], wd[m], wp[m] = _max_over(ds, float(damping[j]), ts, coeffs, velocity)
            vd[m] = verdict_from_poles(wp[m])
            for i, t in enumerate(grid):
                c_t = pd_coefficients(kp, kd, float(t), m, prewarp_omega)
                sweep[m][j, i] = _max_over(ds, float(damping[j]), float(t), c_t, velocity)[0]
        joints.append(
            JointCheck(
                joint=j + 1,
                d_min=float(ds.min()),
                d_max=float(ds.max()),
                b=float(damping[j]),
                max_abs_z=mx,
                worst_d=wd,
                worst_poles=wp,
                verdict=vd,
            )
        )
    return SampledDataCheck(
        kp=kp,
        kd=kd,
        ts=ts,
        methods=tuple(methods),
        prewarp_omega=float(prewarp_omega),
        velocity=velocity,
        joints=joints,
        ts_grid=grid,
        sweep=sweep,
        inertia_source=source,
    )
