"""Running a margin search (:mod:`~robotfmu.study.margin`) on the study's Dask cluster, and
reading its state back from ``margin.csv``.

The design, per variant and draw i (the draws are common random numbers: draw i's random
factors are the same at every step, and are the grid's paired sample i,
:func:`robotfmu.study.runs.run_point`'s stream with key i):

- step 0 at ``low``, step 1 at ``high`` (one round): exceeding at low gives x_i <= low, not
  exceeding at high x_i > high (censored); exceeding at high but not at low a bracket
  (low, high] (and the other way round a monotonicity violation, reported);
- steps 2 .. S + 1: bisection of every open bracket, S = ceil(log2((high - low) / tolerance)),
  one Dask round per step with every draw x variant of that step submitted together (T_s, on
  its ladder of admissible values: bisection of the index, S = ceil(log2(L - 1)) at most,
  a draw's bracket done when its ends are adjacent values or within ``tolerance``);
- with ``check`` one more round: a point the monotone model predicts but no run measured, per
  draw the middle of (low, a_i) (must not exceed) and of (b_i, high) (must exceed); a draw
  whose check disagrees is a violation, counted in the report.

Every run's row (variant, draw, step, kind, factor value, metric, exceeded, status, error) is
appended to ``margin.csv`` as its batch completes (only the client writes, while it holds the
study folder's lock). The plan is a function of the rows only, so a resumed search replays the
rows there and runs only what is missing; a row whose value is not what the plan asks for
means the file belongs to other settings (``margin.json`` tells, and is checked first).
"""

from __future__ import annotations

import bisect
import csv
import io
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .margin import MarginAnswer, MarginSpec, answer, bisection_steps
from .spec import StudyError, StudySpec

__all__ = [
    "MARGIN_CSV",
    "MARGIN_JSON",
    "MarginIncomplete",
    "MarginState",
    "VariantMargin",
    "margin_batch",
    "margin_state",
    "margin_values",
    "plan_draw",
    "run_margin",
]

MARGIN_CSV, MARGIN_JSON = "margin.csv", "margin.json"
Key = tuple[int, int, int]  # (variant index, draw, step)


def columns(spec: StudySpec) -> list[str]:
    m = spec.margin
    return ["variant", "draw", "step", "kind", m.factor, m.column, "exceeded", "status", "error"]


# -- the values of one run -----------------------------------------------------------------------
def margin_values(spec: StudySpec, variant: int, draw: int, x: float) -> dict[str, Any]:
    """Every factor's value of the margin run (variant, draw, x): the base with the variant's
    values, the grid factors at their base values, the random factors' draw ``draw`` (the
    grid's paired sample ``draw``), ``[margin.fixed]``, and the searched factor at ``x``."""
    from .factors import Distribution
    from .runs import drawn

    m = spec.margin
    values = dict(spec.base)
    values.update(dict(spec.variants[variant].values))
    for name, f in spec.factors.items():
        if isinstance(f, Distribution):
            values[name] = drawn(spec, name, f, draw, f"[factors] {name} (margin draw {draw})")
    values.update(dict(m.fixed))
    values[m.factor] = float(x)
    return values


