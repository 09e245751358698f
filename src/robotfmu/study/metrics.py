"""A run's numbers (one table row) from the recorded ticks of the co-simulation.

- max |e|, RMS e, peak |V| and time in saturation per joint:
  :func:`robotfmu.analysis.tracking_metrics` (the experiments' definitions);
- the z = -1 mode: :func:`robotfmu.analysis.alternating_summary` over the whole run, the
  estimate of the T_s sweep (:func:`robotfmu.analysis.alternating_growth`: growth per tick of
  the alternating voltage component, NaN below its 1 mV floor or where the amplifier
  saturates), its amplitude at the end, and the verdict: stable / marginal / unstable from the
  growth, else "below floor" or "saturated";
- energy drawn from the amplifiers, E = int sum_j V_j i_j dt [J]: V_j is held over each tick
  (clipped at the amplifier), the current i = (V - Kb G qd) / R moves with qd inside the tick,
  so each tick is integrated by the trapezoid between i just after t_k (recorded) and i just
  before t_{k+1}, i_{k+1} - (V_{k+1} - V_k) / R.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping

import numpy as np

from robotfmu.analysis import tracking_metrics, z_minus_one_mode

__all__ = ["VERDICTS", "energy_drawn", "metric_columns", "run_metrics"]

#: the verdicts a row can have (sampled.AlternatingSummary)
VERDICTS = ("stable", "marginal", "unstable", "below floor", "saturated")


#: the per-joint metrics (of :func:`robotfmu.analysis.tracking_metrics`) and their units
_PER_JOINT = {"max_error": "rad", "rms_error": "rad", "peak_voltage": "V", "saturation_time": "s"}


@functools.cache
def _per_joint_columns(n: int) -> dict[str, tuple[str, ...]]:
    """metric -> its columns for joints 1..n."""
    return {k: tuple(f"{k}_j{j}_{u}" for j in range(1, n + 1)) for k, u in _PER_JOINT.items()}


def metric_columns(n: int) -> list[str]:
    """The metric columns of the table, in order, for ``n`` joints."""
    cols = ["max_error_rad", "rms_error_rad", "peak_voltage_V", "saturation_time_s"]
    for names in _per_joint_columns(n).values():
        cols += names
    cols += ["growth_per_tick", "alternating_amplitude_V", "verdict", "energy_J"]
    return cols


def energy_drawn(V: np.ndarray, i: np.ndarray, resistance: np.ndarray, ts: float) -> float:
    """int sum_j V_j i_j dt over the recorded ticks [J] (see the module docstring); V the held
    voltages at the motor (after the amplifier), i the currents just after each tick."""
    V, i = np.asarray(V, dtype=float), np.asarray(i, dtype=float)
    if len(V) < 2:
        return 0.0
    i_end = i[1:] - (V[1:] - V[:-1]) / np.asarray(resistance, dtype=float)
    return float(np.sum(V[:-1] * 0.5 * (i[:-1] + i_end)) * ts)


def run_metrics(
    arrays: Mapping[str, np.ndarray],
    *,
    ts: float,
    voltage_limit: np.ndarray,
    amplifier_limit: np.ndarray,
    resistance: np.ndarray,
) -> dict[str, float | str]:
    """The metric columns from the recorded ``arrays`` "t", "e", "V", "i" (ticks x joints):
    ``voltage_limit`` counts saturation (min of amplifier and controller limit),
    ``amplifier_limit`` clips V at the motor (the plant's), ``resistance`` the plant's R."""
    t, e, V, i = (np.asarray(arrays[k], dtype=float) for k in ("t", "e", "V", "i"))
    n = e.shape[1]
    m = tracking_metrics(t, e, V, voltage_limit, ts)
    row: dict[str, float | str] = {
        "max_error_rad": float(m["max_error"].max()),
        "rms_error_rad": float(m["rms_error"].max()),
        "peak_voltage_V": float(m["peak_voltage"].max()),
        "saturation_time_s": float(m["saturation_time"].max()),
    }
    per_joint = _per_joint_columns(n)
    for key in _PER_JOINT:
        row.update(zip(per_joint[key], np.asarray(m[key], dtype=float).tolist(), strict=True))
    alt = z_minus_one_mode(V, ts, v_max=voltage_limit)
    row["growth_per_tick"] = alt.growth
    row["alternating_amplitude_V"] = alt.end_amplitude
    row["verdict"] = alt.verdict
    if m.get("diverged"):
        row["verdict"] = "unstable"
    v_motor = np.clip(V, -np.asarray(amplifier_limit), np.asarray(amplifier_limit))
    row["energy_J"] = energy_drawn(v_motor, i, resistance, ts)
    return row
