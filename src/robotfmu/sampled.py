"""Monolithic sampled-data simulation of the digital controller and the plant (numpy/scipy).

This is the independent reference the co-simulation (plant FMU + controller FMU + master) must
equal to integration tolerance: the controller's outputs are held between ticks (zero-order hold),
so exchanging them every T_s adds no splitting error. It is also the fast engine for parameter
sweeps (back-EMF, sampling period, discretization method).

Pieces (the configuration, :class:`~robotfmu.control.ControllerConfig` and the reference
:class:`~robotfmu.control.QuinticTrajectory`, is :mod:`robotfmu.control`'s; the run analysis
:mod:`robotfmu.analysis`'s):

- :class:`DiscreteController` -- the discrete controller with the semantics of the controller
  FMU (``fmu_src/controller/``): per tick t_k, from the sampled q_k, velocity estimate
  qd_hat_k = (q_k - q_{k-1}) / T_s (or the measured qd_k), e_k = q_ref - q_k,
  w_k = b0 e_k + b1 e_{k-1} - a1 w_{k-1} (C(z), eq. 25-26), v_k = qdd_ref + w_k,
  u_k = D^(q_k) v_k + h^(q_k, qd_hat_k) (eq. 14-19 with a nominal model),
  V_k = diag(R / (G Km)) u_k (eq. 15) saturated at +-V_max; optional one-sample computation delay
  (the paper's Step 3); and an independent-joint PID baseline law;
- :func:`simulate_sampled` -- the plant (eq. 13-15, :mod:`robotfmu.dynamics`) integrated by scipy
  over each [t_k, t_{k+1}] with the voltages held;
- :func:`simulate_analog` -- the continuous-time design (Figs. 3-5), the exact analog loop;
- :func:`simulate_batch` -- many runs at once, fixed-step RK4 (the sweeps' engine).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from robotfmu import dynamics
from robotfmu.analysis import tracking_metrics
from robotfmu.control import DEFAULTS, ControllerConfig, QuinticTrajectory
from robotfmu.description import RobotDescription
from robotfmu.joint_limits import warn_outside_limits
from robotfmu.validators import require_real, tick_count

__all__ = [
    "DiscreteController",
    "SampledResult",
    "simulate_sampled",
    "simulate_analog",
    "simulate_batch",
]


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
            from robotfmu.design.discretize import pd_coefficients  # C(z), eq. 25-26

            omega = config.prewarp_omega if config.method == "prewarp" else None
            self.b0, self.b1, self.a1 = pd_coefficients(
                config.kp, config.kd, ts, config.method, omega
            )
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
    kp: float = DEFAULTS["kp"],
    kd: float = DEFAULTS["kd"],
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
    require_real(t_end, "t_end")
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end = {t_end!r} s: must be > 0")
    if t_eval is None:
        require_real(output_step, "output_step")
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
