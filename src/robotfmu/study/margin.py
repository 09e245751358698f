"""A margin search: the largest value of one factor that the controller tolerates, in the
sense of a probability over the Monte-Carlo draws of the spec's random factors. The spec's
``[margin]`` section, its validation, and the statistics (no Dask here: see
:mod:`~robotfmu.study.margin_run`)::

    [margin]
    factor = "payload_mass"      # the factor searched (numeric; not drawn, not set by a variant)
    range = [0.0, 4.0]           # [low, high] in the factor's units
    metric = "max_error"         # the run metric compared with limit (METRICS)
    limit = 0.008                # default: error_limit (max_error, rms_error), else required
    probability = 0.05           # tolerated P(metric > limit) over the draws
    draws = 40                   # Monte-Carlo draws (common random numbers at every step)
    tolerance = 0.05             # bisection bracket width [factor units] at which to stop
    confidence = 0.9             # of the order-statistics interval of the answer
    [margin.fixed]               # other factors' values (default: their [base] values)
    nominal_mass_scale = 1.0

The model (assumptions): for draw i (the random factors' values theta_i) the metric m(x, theta_i)
is non-decreasing in the factor x, so draw i has a threshold x_i = inf{x : m(x, theta_i) > limit}
and exceeds exactly for x >= x_i. Then P(exceed at x) = F(x) = P(X <= x), estimated by
F_n(x) = #{x_i <= x} / n. With k = floor(n p), F_n(x) <= p exactly for x < x_(k+1) (order
statistic k+1 of the x_i): the answer is x* = x_(k+1), "up to x*, at most a fraction p of the
draws exceed the limit"; it estimates the p-quantile q_p of X. Bisection knows x_i only within
its bracket (a_i, b_i], and order statistics are monotone in the data, so
x_(k+1) is in (a_(k+1), b_(k+1)] (the resolution). Distribution-free interval (F continuous):
P(x_(l) <= q_p <= x_(u)) = B(u - 1; n, p) - B(l - 1; n, p), B the binomial CDF
(:func:`quantile_interval`); reported as [a_(l), b_(u)], which covers x_(l)..x_(u) whatever the
bisection. A draw with no exceeding within the range has x_i > high (censored), one exceeding
already at ``low`` has x_i <= low: the order statistics need only which side they are on.
A failed run (status error) counts as exceeding (a conservative choice, counted in the report).

T_s (``factor = "ts"``) is searched on its admissible values only, T_s = t_end / k for the whole
numbers k that put it in the range (:func:`ts_ladder`: every run must tick exactly at t_end),
bisecting the index of that ladder down to adjacent values (or to ``tolerance``, if given);
its answer is then the ladder value ``lo`` of the bracket: the largest T_s known to be
tolerated.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from .factors import BASE_ONLY, Distribution, factor_def, is_raw

__all__ = [
    "METRICS",
    "MarginAnswer",
    "MarginSpec",
    "answer",
    "bisection_steps",
    "ts_ladder",
    "draws_for_lower_end",
    "metric_column",
    "parse_margin",
    "quantile_interval",
]

#: metric name -> (table column stem, unit, words); ``<name>_j<k>``: joint k only
METRICS: dict[str, tuple[str, str, str]] = {
    "max_error": ("max_error", "rad", "max |e|"),
    "rms_error": ("rms_error", "rad", "RMS e"),
    "peak_voltage": ("peak_voltage", "V", "peak |V|"),
    "saturation_time": ("saturation_time", "s", "time in saturation"),
    "energy": ("energy", "J", "energy drawn"),
}
_ERROR_METRICS = ("max_error", "rms_error")
_PER_JOINT = re.compile(r"^([a-z_]+)_j(\d+)$")
_KEYS = ("factor", "range", "metric", "limit", "probability", "draws", "tolerance",
         "confidence", "fixed", "check")  # fmt: skip
MAX_DRAWS = 10_000
#: the most admissible T_s values a T_s search may span (t_end / k for consecutive k)
MAX_LADDER = 100_000


@dataclass(frozen=True)
class MarginSpec:
    """A validated ``[margin]`` section (see the module docstring)."""

    factor: str
    low: float
    high: float
    metric: str
    limit: float
    probability: float
    draws: int
    tolerance: float
    confidence: float
    fixed: tuple[tuple[str, Any], ...]
    check: bool = True
    unit: str = ""
    #: the admissible values of a discrete factor (T_s: :func:`ts_ladder`), ascending; () for a
    #: continuous one
    ladder: tuple[float, ...] = ()

    @property
    def column(self) -> str:
        """The run metric's key in a row (e.g. max_error_rad)."""
        return metric_column(self.metric)

    @property
    def metric_unit(self) -> str:
        return _metric_parts(self.metric)[1]

    def to_data(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "factor": self.factor,
            "range": [self.low, self.high],
            "metric": self.metric,
            "limit": self.limit,
            "probability": self.probability,
            "draws": self.draws,
            "tolerance": self.tolerance,
            "confidence": self.confidence,
            "check": self.check,
        }
        if self.fixed:
            out["fixed"] = dict(self.fixed)
        return out

    def criterion(self) -> str:
        """The criterion in words with units."""
        words = _metric_parts(self.metric)[2]
        return (
            f"P({words} > {self.limit:g} {self.metric_unit}) <= {self.probability:g} over the "
            f"Monte-Carlo draws"
        )


