"""Benchmark of ``robotfmu.study`` on Dask: many runs of the 3 s paper scenario.

    python bench/study_speed.py [--runs 10000] [--runs-1 2000] [--serial 200] [--batch N]
                                [--fmu-dir DIR] [--tasks-1 400] [--rounds 6] [--turns 4]
                                [--turn-runs 1000]

The paper scenario (PUMA 560, default backward-difference controller, every joint 0 -> 1 rad
in 2 s, T_s = 0.01 s, 3 s, FMI 3.0 pair through robotfmu.master's fastest engine) with the
controller's link masses drawn per run (normal, 1 %), so no two runs are the same. Measured:

1. serial: ``--serial`` runs in this process on one FmuRunner (one master session reused),
   split into the master's session run (``Session.run``: FMU reset, start values, the stepping
   engine), the study's Python around it (scenario -> start values, the recorded arrays,
   metrics);
2. worker run / session run: ``--rounds`` rounds, each ``--serial`` runs of the master's bare
   session run in this process, then the same study runs (the study's task, ``run_batch``,
   in tasks of the study's automatic size for one worker: at most 100 runs, submitted at
   once as a study does) on a 1-worker cluster, the two taking turns so both see the same machine
   load, and on the same core: each round pins this process's main thread and every thread of
   the worker process to one CPU (the rounds go round the CPUs; this process's other threads,
   the scheduler's, to the others), since on a shared virtual machine one CPU can run at half
   the speed of another for seconds; the ratio of the means (target <= 1.15): the task's wall
   time on the worker per run (run points, scenarios, co-simulations, the batch's metrics:
   everything ``run_batch`` does) against the bare ``Session.run`` of the same scenarios, and
   per CPU;
3. 1 worker: ``--runs-1`` runs on a LocalCluster of 1 worker process (1 thread);
4. 2 workers: ``--runs`` runs on a LocalCluster of 2 worker processes (1 thread each) --
   target: 10,000 runs in <= 50 s wall, and the 1 -> 2 workers speed-up (rate on 2 workers /
   rate on 1) >= 1.9;
5. the speed-up by turns: ``--turns`` rounds, each ``--turn-runs`` runs on a new 1-worker
   cluster, then twice as many on a new 2-worker cluster (each started before its clock), so
   both see the machine's load of the same minute (a shared VM's speed drifts from one
   minute to the next); the speed-up is the ratio of the summed rates, printed per turn too;
   each turn then measures the machine's own ceiling in the same minute: the same runs
   (``execute_runs``, no Dask) in one plain process, then in two at once (a warm process
   pool of two);
6. per run, the time inside the runs on the workers (their ``wall_time_s`` column, summed) and
   the scheduler's overhead: (wall x workers - that sum) / runs, with the automatic task size
   and with one run per task (``--tasks-1`` runs); and the worker processes' CPU time per run
   (if it stays while the time inside the runs grows with 2 workers, the workers did not get a
   core each: other load on the machine).

The clusters are the study's own (:func:`robotfmu.study.scheduler.local_cluster`: processes of
one thread, so each worker can have a core) and are started before the clock starts (their
start-up is printed apart). Run by hand, not in CI; numbers depend on the machine's load:
``uptime`` is printed before and after each part.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
import time
import warnings
from pathlib import Path


def spec_for(runs: int):
    from robotfmu.study import study_from_dict

    return study_from_dict(
        {
            "name": "bench",
            "title": "3 s paper scenario, nominal link masses drawn (1 %)",
            "seed": 1,
            "samples": runs,
            "base": {"t_end": 3.0, "ts": 0.01},
            "factors": {
                "nominal_mass_scale": {
                    "distribution": "normal",
                    "mean": 1.0,
                    "std": 0.01,
                    "low": 0.95,
                    "high": 1.05,
                },  # fmt: skip
            },
        }
    )


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _session_run(runner, scen, cpu: bool = False):
    """The master's bare session run of ``scen`` on ``runner``'s session (what
    FmuRunner.simulate calls): its wall time [s] (with ``cpu``: and this thread's CPU time)."""
    from robotfmu.master import CoSimulationWarning

    start = runner.changed(scen.start_values)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoSimulationWarning)
        t0, c0 = time.perf_counter(), time.thread_time()
        runner._session.run(start_values=start, step_size=scen.ts, stop_time=scen.t_end,
                            record=runner.record, engine="auto")  # fmt: skip
        wall, used = time.perf_counter() - t0, time.thread_time() - c0
        return (wall, used) if cpu else wall


