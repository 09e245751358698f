"""Robot descriptions: the single source of truth for every robot and motor parameter.

A description is a TOML file (``robotfmu/robots/<name>.toml``) with the blocks
``[kinematics]`` (DH rows, standard or modified convention), ``[links]`` (mass, centre of mass,
inertia about the COM), ``[drive]`` (gear ratio G, motor inertia Jm, viscous friction Bm, Coulomb
friction Tc), ``[electrical]`` (torque constant Km, back-EMF constant Kb, armature resistance R,
amplifier voltage limit V_max), ``[limits]`` and ``[poses]``. Each block carries a ``source``
note; a block whose numbers are assumptions says ``assumed = true``.

The same object feeds the numpy reference model (:mod:`robotfmu.dynamics`), the design toolkit
and the FMU builder (generated C header and modelDescription start values).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

__all__ = [
    "RobotDescription",
    "RobotDescriptionError",
    "JOINT_FIELDS",
    "list_robots",
    "load_robot",
]


class RobotDescriptionError(ValueError):
    """A robot description file (or an override) is missing a field or holds a bad value."""


# (block, key in the TOML file, attribute, shape per joint, unit, description)
# Angles are stored in degrees in the file (key ending in _deg) and in radians on the object.
JOINT_FIELDS: tuple[tuple[str, str, str, tuple[int, ...], str, str], ...] = (
    ("kinematics", "d", "d", (), "m", "DH link offset d"),
    ("kinematics", "a", "a", (), "m", "DH link length a"),
    ("kinematics", "alpha_deg", "alpha", (), "rad", "DH link twist alpha"),
    ("kinematics", "offset_deg", "offset", (), "rad", "DH joint-angle offset"),
    ("links", "mass", "mass", (), "kg", "link mass"),
    ("links", "com", "com", (3,), "m", "centre of mass in link frame"),
    ("links", "inertia", "inertia", (6,), "kg.m2", "inertia about COM [Ixx Iyy Izz Ixy Iyz Ixz]"),
    ("drive", "gear_ratio", "gear_ratio", (), "1", "gear ratio G (motor:link)"),
    ("drive", "motor_inertia", "motor_inertia", (), "kg.m2", "motor rotor inertia Jm"),
    ("drive", "viscous_friction", "viscous_friction", (), "N.m.s/rad", "motor viscous friction Bm"),
    ("drive", "coulomb_friction_pos", "coulomb_friction_pos", (), "N.m", "Coulomb friction Tc+"),
    ("drive", "coulomb_friction_neg", "coulomb_friction_neg", (), "N.m", "Coulomb friction Tc-"),
    ("electrical", "torque_constant", "torque_constant", (), "N.m/A", "motor torque constant Km"),
    ("electrical", "back_emf_constant", "back_emf_constant", (), "V.s/rad", "back-EMF constant Kb"),
    ("electrical", "resistance", "resistance", (), "Ohm", "armature resistance R"),
    ("electrical", "voltage_limit", "voltage_limit", (), "V", "amplifier voltage limit V_max"),
    ("limits", "q_min_deg", "q_min", (), "rad", "lower joint limit"),
    ("limits", "q_max_deg", "q_max", (), "rad", "upper joint limit"),
)

_BLOCKS = ("kinematics", "links", "drive", "electrical", "limits", "poses")


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """A serial revolute chain with geared permanent-magnet DC motors (SI units, radians).

    Per-joint arrays have length ``n``; ``com`` is (n, 3); ``inertia`` is (n, 6) holding
    [Ixx, Iyy, Izz, Ixy, Iyz, Ixz] about the link's centre of mass, axes parallel to the link frame.
    """

    name: str
    title: str
    convention: str  # "standard" or "modified" DH
    gravity: np.ndarray
    d: np.ndarray
    a: np.ndarray
    alpha: np.ndarray
    offset: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    gear_ratio: np.ndarray
    motor_inertia: np.ndarray
    viscous_friction: np.ndarray
    coulomb_friction_pos: np.ndarray
    coulomb_friction_neg: np.ndarray
    torque_constant: np.ndarray
    back_emf_constant: np.ndarray
    resistance: np.ndarray
    voltage_limit: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    poses: dict[str, np.ndarray] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)
    assumed: dict[str, bool] = field(default_factory=dict)
    origin: str = "<memory>"

    def __post_init__(self) -> None:
        _validate(self)

    # -- derived quantities (paper eq. 13-15) -------------------------------------------------
    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.d.shape[0])

    @property
    def modified_dh(self) -> bool:
        return self.convention == "modified"

    def inertia_matrix(self, j: int) -> np.ndarray:
        """3x3 inertia tensor of link j (0-based) about its COM."""
        ixx, iyy, izz, ixy, iyz, ixz = self.inertia[j]
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])

    @property
    def reflected_motor_inertia(self) -> np.ndarray:
        """Link-side motor inertia G^2 Jm (eq. 13: r^-1 Jm r^-1)."""
        return self.gear_ratio**2 * self.motor_inertia

    @property
    def electrical_damping(self) -> np.ndarray:
        """Link-side damping b = G^2 (Bm + Km Kb / R) (eq. 13) [N.m.s/rad]."""
        return self.gear_ratio**2 * (
            self.viscous_friction + self.torque_constant * self.back_emf_constant / self.resistance
        )

    @property
    def input_gain(self) -> np.ndarray:
        """u = diag(G Km / R) V (eq. 15) [N.m/V]."""
        return self.gear_ratio * self.torque_constant / self.resistance

    def pose(self, name: str) -> np.ndarray:
        """A named pose [rad]; raises KeyError listing the known names."""
        try:
            return self.poses[name].copy()
        except KeyError:
            raise KeyError(
                f"robot {self.name!r} has no pose {name!r}; known poses: {sorted(self.poses)}"
            ) from None

    def replace(self, **changes) -> RobotDescription:
        """A validated copy with some fields changed, e.g. ``robot.replace(back_emf_constant=...)``.

        Scalars given for per-joint fields are broadcast to every joint.
        """
        fixed = {}
        for key, value in changes.items():
            current = getattr(self, key)
            if isinstance(current, np.ndarray):
                value = np.broadcast_to(np.asarray(value, dtype=float), current.shape).copy()
            fixed[key] = value
        return dataclasses.replace(self, **fixed, origin=f"{self.origin} (modified)")

    def joint_values(self) -> dict[str, np.ndarray]:
        """Every per-joint field by attribute name (radians for angles)."""
        return {attr: getattr(self, attr) for _, _, attr, _, _, _ in JOINT_FIELDS}


# -- loading ------------------------------------------------------------------------------------
def list_robots() -> list[str]:
    """Names of the descriptions shipped with the package."""
    folder = resources.files("robotfmu") / "robots"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_robot(name_or_path: str | Path = "puma560") -> RobotDescription:
    """Load a shipped description by name (``"puma560"``, ``"puma560_akb"``, ``"planar2"``)
    or any TOML file by path; validates and raises :class:`RobotDescriptionError`."""
    text_path = Path(name_or_path)
    if text_path.suffix == ".toml" or text_path.exists():
        if not text_path.exists():
            raise RobotDescriptionError(f"robot description file {str(text_path)!r} not found")
        data = text_path.read_bytes()
        origin = str(text_path)
    else:
        resource = resources.files("robotfmu") / "robots" / f"{name_or_path}.toml"
        if not resource.is_file():
            raise RobotDescriptionError(
                f"unknown robot {str(name_or_path)!r}; shipped robots: {list_robots()} "
                "(or give the path of a .toml file)"
            )
        data = resource.read_bytes()
        origin = f"{name_or_path}.toml"
    try:
        table = tomllib.loads(data.decode("utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise RobotDescriptionError(f"{origin}: not valid TOML: {exc}") from exc
    return from_dict(table, origin=origin)


def from_dict(table: dict, origin: str = "<dict>") -> RobotDescription:
    """Build a description from the parsed TOML table (same layout as the files)."""

    def need(block: dict, key: str, where: str):
        if key not in block:
            raise RobotDescriptionError(f"{origin}: missing field '{where}{key}'")
        return block[key]

    for key in ("name", "gravity"):
        need(table, key, "")
    blocks = {}
    for b in _BLOCKS:
        block = need(table, b, "")
        if not isinstance(block, dict):
            raise RobotDescriptionError(f"{origin}: '{b}' must be a table, got {block!r}")
        blocks[b] = block
    convention = need(blocks["kinematics"], "convention", "[kinematics] ")
    if convention not in ("standard", "modified"):
        raise RobotDescriptionError(
            f"{origin}: [kinematics] convention = {convention!r}: must be 'standard' or 'modified'"
        )
    n = _length(need(blocks["kinematics"], "d", "[kinematics] "), origin, "[kinematics] d")
    if n < 1:
        raise RobotDescriptionError(f"{origin}: [kinematics] d is empty: a robot needs a joint")

    values = {}
    for block, key, attr, shape, _, _ in JOINT_FIELDS:
        raw = need(blocks[block], key, f"[{block}] ")
        arr = _array(raw, (n, *shape), origin, f"[{block}] {key}")
        values[attr] = np.deg2rad(arr) if key.endswith("_deg") else arr
    gravity = _array(table["gravity"], (3,), origin, "gravity")

    poses = {}
    for pname, pval in blocks["poses"].items():
        if pname == "source":
            continue
        poses[pname] = np.deg2rad(_array(pval, (n,), origin, f"[poses] {pname}"))
    sources = {b: str(blocks[b].get("source", "")) for b in _BLOCKS}
    for b in _BLOCKS:
        if not sources[b].strip():
            raise RobotDescriptionError(f"{origin}: missing field '[{b}] source' (say where from)")
    assumed = {b: bool(blocks[b].get("assumed", False)) for b in _BLOCKS}
    return RobotDescription(
        name=str(table["name"]),
        title=str(table.get("title", table["name"])),
        convention=convention,
        gravity=gravity,
        poses=poses,
        sources=sources,
        assumed=assumed,
        origin=origin,
        **values,
    )


def _length(raw, origin: str, where: str) -> int:
    if not isinstance(raw, list):
        raise RobotDescriptionError(f"{origin}: {where} must be a list, got {raw!r}")
    return len(raw)


def _array(raw, shape: tuple[int, ...], origin: str, where: str) -> np.ndarray:
    try:
        arr = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise RobotDescriptionError(
            f"{origin}: {where} = {raw!r}: expected numbers of shape {shape}"
        ) from None
    if arr.shape != shape:
        raise RobotDescriptionError(
            f"{origin}: {where} has shape {arr.shape}, expected {shape} (one entry per joint)"
        )
    return arr


# -- validation -----------------------------------------------------------------------------------
def _validate(r: RobotDescription) -> None:
    o = r.origin
    if r.convention not in ("standard", "modified"):
        raise RobotDescriptionError(f"{o}: convention = {r.convention!r}: 'standard' or 'modified'")
    n = r.d.shape[0] if r.d.ndim == 1 else -1
    for block, key, attr, shape, _, _ in JOINT_FIELDS:
        arr = getattr(r, attr)
        if not isinstance(arr, np.ndarray) or arr.shape != (n, *shape):
            raise RobotDescriptionError(
                f"{o}: [{block}] {key} has shape {np.shape(arr)}, expected {(n, *shape)}"
            )
        bad = ~np.isfinite(arr)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise RobotDescriptionError(f"{o}: [{block}] {key}{list(idx)} = {arr[idx]}: not finite")
    if np.shape(r.gravity) != (3,) or not np.all(np.isfinite(r.gravity)):
        raise RobotDescriptionError(f"{o}: gravity = {r.gravity!r}: expected 3 finite numbers")

    def check(block: str, key: str, values: np.ndarray, ok, rule: str) -> None:
        for j, v in enumerate(values):
            if not ok(v):
                raise RobotDescriptionError(
                    f"{o}: [{block}] {key}[{j}] = {float(v)!r} (joint {j + 1}): {rule}"
                )

    check("links", "mass", r.mass, lambda v: v >= 0, "a mass must be >= 0")
    check("drive", "gear_ratio", r.gear_ratio, lambda v: v != 0, "a gear ratio must not be zero")
    check("drive", "motor_inertia", r.motor_inertia, lambda v: v >= 0, "must be >= 0")
    check("drive", "viscous_friction", r.viscous_friction, lambda v: v >= 0, "must be >= 0")
    check("drive", "coulomb_friction_pos", r.coulomb_friction_pos, lambda v: v >= 0, "must be >= 0")
    check("drive", "coulomb_friction_neg", r.coulomb_friction_neg, lambda v: v <= 0, "must be <= 0")
    check("electrical", "torque_constant", r.torque_constant, lambda v: v > 0, "must be > 0")
    check("electrical", "back_emf_constant", r.back_emf_constant, lambda v: v >= 0, "must be >= 0")
    check("electrical", "resistance", r.resistance, lambda v: v > 0, "a resistance must be > 0")
    check("electrical", "voltage_limit", r.voltage_limit, lambda v: v > 0, "must be > 0")
    for j in range(n):
        if r.q_min[j] >= r.q_max[j]:
            raise RobotDescriptionError(
                f"{o}: [limits] joint {j + 1}: q_min = {math.degrees(r.q_min[j])} deg must be "
                f"below q_max = {math.degrees(r.q_max[j])} deg"
            )
        eig = np.linalg.eigvalsh(r.inertia_matrix(j))
        scale = max(1.0, float(np.max(np.abs(r.inertia[j]))))
        if eig.min() < -1e-12 * scale:
            raise RobotDescriptionError(
                f"{o}: [links] inertia[{j}] = {r.inertia[j].tolist()} (link {j + 1}) is not"
                f" positive (semi-)definite: eigenvalues {np.round(eig, 9).tolist()}"
            )
