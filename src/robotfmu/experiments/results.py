"""Results tables (Markdown + CSV) and the figure helpers shared by the experiments."""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robotfmu.plotting import new_figure, save_figure

__all__ = [
    "ExperimentOutput",
    "ResultRow",
    "row_from_result",
    "write_results_table",
    "plot_joints",
    "METHOD_STYLE",
    "method_labels",
    "footnote",
    "preamble",
    "scenario_reference",
]


def scenario_reference(robot, *, t_end: float | None = None, durations: str = "2 s") -> str:
    """The scenario's reference in words: every joint +1 rad from the description's start
    pose, quintic, in ``durations``; and the horizon ``t_end`` [s]."""
    pose = np.round(np.rad2deg(robot.q_start), 3).tolist()
    text = (
        f"every joint +1 rad in {durations} (quintic) from the start pose "
        f"{robot.start_pose!r} = {pose} deg"
    )
    return text + (f", horizon {t_end:g} s" if t_end is not None else "")


def preamble(robot, *, command: str, ts: float | None = None, reference: str = "") -> str:
    """What every results table states first: the robot and its source, whether its electrical
    constants are ASSUMED, the reference, T_s and the command that wrote it."""
    parts = [f"Robot: {robot.title} ({robot.origin})."]
    if robot.assumed.get("electrical", False):
        parts.append("Electrical constants (Km, Kb, R, V_max) are ASSUMED values.")
    if reference:
        parts.append(f"Reference: {reference}.")
    if ts is not None:
        parts.append(f"T_s = {ts:g} s.")
    parts.append(f"Command: `{command}`.")
    return " ".join(parts)


#: line styles per discretization that stay distinguishable when two curves coincide (Tustin
#: and prewarp at 20 rad/s nearly always do, backward and matched on the full plant too): the
#: second of each pair thin and dashed/dotted over the first's thick line and large marker
METHOD_STYLE: dict[str, dict] = {
    "tustin": dict(color="C0", marker="x", ls="-", lw=2.4, ms=9),
    "prewarp": dict(color="C1", marker="+", ls="--", lw=1.2, ms=7, zorder=3),
    "backward": dict(color="C2", marker="o", ls="-", lw=2.4, ms=9, mfc="none", mew=1.5),
    "matched": dict(color="C3", marker="s", ls=":", lw=1.4, ms=4, zorder=3),
}


def method_labels(curves: dict[str, Sequence[float]], rel: float = 0.05) -> dict[str, str]:
    """Legend labels: a method whose curve lies within ``rel`` (relative, every point) of an
    earlier one's says so ("prewarp (on top of tustin)")."""
    labels = {}
    names = list(curves)
    for i, m in enumerate(names):
        y = np.asarray(curves[m], dtype=float)
        label = m
        for other in names[:i]:
            z = np.asarray(curves[other], dtype=float)
            if y.shape == z.shape and np.all(np.abs(y - z) <= rel * np.maximum(abs(y), abs(z))):
                label = f"{m} (on top of {other}: within {100 * rel:g} %)"
                break
        labels[m] = label
    return labels


def footnote(fig, text: str) -> None:
    """A grey note below the axes (engine, assumptions), clear of the data."""
    fig.text(0.01, 0.005, text, fontsize=7, color="0.35", va="bottom", ha="left", wrap=True)


@dataclass(frozen=True)
class ResultRow:
    """One scenario's numbers, per joint (arrays of length n): max and RMS tracking error [rad],
    peak |V| [V], time in saturation [s]."""

    scenario: str
    engine: str
    max_error: np.ndarray
    rms_error: np.ndarray
    peak_voltage: np.ndarray
    saturation_time: np.ndarray
    note: str = ""

    @property
    def n(self) -> int:
        return int(np.asarray(self.max_error).shape[0])


