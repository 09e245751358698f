"""A run's scenario: factor values -> the plant and the controller's nominal model (robot
descriptions), the controller configuration, and from them the FMUs' start values through the
project's own helpers (:func:`robotfmu.closed_loop.plant_start_values`,
:func:`~robotfmu.closed_loop.controller_start_values`, which take every parameter name
from the builder's tables), so no robot-parameter name is written here.

- payload (plant only): the last link becomes link + payload, mass m + m_p, centre of mass and
  inertia about it by the parallel-axis theorem (:func:`with_payload`);
- mismatch (nominal model only): link masses and inertias, Km, Kb, R scaled per joint;
- Coulomb friction (plant only): the description's Tc+/Tc- scaled, switched on when > 0;
- Kb scale and the amplifier limit: the motor itself, plant and nominal model alike.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from robotfmu.builder.robot_params import robot_parameter_values
from robotfmu.closed_loop import (
    controller_setting_values,
    plant_start_values,
    robot_values,
)
from robotfmu.control import ControllerConfig, QuinticTrajectory
from robotfmu.description import RobotDescription

from .factors import is_raw

__all__ = ["Scenario", "scenario", "with_payload", "sphere_inertia"]


@dataclass(frozen=True, eq=False)
class Scenario:
    """Everything one run needs: plant and nominal descriptions, controller configuration,
    T_s [s], horizon [s], and the start values of both FMUs."""

    plant: RobotDescription
    nominal: RobotDescription
    config: ControllerConfig
    ts: float
    t_end: float
    start_values: dict[str, dict[str, Any]]

    @property
    def voltage_limit(self) -> np.ndarray:
        """The limit a held voltage is clipped to: min(amplifier, controller's) per joint."""
        return np.minimum(self.plant.voltage_limit, self.nominal.voltage_limit)


def sphere_inertia(mass: float, radius: float) -> np.ndarray:
    """[Ixx Iyy Izz Ixy Iyz Ixz] of a uniform solid sphere about its centre: 2/5 m r^2."""
    i = 0.4 * float(mass) * float(radius) ** 2
    return np.array([i, i, i, 0.0, 0.0, 0.0])


def _tensor(i6: np.ndarray) -> np.ndarray:
    ixx, iyy, izz, ixy, iyz, ixz = i6
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _six(m: np.ndarray) -> np.ndarray:
    return np.array([m[0, 0], m[1, 1], m[2, 2], m[0, 1], m[1, 2], m[0, 2]])


def with_payload(
    robot: RobotDescription, mass_kg: float, com_m, inertia_kgm2=None
) -> RobotDescription:
    """``robot`` carrying a rigid payload on its last link: mass ``mass_kg`` centred at
    ``com_m`` (last link frame) with inertia ``inertia_kgm2`` = [Ixx Iyy Izz Ixy Iyz Ixz]
    about that centre (None: a point mass). The last link's mass becomes m + m_p, its centre of
    mass c = (m r + m_p r_p) / (m + m_p) and its inertia about c (parallel-axis theorem)
    I = I_L + m (|d|^2 1 - d d^T) + I_p + m_p (|d_p|^2 1 - d_p d_p^T), d = r - c, d_p = r_p - c."""
    mp = float(mass_kg)
    if not (np.isfinite(mp) and mp >= 0):
        raise ValueError(f"payload mass = {mass_kg!r} kg: must be a finite number >= 0")
    rp = np.asarray(com_m, dtype=float).reshape(3)
    ip = np.zeros(6) if inertia_kgm2 is None else np.asarray(inertia_kgm2, dtype=float).reshape(6)
    if mp == 0:
        return robot
    j = robot.n - 1
    m, r = float(robot.mass[j]), robot.com[j]
    total = m + mp
    c = (m * r + mp * rp) / total

    def shift(mass: float, d: np.ndarray) -> np.ndarray:
        return mass * (float(d @ d) * np.eye(3) - np.outer(d, d))

    inertia = _tensor(robot.inertia[j]) + shift(m, r - c) + _tensor(ip) + shift(mp, rp - c)
    masses, coms, inertias = robot.mass.copy(), robot.com.copy(), robot.inertia.copy()
    masses[j], coms[j], inertias[j] = total, c, _six(inertia)
    return robot.replace(mass=masses, com=coms, inertia=inertias)


def _per_joint(values: dict[str, Any], name: str, n: int) -> np.ndarray:
    """The all-joint scale times each joint's own (``<name>_j<k>``; a joint without one keeps
    the all-joint scale, which is what times 1.0 gives, bit for bit)."""
    s = np.full(n, float(values.get(name, 1.0)))
    for k, key in enumerate(_joint_keys(name, n)):
        if key in values:
            s[k] *= float(values[key])
    return s


@functools.cache
def _joint_keys(name: str, n: int) -> tuple[str, ...]:
    return tuple(f"{name}_j{k}" for k in range(1, n + 1))


def _digest(robot: RobotDescription) -> bytes:
    """A key equal for two descriptions with the same fields (every number bit for bit)."""
    import dataclasses
    import hashlib

    h = hashlib.blake2b(digest_size=16)

    def feed(x: Any) -> None:
        if isinstance(x, np.ndarray):
            h.update(f"{x.dtype.str}{x.shape}".encode() + np.ascontiguousarray(x).tobytes())
        elif isinstance(x, dict):
            h.update(b"{")
            for k, v in x.items():
                feed(k)
                feed(v)
            h.update(b"}")
        elif isinstance(x, list | tuple):
            h.update(b"(")
            for v in x:
                feed(v)
            h.update(b")")
        elif dataclasses.is_dataclass(x):
            h.update(type(x).__name__.encode())
            feed([getattr(x, f.name) for f in dataclasses.fields(x)])
        else:
            h.update(repr((type(x).__name__, x)).encode())

    feed(robot)
    return h.digest()


def _key(x: Any) -> Any:
    """A hashable key of a factor value, equal only for the same value bit for bit (0.0 and
    -0.0, 1 and 1.0 and True are different keys; NaN never matches: always built anew)."""
    if isinstance(x, float):
        return (type(x), float(x).hex())
    if isinstance(x, np.ndarray):
        return (np.ndarray, x.dtype.str, x.shape, x.tobytes())
    if isinstance(x, list | tuple):
        return (type(x), tuple(_key(v) for v in x))
    return (type(x), x)


class _Memo:
    """key -> a scenario part, the oldest dropped beyond ``size`` entries. A part is shared by
    every scenario with its key, so it must not be changed (descriptions, trajectories and the
    start-value dicts here are only read; :func:`scenario` copies the dicts it hands out)."""

    def __init__(self, size: int = 64) -> None:
        self.size, self.cache = size, {}

    def get(self, key: Any, make) -> Any:
        """The part of ``key``, made by ``make()`` if it is not remembered (threads of one
        worker may both make it: the same part, remembered once)."""
        hit = self.cache.get(key, _MISS)
        if hit is _MISS:
            hit = make()
            if len(self.cache) >= self.size:
                try:
                    self.cache.pop(next(iter(self.cache)), None)
                except (RuntimeError, StopIteration):  # another thread changed it meanwhile
                    pass
            self.cache[key] = hit
        return hit

    def clear(self) -> None:
        self.cache.clear()


_MISS = object()


class _Parts:
    """The parts of a scenario, remembered per process by the factor values they are made of:
    a study's runs share most of them (a Monte-Carlo draw changes the controller's model only,
    a grid repeats plants and settings), and a run's scenario is the same whether its parts
    were made for it or for an earlier run."""

    def __init__(self) -> None:
        self.robots: dict[int, tuple[RobotDescription, bytes]] = {}
        self.motor, self.plant, self.plant_values = _Memo(), _Memo(), _Memo()
        self.nominal, self.nominal_values = _Memo(), _Memo()
        self.traj, self.settings = _Memo(), _Memo()

    def robot_key(self, robot: RobotDescription) -> bytes:
        """The digest of ``robot``, computed once per description object."""
        hit = self.robots.get(id(robot))
        if hit is None or hit[0] is not robot:
            if len(self.robots) >= 16:
                self.robots.clear()
            hit = self.robots[id(robot)] = (robot, _digest(robot))
        return hit[1]

    def clear(self) -> None:
        self.robots.clear()
        for m in (self.motor, self.plant, self.plant_values, self.nominal,
                  self.nominal_values, self.traj, self.settings):  # fmt: skip
            m.clear()


_parts = _Parts()


def _motor(robot: RobotDescription, kb_scale: float, voltage_limit) -> RobotDescription:
    """The motor itself (plant and nominal model alike): Kb scaled, the amplifier limit."""
    motor = robot
    if kb_scale != 1.0:
        motor = motor.replace(back_emf_constant=robot.back_emf_constant * kb_scale)
    if voltage_limit is not None:
        motor = motor.replace(voltage_limit=voltage_limit)
    return motor


def _plant(motor: RobotDescription, values: dict[str, Any]) -> RobotDescription:
    """The plant: the motor with its Coulomb friction scaled and the payload."""
    plant = motor
    fric = float(values["coulomb_friction_scale"])
    if fric > 0:
        plant = plant.replace(
            coulomb_friction_pos=plant.coulomb_friction_pos * fric,
            coulomb_friction_neg=plant.coulomb_friction_neg * fric,
        )
    mp = float(values["payload_mass"])
    if mp > 0:
        plant = with_payload(
            plant, mp, values["payload_com"], sphere_inertia(mp, values["payload_radius"])
        )
    return plant


def _nominal(motor: RobotDescription, scales: dict[str, np.ndarray]) -> RobotDescription:
    """The controller's model: the motor with link masses and inertias, Km, Kb, R scaled (the
    fields whose scales are all exactly 1 left as they are: what times 1.0 gives, bit for
    bit)."""
    ones = np.ones(motor.n).tobytes()
    factors: dict[str, np.ndarray] = {}
    for name, attrs in _NOMINAL_SCALES.items():
        if scales[name].tobytes() != ones:
            factors.update(dict.fromkeys(attrs, scales[name]))
    return motor.scaled(**factors) if factors else motor


#: scale name -> the description fields it scales (:func:`_nominal`)
_NOMINAL_SCALES = {
    "mass": ("mass", "inertia"),
    "km": ("torque_constant",),
    "kb": ("back_emf_constant",),
    "r": ("resistance",),
}


def _nominal_values(
    parts: _Parts, mkey: tuple, motor: RobotDescription, nominal: RobotDescription
) -> dict[str, Any]:
    """The controller's robot parameters of ``nominal``: the motor's (remembered) with those of
    the fields :func:`_nominal` scaled read anew (the same values as ``robot_values(nominal)``,
    in its order, bit for bit)."""
    base = parts.nominal_values.get((mkey, "motor"), lambda: robot_values(motor))
    scaled = [a for attrs in _NOMINAL_SCALES.values() for a in attrs
              if getattr(nominal, a) is not getattr(motor, a)]  # fmt: skip
    if not scaled:
        return base
    out = dict(base)
    out.update(robot_parameter_values(nominal, scaled))
    return out


@functools.cache
def _raw_keys(keys: tuple[str, ...]) -> tuple[str, ...]:
    """The FMU-parameter factors (``plant.<var>``, ``controller.<var>``) among ``keys``."""
    return tuple(k for k in keys if is_raw(k))


#: the factor values each part is made of (besides the robot and the joints' count): its key
_MOTOR_KEYS = ("kb_scale", "voltage_limit")
_PLANT_KEYS = ("coulomb_friction_scale", "payload_mass", "payload_com", "payload_radius")
_TRAJ_KEYS = ("goal", "duration")
_TOLERANCE_KEYS = ("rtol", "atol")
_SETTING_KEYS = ("law", "kp", "kd", "method", "prewarp_omega", "velocity", "delay", "ts")


def scenario(robot: RobotDescription, values: dict[str, Any]) -> Scenario:
    """The scenario of one run of ``robot`` with the resolved factor ``values`` (a
    :class:`~robotfmu.study.runs.RunPoint`'s). Its parts are remembered by the values they
    are made of (:class:`_Parts`), and made in the same order for every run (so a run with
    two bad values names the same one whichever parts it shares)."""
    n = robot.n
    parts = _parts
    mkey = (parts.robot_key(robot), *(_key(values.get(k)) for k in _MOTOR_KEYS))
    motor = parts.motor.get(
        mkey, lambda: _motor(robot, values["kb_scale"], values.get("voltage_limit"))
    )
    pkey = (mkey, *(_key(values[k]) for k in _PLANT_KEYS))
    plant = parts.plant.get(pkey, lambda: _plant(motor, values))
    scales = {
        name: _per_joint(values, f"nominal_{name}_scale", n) for name in ("mass", "km", "kb", "r")
    }
    nkey = (mkey, *(s.tobytes() for s in scales.values()))
    nominal = parts.nominal.get(nkey, lambda: _nominal(motor, scales))
    tkey = (n, *(_key(values[k]) for k in _TRAJ_KEYS))
    traj = parts.traj.get(
        tkey,
        lambda: QuinticTrajectory.default(
            n, goal_rad=values["goal"], duration_s=values["duration"]
        ),
    )
    config = ControllerConfig(
        law=values["law"],
        nominal=nominal,
        kp=values["kp"],
        kd=values["kd"],
        method=values["method"],
        prewarp_omega=values["prewarp_omega"],
        velocity=values["velocity"],
        delay=values["delay"],
        trajectory=traj,
    )
    ts, t_end = float(values["ts"]), float(values["t_end"])
    pvkey = (pkey, tkey, *(_key(values[k]) for k in _TOLERANCE_KEYS))
    pv = dict(parts.plant_values.get(pvkey, lambda: plant_start_values(
        plant, traj(0.0)[0], np.zeros(n), rtol=values["rtol"], atol=values["atol"]
    )))  # fmt: skip
    pv["enc_counts"] = int(values["encoder_counts"])
    pv["coulomb_friction"] = float(values["coulomb_friction_scale"]) > 0
    skey = (tkey, *(_key(values[k]) for k in _SETTING_KEYS))
    settings = parts.settings.get(skey, lambda: controller_setting_values(config, nominal, ts))
    cv = dict(parts.nominal_values.get(nkey, lambda: _nominal_values(parts, mkey, motor, nominal)))
    cv.update(settings)
    start = {"plant": pv, "controller": cv}
    for key in _raw_keys(tuple(values)):
        fmu, _, var = key.partition(".")
        start[fmu][var] = values[key]
    return Scenario(plant, nominal, config, ts, t_end, start)
