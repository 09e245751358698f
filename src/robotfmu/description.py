"""Robot descriptions: the single source of truth for every robot and motor parameter.

A description is a TOML file (``robotfmu/robots/<name>.toml``) with the blocks
``[kinematics]``, ``[links]`` (mass, centre of mass, inertia about the COM), ``[drive]`` (gear
ratio G, motor inertia Jm, viscous friction Bm, Coulomb friction Tc), ``[electrical]`` (torque
constant Km, back-EMF constant Kb, armature resistance R, amplifier voltage limit V_max),
``[limits]`` and ``[poses]``. Each block carries a ``source`` note; a block whose numbers are
assumptions says ``assumed = true``.

``[kinematics]`` is written in one of three conventions (:mod:`robotfmu.joint_model`):

* ``convention = "general"``: per joint ``xyz`` [m] and ``rpy`` [rad] (the placement in the
  parent link's frame, a URDF ``<origin>``), ``axis`` (unit, in the joint frame), optional
  ``type`` ("revolute", "continuous") and ``joint_names``, and an optional fixed tool frame
  ``tool_xyz``/``tool_rpy`` on the last link; ``[links]`` COM and inertia in the link frames;
* ``convention = "standard"`` or ``"modified"``: DH rows ``d``, ``a``, ``alpha_deg``,
  ``offset_deg`` (modified: row j holds a_{j-1}, alpha_{j-1}), COM and inertia in DH frame j.
  They are converted into the general form when the file is loaded.

Top level: ``name``, ``title``, ``gravity`` (base frame), optional ``start_pose`` (the name of a
pose in ``[poses]``: where the paper's scenario starts; default ``qz``, or all zeros), optional
``source_file`` (what the description was converted from). ``[limits]``: ``q_min_deg``,
``q_max_deg`` (``-inf``/``inf`` allowed for continuous joints), optional ``qd_max`` [rad/s] and
``tau_max`` [N.m]. ``[links]``: every inertia positive semi-definite and, on loading, for a link
with mass, its principal moments within the triangle inequality
(:func:`robotfmu.joint_model.inertia_problem`) unless the link is listed in
``triangle_inequality_exempt`` (1-based; published numbers kept).

The same object feeds the numpy reference model (:mod:`robotfmu.dynamics`), the design toolkit
and the FMU builder (generated C header and modelDescription start values).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from robotfmu.joint_model import (
    JOINT_TYPES,
    dh_to_general,
    inertia_problem,
    inertia_tensor,
    transform,
)
from robotfmu.joint_model import rpy_to_matrix as _rpy_to_matrix

__all__ = [
    "RobotDescription",
    "RobotDescriptionError",
    "DHTable",
    "JOINT_FIELDS",
    "DH_FIELDS",
    "list_robots",
    "load_robot",
    "from_dict",
    "require_robot",
]


class RobotDescriptionError(ValueError):
    """A robot description file (or an override) is missing a field or holds a bad value."""


# (block, key in the TOML file, attribute, shape per joint, unit, description) of every per-joint
# field of the model (the general form). Angles in degrees in the file where the key ends in
# _deg, radians on the object. The [kinematics] keys are those of the general convention.
JOINT_FIELDS: tuple[tuple[str, str, str, tuple[int, ...], str, str], ...] = (
    ("kinematics", "xyz", "joint_xyz", (3,), "m", "joint placement: origin in the parent frame"),
    ("kinematics", "rpy", "joint_rpy", (3,), "rad", "joint placement: roll-pitch-yaw"),
    ("kinematics", "axis", "joint_axis", (3,), "1", "joint axis (unit) in the joint frame"),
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
    ("limits", "qd_max", "qd_max", (), "rad/s", "joint velocity limit (inf: none given)"),
    ("limits", "tau_max", "tau_max", (), "N.m", "joint effort limit (inf: none given)"),
)
#: the DH keys of [kinematics] (conventions "standard" and "modified"), attribute of DHTable
DH_FIELDS: tuple[tuple[str, str, str], ...] = (
    ("d", "d", "m"),
    ("a", "a", "m"),
    ("alpha_deg", "alpha", "rad"),
    ("offset_deg", "offset", "rad"),
)
_OPTIONAL = {"qd_max": math.inf, "tau_max": math.inf}  # per-joint fields with a default
_BLOCKS = ("kinematics", "links", "drive", "electrical", "limits", "poses")
_KINEMATIC_ATTRS = {"joint_xyz", "joint_rpy", "joint_axis", "com", "inertia"}
#: the per-joint number fields a ``replace`` checks alone (the limits take part in checks of
#: other fields and the poses: a change of them is checked in full)
_NUMBER_ATTRS = frozenset(
    attr for *_, attr, _, _, _ in JOINT_FIELDS if attr not in {"q_min", "q_max"}
)
CONVENTIONS = ("general", "standard", "modified")


@dataclass(frozen=True)
class DHTable:
    """The DH rows a description was written in (radians); kept for the record and for the DH
    link frames of :func:`robotfmu.dynamics.link_transforms`."""

    convention: str  # "standard" or "modified"
    d: np.ndarray
    a: np.ndarray
    alpha: np.ndarray
    offset: np.ndarray


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """A serial revolute chain with geared permanent-magnet DC motors (SI units, radians).

    Per-joint arrays have length ``n``. The kinematics are in the general joint form
    (:mod:`robotfmu.joint_model`): ``joint_xyz``, ``joint_rpy``, ``joint_axis`` (n, 3); ``com`` is
    (n, 3) and ``inertia`` (n, 6) [Ixx, Iyy, Izz, Ixy, Iyz, Ixz] about the link's centre of mass,
    both in link j's frame (the joint frame after its motion). ``frame_offsets`` (n, 4, 4): the
    fixed transform from link j's frame to the frame the description names link j's frame (the
    DH frame of a standard-DH description, else identity); ``tool`` (4, 4): the tool frame on
    the last named frame.
    """

    name: str
    title: str
    convention: str  # how the file wrote the kinematics: "general", "standard", "modified"
    gravity: np.ndarray
    joint_xyz: np.ndarray
    joint_rpy: np.ndarray
    joint_axis: np.ndarray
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
    qd_max: np.ndarray
    tau_max: np.ndarray
    joint_type: tuple[str, ...] = ()
    joint_names: tuple[str, ...] = ()
    tool: np.ndarray = field(default_factory=lambda: np.eye(4))
    frame_offsets: np.ndarray | None = None
    dh: DHTable | None = None
    poses: dict[str, np.ndarray] = field(default_factory=dict)
    start_pose: str = "qz"
    sources: dict[str, str] = field(default_factory=dict)
    assumed: dict[str, bool] = field(default_factory=dict)
    source_file: str = ""
    #: links (1-based) whose published inertia breaks the triangle inequality, kept as published
    triangle_exempt: tuple[int, ...] = ()
    origin: str = "<memory>"

    def __post_init__(self) -> None:
        self._fill_defaults()
        _validate(self)

    def _fill_defaults(self) -> None:
        """The joint types, names and frame offsets a description was given without."""
        n = int(np.shape(self.joint_xyz)[0]) if np.ndim(self.joint_xyz) == 2 else 0
        if not self.joint_type:
            object.__setattr__(self, "joint_type", ("revolute",) * n)
        if not self.joint_names:
            object.__setattr__(self, "joint_names", tuple(f"joint{j + 1}" for j in range(n)))
        if self.frame_offsets is None:
            object.__setattr__(self, "frame_offsets", np.tile(np.eye(4), (n, 1, 1)))

    # -- derived quantities (paper eq. 13-15) -------------------------------------------------
    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.joint_xyz.shape[0])

    @property
    def modified_dh(self) -> bool:
        """True if the description was written as a modified-DH table."""
        return self.convention == "modified"

    def inertia_matrix(self, j: int) -> np.ndarray:
        """3x3 inertia tensor of link j (0-based) about its COM, link-frame axes."""
        return inertia_tensor(self.inertia[j])

    def placement(self, j: int) -> np.ndarray:
        """Fixed 4x4 placement of joint j (0-based) in the parent link's frame."""
        return transform(self.joint_xyz[j], _rpy_to_matrix(self.joint_rpy[j]))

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

    @property
    def q_start(self) -> np.ndarray:
        """The start pose [rad] (``start_pose``): where the paper's scenario begins."""
        return self.pose(self.start_pose)

    def sampling_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Finite (lower, upper) bounds [rad] to draw poses from: the joint limits, with
        [-pi, pi] for a joint without limits (its dynamics are 2 pi-periodic)."""
        unbounded = ~(np.isfinite(self.q_min) & np.isfinite(self.q_max))
        return np.where(unbounded, -np.pi, self.q_min), np.where(unbounded, np.pi, self.q_max)

    def pose(self, name: str) -> np.ndarray:
        """A named pose [rad]; raises KeyError listing the known names."""
        if name == "qz" and "qz" not in self.poses:
            return np.zeros(self.n)
        try:
            return self.poses[name].copy()
        except KeyError:
            raise KeyError(
                f"robot {self.name!r} has no pose {name!r}; known poses: {sorted(self.poses)}"
            ) from None

    def replace(self, **changes) -> RobotDescription:
        """A validated copy with some fields changed, e.g. ``robot.replace(back_emf_constant=...)``.

        Scalars given for per-joint fields are broadcast to every joint. Changing a kinematic
        or inertial field (joint_xyz, joint_rpy, joint_axis, com, inertia) makes the copy a
        general-form description (its DH rows no longer describe it).

        A copy that changes only per-joint number fields (mass, inertia, Km, R, ...; not the
        joint limits) is checked for those fields (and, failing that, in full, so a bad value
        is named as always); the fields it shares with this validated description are not
        checked again (a study makes such a copy per run).
        """
        if "convention" in changes or any(k in changes for k in ("d", "a", "alpha", "offset")):
            raise RobotDescriptionError(
                "DH rows are converted into the general form when a description is loaded: "
                "change joint_xyz, joint_rpy, joint_axis (and com, inertia), or build a new "
                "description with robotfmu.description.from_dict"
            )
        fixed = {}
        for key, value in changes.items():
            current = getattr(self, key)
            if isinstance(current, np.ndarray) and key != "tool":
                value = np.broadcast_to(np.asarray(value, dtype=float), current.shape).copy()
            fixed[key] = value
        if _KINEMATIC_ATTRS & set(changes) and self.dh is not None:
            fixed.update(convention="general", dh=None, frame_offsets=None)
        origin = f"{self.origin} (modified)"
        if not changes or not set(changes) <= _NUMBER_ATTRS:
            return dataclasses.replace(self, **fixed, origin=origin)
        new = copy.copy(self)  # shares the unchanged fields, as dataclasses.replace does
        for key, value in fixed.items():
            object.__setattr__(new, key, value)
        object.__setattr__(new, "origin", origin)
        new._fill_defaults()
        if not _passes(new, frozenset(changes)):
            _validate(new)
        return new

    def scaled(self, **factors) -> RobotDescription:
        """A validated copy with per-joint number fields multiplied by positive factors, e.g.
        ``robot.scaled(mass=s, inertia=s, resistance=1.1)``: a factor is a scalar or one per
        joint (an inertia row's six entries take its joint's factor); the products are the
        ones ``replace(mass=robot.mass * s, ...)`` makes, bit for bit.

        A finite factor >= 0 keeps the inertias' positive semi-definiteness and every sign rule
        but "> 0" and "not zero", so the copy is checked for what scaling can still break: those
        rules (a factor 0, a product that underflows), a finite value turned infinite or NaN
        (overflow, 0 x inf); failing that, in full (:meth:`replace`, which names the bad value).
        A factor that is not finite and >= 0 is a RobotDescriptionError naming the field and
        the factor.
        """
        n = self.n
        factor = {}
        for key, f in factors.items():
            if key not in _SCALABLE:
                raise RobotDescriptionError(
                    f"{self.origin}: scaled({key}=...): not a field a factor scales; one of "
                    f"{sorted(_SCALABLE)} (others: replace)"
                )
            factor[key] = np.asarray(f, dtype=float)
        every = np.concatenate([s.ravel() for s in factor.values()]) if factor else np.zeros(0)
        if not (np.isfinite(every).all() and (every >= 0).all()) or any(
            s.shape not in ((), (n,)) for s in factor.values()
        ):
            key, f = next(
                (k, factors[k])
                for k, s in factor.items()
                if s.shape not in ((), (n,)) or not (np.isfinite(s).all() and (s >= 0).all())
            )
            raise RobotDescriptionError(
                f"{self.origin}: scaled({key}={f!r}): a factor must be finite and >= 0, "
                f"a scalar or one per joint ({n})"
            )
        values = {}
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            for key, s in factor.items():
                current = getattr(self, key)
                values[key] = current * (s[:, None] if s.ndim and current.ndim == 2 else s)
        if values and not _scaled_passes(self, values):
            for key, value in values.items():
                j = np.flatnonzero(
                    np.isnan(value).any(axis=-1) if value.ndim == 2 else np.isnan(value)
                )
                if j.size:
                    raise RobotDescriptionError(
                        f"{self.origin}: scaled({key}={factors[key]!r}): joint {j[0] + 1}: "
                        f"{key} = {float(getattr(self, key)[j[0]])} times 0 is undefined"
                    )
            return self.replace(**values)  # names the bad value
        new = copy.copy(self)
        for key, value in values.items():
            object.__setattr__(new, key, value)
        object.__setattr__(new, "origin", f"{self.origin} (modified)")
        return new

    def joint_values(self) -> dict[str, np.ndarray]:
        """Every per-joint field by attribute name (radians for angles)."""
        return {attr: getattr(self, attr) for _, _, attr, _, _, _ in JOINT_FIELDS}


# -- loading ------------------------------------------------------------------------------------
def require_robot(robot) -> RobotDescription:
    """``robot`` itself if it is a :class:`RobotDescription`, else a TypeError saying what to
    pass."""
    if not isinstance(robot, RobotDescription):
        raise TypeError(
            "robot must be a RobotDescription (use robotfmu.load_robot), "
            f"got {type(robot).__name__}"
        )
    return robot


def list_robots() -> list[str]:
    """Names of the descriptions shipped with the package."""
    folder = resources.files("robotfmu") / "robots"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_robot(name_or_path: str | Path = "puma560") -> RobotDescription:
    """Load a shipped description by name (``"puma560"``, ``"puma560_akb"``, ``"planar2"``,
    ``"ur5"``, ``"panda"``) or any TOML file by path; validates and raises
    :class:`RobotDescriptionError`."""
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
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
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
    kin = blocks["kinematics"]
    convention = need(kin, "convention", "[kinematics] ")
    if convention not in CONVENTIONS:
        raise RobotDescriptionError(
            f"{origin}: [kinematics] convention = {convention!r}: must be one of {CONVENTIONS}"
        )
    first = "xyz" if convention == "general" else "d"
    n = _length(need(kin, first, "[kinematics] "), origin, f"[kinematics] {first}")
    if n < 1:
        raise RobotDescriptionError(
            f"{origin}: [kinematics] {first} is empty: a robot needs a joint"
        )

    values: dict = {}
    for block, key, attr, shape, _, _ in JOINT_FIELDS:
        if block == "kinematics" and convention != "general":
            continue
        if key not in blocks[block] and key in _OPTIONAL:
            values[attr] = np.full((n, *shape), _OPTIONAL[key])
            continue
        raw = need(blocks[block], key, f"[{block}] ")
        arr = _array(raw, (n, *shape), origin, f"[{block}] {key}")
        values[attr] = np.deg2rad(arr) if key.endswith("_deg") else arr
    dh = None
    if convention != "general":
        rows = {}
        for key, attr, _ in DH_FIELDS:
            arr = _array(need(kin, key, "[kinematics] "), (n,), origin, f"[kinematics] {key}")
            rows[attr] = np.deg2rad(arr) if key.endswith("_deg") else arr
        for key, arr in rows.items():
            _finite(arr, origin, f"[kinematics] {key}")
        _finite(values["com"], origin, "[links] com")
        _finite(values["inertia"], origin, "[links] inertia")
        dh = DHTable(convention=convention, **rows)
        general = dh_to_general(convention, **rows, com=values["com"], inertia=values["inertia"])
        values.update(general)
    joint_type = _strings(kin.get("type", ["revolute"] * n), n, origin, "[kinematics] type")
    joint_names = _strings(
        kin.get("joint_names", [f"joint{j + 1}" for j in range(n)]),
        n,
        origin,
        "[kinematics] joint_names",
    )
    tool = np.eye(4)
    if "tool_xyz" in kin or "tool_rpy" in kin:
        if convention != "general":
            raise RobotDescriptionError(
                f"{origin}: [kinematics] tool_xyz/tool_rpy: a tool frame is part of the general "
                "form only (a DH table ends in its last frame)"
            )
        txyz = _array(kin.get("tool_xyz", [0.0] * 3), (3,), origin, "[kinematics] tool_xyz")
        trpy = _array(kin.get("tool_rpy", [0.0] * 3), (3,), origin, "[kinematics] tool_rpy")
        _finite(np.concatenate([txyz, trpy]), origin, "[kinematics] tool_xyz/tool_rpy")
        tool = transform(txyz, _rpy_to_matrix(trpy))
    gravity = _array(table["gravity"], (3,), origin, "gravity")

    poses = {}
    for pname, pval in blocks["poses"].items():
        if pname == "source":
            continue
        poses[pname] = np.deg2rad(_array(pval, (n,), origin, f"[poses] {pname}"))
    start_pose = table.get("start_pose", "qz")
    if not isinstance(start_pose, str):
        raise RobotDescriptionError(f"{origin}: start_pose = {start_pose!r}: give a pose name")
    sources = {b: str(blocks[b].get("source", "")) for b in _BLOCKS}
    for b in _BLOCKS:
        if not sources[b].strip():
            raise RobotDescriptionError(f"{origin}: missing field '[{b}] source' (say where from)")
    assumed = {b: bool(blocks[b].get("assumed", False)) for b in _BLOCKS}
    exempt = blocks["links"].get("triangle_inequality_exempt", [])
    if not isinstance(exempt, list) or not all(isinstance(k, int) for k in exempt):
        raise RobotDescriptionError(f"{origin}: [links] triangle_inequality_exempt = {exempt!r}: "
                                    "expected a list of link numbers (1-based)")  # fmt: skip
    robot = RobotDescription(
        name=str(table["name"]),
        title=str(table.get("title", table["name"])),
        convention=convention,
        gravity=gravity,
        joint_type=joint_type,
        joint_names=joint_names,
        tool=tool,
        dh=dh,
        poses=poses,
        start_pose=start_pose,
        sources=sources,
        assumed=assumed,
        source_file=str(table.get("source_file", "")),
        triangle_exempt=tuple(exempt),
        origin=origin,
        **values,
    )
    _check_bodies(robot)
    return robot


def _length(raw, origin: str, where: str) -> int:
    if not isinstance(raw, list):
        raise RobotDescriptionError(f"{origin}: {where} must be a list, got {raw!r}")
    return len(raw)


def _strings(raw, n: int, origin: str, where: str) -> tuple[str, ...]:
    if not isinstance(raw, list) or len(raw) != n or not all(isinstance(s, str) for s in raw):
        raise RobotDescriptionError(f"{origin}: {where} = {raw!r}: expected {n} strings")
    return tuple(raw)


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


def _finite(arr: np.ndarray, origin: str, where: str) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise RobotDescriptionError(f"{origin}: {where}{list(idx)} = {arr[idx]}: not finite")


# -- validation -----------------------------------------------------------------------------------
def _check_bodies(r: RobotDescription) -> None:
    """A file's links with mass must be rigid bodies: principal moments within the triangle
    inequality (checked on loading; a description changed by ``replace`` is checked only for a
    positive semi-definite inertia), unless listed in ``triangle_inequality_exempt``."""
    bad = [k for k in r.triangle_exempt if not 1 <= k <= r.n]
    if bad:
        raise RobotDescriptionError(
            f"{r.origin}: [links] triangle_inequality_exempt = {list(r.triangle_exempt)}: link "
            f"numbers are 1..{r.n} (1-based, as in the messages)"
        )
    for j in range(r.n):
        if j + 1 in r.triangle_exempt:
            continue
        problem = inertia_problem(r.inertia_matrix(j), r.mass[j])
        if problem:
            raise RobotDescriptionError(
                f"{r.origin}: [links] inertia[{j}] = {r.inertia[j].tolist()} (link {j + 1}) "
                f"{problem}; if these are the published numbers, keep them by listing the link "
                f"in [links] triangle_inequality_exempt = [{j + 1}]"
            )


#: the per-joint sign rules (block, key, attribute, test of a value or an array, rule), checked
#: in this order by :func:`_each_field` (naming the first bad value) and :func:`_passes` (at once)
_SIGN_RULES = (
    ("links", "mass", "mass", lambda v: v >= 0, "a mass must be >= 0"),
    ("drive", "gear_ratio", "gear_ratio", lambda v: v != 0, "a gear ratio must not be zero"),
    ("drive", "motor_inertia", "motor_inertia", lambda v: v >= 0, "must be >= 0"),
    ("drive", "viscous_friction", "viscous_friction", lambda v: v >= 0, "must be >= 0"),
    ("drive", "coulomb_friction_pos", "coulomb_friction_pos", lambda v: v >= 0, "must be >= 0"),
    ("drive", "coulomb_friction_neg", "coulomb_friction_neg", lambda v: v <= 0, "must be <= 0"),
    ("electrical", "torque_constant", "torque_constant", lambda v: v > 0, "must be > 0"),
    ("electrical", "back_emf_constant", "back_emf_constant", lambda v: v >= 0, "must be >= 0"),
    ("electrical", "resistance", "resistance", lambda v: v > 0, "a resistance must be > 0"),
    ("electrical", "voltage_limit", "voltage_limit", lambda v: v > 0, "must be > 0"),
    ("limits", "qd_max", "qd_max", lambda v: v > 0, "a velocity limit must be > 0"),
    ("limits", "tau_max", "tau_max", lambda v: v > 0, "an effort limit must be > 0"),
)
#: per-joint fields that may be +-inf (never NaN); every other one must be finite
_MAY_BE_INFINITE = frozenset({"q_min", "q_max", "qd_max", "tau_max"})


def _passes(r: RobotDescription, only: frozenset[str] | None = None) -> bool:
    """Whether every check of :func:`_each_field` passes, vectorized over the joints (a copy
    made by ``replace`` per study run is checked in microseconds). Conservative: near a
    tolerance it says False, and :func:`_each_field` decides (and names the value). ``only``:
    just the checks of these per-joint fields (of a copy whose other fields passed)."""

    def wanted(attr: str) -> bool:
        return only is None or attr in only

    try:
        if r.convention not in CONVENTIONS:
            return False
        n = r.joint_xyz.shape[0] if np.ndim(r.joint_xyz) == 2 else -1
        finite, no_nan = [], []
        for _, _, attr, shape, _, _ in JOINT_FIELDS if only is None else _fields_of(only):
            arr = getattr(r, attr)
            if not isinstance(arr, np.ndarray) or arr.shape != (n, *shape):
                return False
            (no_nan if attr in _MAY_BE_INFINITE else finite).append(arr.ravel())
        if finite and not np.isfinite(np.concatenate(finite)).all():
            return False
        if no_nan and np.isnan(np.concatenate(no_nan)).any():
            return False
        if np.shape(r.frame_offsets) != (n, 4, 4):
            return False
        if only is None:
            if np.shape(r.gravity) != (3,) or not np.all(np.isfinite(r.gravity)):
                return False
            if len(r.joint_type) != n or len(r.joint_names) != n:
                return False
            if any(t not in JOINT_TYPES for t in r.joint_type):
                return False
            if np.shape(r.tool) != (4, 4) or not np.all(np.isfinite(r.tool)):
                return False
        if n and wanted("joint_axis"):
            if np.max(np.abs(np.sqrt(np.sum(r.joint_axis**2, axis=1)) - 1.0)) > 5e-10:
                return False
        if not all(np.all(ok(getattr(r, attr))) for _, _, attr, ok, _ in _SIGN_RULES
                   if wanted(attr)):  # fmt: skip
            return False
        if only is None:
            bounded = np.array([t == "revolute" for t in r.joint_type], dtype=bool)
            if np.any(bounded & ~(np.isfinite(r.q_min) & np.isfinite(r.q_max))):
                return False
            if np.any(r.q_min >= r.q_max):
                return False
        if n and wanted("inertia"):
            i = r.inertia
            J = np.stack(
                [i[:, [0, 3, 5]], i[:, [3, 1, 4]], i[:, [5, 4, 2]]], axis=1
            )  # the tensors of inertia_tensor, joint by joint
            eig = np.linalg.eigvalsh(J)
            tol = 1e-12 * np.maximum(1.0, np.max(np.abs(J), axis=(1, 2)))
            if np.any(eig[:, 0] < -0.5 * tol):
                return False
    except (TypeError, ValueError, AttributeError, IndexError):
        return False
    return True


#: the fields :meth:`RobotDescription.scaled` scales: the inertias and every per-joint number
#: with a sign rule (:data:`_SIGN_RULES`; a factor >= 0 keeps the kinematics, the inertias'
#: definiteness and every rule but the strict ones)
_SCALABLE = frozenset({"inertia", *(attr for _, _, attr, _, _ in _SIGN_RULES)})
#: ... the strict ones ("> 0", "not zero": the rules 0 breaks)
_STRICT = frozenset(attr for _, _, attr, ok, _ in _SIGN_RULES if not ok(0.0))


def _scaled_passes(r: RobotDescription, values: dict[str, np.ndarray]) -> bool:
    """Whether the fields ``values`` of validated ``r``, scaled by factors >= 0, pass what
    scaling can break, all fields at once: no NaN (0 x inf), no finite value turned infinite
    (overflow), and the strict sign rules (:data:`_STRICT`: a factor 0, a product that
    underflows to 0); the others ("<= 0", ">= 0") hold for any factor >= 0."""
    new = np.concatenate([v.ravel() for v in values.values()])
    old = np.concatenate([getattr(r, k).ravel() for k in values])
    if np.isnan(new).any() or np.count_nonzero(np.isfinite(new)) != np.count_nonzero(
        np.isfinite(old)
    ):
        return False
    strict = [v.ravel() for k, v in values.items() if k in _STRICT]
    return not strict or bool(np.all(np.concatenate(strict) != 0))


@functools.cache
def _fields_of(attrs: frozenset[str]) -> tuple[tuple, ...]:
    """The rows of :data:`JOINT_FIELDS` of these attributes."""
    return tuple(row for row in JOINT_FIELDS if row[2] in attrs)


def _validate(r: RobotDescription) -> None:
    if not _passes(r):
        _each_field(r)
    _poses(r)


def _each_field(r: RobotDescription) -> None:
    """The per-field checks, value by value: raises naming the first bad one."""
    o = r.origin
    if r.convention not in CONVENTIONS:
        raise RobotDescriptionError(f"{o}: convention = {r.convention!r}: one of {CONVENTIONS}")
    n = r.joint_xyz.shape[0] if np.ndim(r.joint_xyz) == 2 else -1
    for block, key, attr, shape, _, _ in JOINT_FIELDS:
        arr = getattr(r, attr)
        if not isinstance(arr, np.ndarray) or arr.shape != (n, *shape):
            raise RobotDescriptionError(
                f"{o}: [{block}] {key} has shape {np.shape(arr)}, expected {(n, *shape)}"
            )
        bad = np.isnan(arr) if attr in _MAY_BE_INFINITE else ~np.isfinite(arr)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise RobotDescriptionError(f"{o}: [{block}] {key}{list(idx)} = {arr[idx]}: not finite")
    if np.shape(r.gravity) != (3,) or not np.all(np.isfinite(r.gravity)):
        raise RobotDescriptionError(f"{o}: gravity = {r.gravity!r}: expected 3 finite numbers")
    if len(r.joint_type) != n or len(r.joint_names) != n:
        raise RobotDescriptionError(f"{o}: [kinematics] type / joint_names: expected {n} entries")
    for j, t in enumerate(r.joint_type):
        if t == "prismatic":
            raise RobotDescriptionError(
                f"{o}: [kinematics] type[{j}] = 'prismatic' (joint {j + 1}, "
                f"{r.joint_names[j]!r}): prismatic joints are not supported -- the drive model "
                "(gear ratio motor:link in rad/rad, encoder counts per revolution), the FMU "
                "variables (rad, rad/s) and the scenario are rotary; only revolute and continuous"
            )
        if t not in JOINT_TYPES:
            raise RobotDescriptionError(
                f"{o}: [kinematics] type[{j}] = {t!r} (joint {j + 1}): must be one of {JOINT_TYPES}"
            )
    if np.shape(r.tool) != (4, 4) or not np.all(np.isfinite(r.tool)):
        raise RobotDescriptionError(f"{o}: tool = {r.tool!r}: expected a finite 4x4 transform")
    if np.shape(r.frame_offsets) != (n, 4, 4):
        raise RobotDescriptionError(f"{o}: frame_offsets: expected shape {(n, 4, 4)}")

    def check(block: str, key: str, values: np.ndarray, ok, rule: str) -> None:
        for j, v in enumerate(values):
            if not ok(v):
                raise RobotDescriptionError(
                    f"{o}: [{block}] {key}[{j}] = {float(v)!r} (joint {j + 1}): {rule}"
                )

    for j in range(n):
        norm = float(np.linalg.norm(r.joint_axis[j]))
        if abs(norm - 1.0) > 1e-9:
            raise RobotDescriptionError(
                f"{o}: [kinematics] axis[{j}] = {r.joint_axis[j].tolist()} (joint {j + 1}): "
                f"must be a unit vector (norm {norm:.6g})"
            )
    for block, key, attr, ok, rule in _SIGN_RULES:
        check(block, key, getattr(r, attr), ok, rule)
    for j in range(n):
        if r.joint_type[j] == "revolute" and not (
            np.isfinite(r.q_min[j]) and np.isfinite(r.q_max[j])
        ):
            raise RobotDescriptionError(
                f"{o}: [limits] joint {j + 1} ({r.joint_names[j]!r}) is revolute: its limits "
                "must be finite (a joint without limits is type 'continuous')"
            )
        if r.q_min[j] >= r.q_max[j]:
            raise RobotDescriptionError(
                f"{o}: [limits] joint {j + 1}: q_min = {math.degrees(r.q_min[j])} deg must be "
                f"below q_max = {math.degrees(r.q_max[j])} deg"
            )
    for j in range(n):
        problem = inertia_problem(r.inertia_matrix(j), 0.0)  # positive semi-definite
        if problem:
            raise RobotDescriptionError(
                f"{o}: [links] inertia[{j}] = {r.inertia[j].tolist()} (link {j + 1}) {problem}"
            )


def _poses(r: RobotDescription) -> None:
    """The named poses and the start pose: finite, n angles, within the limits."""
    o, n = r.origin, r.n
    for pname, q in r.poses.items():
        if np.shape(q) != (n,) or not np.all(np.isfinite(q)):
            raise RobotDescriptionError(f"{o}: [poses] {pname}: expected {n} finite angles")
    if r.start_pose != "qz" and r.start_pose not in r.poses:
        raise RobotDescriptionError(
            f"{o}: start_pose = {r.start_pose!r}: no such pose in [poses] "
            f"(known: {sorted(r.poses)})"
        )
    q0 = r.q_start
    outside = np.flatnonzero((q0 < r.q_min - 1e-12) | (q0 > r.q_max + 1e-12))
    if outside.size:
        j = int(outside[0])
        raise RobotDescriptionError(
            f"{o}: start pose {r.start_pose!r}: joint {j + 1} ({r.joint_names[j]!r}) at "
            f"{math.degrees(q0[j]):.6g} deg is outside its limits [{math.degrees(r.q_min[j]):.6g},"
            f" {math.degrees(r.q_max[j]):.6g}] deg: set start_pose to a pose within the limits"
        )
