"""The robot-description parameter families shared by the plant and the controller FMU.

Generated from :data:`robotfmu.description.JOINT_FIELDS` and a :class:`RobotDescription`, so the
FMU parameters and their start values are the description's, bit for bit. The kinematics are the
general joint form (:mod:`robotfmu.joint_model`; a DH description is converted when loaded):
joint j's placement in its parent's frame ``px{j} py{j} pz{j}`` [m], ``roll{j} pitch{j} yaw{j}``
[rad] and its axis ``ax{j} ay{j} az{j}``. Then (joint j from 1) ``m{j} rx{j} ry{j} rz{j} Ixx{j}
Iyy{j} Izz{j} Ixy{j} Iyz{j} Ixz{j} G{j} Jm{j} Bm{j} Tc_pos{j} Tc_neg{j} Km{j} Kb{j} R{j}
V_max{j}``, and the scalars ``gravity_x gravity_y gravity_z coulomb_friction``.
"""

from __future__ import annotations

import functools
from collections.abc import Collection

import numpy as np

from robotfmu.description import JOINT_FIELDS, RobotDescription

from .source_tree import header_define
from .variables import Variable, joint_family

__all__ = [
    "robot_parameters",
    "robot_parameter_values",
    "ROBOT_FAMILIES",
    "ROBOT_SCALARS",
    "POSITIVE_MIN",
    "V_MAX_RANGE",
]

#: smallest accepted value of a parameter that must be > 0 (R, Km): FMI min is inclusive
POSITIVE_MIN = 1e-12
#: declared range of the amplifier limits V_max [V]: 1 mV .. 1 MV (V_max G Km / R stays far from
#: overflow; "no saturation" in a study is V_max = 1e6)
V_MAX_RANGE = (1e-3, 1e6)
#: the most joints the C dynamics hold, read from fmu_src/robot/robot_dynamics.h (its one source)
RB_MAX_JOINTS = header_define("robot/robot_dynamics.h", "RB_MAX_JOINTS")

# attribute -> [(family name, component index or None, min, max, unit, description)]
_ROBOT_FIELDS: dict[str, list[tuple[str, int | None, float | None, float | None, str, str]]] = {
    "joint_xyz": [
        (f"p{ax}", k, None, None, "m", f"placement of joint {{j}} in its parent's frame, {ax}")
        for k, ax in enumerate("xyz")
    ],
    "joint_rpy": [
        (name, k, None, None, "rad", f"placement of joint {{j}}: {name} (URDF rpy)")
        for k, name in enumerate(("roll", "pitch", "yaw"))
    ],
    "joint_axis": [
        (f"a{ax}", k, None, None, "1", f"axis of joint {{j}} in its frame, {ax} (nonzero)")
        for k, ax in enumerate("xyz")
    ],
    "mass": [("m", None, 0.0, None, "kg", "mass of link {j}")],
    "com": [
        (f"r{ax}", k, None, None, "m", f"centre of mass of link {{j}}, {ax} in link frame")
        for k, ax in enumerate("xyz")
    ],
    "inertia": [
        (
            f"I{c}",
            k,
            0.0 if c in ("xx", "yy", "zz") else None,
            None,
            "kg.m2",
            f"inertia I{c} of link {{j}} about its centre of mass",
        )
        for k, c in enumerate(("xx", "yy", "zz", "xy", "yz", "xz"))
    ],
    "gear_ratio": [("G", None, None, None, "1", "gear ratio G of joint {j} (motor:link)")],
    "motor_inertia": [("Jm", None, 0.0, None, "kg.m2", "motor rotor inertia Jm of joint {j}")],
    "viscous_friction": [
        ("Bm", None, 0.0, None, "N.m.s/rad", "motor viscous friction Bm of joint {j}")
    ],
    "coulomb_friction_pos": [
        ("Tc_pos", None, 0.0, None, "N.m", "motor Coulomb friction Tc+ of joint {j}")
    ],
    "coulomb_friction_neg": [
        ("Tc_neg", None, None, 0.0, "N.m", "motor Coulomb friction Tc- of joint {j}")
    ],
    "torque_constant": [
        ("Km", None, POSITIVE_MIN, None, "N.m/A", "motor torque constant Km of joint {j}")
    ],
    "back_emf_constant": [
        ("Kb", None, 0.0, None, "V.s/rad", "motor back-EMF constant Kb of joint {j}")
    ],
    "resistance": [
        ("R", None, POSITIVE_MIN, None, "Ohm", "armature resistance R of joint {j} (> 0)")
    ],
    "voltage_limit": [
        (
            "V_max",
            None,
            V_MAX_RANGE[0],
            V_MAX_RANGE[1],
            "V",
            "amplifier voltage limit V_max of joint {j}",
        )
    ],
}
# joint limits: documentation only, not in the FMUs
_NOT_PARAMETERS = {"q_min", "q_max", "qd_max", "tau_max"}
_TUNABLE = {"V_max"}

