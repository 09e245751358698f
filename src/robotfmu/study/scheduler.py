"""The study's Dask cluster: an existing scheduler by address, or a LocalCluster, with errors
that name the option and no library warnings on the way.

- :func:`connect_scheduler`: ``--scheduler ADDRESS`` (``tcp://HOST:PORT``, ``HOST:PORT``): a
  malformed address or an unreachable scheduler is a :class:`SchedulerError` naming the option
  and the value, raised before anything is written or printed;
- :func:`local_cluster`: ``--workers N`` processes of one thread each, no dashboard port
  contention ("Port 8787 is already in use"), worker logs below errors silenced, and no
  statistical profiler in the workers (:data:`WORKER_CONFIG`: it samples every thread's stack
  every 10 ms, time a run would otherwise have).
"""

from __future__ import annotations

import logging
import re

__all__ = [
    "CONNECT_TIMEOUT_S",
    "WORKER_CONFIG",
    "SchedulerError",
    "connect_scheduler",
    "local_cluster",
]

#: how long to try an existing scheduler [s] before saying it is unreachable
CONNECT_TIMEOUT_S = 10.0

#: the Dask configuration the local workers start with (the nanny hands it to each worker
#: process; its default already sets OMP/MKL/OPENBLAS_NUM_THREADS=1 there)
WORKER_CONFIG = {"distributed.worker.profile.enabled": False}

_ADDRESS = re.compile(r"^(?:(tcp|tls|ws|wss|inproc|ucx)://)?([^\s:/]+|\[[0-9a-fA-F:]+\]):(\d+)$")


class SchedulerError(ValueError):
    """A ``--scheduler`` address that is malformed or does not answer."""


def _check_address(address: str) -> str:
    if not isinstance(address, str) or not _ADDRESS.match(address.strip()):
        raise SchedulerError(
            f"--scheduler {address!r}: not a scheduler address; give tcp://HOST:PORT (what "
            "`python -m dask scheduler` prints, e.g. tcp://10.0.0.5:8786)"
        )
    port = int(_ADDRESS.match(address.strip()).group(3))
    if not 0 < port < 65536:
        raise SchedulerError(f"--scheduler {address!r}: port {port} is not in 1..65535")
    return address.strip()


def connect_scheduler(address: str, timeout: float | None = None):
    """A ``distributed.Client`` on the scheduler at ``address``; SchedulerError naming
    ``--scheduler`` and the address when it is malformed or does not answer within
    ``timeout`` seconds (default :data:`CONNECT_TIMEOUT_S`)."""
    from distributed import Client

    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    address = _check_address(address)
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SchedulerError(
            f"--scheduler {address!r}: no Dask scheduler answers there within {timeout:g} s "
            f"({type(exc).__name__}: {exc}); start one with `python -m dask scheduler`, or "
            "leave --scheduler out to run on this machine"
        ) from None


def local_cluster(n: int):
    """(client, cluster): a LocalCluster of ``n`` worker processes, one thread each, with
    :data:`WORKER_CONFIG`."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set(WORKER_CONFIG):
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # a free port: no "8787 is already in use" warning
            silence_logs=logging.ERROR,
        )
    return Client(cluster), cluster