def _metric_parts(name: str) -> tuple[str, str, str]:
    m = _PER_JOINT.match(name)
    if m and m.group(1) in METRICS:
        stem, unit, words = METRICS[m.group(1)]
        return f"{stem}_j{m.group(2)}", unit, f"{words} of joint {m.group(2)}"
    if name in METRICS:
        return METRICS[name]
    raise KeyError(name)


def metric_column(name: str) -> str:
    """``max_error`` -> ``max_error_rad``, ``peak_voltage_j2`` -> ``peak_voltage_j2_V``."""
    stem, unit, _ = _metric_parts(name)
    return f"{stem}_{unit}"


def _num(v: Any, where: str, unit: str = "") -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{where} = {v!r}: must be a finite number" + (f" [{unit}]" if unit
                                                                           else ""))  # fmt: skip
    return float(v)


def parse_margin(raw: Any, spec_parts: dict[str, Any]) -> MarginSpec:
    """Validate ``[margin]``; ValueError naming the key and the value. ``spec_parts``: the
    spec's ``factors``, ``variants``, ``n`` (joints), ``error_limit``, ``base``."""
    if not isinstance(raw, dict):
        raise ValueError(f"[margin] must be a table, not {raw!r}")
    unknown = sorted(set(raw) - set(_KEYS))
    if unknown:
        raise ValueError(f"[margin]: unknown key(s) {unknown}; it takes {list(_KEYS)}")
    factors, variants, n = spec_parts["factors"], spec_parts["variants"], spec_parts["n"]
    name = raw.get("factor")
    if not isinstance(name, str) or not name:
        raise ValueError(f"[margin] factor = {name!r}: required, the name of the factor searched")
    where = f"[margin] factor = {name!r}"
    if name in BASE_ONLY:
        raise ValueError(f"{where}: a base-only field, not a factor")
    fdef = None if is_raw(name) else factor_def(name, n)
    if fdef is not None and fdef.type is not float:
        raise ValueError(f"{where}: not a continuous number (a {fdef.type.__name__} factor)")
    if isinstance(factors.get(name), Distribution):
        raise ValueError(f"{where}: [factors] draws it at random; the searched factor is not")
    for v in variants:
        if name in dict(v.values):
            raise ValueError(f"{where}: variant {v.name!r} sets it; the search varies it")
    if fdef is None and name not in spec_parts["base"] and name not in factors:
        raise ValueError(
            f"{where}: an FMU parameter is searched only if [base] (or [factors]) gives it too "
            f"([base] {name} = ...), so that its name is checked against the FMUs before any run"
        )
    unit = "" if fdef is None else fdef.unit
    rng = raw.get("range")
    if not isinstance(rng, list) or len(rng) != 2:
        raise ValueError(f"[margin] range = {rng!r}: required, [low, high] [{unit}]")
    lo, hi = (_num(x, f"[margin] range[{i}]", unit) for i, x in enumerate(rng))
    if fdef is not None:
        lo, hi = fdef.check(lo, "[margin] range[0]"), fdef.check(hi, "[margin] range[1]")
    if not lo < hi:
        raise ValueError(f"[margin] range = {rng!r}: needs low < high")
    ladder: tuple[float, ...] = ()
    if name == "ts":
        ladder = ts_ladder(spec_parts["base"]["t_end"], lo, hi)
        lo, hi = ladder[0], ladder[-1]
    metric = raw.get("metric", "max_error")
    try:
        _metric_parts(metric) if isinstance(metric, str) else _metric_parts("")
    except KeyError:
        raise ValueError(
            f"[margin] metric = {metric!r}: must be one of {list(METRICS)} (or <metric>_j<k>, "
            "one joint's)"
        ) from None
    m = _PER_JOINT.match(metric)
    if m and not 1 <= int(m.group(2)) <= n:
        raise ValueError(f"[margin] metric = {metric!r}: the robot has joints 1..{n}")
    munit = _metric_parts(metric)[1]
    base_metric = m.group(1) if m else metric
    if "limit" in raw:
        limit = _num(raw["limit"], "[margin] limit", munit)
        if limit < 0:
            raise ValueError(f"[margin] limit = {raw['limit']!r}: must be >= 0 [{munit}]")
    elif base_metric in _ERROR_METRICS:
        limit = float(spec_parts["error_limit"])
    else:
        raise ValueError(f"[margin] limit: required for metric = {metric!r} [{munit}]")
    p = raw.get("probability", 0.05)
    if not 0 < _num(p, "[margin] probability") < 1:
        raise ValueError(f"[margin] probability = {p!r}: must be in (0, 1)")
    conf = raw.get("confidence", 0.9)
    if not 0 < _num(conf, "[margin] confidence") < 1:
        raise ValueError(f"[margin] confidence = {conf!r}: must be in (0, 1)")
    draws = raw.get("draws", 40)
    if isinstance(draws, bool) or not isinstance(draws, int) or not 1 <= draws <= MAX_DRAWS:
        raise ValueError(f"[margin] draws = {draws!r}: must be a whole number in 1..{MAX_DRAWS}")
    tol = raw.get("tolerance", 0.0 if ladder else (hi - lo) / 64)
    tol = _num(tol, "[margin] tolerance", unit)
    if not (0 < tol < hi - lo or (ladder and tol == 0)):  # a ladder's 0: to adjacent values
        raise ValueError(
            f"[margin] tolerance = {raw.get('tolerance')!r}: must be > 0 and below the range's "
            f"width {hi - lo:g} [{unit}]"
        )
    check = raw.get("check", True)
    if not isinstance(check, bool):
        raise ValueError(f"[margin] check = {check!r}: must be true or false")
    fixed_raw = raw.get("fixed", {})
    if not isinstance(fixed_raw, dict):
        raise ValueError(f"[margin.fixed] must be a table, not {fixed_raw!r}")
    fixed = []
    for key, val in fixed_raw.items():
        w = f"[margin.fixed] {key}"
        if key not in factors:
            raise ValueError(f"{w}: not a factor of [factors] ({list(factors)})")
        if key == name:
            raise ValueError(f"{w}: the searched factor cannot be fixed")
        if is_raw(key):
            if isinstance(val, bool) or not isinstance(val, int | float | bool):
                raise ValueError(f"{w} = {val!r}: an FMU parameter takes a finite number")
            fixed.append((key, val))
        else:
            fixed.append((key, factor_def(key, n).check(val, w)))
    random = [k for k, f in factors.items() if isinstance(f, Distribution)]
    if draws > 1 and not [k for k in random if k not in dict(fixed)]:
        raise ValueError(
            f"[margin] draws = {draws}: no factor is drawn at random, so every draw would be "
            "the same run (give a distribution in [factors] or draws = 1)"
        )
    return MarginSpec(name, lo, hi, metric, limit, float(p), draws, tol, float(conf),
                      tuple(fixed), check, unit, ladder)  # fmt: skip


