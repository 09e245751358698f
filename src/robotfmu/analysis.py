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
    "alternating_component",
    "alternating_growth",
    "ALTERNATING_FLOOR_V",
    "ALTERNATING_MIN_WINDOWS",
    "GROWTH_TOL",
    "AlternatingSummary",
    "alternating_summary",
    "MEASURED_VERDICTS",
    "disagrees",
    "z_minus_one_mode",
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
    T_s). Non-finite samples count as divergence: max error = inf."""
    e = np.asarray(e, dtype=float)
    V = np.asarray(V, dtype=float)
    finite = np.isfinite(e)
    diverged = not finite.all()
    ee = np.where(finite, e, np.inf) if diverged else e
    abs_v = np.abs(V)
    if len(V) and np.isfinite(abs_v).all():
        peak = abs_v.max(axis=0)
    else:  # NaN counts as inf, inf as the largest float
        peak = np.max(np.abs(np.nan_to_num(V, nan=np.inf)), axis=0)
    out: dict[str, np.ndarray | float] = {
        "max_error": np.max(np.abs(ee), axis=0),
        "rms_error": np.sqrt(np.mean(ee**2, axis=0)),
        "peak_voltage": peak,
        "diverged": bool(diverged),
    }
    if voltage_limit is not None:
        sat = abs_v >= np.asarray(voltage_limit) - tol_v
        out["saturation_time"] = sat.sum(axis=0) * float(ts)
        idx = np.flatnonzero(sat.any(axis=1))
        out["first_saturation"] = float(t[idx[0]]) if idx.size else math.nan
    return out


def alternating_component(V: np.ndarray) -> np.ndarray:
    """The z = -1 (alternating, period 2 T_s) component of a sampled signal, per tick: the signal
    high-passed by the fourth difference and demodulated by (-1)^k,
    a_k = (-1)^k (V_k - 4 V_{k-1} + 6 V_{k-2} - 4 V_{k-3} + V_{k-4}) / 16 (0 for k < 4).
    For V_k = A_k (-1)^k + a smooth part, a_k = A_k up to O(T_s^4 d4V/dt4) and the slow change
    of A_k: a mode at z = -rho shows as |a_k| ~ rho^k (rho > 1: unstable; rho = 1: the marginal
    mode the Tustin compensator leaves on the unit circle)."""
    V = np.asarray(V, dtype=float)
    a = np.zeros_like(V)
    sign = np.where(np.arange(V.shape[0]) % 2 == 0, 1.0, -1.0)
    if V.ndim > 1:
        sign = sign[:, None]
    if V.shape[0] > 4:
        d4 = V[4:] - 4.0 * V[3:-1] + 6.0 * V[2:-2] - 4.0 * V[1:-3] + V[:-4]
        a[4:] = sign[4:] * d4 / 16.0
    return a


#: the growth estimate says nothing below this envelope of the alternating component [V]: there
#: it is the trace of the reference's jerk steps (start and end of the move) in the fourth
#: difference -- up to 4.4 mV for one or two 10-tick windows in the stable runs of the T_s sweep
#: (PUMA 560, 1-20 ms) -- and integration noise, not a mode
ALTERNATING_FLOOR_V = 1e-3
#: ... nor with fewer than this many 10-tick windows above the floor and unsaturated
ALTERNATING_MIN_WINDOWS = 3


def _envelope(V: np.ndarray) -> np.ndarray:
    """max_j |a_k|: the alternating component's magnitude per tick, largest over the joints."""
    a = np.abs(alternating_component(V))
    return np.max(a, axis=1) if a.ndim > 1 else a


def _growth_windows(
    V: np.ndarray,
    a: np.ndarray,
    ts: float,
    t_from: float,
    t_to: float,
    floor: float,
    v_max: float | np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(window starts k, envelope of ``a`` (:func:`_envelope` of ``V``) per 10-tick window,
    usable mask: envelope >= ``floor`` and no |V_j| at ``v_max``) over [t_from, t_to];
    ValueError below two windows."""
    k0, k1 = round(t_from / ts), round(t_to / ts)
    starts = np.arange(k0, k1 - 9, 10)
    if len(starts) < 2:
        raise ValueError(f"alternating_growth: [{t_from}, {t_to}] s is too short for T_s = {ts}")
    whole = k0 >= 0 and starts[-1] + 10 <= len(a)  # every window 10 ticks: one reshape
    span = slice(k0, k0 + 10 * len(starts))
    if whole:
        env = a[span].reshape(len(starts), 10).max(axis=1)
    else:
        env = np.array([a[s : s + 10].max() for s in starts])
    ok = env >= floor
    if v_max is not None:
        lim = np.asarray(v_max, dtype=float) * (1.0 - 1e-9)
        sat = np.any(np.abs(V.reshape(len(V), -1)) >= lim, axis=1)
        if whole:
            ok &= ~sat[span].reshape(len(starts), 10).any(axis=1)
        else:
            ok &= ~np.array([sat[s : s + 10].any() for s in starts])
    return starts, env, ok


def _growth(starts: np.ndarray, env: np.ndarray, ok: np.ndarray, floor: float) -> float:
    """exp of the least-squares slope of log envelope over the usable windows (NaN: too few)."""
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
    V = np.asarray(V, dtype=float)
    starts, env, ok = _growth_windows(V, _envelope(V), ts, t_from, t_to, floor, v_max)
    return _growth(starts, env, ok, floor)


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
    reaching ``v_max`` [V] left out as in :func:`alternating_growth`."""
    from robotfmu.design.jury import verdict_from_poles

    V = np.asarray(V, dtype=float)
    a = _envelope(V)
    try:
        starts, env, ok = _growth_windows(V, a, ts, t_from, t_to, ALTERNATING_FLOOR_V, v_max)
        rho = _growth(starts, env, ok, ALTERNATING_FLOOR_V)
        peak, windows = float(env.max()), int(ok.sum())
    except ValueError:  # fewer than two 10-tick windows
        rho, peak, windows = math.nan, math.nan, 0
    end = float(a[-max(10, len(a) // 20) :].max()) if len(a) else math.nan
    verdict = verdict_from_poles([rho], tol=GROWTH_TOL) if math.isfinite(rho) else ""
    if verdict in ("marginal", "unstable") and not end >= ALTERNATING_FLOOR_V:
        # a mode that does not decay is still there at the end: below the floor there, the
        # windows above it were transients (the reference's jerk steps), not a mode
        rho, verdict = math.nan, ""
    if not verdict:
        k0, k1 = round(t_from / ts), round(t_to / ts) + 1
        lim = None if v_max is None else np.asarray(v_max, dtype=float) * (1.0 - 1e-9)
        window = V.reshape(len(V), -1)[k0:k1]
        saturated = lim is not None and bool(np.any(np.abs(window) >= lim))
        verdict = "saturated" if saturated else "below floor"
    return AlternatingSummary(
        growth=rho, end_amplitude=end, verdict=verdict, peak=peak, windows=windows
    )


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
    V = np.asarray(V, dtype=float)
    return alternating_summary(V, ts, 0.0, (len(V) - 1) * ts, v_max=v_max)
