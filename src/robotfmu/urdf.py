"""Any serial arm from its URDF: ``robotfmu import-urdf`` and the way back (:func:`write_urdf`).

:func:`import_urdf` reads a URDF (parsed by ``urdf_parser_py``, the ROS project's parser,
PyPI ``urdfdom-py``) and a motor table, and returns an ordinary robot description table
(:mod:`robotfmu.description`, general joint form) that names its source:

* the chain runs from ``base`` (default: the URDF's root link) to ``tip`` (default: follow the
  only branch that moves, to the child of its last moving joint);
* fixed joints are merged: a link attached by fixed joints to a moving link becomes part of it
  (masses, centres of mass and inertias combined, in the moving link's frame); fixed joints
  between two moving joints are folded into the next joint's placement, and those after the
  last one into the tool frame (``tip``); a movable joint off the chain can be frozen at a
  position with ``fix`` (``{"panda_finger_joint1": 0.0}``) and is then merged like a fixed one;
* joint variables are the URDF joint positions (same zero, same sign); position, velocity and
  effort limits are carried over; ``<dynamics damping friction>`` (link side) is added to the
  motor's viscous friction Bm (as damping / G^2) and Coulomb friction Tc+/- (as friction / |G|);
* the drive and electrical data (G, Jm, Bm, Tc+/-, Km, Kb, R, V_max) come from the motor table
  (TOML, blocks ``[drive]`` and ``[electrical]`` as in a description, each with ``source`` and
  ``assumed``; per-joint lists or one value for every joint; optional ``joints`` naming the
  chain's joints in order, ``[poses]`` in degrees and ``start_pose``, ``title``).

What the URDF lacks, or holds that the model cannot represent, is a :class:`UrdfError` naming
the element: no chain from base to tip, a branch where a chain is expected, a missing
``<inertial>`` or ``<limit>``, a zero-mass link on the chain, an unknown or unsupported joint type
(prismatic, planar, floating on the chain: see :mod:`robotfmu.joint_model`), a bad axis, a
coupled (``<mimic>``) joint on the chain, non-finite numbers.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robotfmu.joint_model import (
    axis_rotation,
    inertia_tensor,
    inertia_vector,
    matrix_to_rpy,
    rpy_to_matrix,
    transform,
)

__all__ = ["UrdfError", "import_urdf", "load_motor_table", "write_urdf", "add_parser"]

DRIVE_KEYS = (
    "gear_ratio",
    "motor_inertia",
    "viscous_friction",
    "coulomb_friction_pos",
    "coulomb_friction_neg",
)
ELECTRICAL_KEYS = ("torque_constant", "back_emf_constant", "resistance", "voltage_limit")
_MOVING = ("revolute", "continuous")


class UrdfError(ValueError):
    """The URDF (or the motor table) cannot become a robot description; the message names the
    element and what to do."""


@dataclass
class _Urdf:
    name: str
    links: dict
    joints: dict  # name -> joint
    parent_joint: dict  # child link -> joint
    children: dict  # link -> [joints]
    where: str
    warnings: list[str] = field(default_factory=list)


# -- parsing ------------------------------------------------------------------------------------
def _parse(text: str, where: str) -> _Urdf:
    try:
        from urdf_parser_py import urdf as up
        from urdf_parser_py.xml_reflection import core
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise UrdfError(
            f"the URDF parser is not installed (pip install urdfdom-py): {exc}"
        ) from exc
    warnings: list[str] = []
    saved = core.on_error
    core.on_error = warnings.append  # the parser's own warnings (unknown tags): collected
    try:
        robot = up.URDF.from_xml_string(text.encode("utf-8"))
    except Exception as exc:  # lxml syntax errors, ParseError with the element's path, ...
        msg = " ".join(str(exc).split())  # one line
        raise UrdfError(f"{where}: cannot parse the URDF: {msg}") from None
    finally:
        core.on_error = saved
    links = {}
    for link in robot.links:
        if link.name in links:
            raise UrdfError(f"{where}: link {link.name!r} is defined twice")
        links[link.name] = link
    joints, parent_joint, children = {}, {}, {name: [] for name in links}
    for j in robot.joints:
        if j.name in joints:
            raise UrdfError(f"{where}: joint {j.name!r} is defined twice")
        for role, link in (("parent", j.parent), ("child", j.child)):
            if link not in links:
                raise UrdfError(
                    f"{where}: joint {j.name!r} names {role} link {link!r}, which the URDF does "
                    "not define"
                )
        if j.child in parent_joint:
            raise UrdfError(
                f"{where}: link {j.child!r} is the child of two joints "
                f"({parent_joint[j.child].name!r} and {j.name!r}): a URDF is a tree"
            )
        joints[j.name] = j
        parent_joint[j.child] = j
        children[j.parent].append(j)
    return _Urdf(robot.name, links, joints, parent_joint, children, where, warnings)


def _finite(values, where: str) -> np.ndarray:
    arr = np.array(values, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise UrdfError(f"{where} = {arr.tolist()}: not finite")
    return arr


def _origin(j, where: str) -> tuple[np.ndarray, np.ndarray]:
    """xyz, rpy of a joint's <origin> (identity when absent, as the URDF spec says)."""
    if j.origin is None:
        return np.zeros(3), np.zeros(3)
    xyz = _finite(j.origin.xyz if j.origin.xyz is not None else [0, 0, 0], f"{where} <origin xyz>")
    rpy = _finite(j.origin.rpy if j.origin.rpy is not None else [0, 0, 0], f"{where} <origin rpy>")
    return xyz, rpy