def row_from_result(scenario: str, result, engine: str, note: str = "") -> ResultRow:
    """A :class:`ResultRow` from a :class:`robotfmu.sampled.SampledResult` (or anything with a
    ``metrics()`` method returning the same keys)."""
    m = result.metrics()
    n = len(m["max_error"])
    sat = m.get("saturation_time", np.full(n, math.nan))
    if m.get("diverged"):
        note = (note + "; " if note else "") + "diverged"
    return ResultRow(
        scenario=scenario,
        engine=engine,
        max_error=np.asarray(m["max_error"], dtype=float),
        rms_error=np.asarray(m["rms_error"], dtype=float),
        peak_voltage=np.asarray(m["peak_voltage"], dtype=float),
        saturation_time=np.asarray(sat, dtype=float),
        note=note,
    )


def _fmt(x: float, digits: int = 3) -> str:
    if not math.isfinite(x):
        return "inf" if x > 0 else "nan"
    return f"{x:.{digits}g}"


def write_results_table(
    rows: Sequence[ResultRow],
    out_dir: str | Path,
    stem: str = "results",
    title: str = "Results",
    *,
    notes: Sequence[str] = (),
    figures: Sequence[str | Path] = (),
    preamble: str = "",
) -> tuple[Path, Path]:
    """Write ``<stem>.md`` (a summary table and a per-joint table, errors in mrad, then the
    ``notes`` as a list and the ``figures`` as links) and ``<stem>.csv`` (one line per scenario
    and joint, SI units). Returns both paths."""
    if not rows:
        raise ValueError("write_results_table: no rows to write")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md_path, csv_path = out / f"{stem}.md", out / f"{stem}.csv"
    n = max(r.n for r in rows)

    lines = [f"# {title}", ""]
    if preamble:
        lines += [preamble, ""]
    lines += [
        "| scenario | engine | max abs(e) [mrad] (joint) | max RMS e [mrad] | peak abs(V) [V] "
        "| time in saturation [s] | note |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        j = int(np.argmax(r.max_error))
        lines.append(
            f"| {r.scenario} | {r.engine} | {_fmt(1e3 * r.max_error[j])} ({j + 1}) "
            f"| {_fmt(1e3 * float(np.max(r.rms_error)))} | {_fmt(float(np.max(r.peak_voltage)))} "
            f"| {_fmt(float(np.nanmax(r.saturation_time)) if np.any(np.isfinite(r.saturation_time)) else math.nan)} "  # noqa: E501
            f"| {r.note} |"
        )
    lines += [
        "",
        "Per joint: max abs(e) / RMS e [mrad], peak abs(V) [V], time in saturation [s].",
        "",
    ]
    head = " | ".join(f"joint {j + 1}" for j in range(n))
    lines += [f"| scenario | quantity | {head} |", "|---|---|" + "---|" * n]
    for r in rows:
        for name, vals, scale in (
            ("max abs(e) [mrad]", r.max_error, 1e3),
            ("RMS e [mrad]", r.rms_error, 1e3),
            ("peak abs(V) [V]", r.peak_voltage, 1.0),
            ("saturation [s]", r.saturation_time, 1.0),
        ):
            cells = " | ".join(_fmt(scale * float(v)) for v in vals)
            lines.append(f"| {r.scenario} | {name} | {cells} |")
    if notes:
        lines += ["", "## Notes", ""] + [f"- {x}" for x in notes]
    if figures:
        lines += ["", "## Figures", ""]
        for f in figures:
            p = Path(f)
            rel = p.name if p.parent.resolve() == out.resolve() else str(p)
            lines.append(f"- [{p.name}]({rel})")
    md_path.write_text("\n".join(lines) + "\n", encoding="utf-8")

    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "scenario",
                "engine",
                "joint",
                "max_error_rad",
                "rms_error_rad",
                "peak_voltage_V",
                "saturation_time_s",
                "note",
            ]
        )
        for r in rows:
            for j in range(r.n):
                w.writerow(
                    [
                        r.scenario,
                        r.engine,
                        j + 1,
                        repr(float(r.max_error[j])),
                        repr(float(r.rms_error[j])),
                        repr(float(r.peak_voltage[j])),
                        repr(float(r.saturation_time[j])),
                        r.note,
                    ]
                )
    return md_path, csv_path


