"""Many runs on the same loaded FMUs: :meth:`CoSimulation.session <.cosim.CoSimulation.session>`.

A :class:`Session` unzips, loads and instantiates every FMU once. Each :meth:`Session.run`
after the first resets the instances (``fmi2Reset`` / ``fmi3Reset``; if that fails or an
instance returned Fatal, it is freed and instantiated again) and initializes them with the
base start values of ``add_fmu`` overlaid by the run's own. A run equals a fresh
``CoSimulation.run`` with the same settings bit for bit (tests/test_session.py). A failed run
raises the usual :class:`~.graph.CoSimulationError` and leaves the session usable; leaving the
``with`` block terminates and frees everything.
"""

from __future__ import annotations

import time
import warnings
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from . import engine_native, fmi_calls
from .cachedir import memo_get, memo_put
from .engine_python import run_python
from .fmi_calls import Caller, Instance, LogRouter
from .graph import ConfigurationError, CoSimulationWarning, ticks_per_interval
from .options import ENGINES, CallLoggerArg, RunOptions, RunSetup
from .result import LogRecord, Result
from .schedule import PLANS, Plan, build_plan, configuration_key
from .system import System

__all__ = ["ENGINES", "Session"]


class Session:
    """Loaded, instantiated FMUs of a :class:`~.system.System` (a
    :class:`~.cosim.CoSimulation`'s) for many runs.

    Use it as a context manager (``with sim.session() as s: s.run(...)``). ``logger`` and
    ``fmi_call_logger`` are the defaults of every run (and see the loading and freeing calls);
    a run's own arguments override them for that run.
    """

    def __init__(
        self,
        system: System,
        *,
        logger: Callable[[LogRecord], None] | None = None,
        fmi_call_logger: CallLoggerArg = None,
    ) -> None:
        self._system = system
        self._insts: dict[str, Instance] = {}
        self._unzipped = fmi_calls.Unzipped()
        self._router = LogRouter(self._insts)
        self._logger = logger
        self._call_logger = fmi_call_logger
        self._calls: list[str] = []
        self._sink: Callable[[str], None] | None = None
        self._open = False
        self._plans: OrderedDict[tuple, Plan] = OrderedDict()  # of configurations not shared
        self.runs = 0
        """Number of runs started in this session."""

    # ------------------------------------------------------------------ lifetime
    def __enter__(self) -> Session:
        self.open()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._open

    def open(self) -> None:
        """Unzip, load and instantiate every FMU (once; :meth:`close` undoes it)."""
        if self._open:
            return
        system = self._system
        if not system.specs:
            raise ConfigurationError("no FMU was added")
        self._router.logger = self._logger
        self._set_sink(self._call_logger)
        caller = Caller()
        self._open = True
        try:
            for name, spec in system.specs.items():
                folder = self._unzipped.folder(
                    spec.path,
                    name,
                    cache=spec.cache,
                    xml_crc=spec.xml_crc,
                    once_per_process=spec.once_per_process,
                )
                inst = Instance(spec=spec, unzip_dir=folder)
                self._insts[name] = inst
                fmi_calls.instantiate(inst, caller, self._router, self._fmu_sink(name))
                system.active_instances.append(name)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Terminate and free every instance and remove the unzipped FMUs; never raises."""
        for inst in reversed(list(self._insts.values())):
            fmi_calls.free(inst)
            if inst.name in self._system.active_instances:
                self._system.active_instances.remove(inst.name)
        self._insts.clear()
        self._unzipped.cleanup()
        self._open = False

    # ------------------------------------------------------------------ call logging
    def _set_sink(self, arg: CallLoggerArg) -> None:
        """Where FMI calls go from now on: a new list (True), a callable, or nowhere."""
        self._calls = []
        self._sink = self._calls.append if arg is True else arg if callable(arg) else None

    def _fmu_sink(self, name: str) -> Callable[[str], None] | None:
        sink = self._sink
        if sink is None:
            return None
        return lambda m: sink(f"[{name}] {m}")

    # ------------------------------------------------------------------ runs
    def run(
        self,
        start_values: Mapping[str, Mapping[str, Any]] | None = None,
        *,
        step_size: float | None = None,
        stop_time: float | None = None,
        record: Sequence[str] | None = None,
        record_every: int = 1,
        strict: bool = False,
        engine: str = "auto",
        exchange: str = "same-step",
        initial_exchange: bool = True,
        step_callback: Callable[[int, float], bool | None] | None = None,
        logger: Callable[[LogRecord], None] | None = None,
        fmi_call_logger: CallLoggerArg = None,
        profile: bool = False,
    ) -> Result:
        """One run on the loaded FMUs; arguments as :meth:`CoSimulation.run
        <.cosim.CoSimulation.run>`, plus ``start_values`` (instance -> {variable: value},
        overlaid on the base start values of ``add_fmu``, checked as ``add_fmu`` checks them)
        and ``step_size`` / ``stop_time`` [s] (None: the CoSimulation's)."""
        options = RunOptions(
            record=record,
            record_every=record_every,
            strict=strict,
            engine=engine,
            exchange=exchange,
            initial_exchange=initial_exchange,
            step_callback=step_callback,
            logger=logger,
            fmi_call_logger=fmi_call_logger,
            profile=profile,
            start_values=start_values,
            step_size=step_size,
            stop_time=stop_time,
        )
        call_logger = fmi_call_logger if fmi_call_logger is not None else self._call_logger
        return self.run_prepared(self._system.prepare(options, call_logger=call_logger))

    def run_prepared(self, setup: RunSetup) -> Result:
        """The run of ``setup`` (:meth:`.system.System.prepare` of this session's system)."""
        options = setup.options
        step_callback, logger = options.step_callback, options.logger
        fmi_call_logger, profile = options.fmi_call_logger, options.profile
        if not self._open:
            raise ConfigurationError(
                "the session is not open: use `with sim.session() as s: s.run(...)`"
            )
        system, insts = self._system, self._insts
        self._router.logger = logger if logger is not None else self._logger
        call_arg = fmi_call_logger if fmi_call_logger is not None else self._call_logger
        if self.runs > 0 or fmi_call_logger is not None:  # (the first run keeps the loading calls)
            self._set_sink(call_arg)
        self.runs += 1
        calls = self._calls
        native_profile = profile and options.engine == "native"
        native_wanted = (
            options.engine != "python"
            and step_callback is None
            and self._sink is None
            and (native_profile or not profile)
        )
        caller = Caller(profile=profile and not native_profile)
        caller.t, caller.k = setup.t0, -1
        try:
            for name, inst in insts.items():
                if inst.used or inst.fmu is None:
                    fmi_calls.reset(inst, caller, self._router, self._fmu_sink(name))
                    if name not in system.active_instances:
                        system.active_instances.append(name)
                if inst.fmu is not None:
                    inst.fmu.fmiCallLogger = self._fmu_sink(name)
            for name, inst in insts.items():
                fmi_calls.initialize(
                    inst,
                    caller,
                    setup.start_values[name],
                    system.relative_tolerance,
                    setup.t0,
                    setup.t_end,
                )
            self._clock_intervals(setup.h, caller)
            self._warn_clocks_ticking_once(setup)
            plan = self._plan(setup)

            engine, reason = "python", "engine='python'"
            if native_wanted:
                reason = plan.native_obstacle() or engine_native.instance_obstacle(
                    list(insts.values())
                )
                if reason is None:
                    reason = engine_native.kernel_obstacle()
                if reason is None:
                    engine = "native"
                elif options.engine == "native":
                    raise ConfigurationError(f"engine='native' cannot run this: {reason}")
            elif options.engine == "auto":
                reason = (
                    "step_callback needs the python engine"
                    if step_callback is not None
                    else "fmi_call_logger needs the python engine"
                    if self._sink is not None
                    else "profile needs the python engine"
                )

            caller.fmu_seconds = dict.fromkeys(insts, 0.0)
            t_loop = time.perf_counter()
            if engine == "native":
                outcome = engine_native.run_native(
                    plan, list(insts.values()), caller, profile=native_profile
                )
            else:
                outcome = run_python(plan, list(insts.values()), caller, step_callback)
            total = time.perf_counter() - t_loop
        finally:
            for inst in insts.values():
                fmi_calls.terminate(inst)

        timing = dict(outcome.timing)
        if profile and engine == "python":
            fmu_total = sum(caller.fmu_seconds.values())
            timing = {
                "loop_total": total,
                "fmu_total": fmu_total,
                "master_overhead": total - fmu_total,
                **{f"fmu:{n}": v for n, v in caller.fmu_seconds.items()},
            }
        if outcome.terminated_by is not None:
            warnings.warn(
                f"co-simulation stopped early by {outcome.terminated_by}",
                CoSimulationWarning,
                stacklevel=3,
            )
        return Result(
            time=outcome.time,
            values=outcome.values,
            step_size=setup.h,
            start_time=setup.t0,
            stop_time=setup.t_end,
            n_ticks=outcome.n_done,
            clock_ticks={
                f"{plan.fmus[c.fmu]}.{c.name}": n
                for c, n in zip(plan.clocks, outcome.clock_ticks, strict=True)
            },
            clock_intervals={
                f"{i.name}.{c}": v for i in insts.values() for c, v in i.clock_interval.items()
            },
            logs={n: list(i.log) for n, i in insts.items()},
            fmi_calls=calls,
            terminated_by=outcome.terminated_by,
            timing=timing,
            engine=engine,
            engine_reason=None if engine == "native" else reason,
            exchange=options.exchange,
        )

    def _clock_intervals(self, h: float, caller: Caller) -> None:
        """Each input clock's interval: the FMU's answer, else the XML's / the user's."""
        for inst in self._insts.values():
            inst.clock_interval.clear()
            inst.clock_every.clear()
            inst.clock_offset.clear()
            for c in inst.spec.clocks.values():
                interval = c.interval
                if c.interval_variability != "constant" and inst.spec.query_clock_intervals:
                    asked = fmi_calls.ask_interval(inst, c, caller)
                    if asked is not None:
                        if c.user_interval and abs(asked - c.interval) > 1e-12 * c.interval:
                            raise ConfigurationError(
                                f"FMU {inst.name!r}: clock {c.name!r} was set to "
                                f"{c.interval} s but the FMU reports {asked} s"
                            )
                        interval = asked
                if interval is None:
                    raise ConfigurationError(
                        f"FMU {inst.name!r}: the interval of clock {c.name!r} is neither "
                        "in the XML (intervalDecimal) nor known to the FMU after "
                        "initialization; pass clock_intervals={...} to add_fmu"
                    )
                inst.clock_interval[c.name] = interval
                inst.clock_every[c.name] = ticks_per_interval(
                    interval, h, f"{inst.name}.{c.name} interval"
                )
                inst.clock_offset[c.name] = (
                    0 if c.shift == 0 else ticks_per_interval(c.shift, h, "clock shift")
                )
            inst.in_event_mode = bool(inst.spec.clocks)  # Event Mode after initialization
            inst.pending_event = False

    def _warn_clocks_ticking_once(self, setup: RunSetup) -> None:
        """A clock whose interval exceeds the run ticks only at its start: say so (a controller
        Ts of 1e6 s with a 0.01 s step was accepted without a word: the arm never moved)."""
        for inst in self._insts.values():
            for c, every in inst.clock_every.items():
                if every > setup.n_steps > 0:
                    warnings.warn(
                        f"FMU {inst.name!r}: clock {c!r} has the interval "
                        f"{inst.clock_interval[c]:g} s, longer than the run "
                        f"({setup.t_end - setup.t0:g} s): it ticks only once, at the start",
                        CoSimulationWarning,
                        stacklevel=4,
                    )

    def _plan(self, setup: RunSetup) -> Plan:
        """The run's plan, kept for runs with the same configuration and settings (in
        :data:`.schedule.PLANS` for cached FMUs, see :func:`.schedule.configuration_key`;
        engines only read a plan)."""
        every = {(i.name, c): m for i in self._insts.values() for c, m in i.clock_every.items()}
        offset = {(i.name, c): m for i in self._insts.values() for c, m in i.clock_offset.items()}
        shared, config = configuration_key(self._system.specs, self._system.connections)
        memo = PLANS if shared else self._plans
        key = (
            config,
            tuple(setup.actions),
            tuple(setup.rec_vars),
            tuple(every.items()),
            tuple(offset.items()),
            setup.t0,
            setup.h,
            setup.n_steps,
            setup.options.record_every,
            setup.options.exchange,
            setup.options.initial_exchange,
        )
        plan = memo_get(memo, key)
        if plan is not None:
            return plan
        plan = build_plan(
            self._system.specs,
            self._system.connections,
            setup.actions,
            setup.rec_vars,
            every,
            offset,
            t0=setup.t0,
            h=setup.h,
            n_steps=setup.n_steps,
            record_every=setup.options.record_every,
            exchange=setup.options.exchange,
            initial_exchange=setup.options.initial_exchange,
        )
        return memo_put(memo, key, plan)