def _axis(j, where: str) -> np.ndarray:
    raw = j.axis if j.axis is not None else [1.0, 0.0, 0.0]  # the URDF default
    try:
        a = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        a = np.full(3, np.nan)
    norm = float(np.linalg.norm(a)) if a.shape == (3,) else math.nan
    if a.shape != (3,) or not np.all(np.isfinite(a)) or not norm > 1e-12:
        raise UrdfError(f"{where}: <axis xyz={np.ravel(a).tolist()}> is not a direction (3 finite "
                        "numbers, not all zero)")  # fmt: skip
    return a / norm


def _joint_transform(j, position: float, where: str) -> np.ndarray:
    """T(origin) * motion(position) of a joint frozen at ``position`` (0 for a fixed joint)."""
    xyz, rpy = _origin(j, where)
    T = transform(xyz, rpy_to_matrix(rpy))
    if j.type == "fixed" or position == 0.0:
        return T
    a = _axis(j, where)
    if j.type in _MOVING:
        return T @ transform(np.zeros(3), axis_rotation(a, position))
    if j.type == "prismatic":
        return T @ transform(a * position, np.eye(3))
    raise UrdfError(f"{where}: a {j.type!r} joint cannot be fixed at a position")


def _limits(j, where: str) -> tuple[float, float, float, float, list[str]]:
    """(lower, upper, velocity, effort, notes) of a moving joint."""
    notes: list[str] = []
    lim = j.limit
    if j.type == "revolute" and lim is None:
        raise UrdfError(f"{where} (revolute) has no <limit>: the URDF must give its lower and "
                        "upper position limits (or be a 'continuous' joint)")  # fmt: skip
    lo, hi = (-math.inf, math.inf) if j.type == "continuous" else (lim.lower, lim.upper)
    if j.type == "revolute":
        lo, hi = (float(v) for v in _finite([lo, hi], f"{where} <limit lower/upper>"))
        if not lo < hi:
            raise UrdfError(f"{where}: <limit lower={lo!r} upper={hi!r}>: lower must be below "
                            "upper (a joint that cannot move is type 'fixed')")  # fmt: skip
    vel = eff = math.inf
    if lim is not None:
        for label, raw in (("velocity", lim.velocity), ("effort", lim.effort)):
            v = float(_finite([raw], f"{where} <limit {label}>")[0])
            if v < 0:
                raise UrdfError(f"{where}: <limit {label}={v!r}> must be >= 0")
            if v == 0:
                notes.append(f"{where}: <limit {label}=0> read as 'no {label} limit given'")
                v = math.inf
            if label == "velocity":
                vel = v
            else:
                eff = v
    return lo, hi, vel, eff, notes


