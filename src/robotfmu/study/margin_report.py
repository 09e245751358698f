"""The margin search in ``summary.md`` (:func:`margin_lines`) and its figure
(:func:`margin_figure`, ``margin.png``), from ``margin.csv`` (:func:`margin_state`). A variant
whose search did not finish says "not run" or "incomplete", never a number."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from .factors import Distribution
from .margin import draws_for_lower_end
from .margin_run import MarginState, VariantMargin, margin_state
from .spec import StudySpec

__all__ = ["margin_figure", "margin_lines"]

MARGIN_PNG = "margin.png"


def _g(x: float) -> str:
    return f"{x:.3g}"


def _unit(spec: StudySpec) -> str:
    u = spec.margin.unit
    return f" {u}" if u and u != "1" else ""


def answer_cell(spec: StudySpec, v: VariantMargin) -> tuple[str, str]:
    """(tolerated value, interval) of a variant, in words."""
    m, u = spec.margin, _unit(spec)
    if v.runs == 0:
        return "not run", "-"
    if not v.complete or v.answer is None:
        return f"incomplete ({v.runs} runs so far; rerun to resume)", "-"
    a = v.answer
    pct = f"{100 * m.probability:g} %"
    if a.below:
        value = f"none: more than {pct} of the draws exceed at {_g(m.low)}{u}"
    elif a.above:
        value = f"> {_g(m.high)}{u} (at most {pct} exceed anywhere in the range)"
    else:
        value = f"{_g(a.estimate)}{u} ({_g(a.lo)} .. {_g(a.hi)})"

    def end(x: float, lower: bool) -> str:
        if math.isnan(x):
            return "-"
        if math.isinf(x):
            return f"<= {_g(m.low)}" if x < 0 else f"> {_g(m.high)}"
        return _g(x)

    if a.below or a.above:
        return value, "-"
    interval = f"{end(a.ci_lo, True)} .. {end(a.ci_hi, False)}{u} ({100 * a.coverage:.0f} %)"
    return value, interval


def _ladder_words(spec: StudySpec) -> str:
    m, t_end = spec.margin, spec.base["t_end"]
    k = (round(t_end / m.high), round(t_end / m.low))
    to = f"{_g(m.tolerance)}{_unit(spec)}" if m.tolerance > 0 else "adjacent values"
    return (
        f"on the admissible values T_s = t_end / k (t_end = {_g(t_end)} s, k = {k[0]}..{k[1]}: "
        f"{len(m.ladder)} values) to {to}; tolerated: the largest admissible value of the "
        "bracket's low end"
    )


def margin_lines(spec: StudySpec, out: str | Path, state: MarginState | None = None) -> list[str]:
    """The "Margin" section of ``summary.md`` (empty without a ``[margin]``)."""
    m = spec.margin
    if m is None:
        return []
    state = state or margin_state(spec, out)
    random = [k for k, f in spec.factors.items()
              if isinstance(f, Distribution) and k not in dict(m.fixed)]  # fmt: skip
    u = _unit(spec)
    held = [f"{k} = {v:g}" if isinstance(v, int | float) else f"{k} = {v}" for k, v in m.fixed]
    lines = [
        "",
        f"## Margin: tolerated {m.factor}",
        "",
        f"Criterion: {m.criterion()} ({m.draws}: {', '.join(random) or 'none drawn'}; "
        + (f"the grid's paired samples 0..{m.draws - 1}" if spec.paired else "their own draws")
        + ", the same at every step), searched in "
        f"{_g(m.low)} .. {_g(m.high)}{u} by bisection of every draw's threshold "
        + (_ladder_words(spec) if m.ladder else f"to {_g(m.tolerance)}{u}")
        + "; the other grid factors at their base values"
        + (f", fixed: {', '.join(held)}" if held else "")
        + ". Tolerated: up to this value at most that fraction of the draws exceed the limit "
        "(the order statistic k + 1 of the draws' thresholds, k = floor(draws x probability); "
        "in brackets its bisection bracket). Interval: distribution-free, from order "
        "statistics (binomial), with its coverage; '-': the draws give no such bound. A failed "
        "run counts as exceeding.",
        "",
        f"| variant | tolerated {m.factor}{' [' + m.unit + ']' if m.unit else ''} | interval "
        "(coverage) | draws | censored (no exceeding up to high) | exceeding at low | runs "
        "| failed | monotonicity |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for v in state.variants:
        value, interval = answer_cell(spec, v)
        a = v.answer
        if a is None:
            lines.append(f"| {v.name} | {value} | - | {m.draws} | - | - | {v.runs} | "
                         f"{v.failed} | - |")  # fmt: skip
            continue
        mono = "ok" if not v.violations else f"{len(v.violations)} violation(s)"
        lines.append(
            f"| {v.name} | {value} | {interval} | {a.n} | {a.censored} | {a.at_low} | {v.runs} "
            f"| {v.failed} | {mono} |"
        )
    if any(v.answer and math.isnan(v.answer.ci_lo) for v in state.variants):
        need = draws_for_lower_end(m.probability, m.confidence)
        lines += ["", f"No lower end ('-'): with {m.draws} draws even the smallest threshold is "
                  f"above the {m.probability:g}-quantile with probability > "
                  f"{1 - m.confidence:g}; a lower end at {100 * m.confidence:g} % needs at "
                  f"least {need} draws."]  # fmt: skip
    bad = [(v.name, x) for v in state.variants for x in v.violations]
    if bad:
        lines += [
            "",
            "Monotonicity violations (the metric not non-decreasing in the factor for that "
            "draw: its threshold is the first crossing bisection found):",
            "",
        ]
        lines += [f"- {name}: {x}" for name, x in bad[:20]]
    return lines


def _points(v: VariantMargin, lo: float, hi: float) -> np.ndarray:
    """Each draw's threshold for the plot: its bracket's middle, low if it exceeded at low,
    high if censored."""
    x = 0.5 * (v.lower + v.upper)
    x = np.where(np.isinf(v.lower), lo, x)
    return np.sort(np.where(np.isinf(v.upper), hi, x))


def margin_figure(spec: StudySpec, out: str | Path, state: MarginState | None = None):
    """``out/margin.png``: per variant the empirical CDF of the draws' thresholds (the fraction
    of draws exceeding the limit at each factor value), the tolerated probability, the answer
    and its interval; None without a ``[margin]`` or any run."""
    from robotfmu.plotting import pyplot, save_figure

    from .figures import axis_label

    m = spec.margin
    if m is None:
        return None
    state = state or margin_state(spec, out)
    if not any(v.runs for v in state.variants):
        return None
    plt = pyplot()
    k = len(state.variants)
    cols = min(k, 2)
    rows = math.ceil(k / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 3.6 * rows), dpi=110, squeeze=False)
    span = m.high - m.low
    for ax, v in zip(axes.flat, state.variants, strict=False):
        ax.set_xlim(m.low - 0.03 * span, m.high + 0.03 * span)
        ax.set_ylim(-0.03, 1.03)
        ax.set_title(v.name, fontsize=10)
        ax.set_xlabel(axis_label(spec, m.factor))
        ax.set_ylabel("draws exceeding [fraction]")
        ax.axhline(m.probability, color="0.4", lw=0.8, ls="--", label=f"p = {m.probability:g}")
        a = v.answer
        if a is None:
            ax.text(0.5, 0.5, "not run" if v.runs == 0 else "incomplete", ha="center",
                    va="center", transform=ax.transAxes, color="0.4")  # fmt: skip
            continue
        x = _points(v, m.low, m.high)
        frac = np.arange(1, len(x) + 1) / len(x)
        ax.step(np.r_[m.low, x, m.high], np.r_[0.0, frac, frac[-1]], where="post", color="C0",
                label="F_n: thresholds <= x")  # fmt: skip
        if a.censored:
            ax.plot([m.high], [1.0 - a.censored / a.n], ">", color="C0",
                    label=f"{a.censored} censored (> high)")  # fmt: skip
        if a.below or a.above:
            value, _ = answer_cell(spec, v)
            ax.text(0.5, 0.5, value, ha="center", va="center", transform=ax.transAxes,
                    fontsize=8, wrap=True)  # fmt: skip
        else:
            c_lo = m.low if not math.isfinite(a.ci_lo) else a.ci_lo
            c_hi = m.high if not math.isfinite(a.ci_hi) else a.ci_hi
            open_end = ", open below" if math.isnan(a.ci_lo) else ""
            open_end += ", open above" if math.isnan(a.ci_hi) else ""
            ax.axvspan(c_lo, c_hi, color="C1", alpha=0.18,
                       label=f"interval ({100 * a.coverage:.0f} %{open_end})")  # fmt: skip
            ax.axvline(a.estimate, color="C1", lw=1.5,
                       label=f"tolerated {_g(a.estimate)}{_unit(spec)}")  # fmt: skip
        ax.legend(fontsize=7, loc="lower right")
    for ax in list(axes.flat)[k:]:
        ax.set_visible(False)
    title = f"{spec.name}: tolerated {m.factor}, {m.criterion()}"
    fig.suptitle(textwrap.fill(title, width=13 * 5 * cols), fontsize=9)  # ~13 characters/inch
    return save_figure(fig, Path(out) / MARGIN_PNG)
