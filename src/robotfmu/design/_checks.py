"""Input checks shared by the design modules: clear ``ValueError`` messages for bad numbers."""

from __future__ import annotations

import math

import numpy as np


def finite(name: str, value: float, unit: str = "") -> float:
    """``value`` as a float; ValueError naming ``name`` if it is not a finite real number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: expected a real number{_u(unit)}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} = {x!r}: must be a finite number{_u(unit)} (got NaN or Inf)")
    return x


def positive(name: str, value: float, unit: str = "") -> float:
    """A finite, strictly positive float; ValueError naming ``name`` otherwise."""
    x = finite(name, value, unit)
    if x <= 0.0:
        raise ValueError(f"{name} = {x!r}: must be > 0{_u(unit)}")
    return x


def nonnegative(name: str, value: float, unit: str = "") -> float:
    """A finite float >= 0; ValueError naming ``name`` otherwise."""
    x = finite(name, value, unit)
    if x < 0.0:
        raise ValueError(f"{name} = {x!r}: must be >= 0{_u(unit)}")
    return x


def finite_matrix(name: str, value, shape: tuple[int, int] | None = None) -> np.ndarray:
    """A finite 2-D float array (scalars become 1x1); ValueError naming ``name`` otherwise."""
    try:
        m = np.atleast_2d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: expected a real matrix") from None
    if m.ndim != 2:
        raise ValueError(f"{name} has shape {m.shape}: expected a matrix")
    if shape is not None and m.shape != shape:
        raise ValueError(f"{name} has shape {m.shape}, expected {shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{name} = {m.tolist()}: contains NaN or Inf")
    return m


def _u(unit: str) -> str:
    return f" [{unit}]" if unit else ""
