"""Running a study on Dask distributed: the client builds the FMUs once, ships them to every
worker once (:class:`~robotfmu.study.worker.FmuPlugin`), submits the runs in batches, writes
each finished batch's rows (only the client writes: :class:`~robotfmu.study.table.StudyTable`)
and shows the progress (on a terminal): runs done, failed, the time left.

A worker that dies takes its batch with it; Dask re-runs the lost task elsewhere, and its rows
are written when it finishes, once (the table skips a run index already written). A batch that
keeps killing workers (Dask's ``KilledWorker``) is split into single runs, each given one more
chance alone, so only a run that kills its worker itself becomes an error row.

A row is ``error`` only when the run itself failed (its message). A task the cluster cancelled
or lost (the scheduler dropping the client, a lost connection) is no result: it is submitted
again, at most :data:`~robotfmu.study.tasks.MAX_RESUBMITS` times, then the study stops with
:class:`StudyIncomplete`, saying how many runs are missing; they are not in the table, so a
rerun does them. Ctrl-C and a gone scheduler end at once: nothing is asked of a scheduler that
is not there, and our own client and cluster are closed within
:data:`~robotfmu.study.tasks.CLOSE_TIMEOUT_S`.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .runs import check_draws, run_point
from .scenario import scenario
from .spec import StudyError, StudySpec
from .table import StudyTable
from .tasks import MAX_RESUBMITS, batches, close_quietly, failure, run_tasks

__all__ = [
    "MAX_RESUBMITS",
    "StudyIncomplete",
    "StudyProgress",
    "StudyResult",
    "batches",
    "check_against_fmus",
    "run_study",
]


@dataclass
class StudyProgress:
    """Counts of a running study, for the progress line."""

    total: int
    done: int = 0
    failed: int = 0
    new: int = 0
    t0: float = field(default_factory=time.perf_counter)

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    @property
    def left_s(self) -> float:
        """Estimated seconds left from this session's rate (nan before the first batch)."""
        if self.new == 0:
            return math.nan
        return (self.total - self.done) * self.elapsed / self.new

    def line(self) -> str:
        left = self.left_s
        eta = "?" if not math.isfinite(left) else _clock(left)
        pct = 100.0 * self.done / self.total if self.total else 100.0
        return (
            f"runs {self.done}/{self.total} ({pct:.0f} %), failed {self.failed}, "
            f"elapsed {_clock(self.elapsed)}, left {eta}"
        )


def _clock(s: float) -> str:
    s = int(round(s))
    return (
        f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"
    )


class _ProgressLine:
    """The project's progress line (:class:`robotfmu.progress.Progress`: on stderr, redrawn in
    place, only on a terminal) with the study's counts."""

    def __init__(self, label: str) -> None:
        from robotfmu.progress import Progress

        self.line = Progress(label)

    def __call__(self, p: StudyProgress, final: bool = False) -> None:
        if final:
            self.line.done()
        else:
            self.line(p.done / p.total if p.total else 1.0, p.line())


@dataclass
class StudyResult:
    """What a study left in ``out``: the table, the counts and the figures."""

    out: Path
    table: Path
    total: int
    done: int
    failed: int
    new: int
    elapsed_s: float
    workers: int
    figures: list[Path] = field(default_factory=list)
    summary: Path | None = None
    margin: Any = None  # this session's margin search (margin_run.MarginRun), if it ran