#: the per-joint family names, in table order
ROBOT_FAMILIES: tuple[str, ...] = tuple(
    spec[0] for attr in _ROBOT_FIELDS for spec in _ROBOT_FIELDS[attr]
)
#: the scalar robot-description parameters
ROBOT_SCALARS: tuple[str, ...] = ("gravity_x", "gravity_y", "gravity_z", "coulomb_friction")


def _check(robot: RobotDescription) -> None:
    if robot.n > RB_MAX_JOINTS:
        raise ValueError(
            f"robot {robot.name!r} has {robot.n} joints: the FMUs' C dynamics hold at most "
            f"{RB_MAX_JOINTS} (RB_MAX_JOINTS in fmu_src/robot/robot_dynamics.h)"
        )
    _check_fields()


@functools.cache
def _check_fields() -> None:
    """Every per-joint field of a description is an FMU parameter or documented as none."""
    known = {attr for _, _, attr, _, _, _ in JOINT_FIELDS}
    missing = known - set(_ROBOT_FIELDS) - _NOT_PARAMETERS
    if missing:
        raise RuntimeError(f"robot description fields without FMU parameters: {sorted(missing)}")


def _families(robot: RobotDescription):
    """(family spec, per-joint values as Python floats) for every joint family, in table order."""
    for attr, specs in _ROBOT_FIELDS.items():
        data = getattr(robot, attr)
        for spec in specs:
            comp = spec[1]
            values = data if comp is None else data[:, comp]
            yield spec, [float(v) for v in values]


@functools.cache
def _value_names(n: int) -> tuple[str, ...]:
    """The per-joint parameter names of :func:`robot_parameter_values` for ``n`` joints, in
    table order (family-major, joints 1..n), then the gravity components."""
    names = [f"{spec[0]}{j + 1}" for specs in _ROBOT_FIELDS.values() for spec in specs
             for j in range(n)]  # fmt: skip
    return (*names, "gravity_x", "gravity_y", "gravity_z")


def robot_parameter_values(
    robot: RobotDescription, fields: Collection[str] | None = None
) -> dict[str, float | bool]:
    """name -> start value of :func:`robot_parameters` (the same values, bit for bit), without
    building the variable table: what a run sets on the FMUs (a study does so per run, so the
    names are made once per joint count and the values read column by column). ``fields``:
    only the parameters of these description attributes (e.g. ``{"mass", "inertia"}``), in
    table order: what differs between a description and a copy that changed only those."""
    _check(robot)
    values: list[float] = []
    names: list[str] = []
    for attr, specs in _ROBOT_FIELDS.items():
        if fields is not None and attr not in fields:
            continue
        data = np.asarray(getattr(robot, attr), dtype=float)
        for spec in specs:
            values += (data if spec[1] is None else data[:, spec[1]]).tolist()
        if fields is not None:
            names += _attr_names(robot.n, attr)
    if fields is not None:
        return dict(zip(names, values, strict=True))
    values += np.asarray(robot.gravity, dtype=float)[:3].tolist()
    out: dict[str, float | bool] = dict(zip(_value_names(robot.n), values, strict=True))
    out["coulomb_friction"] = False
    return out


@functools.cache
def _attr_names(n: int, attr: str) -> tuple[str, ...]:
    """The parameter names of description attribute ``attr`` for ``n`` joints, in table order."""
    return tuple(f"{spec[0]}{j + 1}" for spec in _ROBOT_FIELDS[attr] for j in range(n))


def robot_parameters(robot: RobotDescription) -> list[Variable]:
    """Every robot-description parameter of ``robot`` as FMU parameters (start = description)."""
    _check(robot)
    out: list[Variable] = []
    for (family, _, lo, hi, unit, desc), values in _families(robot):
        out += joint_family(
            family,
            values,
            causality="parameter",
            variability="tunable" if family in _TUNABLE else "fixed",
            min=lo,
            max=hi,
            unit=None if unit == "1" else unit,
            description=desc,
        )
    for k, ax in enumerate("xyz"):
        out.append(
            Variable(
                f"gravity_{ax}",
                causality="parameter",
                variability="fixed",
                start=float(robot.gravity[k]),
                unit="m/s2",
                description=f"gravity vector, {ax} component in the base frame",
            )
        )
    out.append(
        Variable(
            "coulomb_friction",
            type="Boolean",
            causality="parameter",
            variability="fixed",
            start=False,
            description="include the motor Coulomb friction Tc_pos/Tc_neg (off: eq. (13) exactly)",
        )
    )
    return out