def _local_runner(spec, fmu_dir: Path):
    from robotfmu.closed_loop import ensure_fmus
    from robotfmu.study.worker import FmuPair, FmuPlugin, execute_run

    pf, cf = ensure_fmus(spec.robot, fmu_dir, "3.0")
    plugin = FmuPlugin(FmuPair.from_files(pf, cf, spec.robot.n, "3.0"))
    plugin.setup()
    runner = plugin.runner()
    execute_run(runner, spec, 0)  # warm-up: loads and instantiates the FMUs once
    return plugin, runner


#: runs per batch of the serial rows (robotfmu.study.worker.execute_runs, as a task's)
_BATCH = 50


def serial(spec, fmu_dir: Path, runs: int) -> dict:
    """Runs in this process, each split into scenario -> start values, the master's session
    run, the rest of FmuRunner.simulate (changed start values, the recorded arrays) and the
    metrics of the run alone, and the same runs as the study's rows
    (robotfmu.study.worker.execute_runs, the metrics of a batch at once), taking turns
    :data:`_BATCH` runs at a time; the rows' wall time per run."""
    from robotfmu.study.metrics import run_metrics
    from robotfmu.study.runs import run_point
    from robotfmu.study.scenario import scenario
    from robotfmu.study.worker import execute_runs

    plugin, runner = _local_runner(spec, fmu_dir)
    t_scen = t_sim = t_met = t_sess = t_row = 0.0
    errors, engine = [], ""
    for k in range(0, runs, _BATCH):  # a task's batch at a time: split runs, then the rows
        batch = range(k, min(runs, k + _BATCH))
        for i in batch:
            t0 = time.perf_counter()
            scen = scenario(spec.robot, run_point(spec, i).values)
            t1 = time.perf_counter()
            arrays, engine = runner.simulate(scen)
            t2 = time.perf_counter()
            m = run_metrics(arrays, ts=scen.ts, voltage_limit=scen.voltage_limit,
                            amplifier_limit=scen.plant.voltage_limit,
                            resistance=scen.plant.resistance)  # fmt: skip
            t3 = time.perf_counter()
            t_sess += _session_run(runner, scen)
            t_scen, t_sim, t_met = t_scen + t1 - t0, t_sim + t2 - t1, t_met + t3 - t2
            errors.append(m["max_error_rad"])
        t4 = time.perf_counter()
        execute_runs(runner, spec, batch)
        t_row += time.perf_counter() - t4
    plugin.teardown()
    return {
        "per_run": (t_scen + t_sim + t_met) / runs,
        "scenario": t_scen / runs,
        "simulate": t_sim / runs,
        "session": t_sess / runs,
        "metrics": t_met / runs,
        "execute_run": t_row / runs,
        "engine": engine,
        "max_error": max(errors),
    }


def _timed(task, *args):
    """``task(*args)`` on the worker, with its wall time and its thread's CPU time there [s]
    (what the rows cost the worker, batched work and all)."""
    t0, c0 = time.perf_counter(), time.thread_time()
    out = task(*args)
    return out, time.perf_counter() - t0, time.thread_time() - c0


def _pin_threads(cpus: set[int], main: set[int] | None = None) -> None:
    """Pin this process's threads to ``cpus`` (its main thread to ``main`` if given)."""
    import os
    import threading

    me = threading.main_thread().native_id
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), main if main is not None and int(tid) == me else cpus)
        except OSError:  # a thread that ended meanwhile
            pass


