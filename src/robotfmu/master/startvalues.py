"""Checking user start values against an FMU's variables: names (with the closest names),
types and integer ranges (:func:`check_start_values`, used by ``add_fmu`` and by every run of a
session), values given by name (:func:`named_start_values`), and :func:`finite_float` for the
master's own real-valued settings.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .graph import ConfigurationError, unknown_name_message
from .value_names import named_value
from .var_info import VarInfo

__all__ = [
    "check_start_value",
    "check_start_values",
    "finite_float",
    "initial_value",
    "named_start_values",
]


def named_start_values(
    value_names: Mapping[str, Mapping[str, int]], values: Mapping[str, Any], where: str
) -> dict[str, Any]:
    """``values`` with the values given by their name (``"backward"`` for an Int32 whose values
    the FMU names, :mod:`.value_names`; ``value_names`` is
    :attr:`.fmu_description.FmuDescription.value_names`) as their number."""
    if not any(isinstance(x, str) for x in values.values()):
        return dict(values)
    names = value_names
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