# -- the plan ------------------------------------------------------------------------------------
def _between(m: MarginSpec, a: float, b: float) -> float | None:
    """The point halfway between a < b: their mean, or on a ladder the value halfway along
    the index (None if a and b are adjacent there)."""
    if not m.ladder:
        return 0.5 * (a + b)
    i, j = bisect.bisect_left(m.ladder, a), bisect.bisect_left(m.ladder, b)
    return m.ladder[(i + j) // 2] if j - i > 1 else None


def _bisect_at(m: MarginSpec, a: float, b: float) -> float | None:
    """The next bisection point of the bracket (a, b]; None when it is resolved (only on a
    ladder: the continuous bisection runs its fixed number of steps)."""
    if m.ladder and m.tolerance > 0 and b - a <= m.tolerance:
        return None
    return _between(m, a, b)


@dataclass
class DrawResult:
    """One draw's bracket of x_i, (lower, upper], and what it says."""

    lower: float
    upper: float
    done: bool
    violations: list[str] = field(default_factory=list)


def plan_draw(
    m: MarginSpec, res: dict[int, tuple[float, bool]]
) -> tuple[list[tuple[int, str, float]], DrawResult]:
    """The next runs of one draw, [(step, kind, x)], given its results step -> (x, exceeded);
    [] when the draw is done; and its bracket so far. A result whose x is not the plan's
    raises ValueError."""
    lo, hi = m.low, m.high

    def have(step: int, x: float) -> bool:
        if step not in res:
            return False
        if res[step][0] != x:
            raise ValueError(f"step {step} ran at {res[step][0]!r}, the plan asks for {x!r}")
        return True

    ends = [(s, "end", x) for s, x in ((0, lo), (1, hi)) if not have(s, x)]
    if ends:
        return ends, DrawResult(-math.inf, math.inf, False)
    e_lo, e_hi = res[0][1], res[1][1]
    out = DrawResult(-math.inf, math.inf, False)
    checks: list[tuple[int, float, bool]] = []  # (step, x, expected exceeded)
    mid = _between(m, lo, hi)
    last = bisection_steps(m) + 1
    if e_lo:
        out.upper = lo
        if not e_hi:
            out.violations.append(f"exceeds at low = {lo:g} but not at high = {hi:g}")
        checks.append((last + 1, mid, True))
    elif not e_hi:
        out.lower = hi
        checks.append((last + 1, mid, False))
    else:
        a, b = lo, hi
        for s in range(2, last + 1):
            x = _bisect_at(m, a, b)
            if x is None:
                break
            if not have(s, x):
                return [(s, "bisect", x)], DrawResult(a, b, False)
            if res[s][1]:
                b = x
            else:
                a = x
        out.lower, out.upper = a, b
        if a > lo:
            checks.append((last + 1, _between(m, lo, a), False))
        if b < hi:
            checks.append((last + 2, _between(m, b, hi), True))
    checks = [(s, x, e) for s, x, e in checks if x is not None]  # none between adjacent values
    if m.check:
        todo = [(s, "check", x) for s, x, _ in checks if not have(s, x)]
        if todo:
            return todo, out
        for s, x, expected in checks:
            if res[s][1] != expected:
                what = "exceeds" if res[s][1] else "does not exceed"
                out.violations.append(f"{what} at {x:g}, outside its bracket")
    out.done = True
    return [], out


# -- margin.csv ----------------------------------------------------------------------------------
def _ident(spec: StudySpec) -> dict[str, Any]:
    return {"spec": json.loads(spec.canonical()), "margin": spec.margin.to_data()}


def read_margin_rows(spec: StudySpec, out: str | Path) -> dict[Key, dict[str, Any]]:
    """The rows of ``out/margin.csv`` by (variant index, draw, step), complete lines only (the
    first of a repeated key); {} if there is none or it belongs to other settings."""
    path = Path(out) / MARGIN_CSV
    ident = Path(out) / MARGIN_JSON
    if not path.exists() or not ident.exists():
        return {}
    if json.loads(ident.read_text(encoding="utf-8")) != _ident(spec):
        return {}
    text = path.read_text(encoding="utf-8", errors="replace")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    names = {v.name: i for i, v in enumerate(spec.variants)}
    m = spec.margin
    rows: dict[Key, dict[str, Any]] = {}
    for r in csv.DictReader(io.StringIO(text)):
        try:
            key = (names[r["variant"]], int(r["draw"]), int(r["step"]))
            row = {
                "x": float(r[m.factor]),
                "metric": float(r[m.column]) if r[m.column] else math.nan,
                "exceeded": r["exceeded"] == "true",
                "status": r["status"],
                "error": r["error"],
                "kind": r["kind"],
            }
        except (KeyError, ValueError, TypeError):
            continue  # not a row of this search (a cut line): its run is done again
        if 0 <= key[1] < m.draws:
            rows.setdefault(key, row)
    return rows


class _MarginFile:
    """``margin.csv`` opened for appending (created with ``margin.json`` if new)."""

    def __init__(self, spec: StudySpec, out: Path) -> None:
        self.spec, self.path = spec, out / MARGIN_CSV
        out.mkdir(parents=True, exist_ok=True)
        ident_path, ident = out / MARGIN_JSON, _ident(spec)
        _check_ident(spec, out)
        if not ident_path.exists():
            if self.path.exists():
                self.path.unlink()  # rows without their settings: unusable
            ident_path.write_text(json.dumps(ident, indent=1) + "\n", encoding="utf-8")
        if self.path.exists():
            text = self.path.read_text(encoding="utf-8", errors="replace")
            if text and not text.endswith("\n"):  # a write cut short
                self.path.write_text(text[: text.rfind("\n") + 1], encoding="utf-8")
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._fh = self.path.open("a", newline="", encoding="utf-8")
        if new:
            self._write([columns(spec)])

    def _write(self, records: list[list[Any]]) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerows(records)
        self._fh.write(buf.getvalue())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, points: list[tuple[Key, str, float]], results: list[dict]) -> None:
        recs = []
        for ((v, d, s), kind, x), r in zip(points, results, strict=True):
            metric = r.get("metric", math.nan)
            value = "" if math.isnan(metric) else repr(float(metric))
            exceeded = "true" if r["exceeded"] else "false"
            name = self.spec.variants[v].name
            recs.append(
                [name, d, s, kind, repr(float(x)), value, exceeded, r["status"], r["error"]]
            )
        self._write(recs)

    def close(self) -> None:
        self._fh.close()