# -- the chain ----------------------------------------------------------------------------------
def _moves(u: _Urdf, link: str, fixed: set[str]) -> bool:
    """Whether the subtree below ``link`` holds a joint that moves (not fixed, not frozen)."""
    return any(
        (j.type != "fixed" and j.name not in fixed) or _moves(u, j.child, fixed)
        for j in u.children[link]
    )


def _path(u: _Urdf, base: str, tip: str | None, fixed: set[str]) -> list:
    """The joints from base to tip, in order."""
    if tip is not None:
        if tip not in u.links:
            raise UrdfError(f"{u.where}: --tip {tip!r} is not a link of the URDF")
        path, link = [], tip
        while link != base:
            j = u.parent_joint.get(link)
            if j is None:
                raise UrdfError(
                    f"{u.where}: no chain from base {base!r} to tip {tip!r}: {tip!r} is not "
                    f"below {base!r} (the chain above it ends at the root {link!r})"
                )
            path.append(j)
            link = j.parent
        return path[::-1]
    path, link = [], base
    while True:
        moving = [j for j in u.children[link] if (j.type != "fixed" and j.name not in fixed)
                  or _moves(u, j.child, fixed)]  # fmt: skip
        if not moving:
            return path
        if len(moving) > 1:
            names = ", ".join(f"{j.name!r} ({j.type}, to {j.child!r})" for j in moving)
            raise UrdfError(
                f"{u.where}: a branch where a chain is expected: link {link!r} has {len(moving)} "
                f"moving branches ({names}); give --tip LINK, or freeze the other branch's "
                "joints with --fix JOINT"
            )
        path.append(moving[0])
        link = moving[0].child


def _rigid_body(u: _Urdf, root: str, next_joint, fix: dict[str, float]) -> list:
    """[(link, T root <- link)] of every link rigidly attached to ``root`` (fixed or frozen
    joints), not crossing ``next_joint`` (the chain's next moving joint); a moving joint
    elsewhere below is a branch error."""
    out, stack = [], [(root, np.eye(4))]
    while stack:
        link, T = stack.pop()
        out.append((link, T))
        for j in u.children[link]:
            if next_joint is not None and j is next_joint:
                continue
            where = f"{u.where}: joint {j.name!r}"
            if j.type == "fixed" or j.name in fix:
                stack.append((j.child, T @ _joint_transform(j, fix.get(j.name, 0.0), where)))
            else:
                raise UrdfError(
                    f"{where} ({j.type}, parent {link!r}) moves a branch off the chain: a "
                    f"branch where a chain is expected. Freeze it with --fix {j.name}[=POSITION] "
                    "(merged into the link it hangs on) or choose another --tip"
                )
    return out


