"""A co-simulation master for FMI 2.0 / 3.0 Co-Simulation FMUs on fmpy's low-level API.

Zero-order-hold exchange at a fixed communication step T_s. Ticks are counted by an integer k,
t_k = start_time + k * T_s (never by summing floats). Per tick, in the order derived from the
connection graph and the FMUs' declared output dependencies (see :mod:`.graph`):

1. read outputs at t_k (sources first),
2. tick the input clocks of clocked FMI 3 FMUs that are due at k (for k > 0:
   ``fmi3EnterEventMode``; ``fmi3SetClock``; set the clocked inputs; get the clocked outputs;
   ``fmi3UpdateDiscreteStates`` until no update is needed; ``fmi3EnterStepMode`` -- at k = 0 the
   FMU is still in the Event Mode that follows ``fmi3ExitInitializationMode``),
3. pass outputs on to the connected inputs,
4. record, then ``doStep`` every FMU over [t_k, t_k + T_s] (not after the last tick).

That is the "same-step" exchange; ``exchange="jacobi"`` reads every output at t_k before any
input is written, as ecos and fmpy.ssp do (:mod:`.schedule`). A run over [start_time, stop_time]
makes N = (stop_time - start_time) / T_s + 1 exchanges. Nothing here knows about robots: FMUs,
variables and connections are given by name.

The parts: :mod:`.modeldesc` (reading model descriptions, checking start values),
:mod:`.graph` (evaluation order), :mod:`.schedule` (the precomputed plan of a run),
:mod:`.fmi_calls` (loading, initializing, freeing, errors), :mod:`.session` (many runs on the
loaded FMUs), and the two stepping engines :mod:`.engine_python` and :mod:`.engine_native`
(a C loop over the FMUs' own entry points; ``engine="auto"`` picks it when the run allows).
"""

from __future__ import annotations

import os
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from . import engine_native
from .bounds import check_record_size, check_step_count
from .graph import (
    Action,
    AlgebraicLoopError,
    ConfigurationError,
    CoSimulationError,
    CoSimulationWarning,
    ticks_per_interval,
    unconnected_inputs,
    unknown_name_message,
)
from .modeldesc import (
    FMUSpec,
    VarInfo,
    check_start_values,
    describe,
    finite_float,
    named_start_values,
)
from .result import LogRecord, Result
from .schedule import record_rows, schedule_of
from .session import CallLoggerArg, RunSetup, Session, check_engine_args

__all__ = [
    "CoSimulation",
    "CoSimulationError",
    "ConfigurationError",
    "AlgebraicLoopError",
    "CoSimulationWarning",
    "Session",
    "cosimulate",
]

ConnectionsLike = Iterable[tuple[str, str]] | Mapping[str, str | Sequence[str]]


def _split(qualified: str) -> tuple[str, str]:
    if not isinstance(qualified, str) or "." not in qualified:
        raise ConfigurationError(
            f"variable {qualified!r} must be written 'instance.variable', e.g. 'plant.V1'"
        )
    inst, var = qualified.split(".", 1)
    return inst, var


def _n_steps(step_size: float, start_time: float, stop_time: float) -> int:
    """Communication steps over [start_time, stop_time] (an integer multiple of step_size)."""
    if step_size <= 0:
        raise ConfigurationError(f"step_size = {step_size!r} s: must be > 0")
    if stop_time < start_time:
        raise ConfigurationError(f"stop_time {stop_time} s is before start_time {start_time} s")
    if stop_time == start_time:
        return 0
    check_step_count(stop_time - start_time, step_size)
    return ticks_per_interval(stop_time - start_time, step_size, "simulated time span")


