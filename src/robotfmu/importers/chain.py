"""The import seam: a typed serial chain (links, joints, inertias, limits) that every robot-format
importer produces, the motor table that adds the drive and electrical data, and
:func:`write_description`, the one function that turns both into a robot description table
(general joint form, :mod:`robotfmu.description`; joint model: :mod:`robotfmu.joint_model`).

The motor table (TOML) holds blocks ``[drive]`` and ``[electrical]`` as in a description, each
with ``source`` and ``assumed``; per-joint lists or one value for every joint; optional
``joints`` naming the chain's joints in order, ``[poses]`` in degrees, ``start_pose``, ``name``,
``title``. A joint's link-side ``damping`` [N.m.s/rad] and ``friction`` [N.m] are added to the
motor's viscous friction Bm (as damping / G^2) and Coulomb friction Tc+/- (as friction / |G|)
unless ``fold_friction=False``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robotfmu.description import JOINT_FIELDS
from robotfmu.joint_model import inertia_vector, matrix_to_rpy

__all__ = [
    "ChainError",
    "Link",
    "Limits",
    "Joint",
    "Chain",
    "DRIVE_KEYS",
    "ELECTRICAL_KEYS",
    "load_motor_table",
    "motor_block",
    "write_description",
]

DRIVE_KEYS = tuple(key for block, key, *_ in JOINT_FIELDS if block == "drive")
ELECTRICAL_KEYS = tuple(key for block, key, *_ in JOINT_FIELDS if block == "electrical")


class ChainError(ValueError):
    """A chain or its motor table cannot become a robot description (each format's importer
    raises its own subclass, e.g. :class:`robotfmu.importers.urdf_tree.UrdfError`)."""


@dataclass(frozen=True, eq=False)
class Link:
    """A moving link: mass [kg], centre of mass (3,) [m] and inertia (3, 3) about the COM
    [kg.m2], both in the link frame (the joint frame after the joint's rotation)."""

    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Limits:
    """Position [rad] (``-inf``/``inf`` for a continuous joint), velocity [rad/s] and effort
    [N.m] limits (``inf``: none given)."""

    lower: float
    upper: float
    velocity: float = math.inf
    effort: float = math.inf


@dataclass(frozen=True, eq=False)
class Joint:
    """A moving joint: placement ``xyz`` [m], ``rpy`` [rad] in the parent link's frame, unit
    ``axis`` in the joint frame, the link it moves, its limits and link-side friction."""

    name: str
    type: str  # one of robotfmu.joint_model.JOINT_TYPES
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray
    link: Link
    limits: Limits
    damping: float = 0.0  # link-side viscous friction [N.m.s/rad]
    friction: float = 0.0  # link-side Coulomb friction [N.m]


@dataclass(eq=False)
class Chain:
    """A serial chain as an importer read it, with the words the description's ``source``
    fields say about where each part came from."""

    name: str  # the robot's name in the source (the default description name)
    title: str  # the default title
    joints: list[Joint]
    tool: np.ndarray  # (4, 4) fixed tool frame on the last link
    importer: str  # the command that made it, e.g. "robotfmu import-urdf"
    source_file: str  # e.g. "arm.urdf (sha256 0123...)"
    kinematics_source: str
    links_source: str
    limits_source: str
    friction_source: str = "link-side friction"  # what a folded damping/friction is called
    error: type[ChainError] = ChainError  # the importer's exception class
    #: links (1-based) whose published inertia breaks the triangle inequality, kept as published
    triangle_exempt: tuple[int, ...] = ()
    notes: list[str] = field(default_factory=list)


# -- the motor table ------------------------------------------------------------------------------
def load_motor_table(path: str | Path, error: type[ChainError] = ChainError) -> dict:
    """Parse a motor table TOML file (see the module docstring); ``error`` naming the file."""
    p = Path(path)
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"motor table {str(p)!r} not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{p}: not valid TOML: {exc}") from None


def motor_block(motors: dict, block: str, keys: tuple[str, ...], n: int, where: str,
                error: type[ChainError] = ChainError) -> dict:  # fmt: skip
    """Block ``block`` of a motor table: each key as an (n,) array, ``source``, ``assumed``."""
    b = motors.get(block)
    if not isinstance(b, dict):
        raise error(f"{where}: missing block [{block}] ({', '.join(keys)}, source)")
    unknown = sorted(set(b) - set(keys) - {"source", "assumed"})
    if unknown:
        raise error(f"{where}: [{block}] has unknown keys {unknown} (known: {list(keys)})")
    if not str(b.get("source", "")).strip():
        raise error(f"{where}: [{block}] source: say where the numbers come from (and mark "
                    "assumptions with assumed = true)")  # fmt: skip
    out = {"source": str(b["source"])}
    if b.get("assumed"):
        out["assumed"] = True
    for key in keys:
        if key not in b:
            raise error(f"{where}: [{block}] {key} is missing")
        raw = b[key]
        vals = [raw] * n if isinstance(raw, int | float) else raw
        try:
            arr = np.array(vals, dtype=float)
        except (TypeError, ValueError):
            arr = np.array([])
        if arr.shape != (n,) or not np.all(np.isfinite(arr)):
            raise error(f"{where}: [{block}] {key} = {raw!r}: expected one finite number or "
                        f"{n} (one per joint of the chain)")  # fmt: skip
        out[key] = arr
    return out


