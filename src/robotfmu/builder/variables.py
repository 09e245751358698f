"""FMU variable tables: one list of :class:`Variable` per FMU generates the FMI 2.0 and FMI 3.0
modelDescription.xml and the C value-reference header (``fmu_vars.h``/``fmu_vars.c``).

Value references are the positions in the table; vr 0 is always the independent variable
``time``. Per-joint families (``V1`` ... ``V6``) are contiguous, so C code addresses them as
``VR_V(j) == VR_V1 + j``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

__all__ = [
    "Variable",
    "TYPES",
    "CAUSALITIES",
    "VARIABILITIES",
    "time_variable",
    "joint_family",
    "check_table",
    "families",
    "with_changes",
]

TYPES = ("Float64", "Int32", "Boolean", "Clock")
CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local", "independent")
VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")
_C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Variable:
    """One scalar FMU variable.

    ``start`` is in SI units (radians). ``depends_on`` (outputs only) names the inputs an output
    depends on directly at a communication point (direct feedthrough) -- ``()`` for none,
    ``None`` for "all". ``initial_depends_on`` (outputs that are initial unknowns) names the
    knowns its value in Initialization Mode depends on: inputs and parameters -- ``()`` for
    none, ``None`` for "all knowns" (then no ``dependencies`` attribute is written). For a clock
    (type ``"Clock"``), ``interval_parameter`` names the Float64 parameter holding its period,
    whose start value is the clock's ``intervalDecimal``. ``items`` (Int32 only) names the
    values 0, 1, ... (written as an annotation of the variable; robotfmu's APIs accept the
    names, other importers the numbers).
    """

    name: str
    type: str = "Float64"
    causality: str = "local"
    variability: str = "continuous"
    start: float | int | bool | None = None
    min: float | None = None
    max: float | None = None
    unit: str | None = None
    description: str = ""
    clocked: bool = False
    family: str | None = None
    joint: int | None = None  # 0-based joint index within the family
    depends_on: tuple[str, ...] | None = ()
    initial_depends_on: tuple[str, ...] | None = None
    interval_parameter: str | None = None
    items: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if not _C_IDENT.match(self.name):
            raise ValueError(f"variable name {self.name!r} is not a valid C identifier")
        if self.type not in TYPES:
            raise ValueError(f"variable {self.name!r}: type {self.type!r} not in {TYPES}")
        if self.causality not in CAUSALITIES:
            raise ValueError(f"variable {self.name!r}: causality {self.causality!r}")
        if self.variability not in VARIABILITIES:
            raise ValueError(f"variable {self.name!r}: variability {self.variability!r}")
        if self.type != "Float64" and self.variability == "continuous":
            raise ValueError(f"variable {self.name!r}: a {self.type} cannot be continuous")
        if self.start is not None and self.type == "Float64":
            if not math.isfinite(float(self.start)):
                raise ValueError(f"variable {self.name!r}: start = {self.start!r} not finite")
        if self.items is not None:
            if self.type != "Int32" or len(set(self.items)) != len(self.items):
                raise ValueError(f"variable {self.name!r}: items need an Int32 and unique names")
            if not all(_C_IDENT.match(x) for x in self.items):
                raise ValueError(f"variable {self.name!r}: item names must be identifiers")
        if self.start is not None and self.type == "Float64":
            s = float(self.start)
            if self.min is not None and s < self.min:
                raise ValueError(f"variable {self.name!r}: start {s!r} below min {self.min!r}")
            if self.max is not None and s > self.max:
                raise ValueError(f"variable {self.name!r}: start {s!r} above max {self.max!r}")

    @property
    def has_start(self) -> bool:
        """Parameters and inputs carry a start value; outputs are calculated."""
        return self.causality in ("parameter", "input") and self.type != "Clock"


def time_variable() -> Variable:
    """The independent variable (value reference 0)."""
    return Variable(
        "time",
        causality="independent",
        variability="continuous",
        unit="s",
        description="simulation time",
    )


def joint_family(prefix: str, values: Sequence[float] | int, **kwargs) -> list[Variable]:
    """Variables ``prefix1`` ... ``prefixN`` (joints numbered from 1), one per value.

    ``values`` gives the start value per joint, or is the number of joints (no start values).
    ``kwargs`` are passed to :class:`Variable`; ``description`` may hold ``{j}`` (1-based).
    """
    if isinstance(values, int):
        starts: list = [None] * values
    else:
        starts = [_py(v) for v in values]
    desc = kwargs.pop("description", "")
    return [
        Variable(
            f"{prefix}{j + 1}",
            start=start,
            family=prefix,
            joint=j,
            description=desc.format(j=j + 1),
            **kwargs,
        )
        for j, start in enumerate(starts)
    ]


def _py(v):
    """A numpy scalar as the matching Python scalar (keeps every bit of a float)."""
    if isinstance(v, bool):
        return v
    if hasattr(v, "item"):
        return v.item()
    return v


def families(table: Sequence[Variable]) -> dict[str, list[int]]:
    """Family name -> value references (joint order)."""
    out: dict[str, list[int]] = {}
    for vr, v in enumerate(table):
        if v.family is not None:
            out.setdefault(v.family, []).append(vr)
    return out


def check_table(table: Sequence[Variable]) -> list[Variable]:
    """Validate a table (unique names, ``time`` first, contiguous families, known references)."""
    table = list(table)
    if not table or table[0].name != "time" or table[0].causality != "independent":
        raise ValueError("the first variable of a table must be the independent variable 'time'")
    names = [v.name for v in table]
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise ValueError(f"variable name {n!r} appears twice in the table")
        seen.add(n)
    for fam, vrs in families(table).items():
        if vrs != list(range(vrs[0], vrs[0] + len(vrs))):
            raise ValueError(f"family {fam!r} is not contiguous in the table (vrs {vrs})")
        joints = [table[vr].joint for vr in vrs]
        if joints != list(range(len(vrs))):
            raise ValueError(f"family {fam!r}: joints {joints} not numbered 0..{len(vrs) - 1}")
    by_name = {v.name: v for v in table}
    for v in table:
        for dep in v.depends_on or ():
            if dep not in seen:
                raise ValueError(f"variable {v.name!r} depends on unknown variable {dep!r}")
            if by_name[dep].causality != "input":
                raise ValueError(f"variable {v.name!r} depends on {dep!r}, which is no input")
        for dep in v.initial_depends_on or ():
            if dep not in seen:
                raise ValueError(f"variable {v.name!r} depends on unknown variable {dep!r}")
            if by_name[dep].causality not in ("input", "parameter"):
                raise ValueError(
                    f"variable {v.name!r}: initial dependency {dep!r} is no input or parameter"
                )
        if v.type == "Clock":
            p = v.interval_parameter
            if p is None or p not in seen:
                raise ValueError(f"clock {v.name!r} needs interval_parameter naming a parameter")
        if v.has_start and v.start is None:
            raise ValueError(f"{v.causality} {v.name!r} needs a start value")
    return table


def with_changes(variables: Iterable[Variable], **changes) -> list[Variable]:
    """Copies of ``variables`` with some fields changed (e.g. ``clocked=True``)."""
    return [replace(v, **changes) for v in variables]
