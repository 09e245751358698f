"""What runs on a Dask worker: the FMUs shipped once, unzipped once, a loaded runner per worker
thread reused across runs, and the task that turns a batch of run indices into table rows.

- :class:`FmuPair`: the plant and controller FMU files as bytes (built once, in the client);
- :class:`FmuPlugin`: a ``distributed.WorkerPlugin`` carrying the pair; Dask sends it to every
  worker once (and to workers that join or restart later), and its ``setup`` unzips it once
  into the worker's local directory, and moves what the worker holds by then (and again after
  its first batch: the loaded FMUs, the master's session) out of the garbage collector's
  sight (``gc.freeze``), so a run's collections do not traverse the worker's long-lived heap;
- :class:`FmuRunner`: the unzipped FMUs in one process; :meth:`FmuRunner.simulate` is the one
  function that co-simulates a scenario through :mod:`robotfmu.master`;
- :func:`run_batch`: the Dask task; every run's failure (an FMU error, a bad value) becomes
  that run's row with status "error" and the message, never a failed task.
"""

from __future__ import annotations

import gc
import hashlib
import io
import shutil
import tempfile
import threading
import time
import warnings
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from distributed import WorkerPlugin, get_worker

from robotfmu import closed_loop

from .metrics import run_metrics, run_metrics_batch
from .runs import run_point
from .scenario import Scenario, scenario
from .spec import StudySpec

__all__ = [
    "FmuPair",
    "FmuPlugin",
    "FmuRunner",
    "execute_run",
    "execute_runs",
    "simulate_values",
    "simulate_many",
    "run_batch",
    "one_line",
]


@dataclass(frozen=True, eq=False)
class FmuPair:
    """The study's two FMUs as bytes, with the number of joints and a digest of both."""

    plant: bytes
    controller: bytes
    n: int
    fmi_version: str

    @classmethod
    def from_files(cls, plant: str | Path, controller: str | Path, n: int, fmi_version: str):
        return cls(Path(plant).read_bytes(), Path(controller).read_bytes(), n, fmi_version)

    @property
    def digest(self) -> str:
        h = hashlib.sha256(self.plant)
        h.update(self.controller)
        return h.hexdigest()[:16]

    def extract(self, folder: str | Path) -> tuple[Path, Path]:
        """Unzip both FMUs into ``folder`` (plant/, controller/); returns the two folders."""
        out = []
        for kind, data in (("plant", self.plant), ("controller", self.controller)):
            target = Path(folder) / kind
            with zipfile.ZipFile(io.BytesIO(data)) as zf:
                zf.extractall(target)
            out.append(target)
        return out[0], out[1]


_NO_START = object()  # a variable without a start in modelDescription.xml


def one_line(exc: BaseException) -> str:
    """An exception's message on one line (the FMU's log lines joined by ' | ')."""
    text = str(exc) or type(exc).__name__
    return " | ".join(line.strip() for line in text.splitlines() if line.strip())


