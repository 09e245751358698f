"""Dask task handling shared by the grid (:mod:`~robotfmu.study.runner`) and the margin search
(:mod:`~robotfmu.study.margin_run`): how runs are cut into tasks, which task errors mean
"cancelled or lost" (submit again, at most :data:`MAX_RESUBMITS` times) rather than "the run
failed", the loop over the tasks (:func:`run_tasks`: a task that keeps killing workers is split
into single runs, each given one more chance alone, so only a run that kills its worker itself
fails), and cancelling or closing without waiting on a scheduler that is gone."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["MAX_BATCH", "MAX_RESUBMITS", "CLOSE_TIMEOUT_S", "batches", "cancel_quietly",
           "close_quietly", "failure", "is_lost", "run_tasks"]  # fmt: skip

MAX_BATCH = 100
#: how often a task the cluster cancelled or lost is submitted again before the study stops
MAX_RESUBMITS = 3
#: seconds to wait for our own client and LocalCluster to close
CLOSE_TIMEOUT_S = 10


def batches(
    indices: Sequence[int], n_workers: int, batch_size: int | None = None
) -> list[list[int]]:
    """Split ``indices`` into tasks: ``batch_size`` runs each, or (None) about four tasks per
    worker, at most :data:`MAX_BATCH` runs, so the scheduler's cost per task is shared by many
    runs while a lost task loses little; the last ``n_workers`` tasks' runs then go in tasks a
    quarter that size, so the workers finish together (no worker idles through a whole last
    task of another)."""
    auto = batch_size is None
    if auto:
        batch_size = max(1, min(MAX_BATCH, math.ceil(len(indices) / (4 * max(1, n_workers)))))
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
        raise ValueError(f"batch_size = {batch_size!r}: must be a whole number >= 1")
    idx = list(indices)

    def split(part: list[int], size: int) -> list[list[int]]:
        return [part[k : k + size] for k in range(0, len(part), size)]

    if not auto or n_workers < 2 or batch_size < 4:
        return split(idx, batch_size)
    tail = min(len(idx), batch_size * n_workers)
    head = len(idx) - tail
    return split(idx[:head], batch_size) + split(idx[head:], math.ceil(batch_size / 4))


def is_lost(exc: BaseException) -> bool:
    """``exc`` says the task was cancelled or its connection lost, not that a run failed."""
    import asyncio
    import concurrent.futures

    from distributed.comm.core import CommClosedError

    return isinstance(
        exc, asyncio.CancelledError | concurrent.futures.CancelledError | CommClosedError
    )


def failure(exc: BaseException) -> str:
    """The error text of a run whose task failed with ``exc`` (a row's ``error``)."""
    from .worker import one_line

    what = "the worker running it died" if type(exc).__name__ == "KilledWorker" else "task failed"
    return f"{what}: {one_line(exc)}"


def cancel_quietly(client, futures) -> None:
    """Cancel ``futures`` if the scheduler is still there (a gone one would make the client
    wait its 30 s connect timeout: Ctrl-C must end promptly)."""
    if client.status != "running":
        return
    try:
        client.cancel(futures)
    except Exception:
        pass


def close_quietly(client, cluster) -> None:
    """Close our own client and cluster within seconds, even if the scheduler is gone (its
    default would be a TimeoutError after 60 s)."""
    for thing in (client, cluster):
        if thing is None:
            continue
        try:
            thing.close(timeout=CLOSE_TIMEOUT_S)
        except Exception:  # gone already: nothing left to close
            pass


def run_tasks(
    client,
    submit: Callable[[list], Any],
    parts: list[list],
    done: Callable[[list, list], None],
    failed: Callable[[Any, BaseException], Any],
) -> list:
    """Run every part (a list of runs) as a task, ``submit(part)`` giving its future, and
    pass each finished part with its results to ``done(part, results)`` as it completes:

    - a task the cluster cancelled or lost is submitted again, up to :data:`MAX_RESUBMITS`
      times while the client runs, then its runs are given up (returned, never passed on);
    - a task that killed its workers (Dask's ``KilledWorker``) is split into single runs, and
      a single run that did is given one more chance alone (one such retry at a time: it may
      only have been queued on a worker another run killed), then it fails;
    - a task that failed passes ``[failed(run, exc) for run in part]`` to ``done``.

    Returns the runs given up (cancelled or lost; every run still queued when the client lost
    its scheduler is missing from what ``done`` saw too). Ctrl-C or an error in ``done``
    cancels what is queued and propagates."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    # key -> (part, attempt (1: a KilledWorker run's second chance), times resubmitted as lost)
    pending: dict[str, tuple[list, int, int]] = {}
    retry: list[list] = []  # single runs waiting for their second chance
    retrying: list = []  # the second chance running (at most one at a time)
    submitted: list = []
    given_up: list = []

    def send(part: list, attempt: int = 0, lost: int = 0):
        fut = submit(part)
        pending[fut.key] = (part, attempt, lost)
        submitted.append(fut)
        return fut

    def next_retry() -> None:
        if retry:
            fut = send(retry.pop(0), 1)
            retrying.append(fut)
            ac.add(fut)

    ac = as_completed([send(p) for p in parts])
    try:
        for fut in ac:
            part, attempt, lost = pending.pop(fut.key)
            exc = fut.exception() if fut.status == "error" else None
            if fut.status == "finished":
                results = fut.result()
            elif exc is None or is_lost(exc):
                # cancelled or lost by the cluster: not a result of the runs
                fut.release()
                if attempt == 1:
                    retrying.clear()
                if lost < MAX_RESUBMITS and client.status == "running":
                    again = send(part, attempt, lost + 1)
                    if attempt == 1:
                        retrying.append(again)
                    ac.add(again)
                    continue
                given_up.extend(part)
                if client.status != "running":
                    break  # the cluster went away: what is still queued is lost too
                if attempt == 1:
                    next_retry()
                continue
            else:
                if isinstance(exc, KilledWorker) and len(part) > 1:
                    for run in part:  # find the run that kills workers: one run per task
                        ac.add(send([run]))
                    continue
                if isinstance(exc, KilledWorker) and attempt == 0:
                    retry.append(part)
                    if not retrying:
                        next_retry()
                    continue
                results = [failed(run, exc) for run in part]
            if attempt == 1:
                retrying.clear()
                next_retry()
            done(part, results)
            fut.release()
    except BaseException:
        cancel_quietly(client, submitted)
        raise
    if given_up or pending:
        cancel_quietly(client, submitted)
    return given_up
