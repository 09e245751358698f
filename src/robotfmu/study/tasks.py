"""Dask task handling shared by the grid (:mod:`~robotfmu.study.runner`) and the margin search
(:mod:`~robotfmu.study.margin_run`): how runs are cut into tasks, which task errors mean
"cancelled or lost" (submit again, at most :data:`MAX_RESUBMITS` times) rather than "the run
failed", and cancelling or closing without waiting on a scheduler that is gone."""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["MAX_BATCH", "MAX_RESUBMITS", "CLOSE_TIMEOUT_S", "batches", "cancel_quietly",
           "close_quietly", "is_lost"]  # fmt: skip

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
