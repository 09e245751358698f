"""An FMU's variables and input clocks as the master sees them: :class:`VarInfo` (with the fmpy
accessor of its type and the native engine's type code), :class:`VarTable` (variables by name,
made on first use) and :class:`ClockInfo`. Shared by the model-description reader
(:mod:`.fmu_description`), the start-value checks (:mod:`.startvalues`) and the plan
(:mod:`.schedule`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

__all__ = [
    "ClockInfo",
    "NATIVE_BOOL",
    "NATIVE_INT",
    "NATIVE_REAL",
    "VarInfo",
    "VarTable",
    "access_of",
    "native_code",
]

_FMI2_ACCESS = {
    "Real": ("getReal", "setReal", float),
    "Integer": ("getInteger", "setInteger", int),
    "Enumeration": ("getInteger", "setInteger", int),
    "Boolean": ("getBoolean", "setBoolean", bool),
    "String": ("getString", "setString", str),
}

#: type codes of the native engine (value slots are doubles: exact for these three)
NATIVE_REAL, NATIVE_INT, NATIVE_BOOL = 0, 1, 2
_NATIVE_TYPES = {
    2: {
        "Real": NATIVE_REAL,
        "Integer": NATIVE_INT,
        "Enumeration": NATIVE_INT,
        "Boolean": NATIVE_BOOL,
    },
    3: {"Float64": NATIVE_REAL, "Int32": NATIVE_INT, "Boolean": NATIVE_BOOL},
}


def _fmi3_access(vtype: str) -> tuple[str, str, type]:
    if vtype == "Enumeration":
        return "getInt64", "setInt64", int
    conv: type = float if vtype.startswith("Float") else bool if vtype == "Boolean" else int
    if vtype == "String":
        conv = str
    return "get" + vtype, "set" + vtype, conv


def access_of(version: int, vtype: str) -> tuple[str, str, type]:
    """(getter, setter, Python type) of a variable of type ``vtype`` in FMI ``version``."""
    if version == 2:
        return _FMI2_ACCESS.get(vtype, ("getReal", "setReal", float))
    return _fmi3_access(vtype)


def native_code(version: int, vtype: str) -> int | None:
    """The native engine's type code of a scalar of type ``vtype`` (None: it cannot exchange it)."""
    return _NATIVE_TYPES[version].get(vtype)


@dataclass
class VarInfo:
    """One variable: ``getter``/``setter`` name fmpy's accessor methods, ``conv`` the Python type
    of its values, ``clock`` the input clock it belongs to (None: not clocked), ``native`` the
    native engine's type code (None: the native engine cannot exchange it)."""

    name: str
    vr: int
    type: str
    causality: str
    variability: str | None
    clock: str | None
    getter: str
    setter: str
    conv: type
    scalar: bool
    start: Any = None
    native: int | None = None


_VARINFO_FIELDS = tuple(f.name for f in fields(VarInfo))


class VarTable(Mapping[str, VarInfo]):
    """The variables of an FMU by name (XML order), each :class:`VarInfo` made on first use
    from its row of field values: a run looks at a few dozen of an FMU's hundreds of
    variables, and making them all is most of the time of loading a cached model description
    (:mod:`.mdcache`; pickled as the rows)."""

    def __init__(self, rows: dict[str, tuple]) -> None:
        self._rows = rows
        self._made: dict[str, VarInfo] = {}

    @classmethod
    def of(cls, variables: Mapping[str, VarInfo]) -> VarTable:
        table = cls(
            {n: tuple(getattr(v, f) for f in _VARINFO_FIELDS) for n, v in variables.items()}
        )
        table._made.update(variables)
        return table

    def __getitem__(self, name: str) -> VarInfo:
        var = self._made.get(name)
        if var is None:
            var = self._made[name] = VarInfo(*self._rows[name])
        return var

    def __contains__(self, name: object) -> bool:
        return name in self._rows

    def __iter__(self):
        return iter(self._rows)

    def __len__(self) -> int:
        return len(self._rows)

    def __repr__(self) -> str:
        return f"VarTable({len(self)} variables: {', '.join(list(self)[:5])}, ...)"

    def __reduce__(self) -> tuple[type, tuple]:
        return VarTable, (self._rows,)


@dataclass
class ClockInfo:
    """An input clock: interval [s] from the XML (intervalDecimal) or the user, shift [s]."""

    name: str
    vr: int
    interval_variability: str | None
    interval: float | None
    shift: float
    user_interval: bool = False