def worker_ratio(spec, fmu_dir: Path, runs: int, rounds: int) -> dict:
    """Rounds of ``runs`` bare session runs here, then the same runs as study runs on a
    1-worker cluster (the study's task), taking turns, both on one CPU per round (this
    process's main thread and the worker's threads); the means of both [s], and per CPU."""
    import os

    from robotfmu.study.runs import run_point
    from robotfmu.study.scenario import scenario
    from robotfmu.study.scheduler import local_cluster
    from robotfmu.study.tasks import batches
    from robotfmu.study.worker import FmuPlugin, run_batch

    plugin, runner = _local_runner(spec, fmu_dir)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        client, cluster = local_cluster(1)
    here = there = here_cpu = there_cpu = 0.0
    n = 0
    every = sorted(os.sched_getaffinity(0))
    per_cpu: dict[int, list[float]] = {c: [0.0, 0.0] for c in every}  # cpu -> [here, there]
    per_round: list[float] = []
    try:
        remote = FmuPlugin(plugin.fmus)
        client.register_plugin(remote, name=remote.name)
        client.submit(run_batch, spec, list(range(runs)), remote.name, pure=False).result()
        for r in range(rounds):
            cpu = every[r % len(every)]
            others = set(every) - {cpu} or {cpu}
            _pin_threads(others, main={cpu})
            client.run(_pin_threads, {cpu})
            h0, w0 = here, there
            idx = list(range(r * runs, (r + 1) * runs))
            scens = [scenario(spec.robot, run_point(spec, i).values) for i in idx]
            for sc in scens:
                wall, used = _session_run(runner, sc, cpu=True)
                here, here_cpu = here + wall, here_cpu + used
            tasks = batches(idx, 1)  # the study's task size (at most MAX_BATCH runs) ...
            futures = [  # ... all submitted at once, as a study does: queued on the worker
                client.submit(_timed, run_batch, spec, task, remote.name, pure=False)
                for task in tasks
            ]
            for task, (rows, wall, used) in zip(tasks, client.gather(futures), strict=True):
                assert len(rows) == len(task)
                there, there_cpu = there + wall, there_cpu + used
            per_cpu[cpu][0] += here - h0
            per_cpu[cpu][1] += there - w0
            per_round.append((there - w0) / (here - h0))
            n += runs
    finally:
        _pin_threads(set(every))
        client.close()
        cluster.close()
        plugin.teardown()
    return {
        "session": here / n,
        "worker": there / n,
        "session_cpu": here_cpu / n,
        "worker_cpu": there_cpu / n,
        "runs": n,
        "per_cpu": {c: w / h for c, (h, w) in per_cpu.items() if h > 0},
        "per_round": per_round,
    }


def on_cluster(spec, fmu_dir: Path, workers: int, runs: int, batch: int | None) -> dict:
    from robotfmu.study.runner import run_study
    from robotfmu.study.scheduler import local_cluster
    from robotfmu.study.table import read_rows

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        client, cluster = local_cluster(workers)
    startup = time.perf_counter() - t0
    try:
        client.wait_for_workers(workers)
        cpu0 = client.run(time.process_time)
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            res = run_study(spec, out, limit=runs, client=client, fmu_dir=fmu_dir,
                            batch_size=batch, figures=False, progress=_quiet)  # fmt: skip
            wall = time.perf_counter() - t0
            in_runs = sum(r["wall_time_s"] for r in read_rows(res.table))
        cpu1 = client.run(time.process_time)
        cpu = sum(cpu1[w] - cpu0[w] for w in cpu1 if w in cpu0)
    finally:
        client.close()
        cluster.close()
    return {
        "startup": startup,
        "wall": wall,
        "done": res.done,
        "failed": res.failed,
        "in_runs": in_runs,  # the workers' time inside execute_run, summed over the runs
        "cpu": cpu,  # the worker processes' CPU time, summed
        "workers": workers,
    }


_PLAIN: dict = {}  # the plain process's runner (machine_ceiling's pool)


def _plain_init(spec, fmu_dir: Path) -> None:
    _PLAIN["spec"] = spec
    _PLAIN["plugin"], _PLAIN["runner"] = _local_runner(spec, fmu_dir)


def _plain_runs(indices: list[int]) -> float:
    """The rows of ``indices`` in this plain process, in tasks of 100: the wall time [s]."""
    from robotfmu.study.worker import execute_runs

    t0 = time.perf_counter()
    for k in range(0, len(indices), 100):
        execute_runs(_PLAIN["runner"], _PLAIN["spec"], indices[k : k + 100])
    return time.perf_counter() - t0