def check_against_fmus(spec: StudySpec, plant_fmu: Path, controller_fmu: Path) -> None:
    """Before any run: every start value the scenario sets (one run per variant) and every
    ``plant.*`` / ``controller.*`` factor exists in the built FMUs with a fitting type."""
    import difflib

    from robotfmu.master import read_description

    kinds = {}
    for key, path in (("plant", plant_fmu), ("controller", controller_fmu)):
        kinds[key] = {n: v.type for n, v in read_description(path).variables.items()}
    per_variant = spec.grid_size * spec.samples
    for v in range(len(spec.variants)):
        point = run_point(spec, v * per_variant)
        try:
            scen = scenario(spec.robot, point.values)
        except ValueError as exc:
            raise StudyError(
                f"{spec.origin}: variant {point.variant!r} (run {point.index}): {exc}"
            ) from None
        for fmu, values in scen.start_values.items():
            for name, value in values.items():
                if name not in kinds[fmu]:
                    close = difflib.get_close_matches(name, list(kinds[fmu]), n=3)
                    raise StudyError(
                        f"{spec.origin}: the {fmu} FMU ({plant_fmu if fmu == 'plant' else controller_fmu}) "  # noqa: E501
                        f"has no variable {name!r}"
                        + (f" (closest: {close})" if close else "")
                        + "; an FMU parameter is given as plant.<name> / controller.<name>, "
                        "or rebuild the FMUs (robotfmu build) if they are older than the package"
                    )
                typ = kinds[fmu][name]
                if typ == "Boolean" and not isinstance(value, bool):
                    raise StudyError(
                        f"{spec.origin}: {fmu}.{name} = {value!r}: it is a Boolean (true/false)"
                    )
                if typ in ("Integer", "Int32") and (
                    isinstance(value, bool) or not float(value).is_integer()
                ):
                    raise StudyError(
                        f"{spec.origin}: {fmu}.{name} = {value!r}: it is an integer variable"
                    )
                if typ in ("Real", "Float64") and isinstance(value, bool):
                    raise StudyError(f"{spec.origin}: {fmu}.{name} = {value!r}: it is a number")


def _connect(workers: int | None, scheduler: str | None):
    """(client, cluster or None, number of worker threads)."""
    from .scheduler import connect_scheduler, local_cluster

    if scheduler:
        return connect_scheduler(scheduler), None
    n = workers if workers is not None else (os.cpu_count() or 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"workers = {workers!r}: must be a whole number >= 1")
    return local_cluster(n)


def run_study(
    spec: StudySpec,
    out: str | Path,
    *,
    limit: int | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    client=None,
    fmu_dir: str | Path = "dist",
    batch_size: int | None = None,
    figures: bool = True,
    progress: Callable[..., None] | None = None,
    on_batch: Callable[[list[dict[str, Any]]], None] | None = None,
    task: Callable[..., list[dict[str, Any]]] | None = None,
    margin: bool = True,
) -> StudyResult:
    """Run ``spec`` into ``out`` (``runs.csv``, ``spec.toml``, figures, ``summary.md``).

    ``limit``: only runs 0..limit-1. The cluster: ``client`` (a ``distributed.Client``), else
    ``scheduler`` (an address, e.g. "tcp://host:8786"), else a LocalCluster of ``workers``
    processes (default: one per core), one thread each. ``fmu_dir``: where the FMUs are built
    if missing. ``progress(StudyProgress, final=False)``: the progress callback (default: the
    project's progress line on a terminal's stderr); ``on_batch(rows)`` sees each batch's rows
    after they are written. Runs already in ``out/runs.csv`` are skipped. Ctrl-C stops the
    study with a consistent table (rerun to go on). ``task(spec, indices, plugin_name) ->
    rows``: the Dask task (default :func:`~robotfmu.study.worker.run_batch`; the tests give
    one that kills its worker). ``margin``: run the spec's ``[margin]`` search after the grid
    (:mod:`~robotfmu.study.margin_run`; not with ``limit``, which tries a spec's first runs)."""
    import robotfmu
    from robotfmu.closed_loop import ensure_fmus

    from .worker import FmuPair, FmuPlugin, one_line, run_batch

    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise ValueError(f"limit = {limit!r}: must be a whole number >= 1")
    total = spec.n_runs if limit is None else min(limit, spec.n_runs)
    if batch_size is not None:
        batches([0], 1, batch_size)  # checks it before anything runs
    fmi = spec.base["fmi_version"]
    plant_fmu, ctrl_fmu = ensure_fmus(spec.robot, fmu_dir, fmi)
    check_against_fmus(spec, plant_fmu, ctrl_fmu)
    check_draws(spec, total)  # every drawn value, before anything is written or run
    own = client is None
    if own and scheduler:  # a bad --scheduler stops before --out is made
        client = _connect(workers, scheduler)[0]
    try:
        table = StudyTable(out, spec)
    except BaseException:
        if own and client is not None:
            client.close()
        raise
    todo = [i for i in range(total) if i not in table.done]
    prog = StudyProgress(total=total, done=total - len(todo))
    prog.failed = table.failed
    show = progress or _ProgressLine(f"study {spec.name}")
    cluster = None
    plugin_name = None
    n_workers = 0
    result_margin = None
    grid_s = None  # the grid's time, without the margin search's
    try:
        search = margin and limit is None and spec.margin is not None
        if search:  # (a search with other settings in ``out`` stops here, before any run)
            from .margin_run import margin_complete, run_margin

            search = not margin_complete(spec, out)
        if todo or search:
            if own and client is None:
                client, cluster = _connect(workers, scheduler)
            n_workers = sum(client.nthreads().values()) or 1
            fmus = FmuPair.from_files(plant_fmu, ctrl_fmu, spec.robot.n, fmi)
            plugin = FmuPlugin(fmus)
            try:
                client.register_plugin(plugin, name=plugin.name)
            except Exception as exc:  # e.g. a worker without robotfmu
                raise RuntimeError(
                    f"the Dask workers could not take the FMUs ({one_line(exc)}): every worker "
                    f"needs robotfmu {robotfmu.__version__} installed, in the Python that runs "
                    "dask worker"
                ) from None
            plugin_name = plugin.name
            if todo:
                _execute(client, spec, todo, plugin.name, n_workers, batch_size, table, prog,
                         show, on_batch, task or run_batch)  # fmt: skip
            grid_s = prog.elapsed
            if search:
                show(prog, final=True)  # the grid's line gives way to the search's
                result_margin = run_margin(spec, out, client, plugin.name, n_workers,
                                           batch_size=batch_size)  # fmt: skip
        show(prog, final=True)
    except KeyboardInterrupt:
        show(prog, final=True)
        table.close()
        raise
    finally:
        table.close()
        if plugin_name is not None and cluster is None and client.status == "running":
            try:  # free the workers' FMU sessions and unzipped files (an existing cluster)
                client.unregister_worker_plugin(plugin_name)
            except Exception:  # a worker gone away has nothing left to free
                pass
        if own and client is not None:
            close_quietly(client, cluster)
    result = StudyResult(
        out=Path(out),
        table=table.path,
        total=total,
        done=prog.done,
        failed=prog.failed,
        new=prog.new,
        elapsed_s=prog.elapsed if grid_s is None else grid_s,
        workers=n_workers,
        margin=result_margin,
    )
    if figures:
        from .figures import study_figures
        from .summary import write_summary

        result.figures = study_figures(spec, table.path, Path(out))
        if spec.margin is not None:
            from .margin_report import margin_figure

            result.figures += [p for p in [margin_figure(spec, out)] if p is not None]
        result.summary = write_summary(spec, table.path, Path(out), result)
    return result


