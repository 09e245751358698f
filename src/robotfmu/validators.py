"""Number checks shared by the package: a bad value raises an error that names the value, the
argument and what it must be. Imports numpy only, so every layer may use it."""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "is_real",
    "require_real",
    "finite",
    "positive",
    "nonnegative",
    "finite_matrix",
    "tick_count",
    "check_times",
]


def is_real(value) -> bool:
    """True for a real number (int, float, numpy integer or floating), not a bool or a string."""
    return not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating)


def require_real(value, name: str, unit: str = "s", error: type[Exception] = TypeError) -> None:
    """A real number (not a bool, a string or None), else ``error`` naming the argument."""
    if not is_real(value):
        raise error(f"{name} = {value!r}: must be a number [{unit}]")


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


def tick_count(ts: float, t_end: float, *, min_ticks: int = 0) -> int:
    """m = t_end / ts for a run that ticks at t_k = k ts [s] up to t_end [s], checked: both real
    numbers (TypeError), ts finite > 0, t_end finite >= 0, t_end an integer multiple of ts with
    m >= ``min_ticks`` (ValueError naming the values). Shared by every run of the package."""
    require_real(ts, "sampling period ts")
    require_real(t_end, "t_end")
    if not (math.isfinite(ts) and ts > 0):
        raise ValueError(f"sampling period ts = {ts!r} s: must be > 0")
    if not (math.isfinite(t_end) and t_end >= 0):
        raise ValueError(f"t_end = {t_end!r} s: must be >= 0")
    m = round(t_end / ts)
    if m < min_ticks or abs(m * ts - t_end) > 1e-9 * max(1.0, t_end):
        raise ValueError(
            f"t_end = {t_end!r} s is not an integer multiple of T_s = {ts!r} s "
            f"(t_end / T_s = {t_end / ts:.6g}): the runs tick at t_k = k T_s; choose "
            "t_end = m T_s"
        )
    return int(m)


def check_times(ts: float | None = None, t_end: float | None = None) -> None:
    """Check the sampling period ``ts`` = T_s [s] and the horizon ``t_end`` [s] of a run: both
    finite and > 0, and t_end an integer multiple of T_s (the runs tick at t_k = k T_s up to
    t_end); else a ValueError naming the value. ``None`` skips a check."""
    for name, x in (("T_s (sampling period, ts)", ts), ("t_end (horizon)", t_end)):
        if x is None:
            continue
        require_real(x, name, error=ValueError)
        if not (math.isfinite(x) and x > 0):
            raise ValueError(f"{name} = {x!r} s: must be a finite number > 0")
    if ts is not None and t_end is not None:
        tick_count(ts, t_end, min_ticks=1)
