"""Denavit-Hartenberg tables as a :class:`~robotfmu.importers.chain.Chain`: the second importer
behind the seam (the first is :mod:`robotfmu.importers.urdf`).

A DH table (standard or modified rows d, a, alpha, offset, radians; each link's mass, COM and
inertia in DH frame j) is rewritten in the general joint form by
:func:`robotfmu.joint_model.dh_to_general`; a standard table's last DH frame
(``Tx(a_n) Rx(alpha_n)`` on the last general link frame) becomes the tool frame. The joint
variables are the DH joint angles theta_j minus their offsets, as in a DH description.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from robotfmu.description import DHTable, RobotDescription, require_robot
from robotfmu.importers.chain import Chain, ChainError, Joint, Limits, Link
from robotfmu.joint_model import dh_to_general, inertia_tensor

__all__ = ["DHError", "dh_chain", "standard_to_modified", "standard_to_modified_tool"]


class DHError(ChainError):
    """A DH table (or its motor table) cannot become a robot description."""


def _rows(value, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise DHError(f"DH table: {what} = {value!r}: expected numbers of shape {shape}") from None
    if arr.shape != shape:
        raise DHError(f"DH table: {what} has shape {arr.shape}, expected {shape} (one per row)")
    return arr


def dh_chain(
    dh: DHTable,
    mass,
    com,
    inertia,
    q_min,
    q_max,
    qd_max=None,
    tau_max=None,
    *,
    joint_names: list[str] | None = None,
    name: str = "dh_robot",
    title: str | None = None,
    source: str = "a DH table",
    triangle_exempt: tuple[int, ...] = (),
) -> Chain:
    """The chain of a DH table ``dh`` with per-row ``mass`` (n,), ``com`` (n, 3), ``inertia``
    (n, 6) [Ixx Iyy Izz Ixy Iyz Ixz] in DH frame j, position limits ``q_min``/``q_max`` [rad]
    (+-inf: a continuous joint), optional velocity/effort limits (default: none given).
    ``source`` says where the numbers come from (it enters every block's ``source``);
    ``triangle_exempt``: links (1-based) whose published inertia is kept although it breaks the
    triangle inequality (:func:`robotfmu.joint_model.inertia_problem`)."""
    n = np.shape(dh.d)[0] if np.ndim(dh.d) == 1 else 0
    if n < 1:
        raise DHError(f"DH table: d = {dh.d!r}: expected one number per row (at least one row)")
    rows = {k: _rows(getattr(dh, k), (n,), k) for k in ("d", "a", "alpha", "offset")}
    m = _rows(mass, (n,), "mass")
    c = _rows(com, (n, 3), "com")
    inertia_rows = _rows(inertia, (n, 6), "inertia")
    lo, hi = _rows(q_min, (n,), "q_min"), _rows(q_max, (n,), "q_max")
    vel = _rows(np.full(n, math.inf) if qd_max is None else qd_max, (n,), "qd_max")
    eff = _rows(np.full(n, math.inf) if tau_max is None else tau_max, (n,), "tau_max")
    names = list(joint_names) if joint_names is not None else [f"joint{j + 1}" for j in range(n)]
    if len(names) != n:
        raise DHError(f"DH table: joint_names = {names!r}: expected {n} names")
    for key, arr in {**rows, "mass": m, "com": c, "inertia": inertia_rows}.items():
        if not np.all(np.isfinite(arr)):
            raise DHError(f"DH table: {key} = {arr.tolist()}: not finite")
    general = dh_to_general(dh.convention, **rows, com=c, inertia=inertia_rows)
    tensors = [inertia_tensor(v) for v in general["inertia"]]
    joints = [
        Joint(
            name=names[j],
            type="continuous" if np.isinf(lo[j]) and np.isinf(hi[j]) else "revolute",
            xyz=general["joint_xyz"][j],
            rpy=general["joint_rpy"][j],
            axis=general["joint_axis"][j],
            link=Link(f"link{j + 1}", float(m[j]), general["com"][j], tensors[j]),
            limits=Limits(float(lo[j]), float(hi[j]), float(vel[j]), float(eff[j])),
        )
        for j in range(n)
    ]
    return Chain(
        name=name,
        title=title or f"{name} from {source}",
        joints=joints,
        tool=general["frame_offsets"][-1],
        importer="robotfmu.importers.dh",
        source_file=source,
        kinematics_source=f"{source}: {dh.convention} DH rows in the general joint form "
        "(robotfmu.joint_model.dh_to_general); the last DH frame is the tool frame",
        links_source=f"{source}: mass, COM and inertia of each link, moved from DH frame j into "
        "the general link frame",
        limits_source=f"{source}: joint limits",
        error=DHError,
        triangle_exempt=tuple(triangle_exempt),
    )


# -- a standard table rewritten in modified DH ------------------------------------------------
def standard_to_modified(robot: RobotDescription) -> RobotDescription:
    """The same physical arm described in modified (Craig) DH.

    Regrouping the standard product prod_j Rz(theta_j) Tz(d_j) Tx(a_j) Rx(alpha_j) gives modified
    row j = (a_{j-1}, alpha_{j-1}) of standard row j-1 (zero for j = 1) with d_j, theta_j, and a
    fixed tool Tx(a_n) Rx(alpha_n) (:func:`standard_to_modified_tool`, not part of the
    description).  The general joint form (and so every torque) is the same: a standard table is
    converted through these very modified rows; only the named link frames change (standard
    frame j = modified frame j * Tx(a_j) Rx(alpha_j)).
    """
    robot = require_robot(robot)
    if robot.dh is None or robot.dh.convention != "standard":
        raise ValueError(
            f"robot {robot.name!r} is not a standard-DH description "
            f"(convention {robot.convention!r}): nothing to rewrite"
            + (" (already in modified DH)" if robot.convention == "modified" else "")
        )
    dh = robot.dh
    mod = DHTable(
        convention="modified",
        d=dh.d.copy(),
        a=np.concatenate([[0.0], dh.a[:-1]]),
        alpha=np.concatenate([[0.0], dh.alpha[:-1]]),
        offset=dh.offset.copy(),
    )
    return dataclasses.replace(
        robot,
        name=f"{robot.name}_mdh",
        title=f"{robot.title} (rewritten in modified DH)",
        convention="modified",
        dh=mod,
        frame_offsets=None,
        origin=f"standard_to_modified({robot.origin})",
    )


def standard_to_modified_tool(robot: RobotDescription) -> np.ndarray:
    """Fixed 4x4 transform Tx(a_n) Rx(alpha_n): standard frame n = modified frame n * tool."""
    robot = require_robot(robot)
    if robot.dh is None or robot.dh.convention != "standard":
        raise ValueError(f"robot {robot.name!r} is not a standard-DH description")
    return robot.frame_offsets[-1].copy()