def overlapping_joints(y: np.ndarray, rel: float = 0.01) -> list[list[int]]:
    """Joints (0-based columns of ``y``) in groups whose curves lie within ``rel`` of the
    plot's range of each other everywhere (on a figure they are one line), in joint order."""
    y = np.asarray(y, dtype=float)
    finite = y[np.isfinite(y)]
    span = float(finite.max() - finite.min()) if finite.size else 0.0
    groups: list[list[int]] = []
    for j in range(y.shape[1]):
        for g in groups:
            d = np.abs(y[:, j] - y[:, g[0]])
            if span > 0 and np.all(np.isfinite(d)) and float(d.max()) <= rel * span:
                g.append(j)
                break
        else:
            groups.append([j])
    return groups


def _joints_label(group: list[int]) -> str:
    if len(group) == 1:
        return f"joint {group[0] + 1}"
    names = [j + 1 for j in group]
    run = names == list(range(names[0], names[-1] + 1))
    said = f"{names[0]}-{names[-1]}" if run else ", ".join(map(str, names))
    return f"joints {said} (on top of each other)"


def plot_joints(
    t: np.ndarray,
    y: np.ndarray,
    path: str | Path,
    *,
    title: str,
    ylabel: str,
    ref: np.ndarray | None = None,
    limit: float | None = None,
    note: str = "",
    remark: str = "",
) -> Path:
    """One line per joint (the paper's figures overlay the six joints; joints whose curves lie
    on top of each other are one line, named so: :func:`overlapping_joints`); optional dashed
    reference and +-limit lines; ``note`` is printed below the axes (engine, assumptions),
    ``remark`` in a box at the top (what the curves show, e.g. only round-off)."""
    fig, ax = new_figure(title, ylabel)
    y = np.asarray(y)
    for group in overlapping_joints(y):
        j = group[0]
        ax.plot(t, y[:, j], lw=1.2, color=f"C{j}", label=_joints_label(group))
    if ref is not None:  # one dashed line per distinct reference (one when all joints share it)
        ref = np.asarray(ref)
        distinct = [j for j in range(ref.shape[1]) if not any(
            np.array_equal(ref[:, j], ref[:, k]) for k in range(j))]  # fmt: skip
        for i, j in enumerate(distinct):
            ax.plot(t, ref[:, j], "k--", lw=1.0, label="reference" if i == 0 else None)
    if limit is not None:
        for s in (-1, 1):
            ax.axhline(s * limit, color="r", ls=":", lw=1.0)
    ax.legend(fontsize=7, ncol=2)
    if note:
        footnote(fig, note)
    if remark:  # between the title and the axes, clear of the data
        import textwrap

        text = textwrap.fill(remark, 105)
        lines = text.count("\n") + 1
        ax.set_title(title, fontsize=10, pad=6 + 10 * lines)
        ax.text(
            0.5,
            1.012,
            text,
            transform=ax.transAxes,
            fontsize=7.5,
            ha="center",
            va="bottom",
            color="darkred",
        )
    return save_figure(fig, path)


@dataclass
class ExperimentOutput:
    """What an experiment produced: table rows, figure and data files, and notes (one line each)
    for the summary (which engine ran, assumptions, checks)."""

    name: str
    rows: list[ResultRow]
    figures: list[Path]
    notes: list[str]
    files: list[Path] | None = None

    def extend(self, other: ExperimentOutput) -> None:
        self.rows += other.rows
        self.figures += other.figures
        self.notes += other.notes
        self.files = (self.files or []) + (other.files or [])
