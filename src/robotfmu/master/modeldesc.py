"""What the master reads from an FMU's modelDescription.xml (no binary is loaded here).

:func:`describe` turns one FMU (``.fmu`` file or extracted directory) into an :class:`FMUSpec`:
its FMI version, every variable with the fmpy accessor of its type and the input clock it
belongs to, the input clocks with their interval and shift, and the :class:`~.graph.FMUInterface`
the scheduler needs (inputs, outputs, declared dependencies). :func:`check_start_values` is the
one check of user start values (names, types, integer ranges), used by ``add_fmu`` and by every
run of a session.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any
from xml.etree import ElementTree

import numpy as np
from fmpy import read_model_description

from .graph import ConfigurationError, FMUInterface, unknown_name_message
from .value_names import named_value, read_value_names

__all__ = [
    "ClockInfo",
    "FMUSpec",
    "VarInfo",
    "NATIVE_REAL",
    "NATIVE_INT",
    "NATIVE_BOOL",
    "check_start_value",
    "check_start_values",
    "named_start_values",
    "describe",
    "finite_float",
    "initial_value",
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


@dataclass
class ClockInfo:
    """An input clock: interval [s] from the XML (intervalDecimal) or the user, shift [s]."""

    name: str
    vr: int
    interval_variability: str | None
    interval: float | None
    shift: float
    user_interval: bool = False


@dataclass
class FMUSpec:
    """Everything the master knows about one FMU instance before loading it."""

    name: str
    path: str
    md: Any
    version: int  # 2 or 3
    start_values: dict[str, Any]
    variables: dict[str, VarInfo]
    clocks: dict[str, ClockInfo]
    interface: FMUInterface
    debug_logging: bool = False
    validate: bool = False
    query_clock_intervals: bool = True


def _xml_clock_attributes(path: str) -> dict[str, dict[str, str]]:
    """Attributes of every <Clock> element of an FMI 3 modelDescription.xml.

    fmpy's read_model_description does not fill ``intervalDecimal``/``shiftDecimal``.
    """
    if os.path.isdir(path):
        with open(os.path.join(path, "modelDescription.xml"), "rb") as f:
            xml = f.read()
    else:
        with zipfile.ZipFile(path) as z:
            xml = z.read("modelDescription.xml")
    root = ElementTree.fromstring(xml)
    return {e.get("name", ""): dict(e.attrib) for e in root.iter("Clock")}


def describe(
    name: str, path: str, start_values: Mapping[str, Any], clock_intervals: Mapping[str, float]
) -> FMUSpec:
    """Read the model description of the FMU at ``path`` and check the user's start values and
    clock intervals against it (:class:`ConfigurationError` naming the FMU and the variable)."""
    if not (os.path.isfile(path) or os.path.isdir(path)):
        raise ConfigurationError(f"FMU {name!r}: no such file or directory: {path}")
    try:
        md = read_model_description(path, validate=False)
    except Exception as e:
        raise ConfigurationError(
            f"FMU {name!r}: cannot read the model description of {path}: {e}"
        ) from e
    if md.coSimulation is None:
        raise ConfigurationError(f"FMU {name!r} ({path}) has no Co-Simulation interface")
    if md.fmiVersion == "2.0":
        version = 2
    elif md.fmiVersion.startswith("3."):
        version = 3
    else:
        raise ConfigurationError(
            f"FMU {name!r}: FMI version {md.fmiVersion} is not supported (2.0 and 3.0 are)"
        )
    clock_xml = _xml_clock_attributes(path) if version == 3 else {}
    by_vr = {v.valueReference: v for v in md.modelVariables}
    clocks: dict[str, ClockInfo] = {}
    for v in md.modelVariables:
        if v.type == "Clock" and v.causality == "input":
            a = clock_xml.get(v.name, {})
            iv = a.get("intervalDecimal")
            clocks[v.name] = ClockInfo(
                name=v.name,
                vr=v.valueReference,
                interval_variability=a.get("intervalVariability", v.intervalVariability),
                interval=float(iv) if iv is not None else None,
                shift=float(a.get("shiftDecimal", 0.0)),
            )
    variables: dict[str, VarInfo] = {}
    for v in md.modelVariables:
        if v.type == "Clock":
            continue
        clock = None
        for c in v.clocks or []:
            c = by_vr.get(c, c) if isinstance(c, int) else c
            if getattr(c, "name", None) in clocks:
                clock = c.name
                break
        if version == 2:
            getter, setter, conv = _FMI2_ACCESS.get(v.type, ("getReal", "setReal", float))
        else:
            getter, setter, conv = _fmi3_access(v.type)
        variables[v.name] = VarInfo(
            name=v.name,
            vr=v.valueReference,
            type=v.type,
            causality=v.causality,
            variability=v.variability,
            clock=clock,
            getter=getter,
            setter=setter,
            conv=conv,
            scalar=not v.shape,
            start=v.start,
            native=_NATIVE_TYPES[version].get(v.type) if not v.shape else None,
        )
    itf = FMUInterface(name=name, clocks=list(clocks))
    for var in variables.values():
        if not var.scalar or var.conv is str:
            continue
        if var.causality == "input":
            itf.inputs.append(var.name)
        elif var.causality == "output":
            itf.outputs.append(var.name)
        if var.clock is not None:
            itf.clock_of[var.name] = var.clock
    for u in md.outputs:
        if u.variable.name in variables:
            deps = u.dependencies
            itf.dependencies[u.variable.name] = (
                None
                if deps is None
                else [d.name for d in deps if d.causality == "input" and d.type != "Clock"]
            )
            itf.clock_dependencies[u.variable.name] = [
                d.name for d in deps or [] if d.type == "Clock" and d.name in clocks
            ]
    for out in itf.outputs:  # not listed in ModelStructure: conservatively depends on all
        itf.dependencies.setdefault(out, None)

    start_values = named_start_values(path, start_values, f"FMU {name!r}")
    start_values = check_start_values(
        variables, start_values, f"FMU {name!r}", f"FMU {name!r} ({path})"
    )
    for cname, interval in clock_intervals.items():
        if cname not in clocks:
            raise ConfigurationError(
                unknown_name_message("input clock", cname, clocks, where=f"FMU {name!r}")
            )
        c = clocks[cname]
        interval = finite_float(interval, f"FMU {name!r}: clock_intervals[{cname!r}]")
        if c.interval_variability == "constant" and c.interval is not None:
            if abs(float(interval) - c.interval) > 1e-12 * c.interval:
                raise ConfigurationError(
                    f"FMU {name!r}: clock {cname!r} has intervalVariability='constant' with "
                    f"intervalDecimal={c.interval}; it cannot be run at {interval} s "
                    f"(rebuild the FMU or use a clock with intervalVariability='fixed')"
                )
        c.interval = float(interval)
        c.user_interval = True
    return FMUSpec(
        name=name,
        path=str(path),
        md=md,
        version=version,
        start_values=dict(start_values),
        variables=variables,
        clocks=clocks,
        interface=itf,
    )


def named_start_values(path: str, values: Mapping[str, Any], where: str) -> dict[str, Any]:
    """``values`` with the values given by their name (``"backward"`` for an Int32 whose values
    the FMU names, :mod:`.value_names`) as their number."""
    if not any(isinstance(x, str) for x in values.values()):
        return dict(values)
    names = read_value_names(path)
    return {
        k: named_value(x, names[k], f"{where}: start value {k}", ConfigurationError)
        if isinstance(x, str) and k in names
        else x
        for k, x in values.items()
    }


def finite_float(value: Any, what: str) -> float:
    """``float(value)`` for a finite real number, else :class:`ConfigurationError` naming it."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigurationError(f"{what} = {value!r}: must be a number")
    x = float(value)
    if not np.isfinite(x):
        raise ConfigurationError(f"{what} = {value!r}: must be a finite number")
    return x


