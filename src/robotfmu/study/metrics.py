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
from collections.abc import Mapping, Sequence

import numpy as np

from robotfmu.analysis import tracking_metrics_batch, z_minus_one_modes

__all__ = ["VERDICTS", "energy_drawn", "metric_columns", "run_metrics", "run_metrics_batch"]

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
    return _energies(
        np.asarray(V, dtype=float)[None], np.asarray(i, dtype=float)[None], resistance, ts
    )[0]


def _energies(V: np.ndarray, i: np.ndarray, resistance: np.ndarray, ts: float) -> list[float]:
    """:func:`energy_drawn` of runs (runs, ticks, joints): the products at once, each run's
    sum its own (numpy's pairwise sum along each run's contiguous ticks x joints, as for the
    run alone)."""
    runs = V.shape[0]
    if V.shape[1] < 2:
        return [0.0] * runs
    i_end = i[:, 1:] - (V[:, 1:] - V[:, :-1]) / np.asarray(resistance, dtype=float)
    power = V[:, :-1] * 0.5 * (i[:, :-1] + i_end)
    return (power.reshape(runs, -1).sum(axis=1) * ts).tolist()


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
    ``amplifier_limit`` clips V at the motor (the plant's), ``resistance`` the plant's R. One
    run of :func:`run_metrics_batch`."""
    return run_metrics_batch(
        [arrays],
        ts=ts,
        voltage_limit=voltage_limit,
        amplifier_limit=amplifier_limit,
        resistance=resistance,
    )[0]


def run_metrics_batch(
    runs: Sequence[Mapping[str, np.ndarray]],
    *,
    ts: float,
    voltage_limit: np.ndarray,
    amplifier_limit: np.ndarray,
    resistance: np.ndarray,
) -> list[dict[str, float | str]]:
    """:func:`run_metrics` of runs of one scenario's settings (the same ``ts`` and limits) and
    the same number of ticks, stacked and computed at once (numpy's per-call cost paid once,
    not per run); each row that of the run alone, bit for bit."""
    if not runs:
        return []
    t = np.asarray(runs[0]["t"], dtype=float)
    e, V, i = (np.stack([np.asarray(r[k], dtype=float) for r in runs]) for k in ("e", "V", "i"))
    n = e.shape[2]
    m = tracking_metrics_batch(t, e, V, voltage_limit, ts)
    worst = {
        col: m[key].max(axis=1).tolist()
        for col, key in (
            ("max_error_rad", "max_error"),
            ("rms_error_rad", "rms_error"),
            ("peak_voltage_V", "peak_voltage"),
            ("saturation_time_s", "saturation_time"),
        )
    }
    per_joint = _per_joint_columns(n)
    joints = {key: np.asarray(m[key], dtype=float).tolist() for key in _PER_JOINT}
    alt = z_minus_one_modes(V, ts, v_max=voltage_limit)
    limit = np.asarray(amplifier_limit)
    energy = _energies(np.clip(V, -limit, limit), i, resistance, ts)
    diverged = m["diverged"].tolist()
    rows = []
    for r in range(len(runs)):
        row: dict[str, float | str] = {col: worst[col][r] for col in worst}
        for key in _PER_JOINT:
            row.update(zip(per_joint[key], joints[key][r], strict=True))
        row["growth_per_tick"] = alt[r].growth
        row["alternating_amplitude_V"] = alt[r].end_amplitude
        row["verdict"] = "unstable" if diverged[r] else alt[r].verdict
        row["energy_J"] = energy[r]
        rows.append(row)
    return rows
