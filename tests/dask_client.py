"""The study tests' local Dask client: worker processes with one thread each, no dashboard."""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator


@contextlib.contextmanager
def local_client(n_workers: int) -> Iterator:
    """A ``distributed.Client`` of a new LocalCluster of ``n_workers`` processes, closed after."""
    from distributed import Client, LocalCluster

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the cluster's start-up chatter (ports, memory)
        cluster = LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
