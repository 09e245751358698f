"""The study's Dask cluster: an existing scheduler by address, or a LocalCluster, with errors
that name the option and no library warnings on the way.

- :func:`connect_scheduler`: ``--scheduler ADDRESS`` (``tcp://HOST:PORT``, ``HOST:PORT``): a
  malformed address or an unreachable scheduler is a :class:`SchedulerError` naming the option
  and the value, raised before anything is written or printed;
- :func:`local_cluster`: ``--workers N`` processes of one thread each, no dashboard port
  contention ("Port 8787 is already in use"), worker logs below errors silenced, and Dask's
  housekeeping cut to what a study of short runs needs (:data:`WORKER_CONFIG`);
- :func:`worker_config_yaml`: the same configuration as a Dask YAML file for workers started
  by hand (``python -m robotfmu.study.scheduler > ~/.config/dask/robotfmu.yaml``).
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
    "worker_config_yaml",
]

#: how long to try an existing scheduler [s] before saying it is unreachable
CONNECT_TIMEOUT_S = 10.0

#: the Dask configuration the local cluster starts with (the scheduler and the nannies in this
#: process; each nanny hands it to its worker process, whose threads its default already sets
#: OMP/MKL/OPENBLAS_NUM_THREADS=1 for):
#:
#: - no statistical profiler in the workers (it samples every thread's stack every 10 ms);
#: - the event loops' responsiveness tick every 500 ms, not 20 ms, the system monitor's
#:   samples every 2 s, not 0.5 s, the nannies' memory checks every 0.5 s, not 0.1 s: at rest
#:   this process otherwise took 5.3 % of a core and each worker 3.5 % (1.2 % and 0.5 % with
#:   these; bench/cluster_idle.py), time the two cores' runs would not have;
#: - glibc's heap in the workers kept from one run to the next: Dask's MALLOC_TRIM_THRESHOLD_
#:   of 64 KiB (which also fixes the mmap threshold at 128 KiB) gave every array of a batch
#:   fresh pages, 88 minor page faults per run (3.5 with these); here arrays below 16 MiB
#:   come from the heap and it is trimmed above 64 MiB free (a worker's batch needs a few MiB)
WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "500ms",
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": 64 * 2**20,
    "distributed.nanny.pre-spawn-environ.MALLOC_MMAP_THRESHOLD_": 16 * 2**20,
}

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
    :data:`WORKER_CONFIG`; this process's environment is left as it was (the nannies set the
    workers' MALLOC_* variables in it before spawning them, and again for a restarted one)."""
    import os

    import dask
    from distributed import Client, LocalCluster

    with dask.config.set(WORKER_CONFIG):
        spawn_env = dask.config.get("distributed.nanny.pre-spawn-environ")
        before = {k: os.environ.get(k) for k in spawn_env}
        try:
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # a free port: no "8787 is already in use" warning
                silence_logs=logging.ERROR,
            )
        finally:  # a nanny sets the workers' variables in this process too: not ours to keep
            for k, v in before.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
    return Client(cluster), cluster


def worker_config_yaml() -> str:
    """:data:`WORKER_CONFIG` as a Dask YAML configuration file: for workers started by hand
    (``dask worker``), saved in ``~/.config/dask/`` or in a folder ``DASK_CONFIG`` names, on
    every machine that starts workers (a nanny hands its configuration to its workers)."""
    import yaml

    nested: dict = {}
    for key, value in WORKER_CONFIG.items():
        *path, last = key.split(".")
        level = nested
        for part in path:
            level = level.setdefault(part, {})
        level[last] = value
    head = ("# robotfmu's Dask configuration for study workers "
            "(robotfmu.study.scheduler.WORKER_CONFIG)\n")  # fmt: skip
    return head + yaml.safe_dump(nested, sort_keys=False)


if __name__ == "__main__":
    print(worker_config_yaml(), end="")