def ts_ladder(t_end: float, low: float, high: float) -> tuple[float, ...]:
    """The admissible T_s of a search over [low, high] [s]: t_end / k for every whole k with
    low <= t_end / k <= high (within the tick rule's 1e-9 relative slack), ascending.
    ValueError (naming the range) if fewer than two, or more than :data:`MAX_LADDER`."""
    slack = 1e-9
    k_lo = max(1, math.ceil(t_end / high * (1 - slack)))
    k_hi = math.floor(t_end / low * (1 + slack))
    where = f"[margin] range = [{low!r}, {high!r}] s"
    if k_hi - k_lo + 1 < 2:
        raise ValueError(
            f"{where}: holds {max(0, k_hi - k_lo + 1)} admissible T_s (T_s = t_end / k must "
            f"divide t_end = {t_end!r} s); widen it, e.g. to [{t_end / (k_lo + 1):.6g}, "
            f"{t_end / k_lo:.6g}]"
        )
    if k_hi - k_lo + 1 > MAX_LADDER:
        raise ValueError(
            f"{where}: spans {k_hi - k_lo + 1} admissible T_s (t_end / k, k = {k_lo}..{k_hi}), "
            f"more than {MAX_LADDER}: raise low"
        )
    return tuple(t_end / k for k in range(k_hi, k_lo - 1, -1))