class CoSimulation:
    """Co-simulation of FMI 2.0 / 3.0 Co-Simulation FMUs with a zero-order-hold exchange.

    Example::

        sim = CoSimulation(step_size=0.01, start_time=0.0, stop_time=10.0)
        sim.add_fmu("plant", "dist/puma560_plant_fmi3.fmu", start_values={"q_start2": 0.1})
        sim.add_fmu("controller", "dist/puma560_controller_fmi3.fmu")
        sim.connect_by_name("plant", "controller")      # q1..q6, qd1..qd6
        sim.connect_by_name("controller", "plant")      # V1..V6
        result = sim.run(record=["plant.q1", "controller.V1"])

    Parameters: ``step_size`` T_s [s] (communication step), ``start_time``/``stop_time`` [s];
    ``stop_time - start_time`` must be an integer multiple of T_s. ``relative_tolerance`` is
    passed to each FMU's setup (None: the FMU's default experiment, as fmpy.simulate_fmu does).
    """

    def __init__(
        self,
        step_size: float,
        stop_time: float,
        start_time: float = 0.0,
        relative_tolerance: float | None = None,
    ) -> None:
        self.step_size = finite_float(step_size, "step_size")
        self.start_time = finite_float(start_time, "start_time")
        self.stop_time = finite_float(stop_time, "stop_time")
        if relative_tolerance is not None:
            tol = finite_float(relative_tolerance, "relative_tolerance")
            if tol <= 0:
                raise ConfigurationError(
                    f"relative_tolerance = {relative_tolerance!r}: must be > 0 (or None)"
                )
        self.relative_tolerance = relative_tolerance
        self.n_steps = _n_steps(self.step_size, self.start_time, self.stop_time)
        self._specs: dict[str, FMUSpec] = {}
        self._connections: list[tuple[str, str, str, str]] = []
        self._schedules: OrderedDict[tuple, list[Action]] = OrderedDict()  # not shared
        self.active_instances: list[str] = []
        """Names of FMU instances currently instantiated (empty outside :meth:`run`)."""

    # ---------------------------------------------------------------- setup
    @property
    def n_ticks(self) -> int:
        """Number of exchanges a full run makes: (stop_time - start_time) / T_s + 1."""
        return self.n_steps + 1

    @property
    def fmus(self) -> list[str]:
        """Instance names in the order they were added."""
        return list(self._specs)

    @property
    def connections(self) -> list[tuple[str, str]]:
        """Connections as ("src.var", "dst.var") pairs."""
        return [(f"{a}.{b}", f"{c}.{d}") for a, b, c, d in self._connections]

    def add_fmu(
        self,
        name: str,
        path: str | os.PathLike,
        start_values: Mapping[str, Any] | None = None,
        clock_intervals: Mapping[str, float] | None = None,
        debug_logging: bool = False,
        validate: bool = False,
        query_clock_intervals: bool = True,
        cache: bool = True,
    ) -> None:
        """Add an FMU instance.

        ``name``: instance name (no dots), used in connections ("name.variable").
        ``path``: .fmu file or directory of an extracted FMU. ``start_values``: variable name ->
        value (parameters, inputs, start values; a (value, unit) tuple converts units as fmpy
        does). ``clock_intervals``: input clock name -> interval [s] for FMI 3 clocks with
        intervalVariability 'fixed' (set with fmi3SetIntervalDecimal in Initialization Mode).
        ``debug_logging``: instantiate with loggingOn. ``validate``: run fmpy's validator.
        ``query_clock_intervals``: after initialization ask the FMU (fmi3GetIntervalDecimal)
        for the interval of clocks that are not 'constant' (a 'fixed' interval may follow a
        parameter); set False for FMUs that do not implement it (then the XML's intervalDecimal
        or ``clock_intervals`` is used). ``cache``: use robotfmu's caches of model
        descriptions and unzipped binaries for this FMU (:mod:`.cachedir`; False: read it with
        fmpy and unzip it into a temporary folder on every run).
        """
        if not name or "." in name or not isinstance(name, str):
            raise ConfigurationError(f"instance name {name!r} must be a non-empty name without '.'")
        if name in self._specs:
            raise ConfigurationError(f"an FMU instance named {name!r} was already added")
        if not isinstance(path, str | os.PathLike):
            raise ConfigurationError(
                f"FMU {name!r}: path = {path!r} must be the path (str or os.PathLike) of a .fmu "
                "file or of an extracted FMU directory"
            )
        path = os.fspath(path)
        for arg, value in (("start_values", start_values), ("clock_intervals", clock_intervals)):
            if value is not None and not isinstance(value, Mapping):
                raise ConfigurationError(
                    f"FMU {name!r}: {arg} = {value!r} must be a mapping variable name -> value"
                )
        spec = describe(name, path, start_values or {}, clock_intervals or {}, cache=cache)
        spec.debug_logging = debug_logging
        spec.validate = validate
        spec.query_clock_intervals = query_clock_intervals
        if validate:
            from fmpy.validation import validate_fmu

            problems = validate_fmu(path)
            if problems:
                raise ConfigurationError(
                    f"FMU {name!r} ({path}) is not valid:\n  " + "\n  ".join(map(str, problems))
                )
        self._specs[name] = spec

    def _lookup(self, qualified: str, role: str) -> tuple[str, VarInfo]:
        inst, var = _split(qualified)
        if inst not in self._specs:
            raise ConfigurationError(
                unknown_name_message("FMU instance", inst, self._specs) + f" (in {qualified!r})"
            )
        spec = self._specs[inst]
        if var not in spec.variables:
            if role == "output":
                pool = spec.interface.outputs
            elif role == "input":
                pool = spec.interface.inputs
            else:
                pool = list(spec.variables)
            raise ConfigurationError(
                unknown_name_message(role, var, pool or spec.variables, where=f"FMU {inst!r}")
            )
        v = spec.variables[var]
        if not v.scalar:
            raise ConfigurationError(
                f"{qualified} is an array variable; only scalars are supported"
            )
        return inst, v

    def connect(self, src: str | ConnectionsLike, dst: str | None = None) -> None:
        """Connect output ``src`` ("controller.V1") to input ``dst`` ("plant.V1").

        ``connect(pairs_or_dict)`` with one argument is :meth:`connect_all`.
        """
        if dst is None:
            if isinstance(src, str):
                raise ConfigurationError(f"connect({src!r}) needs a destination input")
            self.connect_all(src)
            return
        if not isinstance(src, str):
            raise ConfigurationError(f"connection source {src!r} must be 'instance.variable'")
        sf, sv = self._lookup(src, "output")
        df, dv = self._lookup(dst, "input")
        if sv.causality != "output":
            raise ConfigurationError(
                f"{src} cannot be a connection source: its causality is {sv.causality!r}, "
                "not 'output'"
            )
        if dv.causality != "input":
            raise ConfigurationError(
                f"{dst} cannot be a connection target: its causality is {dv.causality!r}, "
                "not 'input'"
            )
        if (sv.conv is str) != (dv.conv is str):
            raise ConfigurationError(f"cannot connect {src} ({sv.type}) to {dst} ({dv.type})")
        for a, b, c, d in self._connections:
            if (c, d) == (df, dv.name):
                raise ConfigurationError(f"{dst} is already connected (from {a}.{b})")
        self._connections.append((sf, sv.name, df, dv.name))

    def connect_all(self, connections: ConnectionsLike) -> None:
        """Add connections given as (src, dst) pairs or a dict src -> dst (or list of dst)."""
        if isinstance(connections, str):
            raise ConfigurationError(
                f"connections = {connections!r} must be (source, destination) pairs or a dict "
                "source -> destination, e.g. [('controller.V1', 'plant.V1')]"
            )
        if isinstance(connections, Mapping):
            for src, dst in connections.items():
                for d in [dst] if isinstance(dst, str) else dst:
                    self.connect(src, d)
        else:
            for pair in connections:
                if isinstance(pair, str) or len(pair) != 2:
                    raise ConfigurationError(
                        f"connection {pair!r} must be a (source, destination) pair"
                    )
                self.connect(*pair)

    def connect_by_name(
        self, src_fmu: str, dst_fmu: str, name_map: Mapping[str, str] | None = None
    ) -> list[tuple[str, str]]:
        """Connect every output of ``src_fmu`` to the input of ``dst_fmu`` with the same name.

        ``name_map`` maps a source output name to a different destination input name
        (e.g. ``{"q_enc1": "q1"}``). Returns the connections made; error if there is none.
        """
        name_map = dict(name_map or {})
        for f in (src_fmu, dst_fmu):
            if f not in self._specs:
                raise ConfigurationError(unknown_name_message("FMU instance", f, self._specs))
        s_itf, d_itf = self._specs[src_fmu].interface, self._specs[dst_fmu].interface
        for a, b in name_map.items():
            if a not in s_itf.outputs:
                raise ConfigurationError(
                    unknown_name_message("output", a, s_itf.outputs, where=f"FMU {src_fmu!r}")
                    + " (name_map key)"
                )
            if b not in d_itf.inputs:
                raise ConfigurationError(
                    unknown_name_message("input", b, d_itf.inputs, where=f"FMU {dst_fmu!r}")
                    + " (name_map value)"
                )
        mapped_targets = set(name_map.values())
        made = []
        for out in s_itf.outputs:
            target = name_map.get(out, None if out in mapped_targets else out)
            if target is not None and target in d_itf.inputs:
                self.connect(f"{src_fmu}.{out}", f"{dst_fmu}.{target}")
                made.append((f"{src_fmu}.{out}", f"{dst_fmu}.{target}"))
        if not made:
            raise ConfigurationError(
                f"no output of {src_fmu!r} matches an input of {dst_fmu!r} by name "
                f"(outputs: {', '.join(s_itf.outputs[:8])}; inputs: {', '.join(d_itf.inputs[:8])})"
            )
        return made

    def schedule(self) -> list[Action]:
        """Evaluation order of one tick (raises :class:`AlgebraicLoopError` on a loop); derived
        once per configuration (:func:`.schedule.schedule_of`)."""
        return list(schedule_of(self._specs, self._connections, self._schedules))

    def unconnected_inputs(self) -> list[str]:
        """Inputs ("fmu.var") neither connected nor given a start value."""
        return unconnected_inputs(
            {n: s.interface for n, s in self._specs.items()},
            self._connections,
            {n: s.start_values for n, s in self._specs.items()},
        )

    # ---------------------------------------------------------------- runs
    def session(
        self,
        *,
        logger: Callable[[LogRecord], None] | None = None,
        fmi_call_logger: CallLoggerArg = None,
    ) -> Session:
        """Many runs on the same loaded FMUs (unzipped, loaded and instantiated once)::

            with sim.session() as s:
                for kp in (800.0, 1000.0):
                    res = s.run(start_values={"controller": {"Kp": kp}}, record=["plant.q2"])

        See :class:`~.session.Session` and :meth:`Session.run <.session.Session.run>`.
        """
        return Session(self, logger=logger, fmi_call_logger=fmi_call_logger)

    def run(
        self,
        record: Sequence[str] | None = None,
        *,
        record_every: int = 1,
        strict: bool = False,
        step_callback: Callable[[int, float], bool | None] | None = None,
        logger: Callable[[LogRecord], None] | None = None,
        fmi_call_logger: CallLoggerArg = None,
        profile: bool = False,
        engine: str = "auto",
        exchange: str = "same-step",
        initial_exchange: bool = True,
    ) -> Result:
        """Run the co-simulation and return a :class:`Result`.

        ``record``: "fmu.var" names (any scalar variable; default: every output of every FMU).
        ``record_every``: record every n-th tick (the last tick is always recorded).
        ``strict``: unconnected inputs without start value are an error (else a warning).
        ``step_callback(k, t_k)``: called after the exchange of each tick; return False to stop.
        ``logger``: receives every FMU log message as it arrives (they are also collected in
        ``Result.logs``). ``fmi_call_logger``: True collects every FMI call in
        ``Result.fmi_calls``; a callable receives each call as a string. ``profile``: measure
        wall time in the FMI calls per instance vs. the master's own overhead
        (``Result.timing``, seconds; the python engine's FMU share includes fmpy's ctypes
        wrappers; with ``engine="native"`` the kernel times each FMI call in C).

        ``engine``: "auto" (the native C loop when the run allows it: no step_callback, no
        fmi_call_logger, no profile, types it exchanges, a C compiler or a cached build; else
        python, ``Result.engine_reason`` says why), "native" (error if it cannot) or "python".
        ``exchange``: "same-step" (outputs at t_k reach the inputs that depend on them at t_k)
        or "jacobi" (every output is read before any input is written: ecos, fmpy.ssp);
        ``initial_exchange=False`` (Jacobi only) keeps the connected inputs at their start
        values over the first step, as fmpy.ssp does. Both engines give the same numbers bit
        for bit.

        An FMU call that fails raises :class:`CoSimulationError` naming the instance, the FMI
        function, the time and the FMU's log; the FMUs are terminated and freed in any case
        (also on KeyboardInterrupt).
        """
        setup = self._prepare(
            record=record,
            record_every=record_every,
            strict=strict,
            engine=engine,
            exchange=exchange,
            initial_exchange=initial_exchange,
            step_callback=step_callback,
            fmi_call_logger=fmi_call_logger,
        )
        with self.session(logger=logger, fmi_call_logger=fmi_call_logger) as s:
            return s._run(
                setup,
                step_callback=step_callback,
                logger=None,
                fmi_call_logger=None,
                profile=profile,
            )

    def _prepare(
        self,
        *,
        start_values: Mapping[str, Mapping[str, Any]] | None = None,
        step_size: float | None = None,
        stop_time: float | None = None,
        record: Sequence[str] | None,
        record_every: int,
        strict: bool,
        engine: str,
        exchange: str,
        initial_exchange: bool,
        step_callback: Any,
        fmi_call_logger: Any,
    ) -> RunSetup:
        """Validate a run's settings before any FMU is touched."""
        if not self._specs:
            raise ConfigurationError("no FMU was added")
        if isinstance(record_every, bool) or not isinstance(record_every, int | np.integer):
            raise ConfigurationError(f"record_every = {record_every!r}: must be an integer >= 1")
        if record_every < 1:
            raise ConfigurationError(f"record_every must be >= 1, not {record_every}")
        if isinstance(record, str):
            raise ConfigurationError(
                f"record = {record!r} must be a list of 'instance.variable' names, e.g. "
                f"[{record!r}]"
            )
        check_engine_args(engine, exchange, initial_exchange)
        if engine == "native":
            if step_callback is not None:
                raise ConfigurationError(
                    "engine='native' runs no Python per step: step_callback needs "
                    "engine='python' (or 'auto')"
                )
            if fmi_call_logger is not None and fmi_call_logger is not False:
                raise ConfigurationError(
                    "engine='native' calls the FMUs from C: fmi_call_logger needs "
                    "engine='python' (or 'auto')"
                )
            reason = engine_native.kernel_obstacle()
            if reason is not None:
                raise ConfigurationError(f"engine='native' is not available: {reason}")
        h = self.step_size if step_size is None else finite_float(step_size, "step_size")
        t_end = self.stop_time if stop_time is None else finite_float(stop_time, "stop_time")
        t0 = self.start_time
        n_steps = _n_steps(h, t0, t_end)

        if start_values is not None and not isinstance(start_values, Mapping):
            raise ConfigurationError(
                f"start_values = {start_values!r} must be a mapping instance name -> "
                "{variable: value}"
            )
        merged = {n: dict(s.start_values) for n, s in self._specs.items()}
        for name, values in (start_values or {}).items():
            if name not in self._specs:
                raise ConfigurationError(
                    unknown_name_message("FMU instance", name, self._specs) + " (start_values)"
                )
            if not isinstance(values, Mapping):
                raise ConfigurationError(
                    f"FMU {name!r}: start_values = {values!r} must be a mapping variable name "
                    "-> value"
                )
            spec = self._specs[name]
            values = named_start_values(spec.value_names, values, f"FMU {name!r}")
            merged[name].update(
                check_start_values(
                    spec.variables, values, f"FMU {name!r}", f"FMU {name!r} ({spec.path})"
                )
            )

        actions = self.schedule()
        for spec in self._specs.values():
            for c in spec.clocks.values():
                if c.interval_variability not in (None, "constant", "fixed", "calculated"):
                    raise ConfigurationError(
                        f"FMU {spec.name!r}: input clock {c.name!r} has intervalVariability="
                        f"{c.interval_variability!r}; this master ticks periodic clocks only "
                        "(constant, fixed, calculated)"
                    )
                final = (
                    c.interval_variability in (None, "constant")
                    or c.user_interval
                    or not spec.query_clock_intervals
                )
                if c.interval is not None and final:  # fail before loading anything
                    # (a 'fixed' or 'calculated' interval may follow a parameter, e.g. the
                    # controller's Ts: the FMU's answer after initialization is checked then)
                    ticks_per_interval(c.interval, h, f"{spec.name}.{c.name} interval")
                if c.shift != 0:
                    ticks_per_interval(c.shift, h, f"{spec.name}.{c.name} shift")

        if record is None:
            rec_vars = [(n, v) for n, s in self._specs.items() for v in s.interface.outputs]
        else:
            rec_vars = []
            for q in record:
                inst, var = self._lookup(q, "variable")
                if var.conv is str:
                    raise ConfigurationError(f"{q} is a String variable; it cannot be recorded")
                rec_vars.append((inst, var.name))

        missing = unconnected_inputs(
            {n: s.interface for n, s in self._specs.items()}, self._connections, merged
        )
        if missing:
            msg = (
                f"{len(missing)} input(s) neither connected nor given a start value (they keep "
                "the FMU's default start): " + ", ".join(missing)
            )
            if strict:
                raise ConfigurationError(msg)
            warnings.warn(msg, CoSimulationWarning, stacklevel=3)
        check_record_size(record_rows(n_steps, int(record_every)), len(rec_vars))
        return RunSetup(
            h=h,
            t0=t0,
            t_end=t_end,
            n_steps=n_steps,
            record_every=int(record_every),
            rec_vars=rec_vars,
            actions=actions,
            start_values=merged,
            engine=engine,
            exchange=exchange,
            initial_exchange=initial_exchange,
        )


