"""Monolithic sampled-data simulation of the digital controller and the plant (numpy/scipy).

This is the independent reference the co-simulation (plant FMU + controller FMU + master) must
equal to integration tolerance: the controller's outputs are held between ticks (zero-order hold),
so exchanging them every T_s adds no splitting error. It is also the fast engine for parameter
sweeps (back-EMF, sampling period, discretization method).

Pieces:

- :class:`QuinticTrajectory` -- the reference: a rest-to-rest quintic per joint (Fig. 3);
- :class:`ControllerConfig` / :class:`DiscreteController` -- the discrete controller with the
  semantics of the controller FMU (``fmu_src/controller/``): per tick t_k, from the sampled q_k,
  velocity estimate qd_hat_k = (q_k - q_{k-1}) / T_s (or the measured qd_k), e_k = q_ref - q_k,
  w_k = b0 e_k + b1 e_{k-1} - a1 w_{k-1} (C(z), eq. 25-26), v_k = qdd_ref + w_k,
  u_k = D^(q_k) v_k + h^(q_k, qd_hat_k) (eq. 14-19 with a nominal model),
  V_k = diag(R / (G Km)) u_k (eq. 15) saturated at +-V_max; optional one-sample computation delay
  (the paper's Step 3); and an independent-joint PID baseline law;
- :func:`simulate_sampled` -- the plant (eq. 13-15, :mod:`robotfmu.dynamics`) integrated by scipy
  over each [t_k, t_{k+1}] with the voltages held;
- :func:`simulate_analog` -- the continuous-time design (Figs. 3-5), the exact analog loop.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from robotfmu import dynamics
from robotfmu.description import RobotDescription
from robotfmu.joint_limits import warn_outside_limits

__all__ = [
    "METHODS",
    "QuinticTrajectory",
    "ControllerConfig",
    "DiscreteController",
    "SampledResult",
    "simulate_sampled",
    "tick_count",
    "simulate_analog",
    "simulate_batch",
    "alternating_component",
    "alternating_growth",
    "ALTERNATING_FLOOR_V",
    "AlternatingSummary",
    "alternating_summary",
    "z_minus_one_mode",
    "tracking_metrics",
]

METHODS = ("tustin", "prewarp", "backward", "matched")
LAWS = ("fl", "pid")


# -- reference trajectory ------------------------------------------------------------------------
@dataclass(frozen=True)
class QuinticTrajectory:
    """Rest-to-rest quintic per joint (the paper's Fig. 3): from ``start`` to ``goal`` [rad]
    beginning at ``t_start`` [s] and lasting ``duration`` [s]; held at ``start`` before and at
    ``goal`` after. Position, velocity and acceleration are continuous, with zero velocity and
    acceleration at both ends: s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5."""

    start: np.ndarray
    goal: np.ndarray
    t_start: np.ndarray
    duration: np.ndarray

    @classmethod
    def default(cls, n: int = 6, *, goal_rad: float = 1.0, duration_s: float = 2.0):
        """Every joint 0 -> ``goal_rad`` in ``duration_s`` from t = 0 (the paper's scenario)."""
        return cls.make(n, start=0.0, goal=goal_rad, t_start=0.0, duration=duration_s)

    @classmethod
    def for_robot(
        cls, robot: RobotDescription, *, move_rad: float = 1.0, duration_s: float = 2.0
    ) -> QuinticTrajectory:
        """The paper's scenario on ``robot``: every joint from the start pose
        (``robot.start_pose``; zero for the PUMA 560) by ``move_rad`` in ``duration_s`` from
        t = 0. Joint limits are not enforced (the paper's PUMA 560 move takes joint 3 past its
        45 deg limit): :meth:`limit_violations` says where the reference leaves them."""
        start = robot.q_start
        goal = start + move_rad
        return cls.make(robot.n, start=start, goal=goal, t_start=0.0, duration=duration_s)

    def limit_violations(self, robot: RobotDescription) -> list[str]:
        """One line per joint whose rest-to-rest move leaves ``robot``'s position limits (the
        quintic stays between start and goal, so the end points decide)."""
        out = []
        for j in range(min(self.n, robot.n)):
            lo, hi = sorted((float(self.start[j]), float(self.goal[j])))
            if lo < robot.q_min[j] or hi > robot.q_max[j]:
                out.append(
                    f"joint {j + 1} ({robot.joint_names[j]}): the reference spans "
                    f"[{np.rad2deg(lo):.4g}, {np.rad2deg(hi):.4g}] deg, beyond its limits "
                    f"[{np.rad2deg(robot.q_min[j]):.4g}, {np.rad2deg(robot.q_max[j]):.4g}] deg"
                )
        return out

    @classmethod
    def make(cls, n: int, *, start=0.0, goal=1.0, t_start=0.0, duration=2.0) -> QuinticTrajectory:
        """Broadcast scalars or per-joint sequences to ``n`` joints and validate."""
        arrs = [
            np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()
            for x in (start, goal, t_start, duration)
        ]
        return cls(*arrs)

    def __post_init__(self) -> None:
        for name in ("start", "goal", "t_start", "duration"):
            arr = getattr(self, name)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"trajectory {name} = {arr.tolist()}: must be finite")
        if np.any(self.duration <= 0):
            raise ValueError(f"trajectory duration = {self.duration.tolist()} s: must be > 0")

    @property
    def n(self) -> int:
        return int(self.start.shape[0])

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref, qd_ref, qdd_ref) at time ``t`` [s]."""
        tau = np.clip((t - self.t_start) / self.duration, 0.0, 1.0)
        s = tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
        ds = 30.0 * tau**2 * (1.0 - tau) ** 2
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
        delta = self.goal - self.start
        return (
            self.start + delta * s,
            delta * ds / self.duration,
            delta * dds / self.duration**2,
        )

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """References on a time grid: three arrays of shape (len(t), n)."""
        out = [self(float(tk)) for tk in np.asarray(t, dtype=float)]
        return tuple(np.array([o[i] for o in out]).reshape(len(out), self.n) for i in range(3))


# -- controller ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of the discrete controller (names follow the controller FMU's parameters).

    law: "fl" (discontinuous feedback linearization, eq. 14-19 + C(z)) or "pid" (independent-joint
        baseline: V = diag(R/(G Km)) (Kp e + Ki sum(e) T_s + Kd (e_k - e_{k-1}) / T_s), no model).
    nominal: the controller's model of the arm (None: the plant's own description).
    kp [1/s^2], kd [1/s]: PD gains of C(s) = kd s + kp (eq. 22, 25); kd = sqrt(2000), the exact
        LQR value, gives the paper's Tustin C(z) = (9944.27 z - 7944.27)/(z + 1) (eq. 26).
    method: discretization of C(s): "tustin" (the paper, eq. 26), "prewarp" (Fig. 11, at
        ``prewarp_omega`` [rad/s]), "backward" (the project's default: stable on the full plant),
        "matched".
    velocity: "difference" (backward difference of sampled positions) or "measured" (qd input).
    delay: computation delay in samples, 0 or 1 (Step 3 of the paper).
    pid_kp [N.m/rad], pid_ki [N.m/(rad.s)], pid_kd [N.m.s/rad]: baseline gains (link side, the
        same for every joint; the defaults are about the highest that keep the light wrist
        joints stable at T_s = 0.01: pid_kp = 2000 already limit-cycles joints 4-6).
    trajectory: the reference (None: :meth:`QuinticTrajectory.for_robot` of the nominal model:
        every joint from the start pose by +1 rad in 2 s).
    saturate: clip V at the nominal +-V_max (the paper's "considering saturation").
    """

    law: str = "fl"
    nominal: RobotDescription | None = None
    kp: float = 1000.0
    kd: float = math.sqrt(2000.0)
    method: str = "backward"
    prewarp_omega: float = 20.0
    velocity: str = "difference"
    delay: int = 0
    pid_kp: float = 1000.0
    pid_ki: float = 2000.0
    pid_kd: float = 30.0
    trajectory: QuinticTrajectory | None = None
    saturate: bool = True

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"controller law = {self.law!r}: must be one of {LAWS}")
        if self.method not in METHODS:
            raise ValueError(f"controller method = {self.method!r}: must be one of {METHODS}")
        if self.velocity not in ("difference", "measured"):
            raise ValueError(
                f"controller velocity = {self.velocity!r}: must be 'difference' or 'measured'"
            )
        if self.delay not in (0, 1):
            raise ValueError(f"controller delay = {self.delay!r}: must be 0 or 1 sample")
        for name in ("kp", "kd", "prewarp_omega", "pid_kp", "pid_ki", "pid_kd"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"controller {name} = {value!r}: must be a finite number >= 0")
        if self.method == "prewarp" and self.prewarp_omega <= 0:
            raise ValueError(f"controller prewarp_omega = {self.prewarp_omega}: must be > 0")

    def replace(self, **changes) -> ControllerConfig:
        return dataclasses.replace(self, **changes)

    def label(self) -> str:
        if self.law == "pid":
            return "PID baseline"
        if self.method == "prewarp":
            return f"prewarp (omega = {self.prewarp_omega:g} rad/s)"
        return self.method