# -- the state -----------------------------------------------------------------------------------
@dataclass
class VariantMargin:
    """One variant's search: runs in the file, failed runs, whether it is complete, the draws'
    brackets, the answer (None unless complete) and the monotonicity violations."""

    name: str
    runs: int
    failed: int
    complete: bool
    lower: np.ndarray
    upper: np.ndarray
    answer: MarginAnswer | None
    violations: list[str]


@dataclass
class MarginState:
    """The search's state from ``margin.csv``, and the runs of its next round."""

    variants: list[VariantMargin]
    todo: list[tuple[Key, str, float]]

    @property
    def complete(self) -> bool:
        return all(v.complete for v in self.variants)


def margin_state(spec: StudySpec, out: str | Path, rows: dict | None = None) -> MarginState:
    """Replay the rows of ``out/margin.csv`` (or ``rows``) through the plan."""
    m = spec.margin
    rows = read_margin_rows(spec, out) if rows is None else rows
    variants, todo = [], []
    for vi, var in enumerate(spec.variants):
        mine = {k: r for k, r in rows.items() if k[0] == vi}
        lower, upper, viol, complete = [], [], [], True
        for d in range(m.draws):
            res = {k[2]: (r["x"], r["exceeded"]) for k, r in mine.items() if k[1] == d}
            try:
                nxt, dr = plan_draw(m, res)
            except ValueError as exc:
                raise StudyError(
                    f"{Path(out) / MARGIN_CSV}: variant {var.name!r} draw {d}: {exc}; the file "
                    f"is not this search's: delete {MARGIN_CSV} and {MARGIN_JSON} to search again"
                ) from None
            todo += [((vi, d, s), kind, x) for s, kind, x in nxt]
            complete &= dr.done
            lower.append(dr.lower)
            upper.append(dr.upper)
            viol += [f"draw {d}: {v}" for v in dr.violations]
        lo, up = np.asarray(lower), np.asarray(upper)
        variants.append(VariantMargin(
            name=var.name, runs=len(mine),
            failed=sum(r["status"] != "ok" for r in mine.values()), complete=complete,
            lower=lo, upper=up, answer=answer(lo, up, m) if complete else None, violations=viol,
        ))  # fmt: skip
    return MarginState(variants, todo)


def margin_complete(spec: StudySpec, out: str | Path) -> bool:
    """Whether ``out`` holds the whole search; StudyError (before any run) if it holds a
    search with other settings."""
    if spec.margin is None:
        return True
    _check_ident(spec, Path(out))
    return margin_state(spec, out).complete


def _check_ident(spec: StudySpec, out: Path) -> None:
    ident_path = out / MARGIN_JSON
    if ident_path.exists() and json.loads(ident_path.read_text(encoding="utf-8")) != _ident(spec):
        raise StudyError(
            f"{ident_path}: {out} holds a margin search with other settings (or of another "
            f"study): delete {MARGIN_CSV} and {MARGIN_JSON} there to search again, or give "
            "--no-margin"
        )


