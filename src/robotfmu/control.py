"""The controller's configuration, the one place for what the controller can be told.

- :data:`METHODS`, :data:`LAWS`, :data:`VELOCITIES`, :data:`REFERENCES`: the named choices of the
  controller's switches, in the order of the controller FMU's Int32 values (the FMU's ``method``,
  ``law``, ``velocity_source``, ``reference_source``); the design toolkit keys its C(z) formulas
  (eq. 25-26) by :data:`METHODS`, the CLIs and the study's factors take their choices from here;
- :data:`DEFAULTS`: the controller's default parameter values, read by
  :class:`ControllerConfig`, the controller FMU's variable table (its start values), the study's
  factors and the CLIs;
- :class:`QuinticTrajectory`: the reference, a rest-to-rest quintic per joint (Fig. 3);
- :class:`ControllerConfig`: the parameters of the discrete controller (names follow the
  controller FMU's parameters); its C(z) is the design toolkit's
  (:func:`robotfmu.design.discretize.pd_coefficients`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # annotations only: the command line reads DEFAULTS without numpy
    import numpy as np

    from robotfmu.description import RobotDescription

__all__ = [
    "METHODS",
    "LAWS",
    "VELOCITIES",
    "REFERENCES",
    "DEFAULTS",
    "QuinticTrajectory",
    "ControllerConfig",
]

#: discretizations of C(s) (eq. 25), in the order of the controller FMU's ``method`` values
METHODS = ("tustin", "prewarp", "backward", "matched")
#: control laws: feedback linearization (eq. 14-19 + C(z)), the independent-joint PID baseline
LAWS = ("fl", "pid")
#: velocity estimates: backward difference of the sampled positions, or the measured qd input
VELOCITIES = ("difference", "measured")
#: reference sources: the internal quintic, or the inputs q_ref_in, qd_ref_in, qdd_ref_in
REFERENCES = ("internal", "external")

#: the controller's defaults, one table (keys: :class:`ControllerConfig`'s fields, plus ``ts``
#: [s], the sample period, and ``reference``). kp [1/s^2], kd = sqrt(2000) [1/s]: the exact LQR
#: gain (eq. 22), which gives the paper's Tustin C(z) (eq. 26); pid gains [N.m/rad,
#: N.m/(rad.s), N.m.s/rad] are link-side torque gains.
DEFAULTS = MappingProxyType(
    {
        "ts": 0.01,
        "kp": 1000.0,
        "kd": math.sqrt(2000.0),
        "method": "backward",
        "prewarp_omega": 20.0,
        "delay": 0,
        "law": "fl",
        "pid_kp": 1000.0,
        "pid_ki": 2000.0,
        "pid_kd": 30.0,
        "velocity": "difference",
        "reference": "internal",
    }
)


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
        import numpy as np  # where used: the command line reads this module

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
        import numpy as np  # where used: the command line reads this module

        arrs = [
            np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()
            for x in (start, goal, t_start, duration)
        ]
        return cls(*arrs)

    def __post_init__(self) -> None:
        import numpy as np  # where used: the command line reads this module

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
        import numpy as np  # where used: the command line reads this module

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
        import numpy as np  # where used: the command line reads this module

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

    law: str = DEFAULTS["law"]
    nominal: RobotDescription | None = None
    kp: float = DEFAULTS["kp"]
    kd: float = DEFAULTS["kd"]
    method: str = DEFAULTS["method"]
    prewarp_omega: float = DEFAULTS["prewarp_omega"]
    velocity: str = DEFAULTS["velocity"]
    delay: int = DEFAULTS["delay"]
    pid_kp: float = DEFAULTS["pid_kp"]
    pid_ki: float = DEFAULTS["pid_ki"]
    pid_kd: float = DEFAULTS["pid_kd"]
    trajectory: QuinticTrajectory | None = None
    saturate: bool = True

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"controller law = {self.law!r}: must be one of {LAWS}")
        if self.method not in METHODS:
            raise ValueError(f"controller method = {self.method!r}: must be one of {METHODS}")
        if self.velocity not in VELOCITIES:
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
