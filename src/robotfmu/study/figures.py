"""A study's figures (PNG, matplotlib on Agg), from ``runs.csv``:

- ``metrics_vs_<factor>.png``: each metric against the factor, one colour per variant: every
  run as a dot, the median as a line and the Monte-Carlo spread (min-max over the runs at the
  same value; for a drawn factor, per quantile bin) as a band;
- ``probability_vs_<factor>.png``: the fraction of runs whose max |e| exceeds the error limit
  (0.008 rad by default) and of runs that saturate the amplifier;
- ``stability_map.png``: over two factors, the median z = -1 growth factor per cell (red: the
  mode grows, the loop is unstable), with the percentage of runs above the error limit.

Failed runs (status "error") are left out of the metrics and counted in the titles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from robotfmu.analysis import ALTERNATING_FLOOR_V
from robotfmu.plotting import pyplot, save_figure

from .factors import Levels, factor_def, is_raw
from .spec import StudySpec
from .table import read_rows

__all__ = ["FIGURE_METRICS", "axis_label", "study_figures"]

#: (column, axis label, log scale)
FIGURE_METRICS: tuple[tuple[str, str, bool], ...] = (
    ("max_error_rad", "max |e| over joints [rad]", True),
    ("rms_error_rad", "max RMS e over joints [rad]", True),
    ("peak_voltage_V", "peak |V| [V]", False),
    ("saturation_time_s", "time in saturation [s]", False),
    ("growth_per_tick", "z = -1 growth per tick [1]", False),
    ("energy_J", "energy drawn [J]", False),
)
_BINS = 8


def _groups(spec: StudySpec, rows: list[dict], factor: str) -> tuple[list, list[list[dict]], bool]:
    """(x positions or labels, rows per position, categorical) for ``factor``: the levels of a
    list or range; quantile bins (their median) for a drawn number; the names of a choice."""
    f = spec.factors[factor]
    values = [r[factor] for r in rows]
    if isinstance(f, Levels) or f.kind in ("choice", "integers"):
        levels = list(f.values) if isinstance(f, Levels) else sorted(set(values), key=str)
        categorical = any(isinstance(v, str | bool) for v in levels)
        pairs = [(v, [r for r in rows if r[factor] == v]) for v in levels]
        pairs = [(v, g) for v, g in pairs if g]
        return [v for v, _ in pairs], [g for _, g in pairs], categorical
    x = np.asarray(values, dtype=float)
    edges = np.unique(np.quantile(x, np.linspace(0, 1, _BINS + 1))) if len(x) else np.array([])
    if len(edges) < 2:
        return [float(np.median(x))] if len(x) else [], [rows] if rows else [], False
    which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    pos, groups = [], []
    for b in range(len(edges) - 1):
        members = [r for r, w in zip(rows, which, strict=True) if w == b]
        if members:
            pos.append(float(np.median([m[factor] for m in members])))
            groups.append(members)
    return pos, groups, False


def _label(p: Any) -> str:
    return f"{p:.3g}" if isinstance(p, float) else str(p)


def _variants(spec: StudySpec, rows: list[dict]) -> list[tuple[str, list[dict]]]:
    return [(v.name, [r for r in rows if r["variant"] == v.name]) for v in spec.variants]


def _colors(k: int):
    plt = pyplot()
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(k)]


def axis_label(spec: StudySpec, factor: str) -> str:
    """``factor`` with its unit in brackets (:data:`~robotfmu.study.factors.FACTORS`; an FMU
    parameter set by name: the FMU's own unit, not known here)."""
    if is_raw(factor):
        return f"{factor} (FMU parameter)"
    unit = factor_def(factor, spec.robot.n).unit
    return f"{factor} [{unit}]" if unit else factor


def _xaxis(ax, positions: Sequence, categorical: bool, label: str) -> list[float]:
    if categorical:
        ax.set_xticks(range(len(positions)), [_label(p) for p in positions], fontsize=7)
        ax.set_xlabel(label)
        return list(range(len(positions)))
    ax.set_xlabel(label)
    xs = [float(p) for p in positions]
    if len(set(xs)) == 1:  # one level ran: a span around it, not identical limits
        d = 0.1 * abs(xs[0]) or 0.5
        ax.set_xlim(xs[0] - d, xs[0] + d)
    return xs


def _footer_text(spec: StudySpec, rows: list[dict], failed: int) -> str:
    return (
        f"study {spec.name}: {len(rows)} runs ok, {failed} failed; FMU co-simulation "
        f"(robotfmu.master, FMI {spec.base['fmi_version']}); electrical constants ASSUMED"
    )


def _footer(fig, spec: StudySpec, rows: list[dict], failed: int) -> None:
    fig.text(0.01, 0.005, _footer_text(spec, rows, failed), fontsize=7, color="0.35")


def metric_figure(spec: StudySpec, ok: list[dict], failed: int, factor: str, path: Path) -> Path:
    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(12.0, 6.8), dpi=100)
    variants = _variants(spec, ok)
    colors = _colors(len(variants))
    for ax, (col, label, log) in zip(axes.flat, FIGURE_METRICS, strict=True):
        for (vname, vrows), color in zip(variants, colors, strict=True):
            pos, groups, cat = _groups(spec, vrows, factor)
            if not groups:
                continue
            xs = _xaxis(ax, pos, cat, axis_label(spec, factor))
            ys = [np.asarray([r[col] for r in g], dtype=float) for g in groups]
            med = [float(np.nanmedian(y)) if np.any(np.isfinite(y)) else math.nan for y in ys]
            lo = [float(np.nanmin(y)) if np.any(np.isfinite(y)) else math.nan for y in ys]
            hi = [float(np.nanmax(y)) if np.any(np.isfinite(y)) else math.nan for y in ys]
            for x, y in zip(xs, ys, strict=True):
                ax.plot(np.full(len(y), x), y, ".", color=color, alpha=0.25, ms=3)
            ax.fill_between(xs, lo, hi, color=color, alpha=0.15, lw=0)
            ax.plot(xs, med, "-o", color=color, ms=3, lw=1.2, label=vname)
        if col == "max_error_rad":
            ax.axhline(spec.error_limit, color="r", ls=":", lw=1, label=f"{spec.error_limit:g} rad")
        if col == "growth_per_tick":
            ax.axhline(1.0, color="r", ls=":", lw=1)
        values = np.asarray([r[col] for r in ok], dtype=float)
        if log and np.any(np.isfinite(values) & (values > 0)):  # log of nothing positive: warns
            ax.set_yscale("log")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=7)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(
        f"{spec.title}: metrics vs {factor} (line: median; band: min-max over the runs)",
        fontsize=10,
    )
    _footer(fig, spec, ok, failed)
    return save_figure(fig, path)