_INT_RANGES = {
    "Integer": (-(2**31), 2**31 - 1),
    "Enumeration": (-(2**31), 2**31 - 1),
    "Int8": (-(2**7), 2**7 - 1),
    "UInt8": (0, 2**8 - 1),
    "Int16": (-(2**15), 2**15 - 1),
    "UInt16": (0, 2**16 - 1),
    "Int32": (-(2**31), 2**31 - 1),
    "UInt32": (0, 2**32 - 1),
    "Int64": (-(2**63), 2**63 - 1),
    "UInt64": (0, 2**64 - 1),
}


def check_start_values(
    variables: Mapping[str, VarInfo], values: Mapping[str, Any], where: str, unknown_where: str
) -> dict[str, Any]:
    """Every name in ``values`` is a variable (else the closest names) and every value fits its
    type (:func:`check_start_value`); returns the start values to apply."""
    checked = {}
    for key, value in values.items():
        if key not in variables:
            raise ConfigurationError(
                unknown_name_message("variable", key, variables, where=unknown_where)
                + " (start_values)"
            )
        check_start_value(variables[key], value, where)
        checked[key] = value
    return checked


def check_start_value(var: VarInfo, value: Any, where: str) -> None:
    """A start value that the FMU type takes without silent conversion, else
    :class:`ConfigurationError` naming the variable, its type and the value (fmpy would turn
    1.7 into the Integer 1, 0.5 into the Boolean true, and wrap 2**40 into an Int32)."""
    if not var.scalar or var.conv is str:
        return
    v = value[0] if isinstance(value, tuple) and len(value) == 2 else value  # (value, unit)
    what = f"{where}: start value {var.name} ({var.type}) = {v!r}"
    if var.conv is bool:
        if isinstance(v, str) and v.lower() in ("true", "false"):
            return
        if isinstance(v, bool | np.bool_) or (
            isinstance(v, int | float | np.integer | np.floating) and v in (0, 1)
        ):
            return
        raise ConfigurationError(f"{what}: expected True or False")
    if var.conv is int:
        if var.type not in _INT_RANGES:  # e.g. Binary: left to fmpy
            return
        if isinstance(v, float | np.floating) and np.isfinite(v) and float(v).is_integer():
            v = int(v)
        if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer):
            raise ConfigurationError(f"{what}: expected an integer")
        lo, hi = _INT_RANGES[var.type]
        if not lo <= int(v) <= hi:
            raise ConfigurationError(f"{what}: out of the {var.type} range [{lo}, {hi}]")
        return
    if isinstance(v, bool | np.bool_) or not isinstance(v, int | float | np.integer | np.floating):
        raise ConfigurationError(f"{what}: expected a number")


def initial_value(var: VarInfo) -> Any:
    """What a clocked variable holds before its clock first ticks: the XML start, else 0."""
    start = var.start
    try:
        return var.conv(float(start) if start not in (None, "") else 0)
    except (TypeError, ValueError):
        return var.conv(0)
