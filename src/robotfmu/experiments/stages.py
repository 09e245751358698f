"""The main job's stages (``robotfmu run``): independent pieces of work, each a picklable call
that writes its files into one folder and returns an :class:`ExperimentOutput`, run one after
another or concurrently in worker processes, with one progress line for all of them."""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from robotfmu.experiments.results import ExperimentOutput

__all__ = ["Stage", "run_stages", "default_jobs"]


@dataclass(frozen=True)
class Stage:
    """One stage: ``title`` (the log's name), ``func(**kwargs)`` -> ExperimentOutput; ``func``
    must be a module-level function (a worker process receives it pickled). ``weight``: its
    rough share of the work, for the progress line and to start the long ones first."""

    title: str
    func: Callable[..., ExperimentOutput]
    kwargs: dict = field(default_factory=dict)
    weight: float = 1.0


def default_jobs() -> int:
    """Worker processes for the stages: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which stops them (no traceback per worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _call(stage: Stage) -> tuple[ExperimentOutput, float]:
    t0 = time.perf_counter()
    return stage.func(**stage.kwargs), time.perf_counter() - t0


def run_stages(
    stages: Sequence[Stage],
    *,
    jobs: int = 1,
    progress=None,
    on_done: Callable[[Stage, float], None] | None = None,
) -> list[ExperimentOutput]:
    """Run ``stages`` and return their outputs in the order given (whatever order they finish
    in). ``jobs`` > 1: that many worker processes (never more than stages), the heaviest
    stages started first; 1: one after another in this process (the stage gets ``progress``
    itself if its function takes one). ``progress(fraction, detail)``: one line for all
    stages, by weight done. ``on_done(stage, seconds)``: after each stage. Ctrl-C stops the
    workers at once and raises KeyboardInterrupt here."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs = {jobs!r}: must be an integer >= 1")
    report = progress or (lambda fraction, detail="": None)
    total = sum(s.weight for s in stages) or 1.0
    outputs: list[ExperimentOutput | None] = [None] * len(stages)
    if jobs == 1 or len(stages) <= 1:
        done = 0.0
        for i, st in enumerate(stages):
            report(done / total, st.title)
            outputs[i], dt = _call(st)
            done += st.weight
            if on_done is not None:
                on_done(st, dt)
        report(1.0, "")
        return outputs  # type: ignore[return-value]
    order = sorted(range(len(stages)), key=lambda i: -stages[i].weight)
    pool = multiprocessing.get_context().Pool(min(jobs, len(stages)), initializer=_ignore_sigint)
    try:
        pending = {i: pool.apply_async(_call, (stages[i],)) for i in order}
        done = 0.0
        while pending:
            for i in [i for i, r in pending.items() if r.ready()]:
                outputs[i], dt = pending.pop(i).get()  # re-raises the stage's error
                done += stages[i].weight
                if on_done is not None:
                    on_done(stages[i], dt)
            running = ", ".join(stages[i].title for i in sorted(pending))
            report(done / total, f"{len(stages) - len(pending)}/{len(stages)} done; {running}")
            if pending:
                time.sleep(0.05)
        pool.close()
    except BaseException:  # Ctrl-C or a stage's error: stop the others now
        pool.terminate()
        raise
    finally:
        pool.join()
    report(1.0, "")
    return outputs  # type: ignore[return-value]