def bisection_steps(m: MarginSpec) -> int:
    """Bisection steps after the two ends: the smallest s with (high - low) / 2^s <= tol; on a
    ladder of L values, the most that bisecting its index takes, ceil(log2(L - 1))."""
    if m.ladder:
        return max(0, math.ceil(math.log2(len(m.ladder) - 1) - 1e-12))
    return max(0, math.ceil(math.log2((m.high - m.low) / m.tolerance) - 1e-12))


# -- the statistics ----------------------------------------------------------------------------
def quantile_interval(n: int, p: float, confidence: float) -> tuple[int, int, float]:
    """Order-statistic ranks (l, u), 1-based, of a distribution-free interval [x_(l), x_(u)]
    for the p-quantile q_p of n draws (F continuous): P(x_(l) <= q_p) = 1 - B(l - 1; n, p),
    P(q_p <= x_(u)) = B(u - 1; n, p), so the coverage is B(u - 1) - B(l - 1). Two-sided
    (alpha = 1 - confidence): l the largest with B(l - 1) <= alpha / 2, u the smallest with
    B(u - 1) >= 1 - alpha / 2. When one end does not exist (l = 0: (1 - p)^n > alpha / 2, too
    few draws for a lower end; u = n + 1: no upper end), the other is one-sided at the full
    ``confidence`` (B(u - 1) >= confidence, or B(l - 1) <= alpha). Returns (l, u, coverage)."""
    from scipy.stats import binom

    alpha = 1.0 - confidence
    cdf = binom.cdf(np.arange(n + 1), n, p)  # cdf[j] = B(j)

    def lower(a: float) -> int:
        return max((j for j in range(1, n + 1) if cdf[j - 1] <= a), default=0)

    def upper(a: float) -> int:
        return min((j for j in range(1, n + 1) if cdf[j - 1] >= 1 - a), default=n + 1)

    lo, hi = lower(alpha / 2), upper(alpha / 2)
    if lo == 0 and hi <= n:
        hi = upper(alpha)
    elif hi == n + 1 and lo >= 1:
        lo = lower(alpha)
    c_hi = 1.0 if hi == n + 1 else float(cdf[hi - 1])
    c_lo = 0.0 if lo == 0 else float(cdf[lo - 1])
    return lo, hi, c_hi - c_lo


def draws_for_lower_end(p: float, confidence: float) -> int:
    """The fewest draws for which :func:`quantile_interval` has a lower end:
    (1 - p)^n <= (1 - confidence) / 2."""
    return math.ceil(math.log((1.0 - confidence) / 2) / math.log(1.0 - p) - 1e-12)


@dataclass(frozen=True)
class MarginAnswer:
    """One variant's answer: the boundary x* = x_(k+1) within [lo, hi] (bisection resolution),
    its interval [ci_lo, ci_hi] (nan: beyond the draws) with its coverage, and the counts.
    ``below``: more than p of the draws exceed already at ``low``; ``above``: at most p exceed
    anywhere in the range (x* > high)."""

    lo: float
    hi: float
    ci_lo: float
    ci_hi: float
    coverage: float
    n: int
    k: int
    censored: int
    at_low: int
    below: bool
    above: bool
    #: searched on a ladder of admissible values (T_s): the estimate is ``lo``, the largest
    #: admissible value known to be tolerated
    discrete: bool = False

    @property
    def estimate(self) -> float:
        if self.below or self.above:
            return math.nan
        return self.lo if self.discrete else 0.5 * (self.lo + self.hi)


def answer(lower: np.ndarray, upper: np.ndarray, m: MarginSpec) -> MarginAnswer:
    """The answer from the draws' threshold brackets x_i in (lower_i, upper_i] (lower = -inf:
    exceeded at low; upper = inf: censored, never exceeded up to high)."""
    lower, upper = np.sort(np.asarray(lower, float)), np.sort(np.asarray(upper, float))
    n = len(lower)
    k = math.floor(n * m.probability + 1e-12)
    l_rank, u_rank, cov = quantile_interval(n, m.probability, m.confidence)
    lo, hi = float(lower[k]), float(upper[k])  # order statistic k + 1
    below, above = hi <= m.low, lo >= m.high
    ci_lo = float(lower[l_rank - 1]) if l_rank >= 1 else math.nan
    ci_hi = float(upper[u_rank - 1]) if u_rank <= n else math.nan
    return MarginAnswer(
        lo=lo, hi=hi, ci_lo=ci_lo, ci_hi=ci_hi, coverage=cov, n=n, k=k,
        censored=int(np.sum(np.isinf(upper))), at_low=int(np.sum(np.isinf(lower))),
        below=bool(below), above=bool(above), discrete=bool(m.ladder),
    )  # fmt: skip