def _merge(
    u: _Urdf, body: list, chain_link: str, joint_name: str
) -> tuple[float, np.ndarray, np.ndarray, list[str]]:
    """(mass, COM, inertia about the COM) of the rigid body in ``chain_link``'s frame."""
    merged, parts = [], []
    for link, T in body:
        inertial = u.links[link].inertial
        where = f"{u.where}: link {link!r}"
        if inertial is None:
            if link == chain_link:
                raise UrdfError(
                    f"{where} (moved by joint {joint_name!r}) has no <inertial>: give its mass, "
                    "centre of mass and inertia"
                )
            continue
        m = float(_finite([inertial.mass], f"{where} <mass>")[0])
        if m < 0:
            raise UrdfError(f"{where}: <mass value={m!r}> must be >= 0")
        if inertial.inertia is None:
            raise UrdfError(f"{where}: <inertial> has no <inertia> (ixx ... izz)")
        ii = inertial.inertia
        I_in = inertia_tensor(_finite([ii.ixx, ii.iyy, ii.izz, ii.ixy, ii.iyz, ii.ixz],
                                      f"{where} <inertia>"))  # fmt: skip
        eig = np.linalg.eigvalsh(I_in)
        if eig.min() < -1e-12 * max(1.0, float(np.abs(eig).max())):
            raise UrdfError(f"{where}: <inertia> is not positive semi-definite (eigenvalues "
                            f"{np.round(eig, 12).tolist()})")  # fmt: skip
        xyz, rpy = (np.zeros(3), np.zeros(3)) if inertial.origin is None else (
            _finite(inertial.origin.xyz or [0, 0, 0], f"{where} <inertial><origin xyz>"),
            _finite(inertial.origin.rpy or [0, 0, 0], f"{where} <inertial><origin rpy>"),
        )  # fmt: skip
        Ti = T @ transform(xyz, rpy_to_matrix(rpy))
        merged.append((m, Ti[:3, 3], Ti[:3, :3] @ I_in @ Ti[:3, :3].T))
        if link != chain_link:
            parts.append(link)
    M = sum(m for m, _, _ in merged) if len(merged) != 1 else merged[0][0]
    if not M > 0:
        extra = f" (with the merged links {parts})" if parts else ""
        raise UrdfError(
            f"{u.where}: zero-mass link {chain_link!r}{extra} on the chain (moved by joint "
            f"{joint_name!r}): a moving link needs a mass > 0 in its <inertial>"
        )
    if len(merged) == 1:  # nothing to combine: the URDF's numbers as they are
        return M, merged[0][1], merged[0][2], parts
    com = sum(m * c for m, c, _ in merged) / M
    inertia = np.zeros((3, 3))
    for m, c, I_c in merged:
        d = c - com
        inertia += I_c + m * (d @ d * np.eye(3) - np.outer(d, d))
    return M, com, inertia, parts


def _chain(u: _Urdf, base: str, tip: str | None, fix: dict[str, float]) -> dict:
    if base not in u.links:
        raise UrdfError(f"{u.where}: --base {base!r} is not a link of the URDF")
    for name, pos in fix.items():
        j = u.joints.get(name)
        if j is None:
            raise UrdfError(f"{u.where}: --fix {name!r}: the URDF has no such joint")
        if j.type not in ("fixed", *_MOVING, "prismatic"):
            raise UrdfError(f"{u.where}: --fix {name!r}: a {j.type!r} joint cannot be frozen")
        if j.type != "fixed" and j.type != "continuous" and j.limit is not None:
            lo, hi = j.limit.lower, j.limit.upper
            if not (lo - 1e-12 <= pos <= hi + 1e-12):
                raise UrdfError(f"{u.where}: --fix {name}={pos!r} is outside its limits [{lo}, "
                                f"{hi}]")  # fmt: skip
    path = _path(u, base, tip, set(fix))
    moving_idx = [i for i, j in enumerate(path) if j.type != "fixed" and j.name not in fix]
    for i in moving_idx:
        j = path[i]
        where = f"{u.where}: joint {j.name!r}"
        if j.type == "prismatic":
            raise UrdfError(
                f"{where} on the chain is prismatic: not supported (the drive model, the FMU "
                "variables and the scenario are rotary: see robotfmu.joint_model); freeze it "
                f"with --fix {j.name}=POSITION"
            )
        if j.type not in _MOVING:
            raise UrdfError(f"{where} on the chain has type {j.type!r}: a serial arm's joints "
                            "are revolute or continuous (or fixed)")  # fmt: skip
        if j.mimic is not None:
            raise UrdfError(f"{where} mimics joint {j.mimic.joint!r}: coupled joints are not "
                            "modelled (each joint has its own motor)")  # fmt: skip
    if not moving_idx:
        raise UrdfError(f"{u.where}: no moving joint on the chain from {base!r} to "
                        f"{tip or path[-1].child if path else base!r}")  # fmt: skip
    joints, merged_links, notes = [], [], []
    T_acc = np.eye(4)  # fixed joints since the last moving link
    prev = base
    folded: list[str] = []
    k = 0
    for i, j in enumerate(path):
        where = f"{u.where}: joint {j.name!r}"
        if i not in moving_idx:
            T_acc = T_acc @ _joint_transform(j, fix.get(j.name, 0.0), where)
            folded.append(j.name)
            continue
        xyz, rpy = _origin(j, where)
        if folded:  # fold the fixed joints before it into the placement
            T = T_acc @ transform(xyz, rpy_to_matrix(rpy))
            xyz, rpy = T[:3, 3].copy(), matrix_to_rpy(T[:3, :3])
            notes.append(f"fixed joints {folded} folded into the placement of {j.name!r}")
        nxt = path[moving_idx[k + 1]] if k + 1 < len(moving_idx) else None
        body = _rigid_body(u, j.child, nxt, fix)
        M, com, inertia, parts = _merge(u, body, j.child, j.name)
        if parts:
            merged_links.append(f"{j.child} <- {', '.join(parts)}")
        lo, hi, vel, eff, lim_notes = _limits(j, where)
        notes += lim_notes
        damping = friction = 0.0
        if j.dynamics is not None:
            damping = float(j.dynamics.damping or 0.0)
            friction = float(j.dynamics.friction or 0.0)
            if damping < 0 or friction < 0 or not math.isfinite(damping + friction):
                raise UrdfError(f"{where}: <dynamics damping={damping!r} friction={friction!r}>: "
                                "must be finite and >= 0")  # fmt: skip
        joints.append(
            {
                "name": j.name,
                "type": j.type,
                "xyz": xyz,
                "rpy": rpy,
                "axis": _axis(j, where),
                "link": j.child,
                "mass": M,
                "com": com,
                "inertia": inertia,
                "limits": (lo, hi, vel, eff),
                "damping": damping,
                "friction": friction,
                "parent": prev,
            }
        )
        prev = j.child
        T_acc = np.eye(4)
        folded = []
        k += 1
    # beyond the last moving joint: the tool frame (fixed joints to the tip)
    tool = T_acc
    outside = sorted(set(u.links) - _reachable(u, base))
    if outside:
        notes.append(f"links not below the base {base!r} (not part of the model): {outside}")
    return {
        "joints": joints,
        "tool": tool,
        "tip": path[-1].child,
        "merged": merged_links,
        "notes": notes,
    }