def _execute(client, spec, todo, name, n_workers, batch_size, table, prog, show, on_batch, task):
    def submit(batch: list[int]):
        return client.submit(task, spec, batch, name, pure=False)

    def done(batch: list[int], rows: list[dict]) -> None:
        new = table.append(rows)
        prog.done += new
        prog.new += new
        prog.failed = table.failed
        if on_batch is not None:
            on_batch(rows)
        show(prog)

    parts = batches(todo, n_workers, batch_size)
    lost_runs = run_tasks(client, submit, parts, done, lambda i, exc: _failed_row(spec, i, exc))
    if lost_runs or prog.done < prog.total:
        missing = prog.total - prog.done
        raise StudyIncomplete(
            f"the Dask cluster lost {len(lost_runs) or missing} run(s) "
            f"(cancelled or lost tasks, resubmitted up to {MAX_RESUBMITS} times"
            + ("; the client lost its scheduler" if client.status != "running" else "")
            + f"): {missing} of {prog.total} runs are missing from {table.path}, which holds "
            "every run finished so far; run the same command again to resume them",
            missing=missing,
        )


class StudyIncomplete(RuntimeError):
    """The cluster lost runs (cancelled or lost tasks, not failed runs): they are not in the
    table, so a rerun into the same folder does them. ``missing``: how many."""

    def __init__(self, message: str, missing: int) -> None:
        super().__init__(message)
        self.missing = missing


def _failed_row(spec: StudySpec, index: int, exc: BaseException) -> dict[str, Any]:
    point = run_point(spec, index)
    return {
        "run": index,
        "variant": point.variant,
        "sample": point.sample,
        "seed": spec.seed,
        **point.varied(spec),
        "status": "error",
        "error": failure(exc),
    }
