"""The robot-description parameter families shared by the plant and the controller FMU.

Generated from :data:`robotfmu.description.JOINT_FIELDS` and a :class:`RobotDescription`, so the
FMU parameters and their start values are the description's, bit for bit. Names (joint j from 1):
``dh_d{j} dh_a{j} dh_alpha{j} dh_offset{j} m{j} rx{j} ry{j} rz{j} Ixx{j} Iyy{j} Izz{j} Ixy{j}
Iyz{j} Ixz{j} G{j} Jm{j} Bm{j} Tc_pos{j} Tc_neg{j} Km{j} Kb{j} R{j} V_max{j}``, and the scalars
``gravity_x gravity_y gravity_z dh_modified coulomb_friction``.
"""

from __future__ import annotations

from robotfmu.description import JOINT_FIELDS, RobotDescription

from .variables import Variable, joint_family

__all__ = ["robot_parameters", "ROBOT_FAMILIES", "POSITIVE_MIN", "V_MAX_RANGE"]

#: smallest accepted value of a parameter that must be > 0 (R, Km): FMI min is inclusive
POSITIVE_MIN = 1e-12
#: declared range of the amplifier limits V_max [V]: 1 mV .. 1 MV (V_max G Km / R stays far from
#: overflow; "no saturation" in a study is V_max = 1e6)
V_MAX_RANGE = (1e-3, 1e6)

# attribute -> [(family name, component index or None, min, max, unit, description)]
_ROBOT_FIELDS: dict[str, list[tuple[str, int | None, float | None, float | None, str, str]]] = {
    "d": [("dh_d", None, None, None, "m", "DH link offset d of joint {j}")],
    "a": [("dh_a", None, None, None, "m", "DH link length a of joint {j}")],
    "alpha": [("dh_alpha", None, None, None, "rad", "DH link twist alpha of joint {j}")],
    "offset": [("dh_offset", None, None, None, "rad", "DH joint-angle offset of joint {j}")],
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
_NOT_PARAMETERS = {"q_min", "q_max"}  # joint limits: documentation only, not in the FMUs
_TUNABLE = {"V_max"}

#: the per-joint family names, in table order
ROBOT_FAMILIES: tuple[str, ...] = tuple(
    spec[0] for attr in _ROBOT_FIELDS for spec in _ROBOT_FIELDS[attr]
)


def robot_parameters(robot: RobotDescription) -> list[Variable]:
    """Every robot-description parameter of ``robot`` as FMU parameters (start = description)."""
    known = {attr for _, _, attr, _, _, _ in JOINT_FIELDS}
    missing = known - set(_ROBOT_FIELDS) - _NOT_PARAMETERS
    if missing:
        raise RuntimeError(f"robot description fields without FMU parameters: {sorted(missing)}")
    out: list[Variable] = []
    for attr, specs in _ROBOT_FIELDS.items():
        data = getattr(robot, attr)
        for family, comp, lo, hi, unit, desc in specs:
            values = data if comp is None else data[:, comp]
            out += joint_family(
                family,
                [float(v) for v in values],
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
            "dh_modified",
            type="Boolean",
            causality="parameter",
            variability="fixed",
            start=bool(robot.modified_dh),
            description="true: modified (Craig) DH convention; false: standard DH",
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
