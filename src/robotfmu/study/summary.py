"""``summary.md`` of a study, from ``runs.csv``:

- per variant: runs, failed, max |e| (median and worst), P(max |e| > limit), P(saturation),
  the z = -1 verdicts (stable, marginal, unstable from the measured growth; below floor,
  saturated where it says nothing);
- tolerance per variant and grid factor: the range of the factor's levels around its base value
  over which every run (the other grid factors at their base values when those are levels,
  every Monte-Carlo sample) stays within the error limit, and the first level beyond;
- the worst max |e| over the samples on the stability map's two factors, per variant [mrad].
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from .design_check import disagreement_notes
from .factors import Levels, is_raw
from .figures import stability_pair
from .metrics import VERDICTS
from .spec import StudySpec
from .table import read_rows

__all__ = ["session_line", "tolerance", "write_summary"]


def _fmt(x: float, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if not math.isfinite(x):
        return "-" if math.isnan(x) else "inf"
    return f"{x:.{digits}g}"


def _at_base(spec: StudySpec, rows: list[dict], *keep: str) -> list[dict]:
    """Rows with every grid factor but those in ``keep`` at its base value (when that is one of
    its levels)."""
    out = rows
    for name in spec.grid_factors:
        if name in keep:
            continue
        base = spec.base.get(name)
        if base in spec.factors[name].values:
            out = [r for r in out if r[name] == base]
    return out


def tolerance(spec: StudySpec, rows: list[dict], factor: str) -> dict[str, Any]:
    """For grid factor ``factor`` over ``rows`` (one variant, status ok): the contiguous levels
    around the base value at which every run stays within ``spec.error_limit``, as
    {"lo", "hi", "below", "above", "worst", "not_run"}: lo/hi the tolerated range (nan if even
    the level nearest the base exceeds the limit or did not run), below/above the first
    exceeding levels (nan: none, or the level did not run), worst the largest max |e| inside
    the range, not_run whether the range stops at (or, lo nan, starts from) a level without
    runs (a partial study: ``--limit``), so that it may reach further."""
    f = spec.factors[factor]
    assert isinstance(f, Levels)
    levels = sorted(f.values)
    sel = _at_base(spec, rows, factor)
    worst = {v: max((r["max_error_rad"] for r in sel if r[factor] == v), default=math.nan)
             for v in levels}  # fmt: skip
    base = spec.base.get(factor)
    if base is None or isinstance(base, str):
        base = levels[0]
    start = int(np.argmin([abs(v - base) for v in levels]))
    ran = [any(r[factor] == v for r in sel) for v in levels]
    ok = [r and not (worst[v] > spec.error_limit) and math.isfinite(worst[v])
          for r, v in zip(ran, levels, strict=True)]  # fmt: skip
    nan = math.nan
    if not ran[start]:
        return {"lo": nan, "hi": nan, "below": nan, "above": nan, "worst": nan, "not_run": True}
    if not ok[start]:
        return {"lo": nan, "hi": nan, "below": nan, "above": levels[start], "worst": nan,
                "not_run": False}  # fmt: skip
    i = j = start
    while i > 0 and ok[i - 1]:
        i -= 1
    while j < len(levels) - 1 and ok[j + 1]:
        j += 1
    return {
        "lo": levels[i],
        "hi": levels[j],
        # the first level beyond that ran and exceeded; nan: none, or not run
        "below": levels[i - 1] if i > 0 and ran[i - 1] else nan,
        "above": levels[j + 1] if j < len(levels) - 1 and ran[j + 1] else nan,
        "worst": max(worst[v] for v in levels[i : j + 1]),
        # the range stops at a level that did not run: it may reach further
        "not_run": (i > 0 and not ran[i - 1]) or (j < len(levels) - 1 and not ran[j + 1]),
    }


def session_line(result) -> str:
    """What this session ran (a :class:`~robotfmu.study.runner.StudyResult`), for the CLI and
    ``summary.md``."""
    if result.new == 0:
        return "nothing left to run, every run was in the table"
    runs = "1 run" if result.new == 1 else f"{result.new} runs"
    workers = "1 worker" if result.workers == 1 else f"{result.workers} workers"
    return f"{runs} in {result.elapsed_s:.1f} s on {workers}"


def write_summary(spec: StudySpec, table: str | Path, out: str | Path, result=None) -> Path:
    """Write ``out/summary.md``; returns its path."""
    rows = read_rows(table)
    ok = [r for r in rows if r["status"] == "ok"]
    lim = spec.error_limit
    head = spec.name if spec.title == spec.name else f"{spec.name}: {spec.title}"
    lines = [f"# Study {head}", ""]
    if spec.description:
        lines += [spec.description.strip(), ""]
    lines += [
        f"{len(rows)} of {spec.n_runs} runs in the table, {len(rows) - len(ok)} failed. Robot "
        f"{spec.robot.name}, FMI {spec.base['fmi_version']} FMU co-simulation through "
        f"robotfmu.master, horizon {spec.base['t_end']:g} s, seed {spec.seed}, "
        f"{spec.samples} sample(s) per grid point. Error limit {lim:g} rad.",
    ]
    if result is not None:
        lines += ["", f"This session: {session_line(result)}."]
        if getattr(result, "margin", None) is not None:
            mr = result.margin
            lines[-1] += (
                f" Margin search: {mr.new} runs in {mr.rounds} rounds, {mr.elapsed_s:.1f} s."
            )
    lines += [
        "",
        "| variant | runs | failed | median max abs(e) [mrad] | worst max abs(e) [mrad] "
        f"| P(max abs(e) > {lim:g} rad) | P(saturation) | z = -1 mode (runs) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v in spec.variants:
        vr = [r for r in rows if r["variant"] == v.name]
        vo = [r for r in vr if r["status"] == "ok"]
        if not vr:
            lines.append(f"| {v.name} | 0 | - | - | - | - | - | not run |")
            continue
        e = np.asarray([r["max_error_rad"] for r in vo], dtype=float)
        c = Counter(r["verdict"] for r in vo)
        p_e = np.mean(e > lim) if len(e) else math.nan
        p_s = np.mean([r["saturation_time_s"] > 0 for r in vo]) if vo else math.nan
        lines.append(
            f"| {v.name} | {len(vr)} | {len(vr) - len(vo)} "
            f"| {_fmt(1e3 * float(np.median(e))) if len(e) else '-'} "
            f"| {_fmt(1e3 * float(np.max(e))) if len(e) else '-'} "
            f"| {_fmt(float(p_e), 2)} | {_fmt(float(p_s), 2)} "
            f"| {', '.join(f'{k} {c[k]}' for k in VERDICTS if c[k])} |"
        )
    if ok:
        notes = disagreement_notes(spec, ok)
        lines += ["", "## z = -1 verdicts against the design check", ""]
        lines += notes or [
            "Where a run's z = -1 growth says something (stable, marginal, unstable), it agrees "
            "with the design check's eigenvalue verdict for the same loop (`robotfmu design`; "
            "unstable exactly where the design check finds the loop unstable)."
        ]
    grid = [  # an FMU parameter's base is the FMU's own start value: no range around it
        k for k in spec.grid_factors if not is_raw(k) and spec.value_type(k) in (int, float)
    ]
    if grid and ok:
        lines += [
            "",
            f"## Tolerated ranges (every run within {lim:g} rad)",
            "",
            "Each factor's levels around its base value at which every run stays within the "
            "limit, the other grid factors at their base values; in brackets the first level "
            "beyond, where the limit is exceeded.",
            "",
            "| variant | "
            + " | ".join(f"{k} (base {_fmt(spec.base.get(k))})" for k in grid)
            + " |",
            "|---|" + "---|" * len(grid),
        ]
        for v in spec.variants:
            vo = [r for r in ok if r["variant"] == v.name]
            cells = []
            for k in grid:
                t = tolerance(spec, vo, k)
                if math.isnan(t["lo"]):
                    cells.append("not run" if t["not_run"] else
                                 f"none (exceeded at {_fmt(t['above'])})")  # fmt: skip
                    continue
                cell = f"{_fmt(t['lo'])} .. {_fmt(t['hi'])}"
                beyond = [_fmt(t[s]) for s in ("below", "above") if not math.isnan(t[s])]
                beyond += ["beyond: not run"] if t["not_run"] else []
                cells.append(cell + (f" ({', '.join(beyond)})" if beyond else ""))
            lines.append(f"| {v.name} | " + " | ".join(cells) + " |")
    pair = stability_pair(spec)
    if pair and all(isinstance(spec.factors[p], Levels) for p in pair) and ok:
        fx, fy = pair
        xs, ys = spec.factors[fx].values, spec.factors[fy].values
        lines += [
            "",
            f"## Worst max abs(e) over the samples [mrad]: {fy} (rows) x {fx} (columns)",
            "",
            "Other grid factors at their base values where those are levels; bold: above "
            f"{lim:g} rad.",
        ]
        for v in spec.variants:
            vo = _at_base(spec, [r for r in ok if r["variant"] == v.name], fx, fy)
            if not vo:
                lines += ["", f"**{v.name}**: not run"]
                continue
            lines += ["", f"**{v.name}**", "", f"| {fy} \\ {fx} | " + " | ".join(map(_fmt, xs))
                      + " |", "|---|" + "---|" * len(xs)]  # fmt: skip
            for y in ys:
                cells = []
                for x in xs:
                    e = [r["max_error_rad"] for r in vo if r[fx] == x and r[fy] == y]
                    w = max(e) if e else math.nan
                    cell = _fmt(1e3 * w) if e else "not run"
                    cells.append(f"**{cell}**" if w > lim else cell)
                lines.append(f"| {_fmt(y)} | " + " | ".join(cells) + " |")
    if spec.margin is not None:
        from .margin_report import margin_lines

        lines += margin_lines(spec, out)
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        lines += ["", "## Failed runs (first 20)", ""]
        lines += [f"- run {r['run']} ({r['variant']}): {r['error']}" for r in failed[:20]]
    path = Path(out) / "summary.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