class FmuRunner:
    """The unzipped FMU pair in one process (one thread): a :mod:`robotfmu.master` session,
    loaded and instantiated on the first run and reused by every later run (fmi Reset and the
    run's start values), closed by :meth:`close`."""

    def __init__(self, plant_dir: str | Path, controller_dir: str | Path, n: int) -> None:
        self.plant_dir, self.controller_dir, self.n = str(plant_dir), str(controller_dir), n
        self.connections = closed_loop.robot_connections(n, measured_velocity=True, encoder=True)
        self.record = closed_loop.record_names(n, closed_loop.METRIC_SIGNALS)
        self._session = None
        self._xml_start = {
            "plant": _xml_starts(self.plant_dir),
            "controller": _xml_starts(self.controller_dir),
        }

    def changed(self, start_values: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
        """The start values that differ from the FMUs' own (modelDescription.xml) starts: a
        reset instance holds those already (fmi Reset returns to them), so a run sets only
        what it changes -- most of a study's ~400 values per run are the description's."""
        out = {}
        for fmu, values in start_values.items():
            get = self._xml_start[fmu].get
            out[fmu] = {
                k: v
                for k, v in values.items()
                if type(x := get(k, _NO_START)) is not type(v) or x != v
            }
        return out

    def _open(self, scen: Scenario):
        from robotfmu.master import CoSimulation

        sim = CoSimulation(step_size=scen.ts, stop_time=scen.t_end)
        for kind, folder in zip(
            closed_loop.FMU_KINDS, (self.plant_dir, self.controller_dir), strict=True
        ):
            sim.add_fmu(kind, folder)
        sim.connect_all(self.connections)
        session = sim.session()
        session.open()
        self._session = session
        return session

    def simulate(
        self, scen: Scenario, start_values: dict[str, dict[str, Any]] | None = None
    ) -> tuple[dict[str, np.ndarray], str]:
        """Co-simulate ``scen`` through :mod:`robotfmu.master` (its fastest engine): the arrays
        "t", "e", "V", "i" (ticks x joints) and the engine that ran. ``start_values``:
        :meth:`changed` of the scenario's, if already worked out. Raises the master's
        CoSimulationError if an FMU fails (the session stays usable)."""
        from robotfmu.master import CoSimulationWarning

        if start_values is None:
            start_values = self.changed(scen.start_values)
        session = self._session or self._open(scen)
        with warnings.catch_warnings():
            # the controller's external-reference inputs stay unconnected on purpose
            warnings.simplefilter("ignore", CoSimulationWarning)
            res = session.run(
                start_values=start_values,
                step_size=scen.ts,
                stop_time=scen.t_end,
                record=self.record,
                engine="auto",
            )
        if res.terminated_by is not None:
            raise RuntimeError(
                f"the run was stopped early at t = {res.time[-1]:g} s by {res.terminated_by}"
            )
        out = {"t": np.asarray(res.time, dtype=float)}
        out.update(closed_loop.signal_arrays(res, self.n, closed_loop.METRIC_SIGNALS))
        return out, res.engine

    def close(self) -> None:
        """Terminate and free the FMU instances."""
        if self._session is not None:
            self._session.close()
            self._session = None


def _xml_starts(fmu_dir: str) -> dict[str, Any]:
    """name -> start value (float, int or bool) of every variable with one in the FMU's XML."""
    from robotfmu.master import read_description

    out: dict[str, Any] = {}
    for v in read_description(fmu_dir).variables.values():
        if v.start is None or v.type in ("String", "Binary", "Clock"):
            continue
        if v.type == "Boolean":
            out[v.name] = str(v.start).lower() in ("true", "1")
        elif v.type in ("Real", "Float64", "Float32"):
            out[v.name] = float(v.start)
        else:
            out[v.name] = int(v.start)
    return out


def simulate_values(runner: FmuRunner, spec: StudySpec, values: dict[str, Any]) -> dict[str, Any]:
    """Co-simulate the scenario of factor ``values`` on ``runner``: the run's metrics, "engine",
    and "status" "ok", or status "error" with the one-line message (metrics then absent)."""
    out = simulate_many(runner, spec, [values])[0]
    del out["wall_time_s"]
    return out


def simulate_many(
    runner: FmuRunner, spec: StudySpec, runs: Sequence[dict[str, Any]]
) -> list[dict[str, Any]]:
    """:func:`simulate_values` of several runs: every run's scenario and changed start values
    first, then each co-simulated in turn, then the metrics of the runs that share their
    settings (T_s, limits, R, tick count) at once
    (:func:`~robotfmu.study.metrics.run_metrics_batch`: each row that of the run alone); each
    out dict's "wall_time_s" is the run's own time plus its share of its group's metrics."""
    outs: list[dict[str, Any]] = [{} for _ in runs]
    # every run's scenario and the start values it changes first, in one pass: the parts it
    # reads stay in the CPU's caches (a co-simulation between two runs' would evict them)
    prepared: list[tuple[int, Scenario, dict[str, dict[str, Any]]]] = []
    for k, values in enumerate(runs):
        t0 = time.perf_counter()
        try:
            scen = scenario(spec.robot, values)
            prepared.append((k, scen, runner.changed(scen.start_values)))
        except Exception as exc:  # a value the models refuse: the row says so
            outs[k].update(status="error", error=one_line(exc), engine="")
        outs[k]["wall_time_s"] = time.perf_counter() - t0
    groups: dict[tuple, list[tuple[int, dict[str, np.ndarray], Scenario]]] = {}
    for k, scen, start in prepared:
        t0 = time.perf_counter()
        out = outs[k]
        try:
            arrays, out["engine"] = runner.simulate(scen, start)
            key = (
                scen.ts,
                len(arrays["t"]),
                *(np.asarray(x, dtype=float).tobytes() for x in _limits(scen)),
            )
            groups.setdefault(key, []).append((k, arrays, scen))
        except Exception as exc:  # an FMU error: the row says so
            out["status"], out["error"] = "error", one_line(exc)
            out.setdefault("engine", "")
        out["wall_time_s"] += time.perf_counter() - t0
    for members in groups.values():
        t0 = time.perf_counter()
        scen = members[0][2]
        try:
            rows = run_metrics_batch([a for _, a, _ in members], **_metric_settings(scen))
        except Exception:  # cannot happen for recorded arrays; each run alone names its error
            rows = [_one_metrics(a, sc) for _, a, sc in members]
        share = (time.perf_counter() - t0) / len(members)
        for (k, _, _), row in zip(members, rows, strict=True):
            outs[k].update(row)
            if "error" not in row:
                outs[k]["status"], outs[k]["error"] = "ok", ""
            outs[k]["wall_time_s"] += share
    return outs


def _limits(scen: Scenario) -> tuple:
    return (scen.voltage_limit, scen.plant.voltage_limit, scen.plant.resistance)


def _metric_settings(scen: Scenario) -> dict[str, Any]:
    """The keyword arguments of :func:`~robotfmu.study.metrics.run_metrics` for ``scen``."""
    voltage_limit, amplifier_limit, resistance = _limits(scen)
    return {
        "ts": scen.ts,
        "voltage_limit": voltage_limit,
        "amplifier_limit": amplifier_limit,
        "resistance": resistance,
    }


def _one_metrics(arrays: dict[str, np.ndarray], scen: Scenario) -> dict[str, Any]:
    try:
        return run_metrics(arrays, **_metric_settings(scen))
    except Exception as exc:
        return {"status": "error", "error": one_line(exc)}


def execute_run(runner: FmuRunner, spec: StudySpec, index: int) -> dict[str, Any]:
    """Run ``index`` of ``spec`` on ``runner``: its table row (factor values, metrics, status
    "ok", or status "error" with the message and NaN metrics)."""
    return execute_runs(runner, spec, [index])[0]


def execute_runs(
    runner: FmuRunner, spec: StudySpec, indices: Sequence[int]
) -> list[dict[str, Any]]:
    """The table rows of runs ``indices`` of ``spec`` on ``runner`` (:func:`simulate_many`);
    a row's "wall_time_s" covers its run point, scenario, co-simulation and its share of the
    batch's metrics."""
    t0 = time.perf_counter()
    points = [run_point(spec, int(i)) for i in indices]
    point_s = (time.perf_counter() - t0) / max(1, len(points))
    outs = simulate_many(runner, spec, [p.values for p in points])
    rows = []
    for point, out in zip(points, outs, strict=True):
        row: dict[str, Any] = {
            "run": point.index,
            "variant": point.variant,
            "sample": point.sample,
            "seed": spec.seed,
            **point.varied(spec),
        }
        wall = out.pop("wall_time_s") + point_s
        row.update(out)
        row["wall_time_s"] = wall
        rows.append(row)
    return rows


def plugin_name(digest: str) -> str:
    return f"robotfmu-study-fmus-{digest}"


class FmuPlugin(WorkerPlugin):
    """A Dask worker plugin with the FMU pair: ``setup`` unzips it once per worker; the tasks
    get a runner per worker thread from :meth:`runner` (loaded once, reused across runs)."""

    def __init__(self, fmus: FmuPair) -> None:
        self.fmus = fmus
        self.name = plugin_name(fmus.digest)
        self._folder: Path | None = None
        self._local: threading.local | None = None
        self._runners: list[FmuRunner] = []
        self._lock = threading.Lock()
        self._settled = False

    def __getstate__(self) -> dict[str, Any]:  # only the bytes travel
        return {"fmus": self.fmus, "name": self.name}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["fmus"])

    def setup(self, worker=None) -> None:
        root = getattr(worker, "local_directory", None) or tempfile.gettempdir()
        self._folder = Path(tempfile.mkdtemp(prefix=f"{self.name}-", dir=root))
        self._dirs = self.fmus.extract(self._folder)
        self._local = threading.local()
        if worker is not None:
            gc.freeze()  # the worker's imports and state: long-lived

    def settle(self) -> None:
        """After a worker's first batch: its runner's FMUs and session are long-lived too."""
        if not self._settled:
            self._settled = True
            gc.freeze()

    def runner(self) -> FmuRunner:
        """This thread's runner (created on first use)."""
        if self._local is None:
            self.setup()
        r = getattr(self._local, "runner", None)
        if r is None:
            r = FmuRunner(self._dirs[0], self._dirs[1], self.fmus.n)
            self._local.runner = r
            with self._lock:
                self._runners.append(r)
        return r

    def teardown(self, worker=None) -> None:
        with self._lock:
            for r in self._runners:
                r.close()
            self._runners.clear()
        if self._folder is not None:
            shutil.rmtree(self._folder, ignore_errors=True)


def run_batch(spec: StudySpec, indices: Sequence[int], name: str) -> list[dict[str, Any]]:
    """The Dask task: the rows of runs ``indices`` of ``spec``, on this worker's runner from the
    plugin ``name`` (:class:`FmuPlugin`)."""
    plugin = get_worker().plugins.get(name)
    if plugin is None:
        raise RuntimeError(f"this worker has no plugin {name!r}: the FMUs were not shipped to it")
    runner = plugin.runner()
    rows = execute_runs(runner, spec, indices)
    plugin.settle()
    return rows
