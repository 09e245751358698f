"""The URDF tree behind :mod:`robotfmu.importers.urdf`: parsing (``urdf_parser_py``, the ROS
project's parser, PyPI ``urdfdom-py``) with structural checks, the chain from a base link to a tip
link (as :class:`~robotfmu.importers.chain.Joint` objects), and the rigid bodies the chain moves
(fixed joints and frozen joints merged: masses, centres of mass and inertias combined in the
moving link's frame; fixed joints between moving joints folded into the next placement, those
after the last one into the tool frame). Every failure is a :class:`UrdfError` naming the element.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from robotfmu.importers.chain import ChainError, Joint, Limits, Link
from robotfmu.joint_model import (
    axis_rotation,
    inertia_problem,
    inertia_tensor,
    matrix_to_rpy,
    rpy_to_matrix,
    transform,
)

__all__ = ["UrdfError", "parse_urdf", "chain"]

MOVING = ("revolute", "continuous")
#: what only an unexpanded xacro file holds: xacro elements, ${...} and $(...) substitutions
#: (xacro's output may keep the xmlns:xacro declaration: that alone is no sign)
_XACRO = re.compile(r"<xacro:|\$\{|\$\(")


class UrdfError(ChainError):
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
def parse_urdf(text: str, where: str) -> _Urdf:
    try:
        from urdf_parser_py import urdf as up
        from urdf_parser_py.xml_reflection import core
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise UrdfError(
            f"the URDF parser is not installed (pip install urdfdom-py): {exc}"
        ) from exc
    xacro = _XACRO.search(text)
    if xacro:
        out = where.removesuffix(".xacro") if where.endswith(".xacro") else f"{where}.expanded"
        raise UrdfError(
            f"{where}: a xacro file (it holds {xacro.group()!r}), not a URDF: run xacro first "
            f"(`xacro {where} > {out}`: ROS, or the PyPI package xacro) and "
            "import the URDF it writes"
        )
    warnings: list[str] = []
    saved = core.on_error
    core.on_error = warnings.append  # the parser's own warnings (unknown tags): collected
    try:
        robot = up.URDF.from_xml_string(text.encode("utf-8"))
    except Exception as exc:  # lxml syntax errors, ParseError with the element's path, ...
        msg = " ".join(str(exc).split())  # one line
        entity = re.search(r"Entity '([^']*)' not defined", msg)
        if entity:
            msg = (
                f"the XML entity {entity.group(1)!r} is not defined in the file: external "
                "entities (SYSTEM files or URLs) are not read, so that importing a URDF opens no "
                "other file; write the value in its place"
            )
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
    if j.type in MOVING:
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
        problem = inertia_problem(I_in, m)
        if problem:
            raise UrdfError(f"{where}: <inertia> {problem}")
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


def chain(u: _Urdf, base: str, tip: str | None, fix: dict[str, float]) -> dict:
    """The chain base -> tip: ``joints`` (list of :class:`~robotfmu.importers.chain.Joint`),
    ``tool`` (4x4), ``tip``, ``merged`` (what was merged into which link), ``notes``."""
    if base not in u.links:
        raise UrdfError(f"{u.where}: --base {base!r} is not a link of the URDF")
    for name, pos in fix.items():
        j = u.joints.get(name)
        if j is None:
            raise UrdfError(f"{u.where}: --fix {name!r}: the URDF has no such joint")
        if j.type not in ("fixed", *MOVING, "prismatic"):
            raise UrdfError(f"{u.where}: --fix {name!r}: a {j.type!r} joint cannot be frozen")
        if j.type != "fixed" and j.type != "continuous" and j.limit is not None:
            lo, hi = j.limit.lower, j.limit.upper
            if not (lo - 1e-12 <= pos <= hi + 1e-12):
                raise UrdfError(f"{u.where}: --fix {name}={pos!r} is outside its limits [{lo}, "
                                f"{hi}]")  # fmt: skip
    mimic_notes = _check_mimic(u, fix)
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
        if j.type not in MOVING:
            raise UrdfError(f"{where} on the chain has type {j.type!r}: a serial arm's joints "
                            "are revolute or continuous (or fixed)")  # fmt: skip
        if j.mimic is not None:
            raise UrdfError(f"{where} mimics joint {j.mimic.joint!r}: coupled joints are not "
                            "modelled (each joint has its own motor)")  # fmt: skip
    if not moving_idx:
        raise UrdfError(f"{u.where}: no moving joint on the chain from {base!r} to "
                        f"{tip or path[-1].child if path else base!r}")  # fmt: skip
    joints, merged_links, notes = [], [], mimic_notes
    T_acc = np.eye(4)  # fixed joints since the last moving link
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
            Joint(
                name=j.name,
                type=j.type,
                xyz=xyz,
                rpy=rpy,
                axis=_axis(j, where),
                link=Link(j.child, M, com, inertia),
                limits=Limits(lo, hi, vel, eff),
                damping=damping,
                friction=friction,
            )
        )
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


def _check_mimic(u: _Urdf, fix: dict[str, float]) -> list[str]:
    """A frozen joint that ``<mimic>``s another must sit where the coupling puts it (UrdfError);
    notes for one whose leader still moves (the coupling is then not modelled)."""
    notes = []
    for name, pos in fix.items():
        mimic = u.joints[name].mimic
        if mimic is None:
            continue
        leader = mimic.joint
        k = 1.0 if mimic.multiplier is None else float(mimic.multiplier)
        off = 0.0 if mimic.offset is None else float(mimic.offset)
        if leader not in fix:
            notes.append(f"--fix {name}: it <mimic>s {leader!r}, which is not frozen: the coupling "
                         f"{name} = {k:g}*{leader} + {off:g} is not modelled")  # fmt: skip
            continue
        want = k * fix[leader] + off
        if abs(pos - want) > 1e-9 * max(1.0, abs(want)):
            raise UrdfError(
                f"{u.where}: --fix {name}={pos!r} breaks its <mimic> of {leader!r}: the URDF "
                f"couples {name} = {k:g}*{leader} + {off:g}, so with --fix {leader}="
                f"{fix[leader]!r} it must be {name} = {want:.12g} (= {k:g}*{fix[leader]!r} + "
                f"{off:g}): give --fix {name}={want:.12g}"
            )
    return notes


def _reachable(u: _Urdf, base: str) -> set[str]:
    out, stack = set(), [base]
    while stack:
        link = stack.pop()
        out.add(link)
        stack += [j.child for j in u.children[link]]
    return out
