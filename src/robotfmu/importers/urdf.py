"""Any serial arm from its URDF: ``robotfmu import-urdf`` and the way back (:func:`write_urdf`).

:func:`import_urdf` reads a URDF (parsed by ``urdf_parser_py``, the ROS project's parser,
PyPI ``urdfdom-py``) into a :class:`~robotfmu.importers.chain.Chain` and, with a motor table,
returns an ordinary robot description table (:func:`robotfmu.importers.chain.write_description`:
general joint form) that names its source:

* the chain runs from ``base`` (default: the URDF's root link) to ``tip`` (default: follow the
  only branch that moves, to the child of its last moving joint);
* fixed joints are merged: a link attached by fixed joints to a moving link becomes part of it
  (masses, centres of mass and inertias combined, in the moving link's frame); fixed joints
  between two moving joints are folded into the next joint's placement, and those after the
  last one into the tool frame (``tip``); a movable joint off the chain can be frozen at a
  position with ``fix`` (``{"panda_finger_joint1": 0.0}``) and is then merged like a fixed one;
* joint variables are the URDF joint positions (same zero, same sign); position, velocity and
  effort limits are carried over; ``<dynamics damping friction>`` (link side) is added to the
  motor's viscous friction Bm (as damping / G^2) and Coulomb friction Tc+/- (as friction / |G|),
  and a note says so (``fold_friction=False``, ``--no-urdf-friction``: left out);
* a frozen joint that ``<mimic>``s a frozen joint must sit where the coupling puts it; a gripper
  joint at the end of the chain and a robot name taken from ``<robot name>`` are pointed out;
* the drive and electrical data (G, Jm, Bm, Tc+/-, Km, Kb, R, V_max) come from the motor table
  (format: :mod:`robotfmu.importers.chain`).

What the URDF lacks, or holds that the model cannot represent, is a :class:`UrdfError` naming
the element: no chain from base to tip, a branch where a chain is expected, a missing
``<inertial>`` or ``<limit>``, a zero-mass link on the chain, an unknown or unsupported joint type
(prismatic, planar, floating on the chain: see :mod:`robotfmu.joint_model`), a bad axis, a
coupled (``<mimic>``) joint on the chain, non-finite numbers, an inertia no rigid body has (not
positive semi-definite, or principal moments breaking the triangle inequality), a xacro file (run
xacro first), an XML entity (entities are not read).
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np

from robotfmu.importers.chain import Chain, write_description
from robotfmu.importers.chain import load_motor_table as _load_motor_table
from robotfmu.importers.urdf_tree import UrdfError, chain, parse_urdf
from robotfmu.joint_model import matrix_to_rpy

__all__ = ["UrdfError", "import_urdf", "load_motor_table", "write_urdf"]


#: joint names that say "gripper" (Unitree Z1 jointGripper, SO-100/101 Jaw or gripper, fingers)
_GRIPPER = re.compile(r"grip|finger|jaw|claw", re.IGNORECASE)


def load_motor_table(path: str | Path) -> dict:
    """Parse a motor table TOML file (:mod:`robotfmu.importers.chain`); UrdfError naming it."""
    return _load_motor_table(path, UrdfError)


# -- the import -----------------------------------------------------------------------------------
def import_urdf(
    urdf: str | Path,
    motors: dict | str | Path,
    *,
    base: str | None = None,
    tip: str | None = None,
    fix: dict[str, float] | None = None,
    name: str | None = None,
    gravity=(0.0, 0.0, -9.81),
    fold_friction: bool = True,
) -> tuple[dict, list[str]]:
    """A robot description table (general joint form) of the chain ``base`` -> ``tip`` of the
    URDF file ``urdf`` with the drive data of ``motors`` (a table or a TOML path); and notes
    (what was merged, folded, read as 'not given', the parser's warnings). ``fold_friction``:
    add the URDF's ``<dynamics damping friction>`` to the motors (else left out, and said so).
    Raises UrdfError."""
    path = Path(urdf)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise UrdfError(f"URDF file {str(path)!r} not found") from None
    where = path.name
    u = parse_urdf(data.decode("utf-8", errors="replace"), where)
    roots = [link for link in u.links if link not in u.parent_joint]
    if base is None:
        if len(roots) != 1:
            raise UrdfError(f"{where}: the URDF has {len(roots)} root links {roots}: give --base")
        base = roots[0]
    fix = dict(fix or {})
    ch = chain(u, base, tip, fix)
    motor_where = "motor table"
    if not isinstance(motors, dict):
        motor_where = str(motors)
        motors = load_motor_table(motors)
    digest = hashlib.sha256(data).hexdigest()[:16]
    merged = "; ".join(ch["merged"]) or "none"
    typed = Chain(
        name=u.name,
        title=f"{u.name} from {where}",
        joints=ch["joints"],
        tool=ch["tool"],
        importer="robotfmu import-urdf",
        source_file=f"{where} (sha256 {digest}...)",
        kinematics_source=(
            f"robotfmu import-urdf from {where} (sha256 {digest}...): the chain {base} -> "
            f"{ch['tip']}; joint variables are the URDF joint positions (same zero, same "
            "sign); placements and axes are the joints' <origin> and <axis>"
        ),
        links_source=(
            f"URDF <inertial> of each moving link ({where}), about its centre of mass in the "
            f"link frame; fixed children merged (mass, COM, inertia combined): {merged}"
        ),
        limits_source=f"URDF <limit> of each joint ({where}): position, velocity, effort",
        friction_source="URDF's link-side <dynamics>",
        error=UrdfError,
    )
    last = ch["joints"][-1].name
    gripper_hint = None
    if "joints" not in motors and _GRIPPER.search(last):
        gripper_hint = (f"the chain's last moving joint {last!r} looks like a gripper: it is "
                        f"imported as joint {len(ch['joints'])} of the arm; to leave it out, "
                        f"freeze it with --fix {last}[=POSITION] (or list the arm's joints in "
                        "the motor table's `joints`)")  # fmt: skip
    try:
        table, folded = write_description(typed, motors, motor_where=motor_where, name=name,
                                          gravity=gravity, fold_friction=fold_friction)  # fmt: skip
    except UrdfError as exc:
        if gripper_hint is None:
            raise
        raise UrdfError(f"{exc}; {gripper_hint}") from None
    notes = ch["notes"] + [f"merged: {merged}"] + [f"{n}; --no-urdf-friction leaves it out"
                                                    for n in folded]  # fmt: skip
    if not fold_friction and any(j.damping or j.friction for j in typed.joints):
        notes.append(
            f"left out (--no-urdf-friction): the URDF's <dynamics> damping "
            f"{[j.damping for j in typed.joints]} N.m.s/rad and friction "
            f"{[j.friction for j in typed.joints]} N.m; the motors' friction is the table's"
        )
    if gripper_hint:
        notes.append(gripper_hint)
    if not (name or motors.get("name")):
        from robotfmu.builder.compile import fmu_filename

        notes.append(f"robot name {u.name!r} taken from the URDF's <robot name>: it names the "
                     f"FMUs ({fmu_filename(u.name, 'plant', '2.0')}, ...); give --name NAME "
                     "for another")  # fmt: skip
    if fix:
        notes.append(f"frozen joints: {fix}")
    notes += [f"URDF parser: {w}" for w in u.warnings[:3]]
    if len(u.warnings) > 3:
        notes.append(f"URDF parser: {len(u.warnings) - 3} more warnings of this kind")
    return table, notes


# -- the way back ---------------------------------------------------------------------------------
def write_urdf(robot, *, base_link: str = "base") -> str:
    """URDF text of a description's rigid arm (joints, placements, axes, link inertials,
    position/velocity/effort limits, the tool frame as a fixed joint): the same dynamics for any
    URDF tool (Pinocchio in the tests). Motors are not part of URDF."""

    def f(x) -> str:
        return repr(float(x))

    def v3(a) -> str:
        return " ".join(f(x) for x in a)

    lines = [f'<robot name="{robot.name}">', f'  <link name="{base_link}"/>']
    parent = base_link
    for j in range(robot.n):
        link = f"link{j + 1}"
        I = robot.inertia[j]  # noqa: E741
        lines += [
            f'  <link name="{link}">',
            "    <inertial>",
            f'      <origin xyz="{v3(robot.com[j])}" rpy="0 0 0"/>',
            f'      <mass value="{f(robot.mass[j])}"/>',
            f'      <inertia ixx="{f(I[0])}" iyy="{f(I[1])}" izz="{f(I[2])}" ixy="{f(I[3])}" '
            f'iyz="{f(I[4])}" ixz="{f(I[5])}"/>',
            "    </inertial>",
            "  </link>",
        ]
        jt = robot.joint_type[j]
        lim = ""
        vel = robot.qd_max[j] if np.isfinite(robot.qd_max[j]) else 0.0
        eff = robot.tau_max[j] if np.isfinite(robot.tau_max[j]) else 0.0
        if jt == "revolute":
            lim = (f'    <limit lower="{f(robot.q_min[j])}" upper="{f(robot.q_max[j])}" '
                   f'velocity="{f(vel)}" effort="{f(eff)}"/>')  # fmt: skip
        lines += [
            f'  <joint name="{robot.joint_names[j]}" type="{jt}">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{link}"/>',
            f'    <origin xyz="{v3(robot.joint_xyz[j])}" rpy="{v3(robot.joint_rpy[j])}"/>',
            f'    <axis xyz="{v3(robot.joint_axis[j])}"/>',
            *([lim] if lim else []),
            "  </joint>",
        ]
        parent = link
    tool = robot.frame_offsets[-1] @ robot.tool
    lines += [
        '  <link name="tool"/>',
        '  <joint name="tool_fixed" type="fixed">',
        f'    <parent link="{parent}"/>',
        '    <child link="tool"/>',
        f'    <origin xyz="{v3(tool[:3, 3])}" rpy="{v3(matrix_to_rpy(tool[:3, :3]))}"/>',
        "  </joint>",
        "</robot>",
    ]
    return "\n".join(lines) + "\n"