def probability_figure(
    spec: StudySpec, ok: list[dict], failed: int, factor: str, path: Path
) -> Path:
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11.0, 4.2), dpi=100)
    variants = _variants(spec, ok)
    for (vname, vrows), color in zip(variants, _colors(len(variants)), strict=True):
        pos, groups, cat = _groups(spec, vrows, factor)
        if not groups:
            continue
        for ax, test in (
            (ax1, lambda r: r["max_error_rad"] > spec.error_limit),
            (ax2, lambda r: r["saturation_time_s"] > 0),
        ):
            xs = _xaxis(ax, pos, cat, axis_label(spec, factor))
            ax.plot(xs, [np.mean([test(r) for r in g]) for g in groups], "-o", color=color,
                    ms=3, label=vname)  # fmt: skip
    ax1.set_ylabel(f"P(max |e| > {spec.error_limit:g} rad)")
    ax2.set_ylabel("P(amplifier saturates)")
    for ax in (ax1, ax2):
        ax.set_ylim(-0.03, 1.03)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{spec.title}: probability vs {factor}", fontsize=10)
    _footer(fig, spec, ok, failed)
    return save_figure(fig, path)


def stability_pair(spec: StudySpec) -> tuple[str, str] | None:
    """The stability map's two factors: the spec's ``[figures] stability_map``, else the first
    two numeric factors."""
    if spec.stability_map:
        return spec.stability_map
    numeric = [k for k in spec.factors if spec.value_type(k) in (int, float)]
    return (numeric[0], numeric[1]) if len(numeric) >= 2 else None