def cosimulate(
    fmus: Mapping[str, str | os.PathLike],
    connections: ConnectionsLike,
    step_size: float,
    stop_time: float,
    start_values: Mapping[str, Mapping[str, Any]] | None = None,
    start_time: float = 0.0,
    record: Sequence[str] | None = None,
    strict: bool = False,
    clock_intervals: Mapping[str, Mapping[str, float]] | None = None,
    relative_tolerance: float | None = None,
    **run_options: Any,
) -> Result:
    """Co-simulate FMUs in one call.

    ``fmus``: instance name -> FMU path; ``connections``: (src, dst) pairs or dict src -> dst,
    e.g. ``[("controller.V1", "plant.V1"), ("plant.q1", "controller.q1")]``;
    ``start_values``: instance -> {variable: value}; ``clock_intervals``: instance ->
    {clock: interval [s]}. Other keyword arguments go to :meth:`CoSimulation.run`.
    """
    for arg, value in (
        ("fmus", fmus),
        ("start_values", start_values),
        ("clock_intervals", clock_intervals),
    ):
        if value is not None and not isinstance(value, Mapping):
            raise ConfigurationError(
                f"{arg} = {value!r} must be a mapping instance name -> "
                + ("FMU path" if arg == "fmus" else "{name: value}")
            )
    sim = CoSimulation(
        step_size=step_size,
        stop_time=stop_time,
        start_time=start_time,
        relative_tolerance=relative_tolerance,
    )
    start_values = start_values or {}
    clock_intervals = clock_intervals or {}
    for name in list(start_values) + list(clock_intervals):
        if name not in fmus:
            raise ConfigurationError(unknown_name_message("FMU instance", name, fmus))
    for name, path in fmus.items():
        sim.add_fmu(
            name,
            path,
            start_values=start_values.get(name),
            clock_intervals=clock_intervals.get(name),
        )
    sim.connect_all(connections)
    return sim.run(record=record, strict=strict, **run_options)