def _reachable(u: _Urdf, base: str) -> set[str]:
    out, stack = set(), [base]
    while stack:
        link = stack.pop()
        out.add(link)
        stack += [j.child for j in u.children[link]]
    return out


# -- the motor table -----------------------------------------------------------------------------
def load_motor_table(path: str | Path) -> dict:
    """Parse a motor table TOML file (see the module docstring); UrdfError naming the file."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UrdfError(f"motor table {str(p)!r} not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UrdfError(f"{p}: not valid TOML: {exc}") from None


def _motor_block(motors: dict, block: str, keys: tuple[str, ...], n: int, where: str) -> dict:
    b = motors.get(block)
    if not isinstance(b, dict):
        raise UrdfError(f"{where}: missing block [{block}] ({', '.join(keys)}, source)")
    unknown = sorted(set(b) - set(keys) - {"source", "assumed"})
    if unknown:
        raise UrdfError(f"{where}: [{block}] has unknown keys {unknown} (known: {list(keys)})")
    if not str(b.get("source", "")).strip():
        raise UrdfError(f"{where}: [{block}] source: say where the numbers come from (and mark "
                        "assumptions with assumed = true)")  # fmt: skip
    out = {"source": str(b["source"])}
    if b.get("assumed"):
        out["assumed"] = True
    for key in keys:
        if key not in b:
            raise UrdfError(f"{where}: [{block}] {key} is missing")
        raw = b[key]
        vals = [raw] * n if isinstance(raw, int | float) else raw
        try:
            arr = np.array(vals, dtype=float)
        except (TypeError, ValueError):
            arr = np.array([])
        if arr.shape != (n,) or not np.all(np.isfinite(arr)):
            raise UrdfError(f"{where}: [{block}] {key} = {raw!r}: expected one finite number or "
                            f"{n} (one per joint of the chain)")  # fmt: skip
        out[key] = arr
    return out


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
) -> tuple[dict, list[str]]:
    """A robot description table (general joint form) of the chain ``base`` -> ``tip`` of the
    URDF file ``urdf`` with the drive data of ``motors`` (a table or a TOML path); and notes
    (what was merged, folded, read as 'not given', the parser's warnings). Raises UrdfError."""
    path = Path(urdf)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise UrdfError(f"URDF file {str(path)!r} not found") from None
    where = path.name
    u = _parse(data.decode("utf-8", errors="replace"), where)
    roots = [link for link in u.links if link not in u.parent_joint]
    if base is None:
        if len(roots) != 1:
            raise UrdfError(f"{where}: the URDF has {len(roots)} root links {roots}: give --base")
        base = roots[0]
    fix = dict(fix or {})
    chain = _chain(u, base, tip, fix)
    n = len(chain["joints"])
    motor_where = "motor table"
    if not isinstance(motors, dict):
        motor_where = str(motors)
        motors = load_motor_table(motors)
    names = [j["name"] for j in chain["joints"]]
    if "joints" in motors and list(motors["joints"]) != names:
        raise UrdfError(f"{motor_where}: joints = {list(motors['joints'])} but the chain's joints "
                        f"are {names} (in this order)")  # fmt: skip
    drive = _motor_block(motors, "drive", DRIVE_KEYS, n, motor_where)
    electrical = _motor_block(motors, "electrical", ELECTRICAL_KEYS, n, motor_where)
    damping = np.array([j["damping"] for j in chain["joints"]])
    friction = np.array([j["friction"] for j in chain["joints"]])
    if np.any(damping) or np.any(friction):
        G = drive["gear_ratio"]
        if np.any(G == 0):
            raise UrdfError(f"{motor_where}: [drive] gear_ratio holds a zero")
        drive["viscous_friction"] = drive["viscous_friction"] + damping / G**2
        drive["coulomb_friction_pos"] = drive["coulomb_friction_pos"] + friction / np.abs(G)
        drive["coulomb_friction_neg"] = drive["coulomb_friction_neg"] - friction / np.abs(G)
        drive["source"] += (
            f" Plus the URDF's link-side <dynamics>: damping {damping.tolist()} N.m.s/rad added "
            f"as damping/G^2 to viscous_friction, friction {friction.tolist()} N.m as "
            "friction/|G| to the Coulomb friction."
        )
    lo = np.array([j["limits"][0] for j in chain["joints"]])
    hi = np.array([j["limits"][1] for j in chain["joints"]])
    poses: dict = {"source": "robotfmu import-urdf: qz (zero, if within the limits), mid (the "
                             "middle of each joint's range)"}  # fmt: skip
    zero_ok = bool(np.all((lo <= 0) & (hi >= 0)))
    if zero_ok:
        poses["qz"] = [0.0] * n
    bounded = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(bounded, 0.5 * (np.where(bounded, lo, 0.0) + np.where(bounded, hi, 0.0)), 0.0)
    poses["mid"] = np.rad2deg(mid)
    if isinstance(motors.get("poses"), dict):
        extra = dict(motors["poses"])
        src = extra.pop("source", "")
        poses["source"] += f"; {src}" if src else ""
        poses.update(extra)
    start = motors.get("start_pose", "qz" if zero_ok else "mid")
    digest = hashlib.sha256(data).hexdigest()[:16]
    merged = "; ".join(chain["merged"]) or "none"
    robot_name = name or motors.get("name") or u.name
    kin: dict = {
        "source": (
            f"robotfmu import-urdf from {where} (sha256 {digest}...): the chain {base} -> "
            f"{chain['tip']}; joint variables are the URDF joint positions (same zero, same "
            "sign); placements and axes are the joints' <origin> and <axis>"
        ),
        "convention": "general",
        "joint_names": names,
        "type": [j["type"] for j in chain["joints"]],
        "xyz": [j["xyz"] for j in chain["joints"]],
        "rpy": [j["rpy"] for j in chain["joints"]],
        "axis": [j["axis"] for j in chain["joints"]],
    }
    tool = chain["tool"]
    if not np.array_equal(tool, np.eye(4)):
        kin["tool_xyz"] = tool[:3, 3]
        kin["tool_rpy"] = matrix_to_rpy(tool[:3, :3])
    table = {
        "name": str(robot_name),
        "title": str(motors.get("title", f"{u.name} from {where}")),
        "source_file": f"{where} (sha256 {digest}...)",
        "gravity": list(gravity),
        "start_pose": start,
        "kinematics": kin,
        "links": {
            "source": (
                f"URDF <inertial> of each moving link ({where}), about its centre of mass in the "
                f"link frame; fixed children merged (mass, COM, inertia combined): {merged}"
            ),
            "mass": [j["mass"] for j in chain["joints"]],
            "com": [j["com"] for j in chain["joints"]],
            "inertia": [inertia_vector(j["inertia"]) for j in chain["joints"]],
        },
        "drive": drive,
        "electrical": electrical,
        "limits": {
            "source": f"URDF <limit> of each joint ({where}): position, velocity, effort",
            "q_min_deg": np.rad2deg(lo),
            "q_max_deg": np.rad2deg(hi),
            "qd_max": [j["limits"][2] for j in chain["joints"]],
            "tau_max": [j["limits"][3] for j in chain["joints"]],
        },
        "poses": poses,
    }
    notes = chain["notes"] + [f"merged: {merged}"]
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


# -- CLI ------------------------------------------------------------------------------------------
def _parse_fix(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items or []:
        name, _, value = item.partition("=")
        try:
            out[name] = float(value) if value else 0.0
        except ValueError:
            raise UrdfError(
                f"--fix {item!r}: expected JOINT or JOINT=POSITION (a number)"
            ) from None
    return out


def _cmd_import(args) -> int:
    from robotfmu.description import RobotDescriptionError, from_dict
    from robotfmu.description_toml import dump_description

    table, notes = import_urdf(
        args.urdf, args.motors, base=args.base, tip=args.tip, fix=_parse_fix(args.fix),
        name=args.name, gravity=tuple(args.gravity),
    )  # fmt: skip
    out = Path(args.out)
    try:  # the result must load as an ordinary description
        robot = from_dict(table, origin=str(out))
    except RobotDescriptionError as exc:
        raise UrdfError(f"the converted description does not validate: {exc}") from None
    command = (
        f"robotfmu import-urdf {Path(args.urdf).name} --motors {Path(args.motors).name}"
        + (f" --base {args.base}" if args.base else "")
        + (f" --tip {args.tip}" if args.tip else "")
        + "".join(f" --fix {x}" for x in args.fix or [])
    )
    header = (
        f"{robot.title}.\nConverted by `{command}`.\n"
        "SI units; angles in degrees where the key ends in _deg, rpy in radians."
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(dump_description(table, header), encoding="utf-8")
    for note in notes:
        print(f"  {note}")
    print(f"wrote {out}: {robot.n} joints {list(robot.joint_names)}")
    return 0


def add_parser(subparsers) -> None:
    """Register ``import-urdf`` on the ``robotfmu`` command's subparsers."""
    p = subparsers.add_parser(
        "import-urdf",
        help="convert a URDF serial chain + a motor table into a robot description TOML",
        description="Convert the chain BASE -> TIP of a URDF into a robot description (general "
        "joint form): fixed joints merged, limits carried over, the drive and electrical data "
        "from MOTORS.toml ([drive], [electrical]; see robotfmu.urdf).",
    )
    p.add_argument("urdf", metavar="FILE.urdf", help="the URDF file")
    p.add_argument("--motors", required=True, metavar="MOTORS.toml", help="the motor table")
    p.add_argument("--out", required=True, metavar="ROBOT.toml", help="the description to write")
    p.add_argument("--base", help="first link of the chain (default: the URDF's root link)")
    p.add_argument("--tip", help="last link of the chain (default: follow the moving branch)")
    p.add_argument(
        "--fix",
        action="append",
        metavar="JOINT[=POS]",
        help="freeze a joint at POS (default 0; rad or m) and merge it like a fixed joint "
        "(repeatable), e.g. gripper fingers",
    )
    p.add_argument("--name", help="the robot's name (default: the motor table's or the URDF's)")
    p.add_argument(
        "--gravity",
        type=float,
        nargs=3,
        default=[0.0, 0.0, -9.81],
        metavar=("GX", "GY", "GZ"),
        help="gravity in the base frame [m/s2] (0 0 -9.81)",
    )
    p.set_defaults(func=_cmd_import)