def _fold_friction(chain: Chain, drive: dict, where: str) -> str | None:
    """Add the joints' link-side damping/friction to the drive (Bm += d/G^2, Tc+- += +-f/|G|);
    a note saying what was added, or None when there is nothing."""
    damping = np.array([j.damping for j in chain.joints])
    friction = np.array([j.friction for j in chain.joints])
    if not (np.any(damping) or np.any(friction)):
        return None
    G = drive["gear_ratio"]
    if np.any(G == 0):
        raise chain.error(f"{where}: [drive] gear_ratio holds a zero")
    drive["viscous_friction"] = drive["viscous_friction"] + damping / G**2
    drive["coulomb_friction_pos"] = drive["coulomb_friction_pos"] + friction / np.abs(G)
    drive["coulomb_friction_neg"] = drive["coulomb_friction_neg"] - friction / np.abs(G)
    drive["source"] += (
        f" Plus the {chain.friction_source}: damping {damping.tolist()} N.m.s/rad added "
        f"as damping/G^2 to viscous_friction, friction {friction.tolist()} N.m as "
        "friction/|G| to the Coulomb friction."
    )
    return (f"folded into the motors: the {chain.friction_source}, damping "
            f"{damping.tolist()} N.m.s/rad (Bm += damping/G^2) and friction {friction.tolist()} "
            "N.m (Tc += friction/|G|)")  # fmt: skip


# -- the description ------------------------------------------------------------------------------
def write_description(
    chain: Chain,
    motors: dict,
    *,
    motor_where: str = "motor table",
    name: str | None = None,
    gravity=(0.0, 0.0, -9.81),
    fold_friction: bool = True,
) -> tuple[dict, list[str]]:
    """The description table (general joint form, the layout ``from_dict`` reads) of ``chain``
    with the drive and electrical data of ``motors`` (a parsed motor table), and notes on what
    was added (the folded friction). Raises ``chain.error`` naming the motor table."""
    err = chain.error
    n = len(chain.joints)
    names = [j.name for j in chain.joints]
    if "joints" in motors and list(motors["joints"]) != names:
        raise err(f"{motor_where}: joints = {list(motors['joints'])} but the chain's joints "
                  f"are {names} (in this order)")  # fmt: skip
    drive = motor_block(motors, "drive", DRIVE_KEYS, n, motor_where, err)
    electrical = motor_block(motors, "electrical", ELECTRICAL_KEYS, n, motor_where, err)
    notes = []
    folded = _fold_friction(chain, drive, motor_where) if fold_friction else None
    if folded:
        notes.append(folded)
    lo = np.array([j.limits.lower for j in chain.joints])
    hi = np.array([j.limits.upper for j in chain.joints])
    poses: dict = {"source": f"{chain.importer}: qz (zero, if within the limits), mid (the "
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
    kin: dict = {
        "source": chain.kinematics_source,
        "convention": "general",
        "joint_names": names,
        "type": [j.type for j in chain.joints],
        "xyz": [j.xyz for j in chain.joints],
        "rpy": [j.rpy for j in chain.joints],
        "axis": [j.axis for j in chain.joints],
    }
    if not np.array_equal(chain.tool, np.eye(4)):
        kin["tool_xyz"] = chain.tool[:3, 3]
        kin["tool_rpy"] = matrix_to_rpy(chain.tool[:3, :3])
    table = {
        "name": str(name or motors.get("name") or chain.name),
        "title": str(motors.get("title", chain.title)),
        "source_file": chain.source_file,
        "gravity": list(gravity),
        "start_pose": motors.get("start_pose", "qz" if zero_ok else "mid"),
        "kinematics": kin,
        "links": {
            "source": chain.links_source,
            "mass": [j.link.mass for j in chain.joints],
            "com": [j.link.com for j in chain.joints],
            "inertia": [inertia_vector(j.link.inertia) for j in chain.joints],
        },
        "drive": drive,
        "electrical": electrical,
        "limits": {
            "source": chain.limits_source,
            "q_min_deg": np.rad2deg(lo),
            "q_max_deg": np.rad2deg(hi),
            "qd_max": [j.limits.velocity for j in chain.joints],
            "tau_max": [j.limits.effort for j in chain.joints],
        },
        "poses": poses,
    }
    if chain.triangle_exempt:
        table["links"]["triangle_inequality_exempt"] = list(chain.triangle_exempt)
    return table, notes
