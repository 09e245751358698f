"""The study tests' local Dask client: the study's own LocalCluster
(:func:`robotfmu.study.scheduler.local_cluster`: worker processes of one thread each, its Dask
configuration), so the tests run the workers a study runs on."""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator


@contextlib.contextmanager
def local_client(n_workers: int) -> Iterator:
    """A ``distributed.Client`` of a new LocalCluster of ``n_workers`` processes, closed after."""
    from robotfmu.study.scheduler import local_cluster

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the cluster's start-up chatter (ports, memory)
        client, cluster = local_cluster(n_workers)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