def stability_map(spec: StudySpec, ok: list[dict], failed: int, path: Path) -> Path | None:
    pair = stability_pair(spec)
    if pair is None:
        return None
    fx, fy = pair
    plt = pyplot()
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.patches import Rectangle

    variants = [(n, r) for n, r in _variants(spec, ok) if r]  # a variant not run: no panel
    if not variants:
        return None
    ncol = min(2, len(variants))
    nrow = math.ceil(len(variants) / ncol)
    fig, axes = plt.subplots(
        nrow,
        ncol,
        figsize=(5.5 * ncol + 1.0, 4.2 * nrow + 0.6),
        dpi=100,
        squeeze=False,
        layout="constrained",
    )
    cells = []
    for vname, vrows in variants:
        px, gx, _ = _groups(spec, vrows, fx)
        grid = []
        for g in gx:
            py, gy, _ = _groups(spec, g, fy)
            grid.append(dict(zip([_label(p) for p in py], gy, strict=True)))
        ylabels = [_label(p) for p in _groups(spec, vrows, fy)[0]]
        cells.append((vname, [_label(p) for p in px], ylabels, grid))
    growth = [
        float(np.nanmedian([r["growth_per_tick"] for r in g]))
        for _, _, _, grid in cells
        for col in grid
        for g in col.values()
        if g and np.any(np.isfinite([r["growth_per_tick"] for r in g]))
    ]
    span = max([abs(g - 1.0) for g in growth] + [1e-3])
    norm = TwoSlopeNorm(vmin=1.0 - span, vcenter=1.0, vmax=1.0 + span)
    mesh = None
    for ax, (vname, xl, yl, grid) in zip(axes.flat, cells, strict=False):
        z = np.full((len(yl), len(xl)), np.nan)
        for i, col in enumerate(grid):
            for j, y in enumerate(yl):
                g = col.get(y, [])
                if not g:  # not run (a partial study): hatched, not grey
                    ax.add_patch(Rectangle((i - 0.5, j - 0.5), 1, 1, facecolor="w",
                                           hatch="///", edgecolor="0.75", lw=0))  # fmt: skip
                    ax.text(i, j, "not run", ha="center", va="center", fontsize=5, color="0.4")
                    continue
                vals = [r["growth_per_tick"] for r in g]
                if np.any(np.isfinite(vals)):  # the runs where the estimate says something
                    z[j, i] = float(np.nanmedian(vals))
                p = np.mean([r["max_error_rad"] > spec.error_limit for r in g])
                dark = np.isfinite(z[j, i]) and abs(float(norm(z[j, i])) - 0.5) > 0.3
                ax.text(i, j, f"{100 * p:.0f}%", ha="center", va="center", fontsize=6,
                        color="w" if dark else "k")  # fmt: skip
        cmap = plt.get_cmap("RdBu_r").with_extremes(bad="0.82")
        mesh = ax.imshow(z, origin="lower", cmap=cmap, norm=norm, aspect="auto")
        ax.set_xticks(range(len(xl)), xl, fontsize=7, rotation=45)
        ax.set_yticks(range(len(yl)), yl, fontsize=7)
        ax.set_xlabel(axis_label(spec, fx))
        ax.set_ylabel(axis_label(spec, fy))
        ax.set_title(vname, fontsize=9)
    for ax in list(axes.flat)[len(cells) :]:
        ax.axis("off")
    if mesh is not None and growth:  # no colour bar where nothing was measured
        fig.colorbar(mesh, ax=axes, shrink=0.8, label="median z = -1 growth per tick")
    import textwrap

    head = (
        f"{spec.title}: stability map (red: the z = -1 mode grows; grey: no growth to measure, "
        f"below the {1e3 * ALTERNATING_FLOOR_V:g} mV floor or saturated; hatched: not run; "
        f"cell text: runs above {spec.error_limit:g} rad)"
    )
    width = 25 * ncol + 40
    foot = textwrap.fill(_footer_text(spec, ok, failed), width)
    fig.suptitle(textwrap.fill(head, width) + f"\n{foot}", fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def study_figures(spec: StudySpec, table: str | Path, out: str | Path) -> list[Path]:
    """Every figure of the study in ``out`` (see the module docstring); [] if no run is ok."""
    rows = read_rows(table)
    ok = [r for r in rows if r["status"] == "ok"]
    failed = len(rows) - len(ok)
    if not ok:
        return []
    out = Path(out)
    paths: list[Any] = []
    for factor in spec.factors:
        paths.append(
            metric_figure(spec, ok, failed, factor, out / f"metrics_vs_{_safe(factor)}.png")
        )
        paths.append(
            probability_figure(
                spec, ok, failed, factor, out / f"probability_vs_{_safe(factor)}.png"
            )
        )
    paths.append(stability_map(spec, ok, failed, out / "stability_map.png"))
    return [p for p in paths if p is not None]


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in name)