def compensator_coefficients(config: ControllerConfig, ts: float) -> tuple[float, float, float]:
    """(b0, b1, a1) of C(z) = (b0 + b1 z^-1) / (1 + a1 z^-1) from the design toolkit (one
    definition shared with the controller FMU)."""
    try:
        from robotfmu.design import pd_coefficients
    except ImportError:  # the toolkit's package namespace may not re-export it
        from robotfmu.design.discretize import pd_coefficients

    omega = config.prewarp_omega if config.method == "prewarp" else None
    coeffs = pd_coefficients(config.kp, config.kd, ts, config.method, omega)
    b0, b1, a1 = (float(c) for c in _as_b0_b1_a1(coeffs))
    return b0, b1, a1


def _as_b0_b1_a1(coeffs) -> tuple[float, float, float]:
    """Accept the design toolkit's result as a (b0, b1, a1) tuple or an object with attributes."""
    if all(hasattr(coeffs, k) for k in ("b0", "b1", "a1")):
        return coeffs.b0, coeffs.b1, coeffs.a1
    b0, b1, a1 = coeffs
    return b0, b1, a1


class DiscreteController:
    """The controller's state machine: call :meth:`tick` once per sample t_k = k T_s with the
    sampled measurement; returns the voltages to hold over [t_k, t_{k+1}].

    State (all zero at the first tick, the FMU's start values): e_{k-1}, w_{k-1}, q_{k-1} (set to
    q_0 at k = 0, so qd_hat_0 = 0), the PID integral, and, with delay = 1, the voltage computed at
    the previous tick (0 V at k = 0).
    """

    def __init__(self, config: ControllerConfig, nominal: RobotDescription, ts: float) -> None:
        if not (math.isfinite(ts) and ts > 0):
            raise ValueError(f"sampling period ts = {ts!r} s: must be > 0")
        self.config = config
        self.nominal = nominal
        self.ts = float(ts)
        self.trajectory = config.trajectory or QuinticTrajectory.for_robot(nominal)
        if self.trajectory.n != nominal.n:
            raise ValueError(
                f"trajectory has {self.trajectory.n} joints, the robot {nominal.name!r} {nominal.n}"
            )
        if config.law == "fl":
            self.b0, self.b1, self.a1 = compensator_coefficients(config, ts)
        else:
            self.b0 = self.b1 = self.a1 = 0.0
        self.volt_per_torque = 1.0 / nominal.input_gain  # R / (G Km), eq. (15)
        self.reset()

    def reset(self) -> None:
        n = self.nominal.n
        self.k = 0
        self.e_prev = np.zeros(n)
        self.w_prev = np.zeros(n)
        self.q_prev: np.ndarray | None = None
        self.integral = np.zeros(n)
        self.v_held = np.zeros(n)

    def velocity_estimate(self, q: np.ndarray, qd: np.ndarray | None = None) -> np.ndarray:
        """qd_hat_k: backward difference (q_k - q_{k-1}) / T_s (0 at k = 0) or the measured qd."""
        if self.config.velocity == "measured":
            if qd is None:
                raise ValueError("velocity='measured' needs the measured qd at every tick")
            return np.asarray(qd, dtype=float)
        q_prev = q if self.q_prev is None else self.q_prev
        return (q - q_prev) / self.ts

    def tick(
        self,
        t: float,
        q: np.ndarray,
        qd: np.ndarray | None = None,
        *,
        model: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> dict[str, np.ndarray]:
        """One sample at time ``t`` [s] from the measured ``q`` [rad] (and ``qd`` [rad/s] when the
        config says ``velocity="measured"``). ``model`` = (D^(q), h^(q, qd_hat)) if the caller
        has computed them (batched runs); else they come from the nominal model. Returns a dict
        with V (applied), V_computed, e, q_ref, qd_ref, qdd_ref, qd_hat, w, u."""
        cfg, ts = self.config, self.ts
        q = np.asarray(q, dtype=float)
        if not np.all(np.isfinite(q)):
            raise ValueError(f"measured q = {q.tolist()} at t = {t}: not finite")
        q_ref, qd_ref, qdd_ref = self.trajectory(t)
        e = q_ref - q
        qd_hat = self.velocity_estimate(q, qd)
        if cfg.law == "fl":
            w = self.b0 * e + self.b1 * self.e_prev - self.a1 * self.w_prev  # C(z) e
            v = qdd_ref + w
            if model is None:
                model = (
                    dynamics.mass_matrix(self.nominal, q),
                    dynamics.bias(self.nominal, q, qd_hat),
                )
            u = model[0] @ v + model[1]
        else:
            self.integral = self.integral + e * ts
            de = (e - self.e_prev) / ts if self.k > 0 else np.zeros_like(e)
            w = cfg.pid_kp * e + cfg.pid_ki * self.integral + cfg.pid_kd * de
            u = w
        v_cmd = u * self.volt_per_torque
        if cfg.saturate:
            v_cmd = np.clip(v_cmd, -self.nominal.voltage_limit, self.nominal.voltage_limit)
        v_out = self.v_held if cfg.delay == 1 else v_cmd
        self.v_held = v_cmd
        self.e_prev, self.w_prev, self.q_prev = e, w, q
        self.k += 1
        return {
            "V": v_out,
            "V_computed": v_cmd,
            "e": e,
            "q_ref": q_ref,
            "qd_ref": qd_ref,
            "qdd_ref": qdd_ref,
            "qd_hat": qd_hat,
            "w": w,
            "u": u,
        }


# -- results -------------------------------------------------------------------------------------
@dataclass
class SampledResult:
    """A run on the tick grid t_k = k T_s, k = 0..N-1 (arrays of shape (N, n)).

    q, qd: plant state at t_k; V: voltage held over [t_k, t_{k+1}] (after the plant's amplifier
    limit); e, q_ref, qd_ref, qdd_ref: the controller's outputs at t_k; current i and load torque
    tau at t_k (just after the tick, with V_k applied). With ``dense=True``: t_dense, q_dense,
    qd_dense on a finer grid (``dense_per_tick`` points per interval) for plotting.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    V: np.ndarray
    e: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    i: np.ndarray
    tau: np.ndarray
    ts: float
    label: str = ""
    voltage_limit: np.ndarray | None = None
    t_dense: np.ndarray | None = None
    q_dense: np.ndarray | None = None
    qd_dense: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return int(self.q.shape[1])

    def metrics(self) -> dict[str, np.ndarray | float]:
        return tracking_metrics(self.t, self.e, self.V, self.voltage_limit, self.ts)


def tracking_metrics(
    t: np.ndarray,
    e: np.ndarray,
    V: np.ndarray,
    voltage_limit: np.ndarray | None,
    ts: float,
    *,
    tol_v: float = 1e-9,
) -> dict[str, np.ndarray | float]:
    """Max and RMS tracking error per joint [rad], peak |V| per joint [V], and the time in
    saturation per joint [s] (ticks whose held voltage is within ``tol_v`` of the limit, times
    T_s). Non-finite samples count as divergence: max error = inf."""
    e = np.asarray(e, dtype=float)
    V = np.asarray(V, dtype=float)
    finite = np.all(np.isfinite(e), axis=1)
    ee = np.where(np.isfinite(e), e, np.inf)
    out: dict[str, np.ndarray | float] = {
        "max_error": np.max(np.abs(ee), axis=0),
        "rms_error": np.sqrt(np.mean(ee**2, axis=0)),
        "peak_voltage": np.max(np.abs(np.nan_to_num(V, nan=np.inf)), axis=0),
        "diverged": bool(not finite.all()),
    }
    if voltage_limit is not None:
        sat = np.abs(V) >= np.asarray(voltage_limit) - tol_v
        out["saturation_time"] = sat.sum(axis=0) * float(ts)
        idx = np.flatnonzero(sat.any(axis=1))
        out["first_saturation"] = float(t[idx[0]]) if idx.size else math.nan
    return out


def alternating_component(V: np.ndarray) -> np.ndarray:
    """The z = -1 (alternating, period 2 T_s) component of a sampled signal, per tick: the signal
    high-passed by the fourth difference and demodulated by (-1)^k,
    a_k = (-1)^k (V_k - 4 V_{k-1} + 6 V_{k-2} - 4 V_{k-3} + V_{k-4}) / 16 (0 for k < 4).
    For V_k = A_k (-1)^k + a smooth part, a_k = A_k up to O(T_s^4 d4V/dt4) and the slow change
    of A_k: a mode at z = -rho shows as |a_k| ~ rho^k (rho > 1: unstable; rho = 1: the marginal
    mode the Tustin compensator leaves on the unit circle)."""
    V = np.asarray(V, dtype=float)
    a = np.zeros_like(V)
    sign = np.where(np.arange(V.shape[0]) % 2 == 0, 1.0, -1.0)
    if V.ndim > 1:
        sign = sign[:, None]
    if V.shape[0] > 4:
        d4 = V[4:] - 4.0 * V[3:-1] + 6.0 * V[2:-2] - 4.0 * V[1:-3] + V[:-4]
        a[4:] = sign[4:] * d4 / 16.0
    return a


#: the growth estimate says nothing below this envelope of the alternating component [V]: there
#: it is the trace of the reference's jerk steps (start and end of the move) in the fourth
#: difference -- up to 4.4 mV for one or two 10-tick windows in the stable runs of the T_s sweep
#: (PUMA 560, 1-20 ms) -- and integration noise, not a mode
ALTERNATING_FLOOR_V = 1e-3
#: ... nor with fewer than this many 10-tick windows above the floor and unsaturated
ALTERNATING_MIN_WINDOWS = 3


def _envelope(V: np.ndarray) -> np.ndarray:
    """max_j |a_k|: the alternating component's magnitude per tick, largest over the joints."""
    a = np.abs(alternating_component(V))
    return np.max(a, axis=1) if a.ndim > 1 else a


def _growth_windows(
    V: np.ndarray,
    a: np.ndarray,
    ts: float,
    t_from: float,
    t_to: float,
    floor: float,
    v_max: float | np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(window starts k, envelope of ``a`` (:func:`_envelope` of ``V``) per 10-tick window,
    usable mask: envelope >= ``floor`` and no |V_j| at ``v_max``) over [t_from, t_to];
    ValueError below two windows."""
    k0, k1 = round(t_from / ts), round(t_to / ts)
    starts = np.arange(k0, k1 - 9, 10)
    if len(starts) < 2:
        raise ValueError(f"alternating_growth: [{t_from}, {t_to}] s is too short for T_s = {ts}")
    env = np.array([a[s : s + 10].max() for s in starts])
    ok = env >= floor
    if v_max is not None:
        lim = np.asarray(v_max, dtype=float) * (1.0 - 1e-9)
        sat = np.any(np.abs(V.reshape(len(V), -1)) >= lim, axis=1)
        ok &= ~np.array([sat[s : s + 10].any() for s in starts])
    return starts, env, ok


def _growth(starts: np.ndarray, env: np.ndarray, ok: np.ndarray, floor: float) -> float:
    """exp of the least-squares slope of log envelope over the usable windows (NaN: too few)."""
    if ok.sum() < max(2, ALTERNATING_MIN_WINDOWS if floor > 0 else 2):
        return math.nan
    slope = np.polyfit(starts[ok], np.log(np.maximum(env[ok], 1e-300)), 1)[0]
    return float(np.exp(slope))


def alternating_growth(
    V: np.ndarray,
    ts: float,
    t_from: float,
    t_to: float,
    *,
    floor: float = ALTERNATING_FLOOR_V,
    v_max: float | np.ndarray | None = None,
) -> float:
    """Per-tick growth factor rho of the alternating component's envelope between ``t_from`` and
    ``t_to`` [s] (least-squares slope of log max_j |a_k| over the 10-tick windows whose envelope
    is at least ``floor`` [V] and in which no |V_j| reaches ``v_max`` [V] (saturation caps the
    mode)): rho > 1 means the z = -1 mode grows (the Tustin loop on the full back-EMF plant),
    rho < 1 that it decays. NaN -- the estimate says nothing -- with fewer than
    :data:`ALTERNATING_MIN_WINDOWS` such windows. What the reports state is this estimate over
    the whole run: :func:`z_minus_one_mode`."""
    V = np.asarray(V, dtype=float)
    starts, env, ok = _growth_windows(V, _envelope(V), ts, t_from, t_to, floor, v_max)
    return _growth(starts, env, ok, floor)


#: a measured growth per tick within this of 1 is "marginal" (the estimate's resolution)
GROWTH_TOL = 1e-3


@dataclass(frozen=True)
class AlternatingSummary:
    """The z = -1 mode of a run's voltages: ``growth`` rho per tick over the window
    (:func:`alternating_growth`, NaN where it says nothing), the envelope max_j |a_k| over the
    run's last max(10, N/20) ticks (``end_amplitude`` [V]) and the verdict: rho classified as a
    pole magnitude (:func:`robotfmu.design.jury.verdict_from_poles` with tolerance
    :data:`GROWTH_TOL`: "stable", "marginal", "unstable"), or, for NaN, "saturated" (the
    amplifier limit capped the windows) or "below floor" (the component stays under
    :data:`ALTERNATING_FLOOR_V`: no mode to measure). ``peak`` [V]: the largest 10-tick
    envelope in the window; ``windows``: how many 10-tick windows the estimate used (at or
    above the floor, unsaturated)."""

    growth: float
    end_amplitude: float
    verdict: str
    peak: float = math.nan
    windows: int = 0


def alternating_summary(
    V: np.ndarray,
    ts: float,
    t_from: float,
    t_to: float,
    *,
    v_max: float | np.ndarray | None = None,
) -> AlternatingSummary:
    """:class:`AlternatingSummary` of ``V`` (ticks x joints) over [t_from, t_to] [s], windows
    reaching ``v_max`` [V] left out as in :func:`alternating_growth`."""
    from robotfmu.design.jury import verdict_from_poles

    V = np.asarray(V, dtype=float)
    a = _envelope(V)
    try:
        starts, env, ok = _growth_windows(V, a, ts, t_from, t_to, ALTERNATING_FLOOR_V, v_max)
        rho = _growth(starts, env, ok, ALTERNATING_FLOOR_V)
        peak, windows = float(env.max()), int(ok.sum())
    except ValueError:  # fewer than two 10-tick windows
        rho, peak, windows = math.nan, math.nan, 0
    end = float(a[-max(10, len(a) // 20) :].max()) if len(a) else math.nan
    if math.isfinite(rho):
        verdict = verdict_from_poles([rho], tol=GROWTH_TOL)
    else:
        k0, k1 = round(t_from / ts), round(t_to / ts) + 1
        lim = None if v_max is None else np.asarray(v_max, dtype=float) * (1.0 - 1e-9)
        window = V.reshape(len(V), -1)[k0:k1]
        saturated = lim is not None and bool(np.any(np.abs(window) >= lim))
        verdict = "saturated" if saturated else "below floor"
    return AlternatingSummary(
        growth=rho, end_amplitude=end, verdict=verdict, peak=peak, windows=windows
    )


def z_minus_one_mode(
    V: np.ndarray, ts: float, *, v_max: float | np.ndarray | None = None
) -> AlternatingSummary:
    """The z = -1 mode of a run as every report states it -- ``robotfmu run``'s notes, the T_s
    sweep, a study's rows, README: :func:`alternating_summary` of the voltages ``V`` (ticks
    t_k = k ``ts`` from 0) over the whole run, the 10-tick windows that reach the amplifier
    limit ``v_max`` [V] left out. One estimator, one window: the tests hold README's numbers
    to it (tests/test_readme_claims.py)."""
    V = np.asarray(V, dtype=float)
    return alternating_summary(V, ts, 0.0, (len(V) - 1) * ts, v_max=v_max)


# -- simulations ---------------------------------------------------------------------------------
def _check_number(value, name: str) -> None:
    """A real number (not a bool, a string or None), else TypeError naming the argument."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise TypeError(f"{name} = {value!r}: must be a number [s]")


def tick_count(ts: float, t_end: float, *, min_ticks: int = 0) -> int:
    """m = t_end / ts for a run that ticks at t_k = k ts [s] up to t_end [s], checked: both real
    numbers (TypeError), ts finite > 0, t_end finite >= 0, t_end an integer multiple of ts with
    m >= ``min_ticks`` (ValueError naming the values). Shared by every run of the package."""
    _check_number(ts, "sampling period ts")
    _check_number(t_end, "t_end")
    if not (math.isfinite(ts) and ts > 0):
        raise ValueError(f"sampling period ts = {ts!r} s: must be > 0")
    if not (math.isfinite(t_end) and t_end >= 0):
        raise ValueError(f"t_end = {t_end!r} s: must be >= 0")
    m = round(t_end / ts)
    if m < min_ticks or abs(m * ts - t_end) > 1e-9 * max(1.0, t_end):
        raise ValueError(
            f"t_end = {t_end!r} s is not an integer multiple of T_s = {ts!r} s "
            f"(t_end / T_s = {t_end / ts:.6g}): the runs tick at t_k = k T_s; choose "
            "t_end = m T_s"
        )
    return int(m)


def simulate_sampled(
    plant: RobotDescription,
    controller: ControllerConfig,
    ts: float,
    t_end: float,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    integrator: str = "DOP853",
    dense: bool = False,
    dense_per_tick: int = 5,
    stop_on_divergence: float = 1e3,
) -> SampledResult:
    """Sampled-data simulation: at every tick t_k = k ``ts`` (k = 0..t_end/ts, integer counted)
    the controller reads q(t_k) (and qd(t_k)), computes V_k, and the plant (eq. 13-15) is
    integrated over [t_k, t_{k+1}] by scipy ``solve_ivp`` with V_k held (zero-order hold), clipped
    at the plant's amplifier limit +-V_max.

    q0, qd0: initial state [rad, rad/s] (default: the reference at t = 0, at rest).
    rtol, atol: integrator tolerances (the defaults make this the 1e-6 rad reference for the
    co-simulation; sweeps may loosen them). A run whose |q| exceeds ``stop_on_divergence`` rad
    stops early; the remaining samples are NaN and ``info["diverged_at"]`` says when.
    """
    steps = tick_count(ts, t_end)
    if not isinstance(controller, ControllerConfig):
        raise TypeError(f"controller = {controller!r}: must be a ControllerConfig")
    nominal = controller.nominal if controller.nominal is not None else plant
    if nominal.n != plant.n:
        raise ValueError(f"nominal model has {nominal.n} joints, the plant {plant.n}")
    ctrl = DiscreteController(controller, nominal, ts)
    n = plant.n
    for name, x in (("q0", q0), ("qd0", qd0)):
        if x is not None and np.size(x) != n:
            raise ValueError(f"{name} has {np.size(x)} values: the robot has {n} joints")
    q_ref0 = ctrl.trajectory(0.0)[0]
    q = np.array(q_ref0 if q0 is None else q0, dtype=float).reshape(n)
    qd = np.zeros(n) if qd0 is None else np.array(qd0, dtype=float).reshape(n)
    warn_outside_limits(plant, q, "the initial position q0")
    N = steps + 1
    t = np.arange(N) * ts
    rec = {
        k: np.full((N, n), np.nan)
        for k in ("q", "qd", "V", "e", "q_ref", "qd_ref", "qdd_ref", "i", "tau")
    }
    t_dense, q_dense, qd_dense = [], [], []
    info: dict = {"method": controller.label(), "nfev": 0}
    vmax = plant.voltage_limit
    for k in range(N):
        tk = k * ts
        out = ctrl.tick(tk, q, qd)
        v = np.clip(out["V"], -vmax, vmax)
        rec["q"][k], rec["qd"][k], rec["V"][k] = q, qd, v
        for name in ("e", "q_ref", "qd_ref", "qdd_ref"):
            rec[name][k] = out[name]
        rec["i"][k] = dynamics.motor_current(plant, qd, v)
        qdd = dynamics.forward_dynamics(plant, q, qd, v)
        rec["tau"][k] = dynamics.load_torque(plant, qd, qdd, v)
        if k == N - 1:
            break
        sol = solve_ivp(
            dynamics.state_derivative(plant, v),
            (tk, (k + 1) * ts),
            np.concatenate([q, qd]),
            method=integrator,
            rtol=rtol,
            atol=atol,
            dense_output=dense,
        )
        if not sol.success:
            raise RuntimeError(f"plant integration failed on [{tk}, {tk + ts}] s: {sol.message}")
        info["nfev"] += sol.nfev
        x = sol.y[:, -1]
        if dense:
            tt = np.linspace(tk, (k + 1) * ts, dense_per_tick, endpoint=False)
            xx = sol.sol(tt)
            t_dense.append(tt)
            q_dense.append(xx[:n].T)
            qd_dense.append(xx[n:].T)
        q, qd = x[:n].copy(), x[n:].copy()
        if not np.all(np.isfinite(x)) or np.max(np.abs(q)) > stop_on_divergence:
            info["diverged_at"] = (k + 1) * ts
            break
    result = SampledResult(
        t=t,
        ts=float(ts),
        label=controller.label(),
        voltage_limit=np.minimum(vmax, nominal.voltage_limit),
        info=info,
        **rec,
    )
    if dense and t_dense:
        result.t_dense = np.concatenate(t_dense + [[t[-1]]])
        result.q_dense = np.vstack(q_dense + [rec["q"][-1:]])
        result.qd_dense = np.vstack(qd_dense + [rec["qd"][-1:]])
    return result


def simulate_analog(
    plant: RobotDescription,
    t_end: float,
    *,
    kp: float = 1000.0,
    kd: float = math.sqrt(2000.0),
    nominal: RobotDescription | None = None,
    trajectory: QuinticTrajectory | None = None,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    saturate: bool = True,
    t_eval: np.ndarray | None = None,
    output_step: float = 0.01,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> SampledResult:
    """The continuous-time design of Step 1 (Figs. 3-5): the analog feedback-linearization law
    u = D^(q) (qdd_d + Kd de/dt + Kp e) + h^(q, qd) (eq. 14-22) with the exact velocity, V =
    diag(R/(G Km)) u saturated at +-V_max, integrated together with the plant by scipy.

    Why this and not the digital controller at a tiny T_s: this is the analog reference exactly
    (no sampling, no velocity estimate, no discretization of C(s)), so "analog vs. digital"
    compares against the true continuous loop rather than against another discrete one whose
    own discretization error and z = -1 mode (Tustin) would contaminate the comparison; and it
    costs one ODE solve instead of thousands of tiny ZOH intervals.

    The result uses the ``output_step`` grid (or ``t_eval``); V, i, tau are evaluated on it.
    """
    _check_number(t_end, "t_end")
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end = {t_end!r} s: must be > 0")
    if t_eval is None:
        _check_number(output_step, "output_step")
        if not (math.isfinite(output_step) and output_step > 0):
            raise ValueError(f"output_step = {output_step!r} s: must be a finite number > 0")
    nominal = plant if nominal is None else nominal
    traj = trajectory or QuinticTrajectory.for_robot(plant)
    n = plant.n
    lim = np.minimum(plant.voltage_limit, nominal.voltage_limit)
    vpt = 1.0 / nominal.input_gain

    def voltage(t, q, qd):
        q_ref, qd_ref, qdd_ref = traj(t)
        v = qdd_ref + kd * (qd_ref - qd) + kp * (q_ref - q)
        u = dynamics.mass_matrix(nominal, q) @ v + dynamics.bias(nominal, q, qd)
        V = u * vpt
        return np.clip(V, -lim, lim) if saturate else V

    def rhs(t, x):
        q, qd = x[:n], x[n:]
        V = np.clip(voltage(t, q, qd), -plant.voltage_limit, plant.voltage_limit)
        return np.concatenate([qd, dynamics.forward_dynamics(plant, q, qd, V)])

    if t_eval is None:
        steps = max(1, round(t_end / output_step))
        t_eval = np.linspace(0.0, t_end, steps + 1)
    x0 = np.concatenate(
        [
            traj(0.0)[0] if q0 is None else np.asarray(q0, dtype=float),
            np.zeros(n) if qd0 is None else np.asarray(qd0, dtype=float),
        ]
    )
    sol = solve_ivp(rhs, (0.0, t_end), x0, method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"analog simulation failed: {sol.message}")
    N = len(sol.t)
    rec = {k: np.zeros((N, n)) for k in ("V", "e", "q_ref", "qd_ref", "qdd_ref", "i", "tau")}
    qs, qds = sol.y[:n].T, sol.y[n:].T
    for k, tk in enumerate(sol.t):
        rec["q_ref"][k], rec["qd_ref"][k], rec["qdd_ref"][k] = traj(float(tk))
        rec["e"][k] = rec["q_ref"][k] - qs[k]
        v = np.clip(voltage(float(tk), qs[k], qds[k]), -plant.voltage_limit, plant.voltage_limit)
        rec["V"][k] = v
        rec["i"][k] = dynamics.motor_current(plant, qds[k], v)
        qdd = dynamics.forward_dynamics(plant, qs[k], qds[k], v)
        rec["tau"][k] = dynamics.load_torque(plant, qds[k], qdd, v)
    step = float(sol.t[1] - sol.t[0]) if N > 1 else output_step
    return SampledResult(
        t=sol.t,
        q=qs,
        qd=qds,
        ts=step,
        label="analog",
        voltage_limit=lim,
        info={"nfev": sol.nfev},
        **rec,
    )


# -- batched fast engine for sweeps ----------------------------------------------------------------
_RIGID_FIELDS = ("gravity", "joint_xyz", "joint_rpy", "joint_axis", "mass", "com", "inertia")


def _rigid_arm(robot: RobotDescription) -> RobotDescription:
    """The arm without its motors' diagonal terms: mass_matrix = A(q), bias = Coriolis + gravity."""
    return robot.replace(motor_inertia=0.0, viscous_friction=0.0, back_emf_constant=0.0)


def _same_rigid(a: RobotDescription, b: RobotDescription) -> bool:
    return a.n == b.n and all(np.array_equal(getattr(a, f), getattr(b, f)) for f in _RIGID_FIELDS)


def simulate_batch(
    plants: RobotDescription | list[RobotDescription],
    controllers: list[ControllerConfig],
    ts: float | list[float],
    t_end: float,
    *,
    max_step: float = 0.005,
    progress: Callable[[float], None] | None = None,
) -> list[SampledResult]:
    """Many sampled-data runs at once (the fast engine for sweeps): the scheme of
    :func:`simulate_sampled` (tick, voltages held over [t_k, t_{k+1}]), but all runs advance
    together with fixed-step classical Runge-Kutta 4 on batched dynamics.

    ``ts`` may differ per run (a list): the runs then share an integration step h that divides
    every T_s (h <= ``max_step`` [s]) and each controller ticks at its own multiples of h
    (integer counted). ``t_end`` must be a multiple of every T_s.

    The rigid arm A(q), Coriolis and gravity (``robotfmu.dynamics``, batch form) is shared; each
    run may have its own drive and electrical constants (G, Jm, Bm, Km, Kb, R, V_max: the diagonal
    terms of eq. 13-15), controller and trajectory. Nominal models must have the plant's
    rigid-body parameters (use :func:`simulate_sampled` for model mismatch). Agreement with
    :func:`simulate_sampled` is tested (about 1e-8 rad at T_s = 0.01 with h = 5 ms).
    ``progress(fraction)`` is called with the fraction of the horizon done, every 1 %.
    """
    if isinstance(plants, RobotDescription):
        plants = [plants] * len(controllers)
    if len(plants) != len(controllers) or not controllers:
        raise ValueError(
            f"simulate_batch: {len(plants)} plants for {len(controllers)} controllers "
            "(give one plant, or one per controller)"
        )
    B = len(controllers)
    ts_list = [float(ts)] * B if np.isscalar(ts) else [float(x) for x in ts]
    if len(ts_list) != B:
        raise ValueError(f"simulate_batch: {len(ts_list)} sampling periods for {B} runs")
    ticks = [tick_count(x, t_end) for x in ts_list]
    if not (math.isfinite(max_step) and max_step > 0):
        raise ValueError(f"max_step = {max_step!r} s: must be > 0")
    ns = [round(x * 1e9) for x in ts_list]  # common step: gcd of the periods in nanoseconds
    base_ns = math.gcd(*ns)
    sub = max(1, math.ceil(base_ns * 1e-9 / max_step - 1e-9))
    h = base_ns * 1e-9 / sub
    every = [m // base_ns * sub for m in ns]  # integration steps per tick of each run
    total = ticks[0] * every[0]
    base = plants[0]
    nominals = [
        c.nominal if c.nominal is not None else p for c, p in zip(controllers, plants, strict=True)
    ]
    for r in (*plants, *nominals):
        if not _same_rigid(base, r):
            raise ValueError(
                f"simulate_batch: robot {r.name!r} ({r.origin}) has other rigid-body parameters "
                f"than {base.name!r}; only drive/electrical constants may differ in a batch"
            )
    rigid = _rigid_arm(base)
    n = base.n
    ctrls = [
        DiscreteController(c, nom, x)
        for c, nom, x in zip(controllers, nominals, ts_list, strict=True)
    ]

    def per_run(robots, attr):
        return np.array([getattr(r, attr) for r in robots])

    p_jm, p_b = per_run(plants, "reflected_motor_inertia"), per_run(plants, "electrical_damping")
    p_gain, p_vmax = per_run(plants, "input_gain"), per_run(plants, "voltage_limit")
    G, Kb, R = (per_run(plants, a) for a in ("gear_ratio", "back_emf_constant", "resistance"))
    Km, Jm, Bm = (
        per_run(plants, a) for a in ("torque_constant", "motor_inertia", "viscous_friction")
    )
    n_jm = per_run(nominals, "reflected_motor_inertia")
    n_b = per_run(nominals, "electrical_damping")
    eye = np.eye(n)

    def model(jm, b, Q, QD):
        D = dynamics.mass_matrix(rigid, Q) + jm[:, :, None] * eye
        return D, dynamics.bias(rigid, Q, QD) + b * QD

    def accel(Q, QD, U):
        D, hh = model(p_jm, p_b, Q, QD)
        return np.linalg.solve(D, (U - hh)[..., None])[..., 0]

    Q = np.array([c.trajectory(0.0)[0] for c in ctrls])
    for b in range(B):
        warn_outside_limits(plants[b], Q[b], f"run {b}: the initial position (reference start)")
    QD = np.zeros((B, n))
    U = np.zeros((B, n))
    names = ("q", "qd", "V", "e", "q_ref", "qd_ref", "qdd_ref", "i", "tau")
    rec = [{k: np.full((m + 1, n), np.nan) for k in names} for m in ticks]
    alive = np.ones(B, dtype=bool)
    report_every = max(1, total // 100)
    for step in range(total + 1):
        if progress is not None and step % report_every == 0:
            progress(step / max(total, 1))
        due = [b for b in range(B) if step % every[b] == 0 and alive[b]]
        if due:
            idx = np.array(due)
            qd_hat = np.array([ctrls[b].velocity_estimate(Q[b], QD[b]) for b in due])
            Dn, hn = model(n_jm[idx], n_b[idx], Q[idx], qd_hat)
            for i, b in enumerate(due):
                k = step // every[b]
                out = ctrls[b].tick(k * ts_list[b], Q[b], QD[b], model=(Dn[i], hn[i]))
                V = np.clip(out["V"], -p_vmax[b], p_vmax[b])
                U[b] = p_gain[b] * V
                r = rec[b]
                r["q"][k], r["qd"][k], r["V"][k] = Q[b], QD[b], V
                for name in ("e", "q_ref", "qd_ref", "qdd_ref"):
                    r[name][k] = out[name]
                cur = (V - Kb[b] * G[b] * QD[b]) / R[b]
                r["i"][k] = cur
                r["_qdd_pending"] = k  # load torque needs qdd at the tick: from k1 below
        if step == total:
            k1v = accel(Q, QD, U)
        else:  # classical RK4 on x = [Q, QD], U held (ZOH)
            k1q, k1v = QD, accel(Q, QD, U)
            k2q, k2v = QD + 0.5 * h * k1v, accel(Q + 0.5 * h * k1q, QD + 0.5 * h * k1v, U)
            k3q, k3v = QD + 0.5 * h * k2v, accel(Q + 0.5 * h * k2q, QD + 0.5 * h * k2v, U)
            k4q, k4v = QD + h * k3v, accel(Q + h * k3q, QD + h * k3v, U)
        for b in due:
            r = rec[b]
            k = r.pop("_qdd_pending")
            r["tau"][k] = G[b] * Km[b] * r["i"][k] - G[b] ** 2 * (Jm[b] * k1v[b] + Bm[b] * QD[b])
        if step == total:
            break
        Q = Q + h / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
        QD = QD + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        bad = alive & (
            ~np.all(np.isfinite(Q) & np.isfinite(QD), axis=1) | (np.abs(Q).max(axis=1) > 1e3)
        )
        if bad.any():  # a diverged run is frozen (NaN from here on); the others continue
            alive &= ~bad
            Q[bad], QD[bad], U[bad] = 0.0, 0.0, 0.0
    results = []
    for b, (c, p, nom) in enumerate(zip(controllers, plants, nominals, strict=True)):
        results.append(
            SampledResult(
                t=np.arange(ticks[b] + 1) * ts_list[b],
                ts=ts_list[b],
                label=c.label(),
                voltage_limit=np.minimum(p.voltage_limit, nom.voltage_limit),
                info={"method": c.label(), "engine": f"sampled.simulate_batch (RK4, h = {h:g} s)"},
                **rec[b],
            )
        )
    return results