# -- the Dask task and loop ----------------------------------------------------------------------
def margin_batch(
    spec: StudySpec, points: list[tuple[int, int, float]], name: str
) -> list[dict[str, Any]]:
    """The Dask task: for each (variant index, draw, x) the run's metric, exceeded, status
    and error, on this worker's runner from the plugin ``name``
    (:class:`~robotfmu.study.worker.FmuPlugin`; :func:`~robotfmu.study.worker.simulate_many`)."""
    from distributed import get_worker

    from .worker import one_line, simulate_many

    plugin = get_worker().plugins.get(name)
    if plugin is None:
        raise RuntimeError(f"this worker has no plugin {name!r}: the FMUs were not shipped to it")
    runner = plugin.runner()
    m = spec.margin
    out: list[dict[str, Any] | None] = []
    todo: list[tuple[int, dict[str, Any]]] = []
    for v, d, x in points:
        try:
            todo.append((len(out), margin_values(spec, v, d, x)))
            out.append(None)
        except Exception as exc:  # a value the scenario refuses: this run's row says so
            out.append(_result({"status": "error", "error": one_line(exc)}, m))
    for (k, _), r in zip(
        todo, simulate_many(runner, spec, [vals for _, vals in todo]), strict=True
    ):
        out[k] = _result(r, m)
    return out  # type: ignore[return-value]


def _result(r: dict[str, Any], m: MarginSpec) -> dict[str, Any]:
    metric = float(r.get(m.column, math.nan)) if r["status"] == "ok" else math.nan
    # a failed run, or a metric that is not a number, counts as exceeding
    exceeded = not (metric <= m.limit)
    return {"metric": metric, "exceeded": exceeded, "status": r["status"], "error": r["error"]}


class MarginIncomplete(RuntimeError):
    """The cluster lost margin runs: rerun the same command to resume the search."""


@dataclass
class MarginRun:
    """What this session's margin search did."""

    new: int = 0
    failed: int = 0
    rounds: int = 0
    elapsed_s: float = 0.0


def run_margin(
    spec: StudySpec,
    out: str | Path,
    client,
    plugin_name: str,
    n_workers: int,
    *,
    batch_size: int | None = None,
    progress: Callable[[str], None] | None = None,
    task: Callable[..., list[dict[str, Any]]] | None = None,
) -> MarginRun:
    """Run (or resume) the margin search of ``spec`` into ``out/margin.csv`` on ``client``
    (the FMU plugin ``plugin_name`` registered), one Dask round per step; the caller holds the
    study folder's lock. ``progress(line)`` sees a line per round (default: the project's
    progress line, on a terminal's stderr); ``task``: the Dask task (default
    :func:`margin_batch`)."""
    from robotfmu.progress import Progress

    t0 = time.perf_counter()
    f = _MarginFile(spec, Path(out))
    done = MarginRun()
    line = Progress(f"margin search {spec.name}")
    rounds = bisection_steps(spec.margin) + 2  # the ends, the steps, the checks
    try:
        while True:
            state = margin_state(spec, out)
            if state.complete:
                break
            done.rounds += 1
            text = f"round {done.rounds}: {len(state.todo)} runs, {done.new} done"
            if progress:
                progress(f"margin {spec.name}: {text}")
            else:
                line(min(done.rounds - 1, rounds) / rounds, text)
            _round(client, spec, state.todo, plugin_name, n_workers, batch_size,
                   task or margin_batch, f, done)  # fmt: skip
    finally:
        f.close()
        line.done()
        done.elapsed_s = time.perf_counter() - t0
    return done


def _round(client, spec, todo, plugin_name, n_workers, batch_size, task, f, done) -> None:
    """One round: every run of ``todo`` submitted together (in batches), each batch's rows
    written as it completes (:func:`~robotfmu.study.tasks.run_tasks`: a lost or cancelled
    task is submitted again, then :class:`MarginIncomplete`; a task that kills its worker is
    split until the run that does it alone is an error row; a failed task gives error rows)."""
    from .tasks import batches, failure, run_tasks

    def submit(part):
        pts = [(k[0], k[1], x) for k, _, x in part]
        return client.submit(task, spec, pts, plugin_name, pure=False)

    def write(part, results) -> None:
        f.append(part, results)
        done.new += len(part)
        done.failed += sum(r["status"] != "ok" for r in results)

    def failed(point, exc) -> dict[str, Any]:
        return {"metric": math.nan, "exceeded": True, "status": "error", "error": failure(exc)}

    parts = [[todo[i] for i in b] for b in batches(list(range(len(todo))), n_workers, batch_size)]
    lost = run_tasks(client, submit, parts, write, failed)
    if lost:
        raise MarginIncomplete(
            f"the Dask cluster lost margin runs ({len(lost)}); {f.path} holds every run "
            "finished so far: run the same command again to resume the search"
        )
