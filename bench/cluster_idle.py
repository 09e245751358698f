"""Benchmark of the study's local Dask cluster at rest: the CPU its processes take while no task
runs, with the study's configuration and with Dask's defaults.

    python bench/cluster_idle.py [--workers 2] [--seconds 10]

For each configuration, :func:`robotfmu.study.scheduler.local_cluster` starts the workers (Dask's
defaults: ``WORKER_CONFIG`` emptied but for the profiler switch, which is Dask's default too,
``True``). The clock starts 2 s after the workers join. The bench then prints the percent of a
core that this process (the scheduler, the nannies, the client) and each worker took over
``--seconds`` s. It also prints the minor page faults per run of a worker's rows (100 runs of
the 3 s paper scenario, ``run_batch``) under each configuration, which needs the FMUs (built
into a temporary folder unless ``--fmu-dir``). Run by hand, not in CI; ``uptime`` is printed.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time
import warnings
from pathlib import Path


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _worker_faults() -> int:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def _worker_cpu() -> float:
    import time

    return time.process_time()


def measure(config: dict, workers: int, seconds: float, fmu_dir: Path) -> dict:
    import robotfmu.study.scheduler as sched
    from robotfmu.closed_loop import ensure_fmus
    from robotfmu.study.worker import FmuPair, FmuPlugin, run_batch

    sys.path.insert(0, str(Path(__file__).parent))
    from study_speed import spec_for

    saved = sched.WORKER_CONFIG
    sched.WORKER_CONFIG = config
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            client, cluster = sched.local_cluster(workers)
    finally:
        sched.WORKER_CONFIG = saved
    try:
        client.wait_for_workers(workers)
        time.sleep(2.0)
        c0, w0 = _cpu(), client.run(_worker_cpu)
        time.sleep(seconds)
        c1, w1 = _cpu(), client.run(_worker_cpu)
        spec = spec_for(200 * workers)
        pf, cf = ensure_fmus(spec.robot, fmu_dir, "3.0")
        plugin = FmuPlugin(FmuPair.from_files(pf, cf, spec.robot.n, "3.0"))
        client.register_plugin(plugin, name=plugin.name)
        addresses = list(client.scheduler_info()["workers"])
        for batch in (0, 1):  # a warm-up batch on each worker (the FMUs loaded), then the one
            f0 = client.run(_worker_faults)
            futures = [
                client.submit(run_batch, spec, list(range(100 * (2 * k + batch), 100 * (2 * k
                              + batch + 1))), plugin.name, pure=False, workers=[a])
                for k, a in enumerate(addresses)
            ]  # fmt: skip
            client.gather(futures)
        f1 = client.run(_worker_faults)
    finally:
        client.close()
        cluster.close()
    return {
        "client": 100 * (c1 - c0) / seconds,
        "workers": [100 * (w1[k] - w0[k]) / seconds for k in w1],
        "faults": sum(f1[k] - f0[k] for k in f1) / (100 * workers),
    }


def main() -> None:
    import tempfile

    from robotfmu.study.scheduler import WORKER_CONFIG

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--fmu-dir", default=None, help="FMU folder (default: a temporary one)")
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    fmu_dir = Path(args.fmu_dir or tmp.name)
    print("before:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    defaults = {"distributed.worker.profile.enabled": True}
    for name, config in (("WORKER_CONFIG", WORKER_CONFIG), ("Dask's defaults", defaults)):
        r = measure(config, args.workers, args.seconds, fmu_dir)
        each = ", ".join(f"{x:.1f}" for x in r["workers"])
        print(f"{name}: at rest this process {r['client']:.1f} % of a core, each worker {each} %;"
              f" a worker's rows {r['faults']:.1f} minor page faults per run")  # fmt: skip
    print("after:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())


if __name__ == "__main__":
    main()