def speedup_by_turns(spec, fmu_dir: Path, turns: int, runs: int, batch: int | None) -> dict:
    """``turns`` rounds of ``runs`` runs on 1 worker, then ``2 runs`` on 2 workers (new
    clusters each, started before the clock), then the machine's ceiling: ``runs`` runs in one
    plain process, then ``runs`` in each of two at once; the summed walls and the speed-ups."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    walls = {1: 0.0, 2: 0.0, "alone": 0.0, "together": 0.0}
    per_turn, ceiling = [], []
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=ctx, initializer=_plain_init,
                             initargs=(spec, fmu_dir)) as pool:  # fmt: skip
        list(pool.map(_plain_runs, [[0], [1]]))  # both processes up and warm
        for _ in range(turns):
            one = on_cluster(spec, fmu_dir, 1, runs, batch)
            two = on_cluster(spec, fmu_dir, 2, 2 * runs, batch)
            assert one["failed"] == two["failed"] == 0
            walls[1], walls[2] = walls[1] + one["wall"], walls[2] + two["wall"]
            per_turn.append((two["done"] / two["wall"]) / (one["done"] / one["wall"]))
            alone = pool.submit(_plain_runs, list(range(runs))).result()
            t0 = time.perf_counter()
            list(pool.map(_plain_runs, [list(range(runs)), list(range(runs, 2 * runs))]))
            together = time.perf_counter() - t0
            walls["alone"], walls["together"] = walls["alone"] + alone, walls["together"] + together
            ceiling.append(2 * alone / together)
    return {"speedup": (2 * runs * turns / walls[2]) / (runs * turns / walls[1]),
            "per_turn": per_turn, "wall_1": walls[1], "wall_2": walls[2],
            "ceiling": 2 * walls["alone"] / walls["together"],
            "ceiling_per_turn": ceiling}  # fmt: skip


def _quiet(*_args, **_kwargs) -> None:
    """No progress line (its redraws would cost the client time the workers compete for)."""


def _overhead(what: str, r: dict) -> None:
    """Per run: the time a worker spent inside the runs, and what the cluster added on top
    (worker-seconds of wall time not inside a run: scheduling, transfer, client, idling)."""
    inside = r["in_runs"] / r["done"]
    over = (r["wall"] * r["workers"] - r["in_runs"]) / r["done"]
    print(
        f"  {what}: {1e3 * inside:.2f} ms per run inside the workers' runs (worker CPU "
        f"{1e3 * r['cpu'] / r['done']:.2f} ms per run), {1e3 * over:.2f} ms per run of "
        "scheduler/transfer/idle overhead (worker-seconds)"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10_000, help="runs on 2 workers (10000)")
    ap.add_argument("--runs-1", type=int, default=2000, help="runs on 1 worker (2000)")
    ap.add_argument("--serial", type=int, default=200, help="runs in this process (200)")
    ap.add_argument("--rounds", type=int, default=6, help="worker/session rounds (6)")
    ap.add_argument("--tasks-1", type=int, default=400, help="runs with one run per task (400)")
    ap.add_argument("--batch", type=int, default=None, help="runs per task (default: automatic)")
    ap.add_argument("--turns", type=int, default=4, help="1/2-worker turns for the speed-up (4)")
    ap.add_argument("--turn-runs", type=int, default=1000, help="runs per 1-worker turn (1000)")
    ap.add_argument("--fmu-dir", default=None, help="FMU folder (default: a temporary one)")
    args = ap.parse_args()
    print(f"before: {uptime()}")
    tmp = tempfile.TemporaryDirectory()
    fmu_dir = Path(args.fmu_dir or tmp.name)
    need = max(args.runs, args.runs_1, args.serial * max(1, args.rounds), args.tasks_1,
               2 * args.turn_runs)  # fmt: skip
    spec = spec_for(need)
    if args.serial > 0:
        s = serial(spec, fmu_dir, args.serial)
        print(
            f"serial ({args.serial} runs, one process): {1e3 * s['per_run']:.2f} ms per run = "
            f"FmuRunner.simulate {1e3 * s['simulate']:.2f} ms (engine {s['engine']}; the bare "
            f"Session.run {1e3 * s['session']:.2f} ms) + scenario -> start values "
            f"{1e3 * s['scenario']:.2f} ms + metrics {1e3 * s['metrics']:.2f} ms (alone); "
            f"execute_runs (the rows, {_BATCH} at a time) {1e3 * s['execute_run']:.2f} ms = "
            f"{s['execute_run'] / s['session']:.3f}"
            f" x the session run; max |e| over the runs {s['max_error']:.3g} rad"
        )
        print(f"  {uptime()}")
    if args.serial > 0 and args.rounds > 0:
        w = worker_ratio(spec, fmu_dir, args.serial, args.rounds)
        print(
            f"worker run / session run ({w['runs']} runs each, taking turns): "
            f"{1e3 * w['worker']:.2f} ms / {1e3 * w['session']:.2f} ms = "
            f"{w['worker'] / w['session']:.3f} (target <= 1.15); by the threads' CPU time "
            f"{1e3 * w['worker_cpu']:.2f} ms / {1e3 * w['session_cpu']:.2f} ms = "
            f"{w['worker_cpu'] / w['session_cpu']:.3f}; per CPU "
            + ", ".join(f"{c}: {x:.3f}" for c, x in w["per_cpu"].items())
            + f"; the rounds' median {statistics.median(w['per_round']):.3f} (range "
            f"{min(w['per_round']):.3f}-{max(w['per_round']):.3f})"
        )
        print(f"  {uptime()}")
    rate1 = None
    if args.runs_1 > 0:
        one = on_cluster(spec, fmu_dir, 1, args.runs_1, args.batch)
        rate1 = one["done"] / one["wall"]
        print(
            f"1 worker: {one['done']} runs in {one['wall']:.1f} s ({1e3 / rate1:.2f} ms per run; "
            f"cluster start-up {one['startup']:.1f} s), {one['failed']} failed"
        )
        _overhead("1 worker, automatic task size", one)
        print(f"  {uptime()}")
    if args.runs > 0:
        two = on_cluster(spec, fmu_dir, 2, args.runs, args.batch)
        rate2 = two["done"] / two["wall"]
        print(
            f"2 workers: {two['done']} runs in {two['wall']:.1f} s ({1e3 / rate2:.2f} ms per "
            f"run; cluster start-up {two['startup']:.1f} s), {two['failed']} failed; target "
            f"<= 50 s for 10,000 runs ({1e4 / rate2:.1f} s at this rate)"
        )
        _overhead("2 workers, automatic task size", two)
        if rate1:
            # the workers' CPU per run: what the rate would be if each worker had a core
            cpu_rate = 2 * (one["cpu"] / one["done"]) / (two["cpu"] / two["done"])
            print(
                f"speed-up 1 -> 2 workers: {rate2 / rate1:.2f} (target >= 1.9); from the "
                f"workers' CPU time per run (each worker on a core of its own): {cpu_rate:.2f}"
            )
        print(f"  {uptime()}")
    if args.turns > 0 and args.turn_runs > 0:
        t = speedup_by_turns(spec, fmu_dir, args.turns, args.turn_runs, args.batch)
        print(
            f"speed-up 1 -> 2 workers by turns ({args.turns} x {args.turn_runs} runs on 1 worker "
            f"in {t['wall_1']:.1f} s, then {2 * args.turn_runs} on 2 in {t['wall_2']:.1f} s): "
            f"{t['speedup']:.2f} (target >= 1.9); per turn "
            + ", ".join(f"{x:.2f}" for x in t["per_turn"])
            + f"; the machine's own (two plain processes at once against one): "
            f"{t['ceiling']:.2f}, per turn " + ", ".join(f"{x:.2f}" for x in t["ceiling_per_turn"])
        )
        print(f"  {uptime()}")
    if args.tasks_1 > 0:
        single = on_cluster(spec, fmu_dir, 1, args.tasks_1, 1)
        _overhead(f"1 worker, one run per task ({single['done']} runs)", single)
    print(f"after: {uptime()}")


if __name__ == "__main__":
    main()
