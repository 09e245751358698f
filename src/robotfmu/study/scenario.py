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

from dataclasses import dataclass
from typing import Any

import numpy as np

from robotfmu.closed_loop import controller_start_values, plant_start_values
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
    """The all-joint scale times each joint's own (``<name>_j<k>``)."""
    s = np.full(n, float(values.get(name, 1.0)))
    for k in range(1, n + 1):
        s[k - 1] *= float(values.get(f"{name}_j{k}", 1.0))
    return s


def _digest(robot: RobotDescription) -> bytes:
    """A key equal for two descriptions with the same numbers."""
    import hashlib

    h = hashlib.blake2b(digest_size=16)
    h.update(robot.name.encode() + robot.convention.encode())
    for v in (robot.gravity, *robot.joint_values().values()):
        h.update(np.ascontiguousarray(v, dtype=float).tobytes())
    return h.digest()


class _PlantValues:
    """plant_start_values, remembered per plant (a study repeats few plants: the Monte-Carlo
    draws are in the controller's model)."""

    def __init__(self, size: int = 64) -> None:
        self.size, self.cache = size, {}

    def __call__(self, plant, q0, qd0, rtol, atol) -> dict[str, Any]:

        key = (_digest(plant), q0.tobytes(), qd0.tobytes(), rtol, atol)
        hit = self.cache.get(key)
        if hit is None:
            if len(self.cache) >= self.size:
                self.cache.pop(next(iter(self.cache)))
            hit = self.cache[key] = plant_start_values(plant, q0, qd0, rtol=rtol, atol=atol)
        return dict(hit)


_plant_values = _PlantValues()


def scenario(robot: RobotDescription, values: dict[str, Any]) -> Scenario:
    """The scenario of one run of ``robot`` with the resolved factor ``values`` (a
    :class:`~robotfmu.study.runs.RunPoint`'s)."""

    n = robot.n
    motor = robot
    if values["kb_scale"] != 1.0:
        motor = motor.replace(back_emf_constant=robot.back_emf_constant * values["kb_scale"])
    if values.get("voltage_limit") is not None:
        motor = motor.replace(voltage_limit=values["voltage_limit"])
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
    scales = {
        name: _per_joint(values, f"nominal_{name}_scale", n) for name in ("mass", "km", "kb", "r")
    }
    nominal = motor
    if any(np.any(s != 1.0) for s in scales.values()):
        nominal = motor.replace(
            mass=motor.mass * scales["mass"],
            inertia=motor.inertia * scales["mass"][:, None],
            torque_constant=motor.torque_constant * scales["km"],
            back_emf_constant=motor.back_emf_constant * scales["kb"],
            resistance=motor.resistance * scales["r"],
        )
    traj = QuinticTrajectory.default(n, goal_rad=values["goal"], duration_s=values["duration"])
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
    pv = _plant_values(plant, traj(0.0)[0], np.zeros(n), values["rtol"], values["atol"])
    pv["enc_counts"] = int(values["encoder_counts"])
    pv["coulomb_friction"] = fric > 0
    cv = controller_start_values(config, nominal, ts)
    start = {"plant": pv, "controller": cv}
    for key, val in values.items():
        if is_raw(key):
            fmu, _, var = key.partition(".")
            start[fmu][var] = val
    return Scenario(plant, nominal, config, ts, t_end, start)
