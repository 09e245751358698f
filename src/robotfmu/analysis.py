"""The run analysis: what every report states about a run's recorded signals.

- :func:`tracking_metrics`: max and RMS tracking error, peak voltage, time in saturation;
- the z = -1 mode (the alternating, period-2 T_s component the Tustin compensator's pole at
  z = -1 leaves, eq. 26-32): :func:`alternating_component`, its growth per tick
  (:func:`alternating_growth`), the verdict (:func:`alternating_summary`) and the one estimate
  the reports state, over the whole run (:func:`z_minus_one_mode`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "tracking_metrics",
    "tracking_metrics_batch",
    "alternating_component",
    "alternating_growth",
    "ALTERNATING_FLOOR_V",
    "ALTERNATING_MIN_WINDOWS",
    "GROWTH_TOL",
    "AlternatingSummary",
    "alternating_summary",
    "alternating_summaries",
    "MEASURED_VERDICTS",
    "disagrees",
    "z_minus_one_mode",
    "z_minus_one_modes",
]


def tracking_metrics(
    t: np.ndarray,
    e: np.ndarray,
    V: np.ndarray,
    voltage_limit: np.ndarray | None,
    ts: float,
    *,
    tol_v: float = 1e-9,
) -> dict[str, np.ndarray | float]:
    """Max and RMS tracking error per joint [rad], peak |V| per joint [V], and the time in
    saturation per joint [s] (ticks whose held voltage is within ``tol_v`` of the limit, times
    T_s). Non-finite samples count as divergence: max error = inf. One run of
    :func:`tracking_metrics_batch`."""
    m = tracking_metrics_batch(
        t, np.asarray(e, dtype=float)[None], np.asarray(V, dtype=float)[None], voltage_limit, ts,
        tol_v=tol_v,
    )  # fmt: skip
    out: dict[str, np.ndarray | float] = {k: v[0] for k, v in m.items()}
    out["diverged"] = bool(out["diverged"])
    if "first_saturation" in out:
        out["first_saturation"] = float(out["first_saturation"])
    return out


def _ticks_last(x: np.ndarray) -> np.ndarray:
    """Runs (runs, ticks[, joints]) as a contiguous (runs, joints, ticks) copy (one joint for
    (runs, ticks)): every reduction along the ticks then runs over contiguous memory, about ten
    times faster than over the ticks axis of (runs, ticks, joints) with its few joints inside."""
    x = np.asarray(x, dtype=float)
    return np.ascontiguousarray(x.reshape(x.shape[0], x.shape[1], -1).transpose(0, 2, 1))


def _per_joint_limit(v_max: float | np.ndarray) -> np.ndarray:
    """A limit (scalar or per joint) broadcasting against (runs, joints, ticks)."""
    lim = np.asarray(v_max, dtype=float)
    return lim.reshape(-1, 1) if lim.ndim else lim


def tracking_metrics_batch(
    t: np.ndarray,
    e: np.ndarray,
    V: np.ndarray,
    voltage_limit: np.ndarray | None,
    ts: float,
    *,
    tol_v: float = 1e-9,
) -> dict[str, np.ndarray]:
    """:func:`tracking_metrics` of runs stacked on a first axis, at once: ``e``, ``V`` (runs,
    ticks[, joints]) on the ticks ``t``; every result with the runs first ("diverged" a bool
    and "first_saturation" [s] (NaN: never) per run), each run's numbers those of the run
    alone, bit for bit (each run's reductions run along its own ticks either way)."""
    e = np.asarray(e, dtype=float)
    runs, shape = e.shape[0], e.shape[:1] + e.shape[2:]  # the per-joint results' shape
    ee, vv = _ticks_last(e), _ticks_last(V)  # (runs, joints, ticks)
    finite = np.isfinite(ee)
    diverged = ~finite.reshape(runs, -1).all(axis=1)
    if diverged.any():
        ee = np.where(finite, ee, np.inf)
    abs_v = np.abs(vv)
    peak = abs_v.max(axis=2)
    bad = ~np.isfinite(peak)
    if bad.any():  # NaN counts as inf, inf as the largest float
        for r in np.flatnonzero(bad.any(axis=1)):
            peak[r] = np.max(np.abs(np.nan_to_num(vv[r], nan=np.inf)), axis=1)
    out: dict[str, np.ndarray] = {
        "max_error": np.abs(ee).max(axis=2).reshape(shape),
        "rms_error": np.sqrt(np.mean(ee**2, axis=2)).reshape(shape),
        "peak_voltage": peak.reshape(shape),
        "diverged": diverged,
    }
    if voltage_limit is not None:
        sat = abs_v >= _per_joint_limit(voltage_limit) - tol_v
        out["saturation_time"] = (sat.sum(axis=2) * float(ts)).reshape(shape)
        any_joint = sat.any(axis=1)  # (runs, ticks)
        hit = any_joint.any(axis=1)
        first = np.full(runs, math.nan)
        if hit.any():
            first[hit] = np.asarray(t, dtype=float)[any_joint[hit].argmax(axis=1)]
        out["first_saturation"] = first
    return out


def alternating_component(V: np.ndarray) -> np.ndarray:
    """The z = -1 (alternating, period 2 T_s) component of a sampled signal, per tick: the signal
    high-passed by the fourth difference and demodulated by (-1)^k,
    a_k = (-1)^k (V_k - 4 V_{k-1} + 6 V_{k-2} - 4 V_{k-3} + V_{k-4}) / 16 (0 for k < 4).
    For V_k = A_k (-1)^k + a smooth part, a_k = A_k up to O(T_s^4 d4V/dt4) and the slow change
    of A_k: a mode at z = -rho shows as |a_k| ~ rho^k (rho > 1: unstable; rho = 1: the marginal
    mode the Tustin compensator leaves on the unit circle)."""
    V = np.asarray(V, dtype=float)
    a = _alternating(_ticks_last(V[None]))[0]  # (joints, ticks)
    return np.ascontiguousarray(a.T.reshape(V.shape))


def _alternating(V: np.ndarray) -> np.ndarray:
    """:func:`alternating_component` of runs (runs, joints, ticks) at once."""
    a = np.zeros_like(V)
    ticks = V.shape[2]
    if ticks > 4:
        sign = np.where(np.arange(4, ticks) % 2 == 0, 1.0 / 16.0, -1.0 / 16.0)
        d4 = V[..., 4:] - 4.0 * V[..., 3:-1] + 6.0 * V[..., 2:-2] - 4.0 * V[..., 1:-3] + V[..., :-4]
        a[..., 4:] = sign * d4
    return a


#: the growth estimate says nothing below this envelope of the alternating component [V]: there
#: it is the trace of the reference's jerk steps (start and end of the move) in the fourth
#: difference -- up to 4.4 mV for one or two 10-tick windows in the stable runs of the T_s sweep
#: (PUMA 560, 1-20 ms) -- and integration noise, not a mode
ALTERNATING_FLOOR_V = 1e-3
#: ... nor with fewer than this many 10-tick windows above the floor and unsaturated
ALTERNATING_MIN_WINDOWS = 3


def _envelope(a: np.ndarray) -> np.ndarray:
    """max_j |a_k| per run and tick (runs, ticks): the magnitude of the alternating components
    ``a`` (runs, joints, ticks), largest over the joints."""
    return np.abs(a).max(axis=1)


def _growth_windows(
    V: np.ndarray,
    a: np.ndarray,
    ts: float,
    t_from: float,
    t_to: float,
    floor: float,
    v_max: float | np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(window starts k, envelope of ``a`` (:func:`_envelope` of the runs ``V``, (runs, joints,
    ticks)) per run and 10-tick window, usable mask per run and window: envelope >= ``floor``
    and no |V_j| at ``v_max``) over [t_from, t_to]; ValueError below two windows."""
    runs, ticks = a.shape
    k0, k1 = round(t_from / ts), round(t_to / ts)
    starts = np.arange(k0, k1 - 9, 10)
    if len(starts) < 2:
        raise ValueError(f"alternating_growth: [{t_from}, {t_to}] s is too short for T_s = {ts}")
    whole = k0 >= 0 and starts[-1] + 10 <= ticks  # every window 10 ticks: one reshape
    span = slice(k0, k0 + 10 * len(starts))
    if whole:
        env = a[:, span].reshape(runs, len(starts), 10).max(axis=2)
    else:
        env = np.stack([a[:, s : s + 10].max(axis=1) for s in starts], axis=1)
    ok = env >= floor
    if v_max is not None:
        lim = _per_joint_limit(v_max) * (1.0 - 1e-9)
        sat = np.any(np.abs(V) >= lim, axis=1)
        if whole:
            ok &= ~sat[:, span].reshape(runs, len(starts), 10).any(axis=2)
        else:
            ok &= ~np.stack([sat[:, s : s + 10].any(axis=1) for s in starts], axis=1)
    return starts, env, ok


def _growth(starts: np.ndarray, env: np.ndarray, ok: np.ndarray, floor: float) -> float:
    """exp of the least-squares slope of log envelope over the usable windows of one run (NaN:
    too few)."""
    if ok.sum() < max(2, ALTERNATING_MIN_WINDOWS if floor > 0 else 2):
        return math.nan
    slope = np.polyfit(starts[ok], np.log(np.maximum(env[ok], 1e-300)), 1)[0]
    return float(np.exp(slope))


def alternating_growth(
    V: np.ndarray,
    ts: float,
    t_from: float,
    t_to: float,
    *,
    floor: float = ALTERNATING_FLOOR_V,
    v_max: float | np.ndarray | None = None,
) -> float:
    """Per-tick growth factor rho of the alternating component's envelope between ``t_from`` and
    ``t_to`` [s] (least-squares slope of log max_j |a_k| over the 10-tick windows whose envelope
    is at least ``floor`` [V] and in which no |V_j| reaches ``v_max`` [V] (saturation caps the
    mode)): rho > 1 means the z = -1 mode grows (the Tustin loop on the full back-EMF plant),
    rho < 1 that it decays. NaN -- the estimate says nothing -- with fewer than
    :data:`ALTERNATING_MIN_WINDOWS` such windows. What the reports state is this estimate over
    the whole run: :func:`z_minus_one_mode`."""
    V = _ticks_last(np.asarray(V, dtype=float)[None])
    starts, env, ok = _growth_windows(V, _envelope(_alternating(V)), ts, t_from, t_to, floor, v_max)
    return _growth(starts, env[0], ok[0], floor)


#: a measured growth per tick within this of 1 is "marginal" (the estimate's resolution)
GROWTH_TOL = 1e-3


@dataclass(frozen=True)
class AlternatingSummary:
    """The z = -1 mode of a run's voltages: ``growth`` rho per tick over the window
    (:func:`alternating_growth`, NaN where it says nothing), the envelope max_j |a_k| over the
    run's last max(10, N/20) ticks (``end_amplitude`` [V]) and the verdict: rho classified as a
    pole magnitude (:func:`robotfmu.design.jury.verdict_from_poles` with tolerance
    :data:`GROWTH_TOL`: "stable", "marginal", "unstable"), or, for NaN, "saturated" (the
    amplifier limit capped the windows) or "below floor" (the component stays under
    :data:`ALTERNATING_FLOOR_V`: no mode to measure). The floor holds at the end too: a mode
    that does not decay (marginal, unstable) but ends below the floor was no mode -- its windows
    were transients -- so growth is NaN and the verdict "below floor" (the one rule: the run
    notes, the T_s sweep and a study's rows all take it from here). ``peak`` [V]: the largest
    10-tick envelope in the window; ``windows``: how many 10-tick windows the estimate used (at or
    above the floor, unsaturated)."""

    growth: float
    end_amplitude: float
    verdict: str
    peak: float = math.nan
    windows: int = 0


def alternating_summary(
    V: np.ndarray,
    ts: float,
    t_from: float,
    t_to: float,
    *,
    v_max: float | np.ndarray | None = None,
) -> AlternatingSummary:
    """:class:`AlternatingSummary` of ``V`` (ticks x joints) over [t_from, t_to] [s], windows
    reaching ``v_max`` [V] left out as in :func:`alternating_growth`: one run of
    :func:`alternating_summaries`."""
    return alternating_summaries(np.asarray(V, dtype=float)[None], ts, t_from, t_to, v_max=v_max)[0]


def alternating_summaries(
    V: np.ndarray,
    ts: float,
    t_from: float,
    t_to: float,
    *,
    v_max: float | np.ndarray | None = None,
) -> list[AlternatingSummary]:
    """:func:`alternating_summary` of runs stacked on a first axis (runs, ticks[, joints]), the
    arrays at once and the growth fit per run that has windows for one: each run's summary is
    that of the run alone, bit for bit."""
    from robotfmu.design.jury import verdict_from_poles

    V = _ticks_last(V)  # (runs, joints, ticks)
    runs, ticks = V.shape[0], V.shape[2]
    a = _envelope(_alternating(V))
    try:
        starts, env, ok = _growth_windows(V, a, ts, t_from, t_to, ALTERNATING_FLOOR_V, v_max)
        rhos = [_growth(starts, env[r], ok[r], ALTERNATING_FLOOR_V) for r in range(runs)]
        peaks, counts = env.max(axis=1).tolist(), ok.sum(axis=1).tolist()
    except ValueError:  # fewer than two 10-tick windows
        rhos, peaks, counts = [math.nan] * runs, [math.nan] * runs, [0] * runs
    ends = a[:, -max(10, ticks // 20) :].max(axis=1).tolist() if ticks else [math.nan] * runs
    saturated: list[bool] | None = None
    out = []
    for r in range(runs):
        rho, end = rhos[r], ends[r]
        verdict = verdict_from_poles([rho], tol=GROWTH_TOL) if math.isfinite(rho) else ""
        if verdict in ("marginal", "unstable") and not end >= ALTERNATING_FLOOR_V:
            # a mode that does not decay is still there at the end: below the floor there, the
            # windows above it were transients (the reference's jerk steps), not a mode
            rho, verdict = math.nan, ""
        if not verdict:
            if saturated is None:
                saturated = _saturated(V, ts, t_from, t_to, v_max)
            verdict = "saturated" if saturated[r] else "below floor"
        out.append(
            AlternatingSummary(
                growth=rho, end_amplitude=end, verdict=verdict, peak=peaks[r], windows=counts[r]
            )
        )
    return out


def _saturated(
    V: np.ndarray, ts: float, t_from: float, t_to: float, v_max: float | np.ndarray | None
) -> list[bool]:
    """Per run (runs, joints, ticks): whether some |V_j| reaches ``v_max`` in [t_from, t_to]."""
    if v_max is None:
        return [False] * V.shape[0]
    k0, k1 = round(t_from / ts), round(t_to / ts) + 1
    lim = _per_joint_limit(v_max) * (1.0 - 1e-9)
    return np.any(np.abs(V[..., k0:k1]) >= lim, axis=(1, 2)).tolist()


#: the verdicts that state a measured z = -1 growth (the others say nothing about the mode)
MEASURED_VERDICTS = ("stable", "marginal", "unstable")


def disagrees(measured: str, design: str) -> bool:
    """Whether a run's measured z = -1 verdict (:class:`AlternatingSummary`) contradicts the
    design check's eigenvalue verdict on the same loop
    (:meth:`robotfmu.design.discrete_loops.SampledDataCheck.verdict`): the measurement said
    something and exactly one of the two is "unstable" (marginal against stable is within the
    estimate's resolution, :data:`GROWTH_TOL`)."""
    if measured not in MEASURED_VERDICTS:
        return False
    return (measured == "unstable") != (design == "unstable")


def z_minus_one_mode(
    V: np.ndarray, ts: float, *, v_max: float | np.ndarray | None = None
) -> AlternatingSummary:
    """The z = -1 mode of a run as every report states it -- ``robotfmu run``'s notes, the T_s
    sweep, a study's rows, README: :func:`alternating_summary` of the voltages ``V`` (ticks
    t_k = k ``ts`` from 0) over the whole run, the 10-tick windows that reach the amplifier
    limit ``v_max`` [V] left out. One estimator, one window: the tests hold README's numbers
    to it (tests/test_readme_claims.py)."""
    return z_minus_one_modes(np.asarray(V, dtype=float)[None], ts, v_max=v_max)[0]


def z_minus_one_modes(
    V: np.ndarray, ts: float, *, v_max: float | np.ndarray | None = None
) -> list[AlternatingSummary]:
    """:func:`z_minus_one_mode` of runs stacked on a first axis (runs, ticks[, joints])."""
    V = np.asarray(V, dtype=float)
    return alternating_summaries(V, ts, 0.0, (V.shape[1] - 1) * ts, v_max=v_max)
