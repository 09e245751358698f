"""The system a co-simulation runs: its time grid, FMU instances (:class:`~.fmu_description.
FmuDescription`) and connections, with the lookups, the evaluation order and
:meth:`System.prepare`, which checks one run's :class:`~.options.RunOptions` against them and
derives its :class:`~.options.RunSetup` before any FMU is touched. :class:`~.cosim.CoSimulation`
builds a System; :class:`~.session.Session` runs one.
"""

from __future__ import annotations

import warnings
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

from .bounds import check_record_size, check_step_count
from .fmu_description import FmuDescription
from .graph import (
    Action,
    ConfigurationError,
    CoSimulationWarning,
    ticks_per_interval,
    unconnected_inputs,
    unknown_name_message,
)
from .options import CallLoggerArg, RunOptions, RunSetup
from .schedule import record_rows, schedule_of
from .startvalues import check_start_values, finite_float, named_start_values
from .var_info import VarInfo

__all__ = ["Connection", "System", "n_steps_of", "split_name"]

#: (source instance, output, destination instance, input)
Connection = tuple[str, str, str, str]


def split_name(qualified: str) -> tuple[str, str]:
    """("instance", "variable") of "instance.variable"."""
    if not isinstance(qualified, str) or "." not in qualified:
        raise ConfigurationError(
            f"variable {qualified!r} must be written 'instance.variable', e.g. 'plant.V1'"
        )
    inst, var = qualified.split(".", 1)
    return inst, var


def n_steps_of(step_size: float, start_time: float, stop_time: float) -> int:
    """Communication steps over [start_time, stop_time] (an integer multiple of step_size)."""
    if step_size <= 0:
        raise ConfigurationError(f"step_size = {step_size!r} s: must be > 0")
    if stop_time < start_time:
        raise ConfigurationError(f"stop_time {stop_time} s is before start_time {start_time} s")
    if stop_time == start_time:
        return 0
    check_step_count(stop_time - start_time, step_size)
    return ticks_per_interval(stop_time - start_time, step_size, "simulated time span")


class System:
    """FMU instances and connections on a time grid: ``step_size`` T_s [s], ``start_time`` /
    ``stop_time`` [s] (their difference an integer multiple of T_s), ``relative_tolerance``
    (None: each FMU's default experiment). ``specs``: instance name -> description (in the
    order added); ``connections``: :data:`Connection` tuples; ``active_instances``: the
    instances a session has instantiated now."""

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
        self.n_steps = n_steps_of(self.step_size, self.start_time, self.stop_time)
        self.specs: dict[str, FmuDescription] = {}
        self.connections: list[Connection] = []
        self._schedules: OrderedDict[tuple, list[Action]] = OrderedDict()  # not shared
        self._records: dict[tuple[str, ...], list[tuple[str, str]]] = {}
        self.active_instances: list[str] = []

    def add(self, spec: FmuDescription) -> None:
        """Add an FMU instance (its name not taken yet)."""
        if spec.name in self.specs:
            raise ConfigurationError(f"an FMU instance named {spec.name!r} was already added")
        self.specs[spec.name] = spec
        self._records.clear()

    def spec(self, name: str, where: str = "") -> FmuDescription:
        """The instance ``name`` (else the closest names; ``where`` is appended)."""
        if name not in self.specs:
            raise ConfigurationError(unknown_name_message("FMU instance", name, self.specs) + where)
        return self.specs[name]

    def lookup(self, qualified: str, role: str) -> tuple[str, VarInfo]:
        """(instance, scalar variable) of "instance.variable"; ``role`` ("output", "input" or
        "variable") chooses the names an error offers as the closest."""
        inst, var = split_name(qualified)
        spec = self.spec(inst, f" (in {qualified!r})")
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

    def connect(self, src: str, dst: str) -> None:
        """Connect output ``src`` ("controller.V1") to input ``dst`` ("plant.V1")."""
        if not isinstance(src, str):
            raise ConfigurationError(f"connection source {src!r} must be 'instance.variable'")
        sf, sv = self.lookup(src, "output")
        df, dv = self.lookup(dst, "input")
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
        for a, b, c, d in self.connections:
            if (c, d) == (df, dv.name):
                raise ConfigurationError(f"{dst} is already connected (from {a}.{b})")
        self.connections.append((sf, sv.name, df, dv.name))

    def schedule(self) -> list[Action]:
        """Evaluation order of one tick (raises :class:`~.graph.AlgebraicLoopError` on a loop);
        derived once per configuration (:func:`.schedule.schedule_of`)."""
        return list(schedule_of(self.specs, self.connections, self._schedules))

    def unconnected_inputs(self, start_values: Mapping[str, Mapping[str, Any]]) -> list[str]:
        """Inputs ("fmu.var") neither connected nor in ``start_values`` (instance -> values)."""
        return unconnected_inputs(
            {n: s.interface for n, s in self.specs.items()}, self.connections, start_values
        )

    def prepare(self, options: RunOptions, call_logger: CallLoggerArg = None) -> RunSetup:
        """Check a run's options against the system before any FMU is touched and derive its
        setup; ``call_logger``: the FMI call logger in force (the run's or its session's)."""
        if not self.specs:
            raise ConfigurationError("no FMU was added")
        options.check_native(call_logger)
        h = (
            self.step_size
            if options.step_size is None
            else finite_float(options.step_size, "step_size")
        )
        t_end = (
            self.stop_time
            if options.stop_time is None
            else finite_float(options.stop_time, "stop_time")
        )
        t0 = self.start_time
        n_steps = n_steps_of(h, t0, t_end)

        start_values = options.start_values
        if start_values is not None and not isinstance(start_values, Mapping):
            raise ConfigurationError(
                f"start_values = {start_values!r} must be a mapping instance name -> "
                "{variable: value}"
            )
        merged = {n: dict(s.start_values) for n, s in self.specs.items()}
        for name, values in (start_values or {}).items():
            spec = self.spec(name, " (start_values)")
            if not isinstance(values, Mapping):
                raise ConfigurationError(
                    f"FMU {name!r}: start_values = {values!r} must be a mapping variable name "
                    "-> value"
                )
            values = named_start_values(spec.value_names, values, f"FMU {name!r}")
            merged[name].update(
                check_start_values(
                    spec.variables, values, f"FMU {name!r}", f"FMU {name!r} ({spec.path})"
                )
            )

        actions = self.schedule()
        self._check_clocks(h)

        if options.record is None:
            rec_vars = [(n, v) for n, s in self.specs.items() for v in s.interface.outputs]
        else:
            rec_vars = self._recorded(options.record)

        missing = self.unconnected_inputs(merged)
        if missing:
            msg = (
                f"{len(missing)} input(s) neither connected nor given a start value (they keep "
                "the FMU's default start): " + ", ".join(missing)
            )
            if options.strict:
                raise ConfigurationError(msg)
            warnings.warn(msg, CoSimulationWarning, stacklevel=3)
        check_record_size(record_rows(n_steps, int(options.record_every)), len(rec_vars))
        return RunSetup(
            options=options,
            h=h,
            t0=t0,
            t_end=t_end,
            n_steps=n_steps,
            rec_vars=rec_vars,
            actions=actions,
            start_values=merged,
        )

    def _recorded(self, record) -> list[tuple[str, str]]:
        """(instance, variable) of each name to record, checked; remembered per list of names
        (a session's runs record the same) until an FMU is added."""
        key = tuple(record) if all(type(q) is str for q in record) else None
        hit = self._records.get(key) if key is not None else None
        if hit is None:
            hit = []
            for q in record:
                inst, var = self.lookup(q, "variable")
                if var.conv is str:
                    raise ConfigurationError(f"{q} is a String variable; it cannot be recorded")
                hit.append((inst, var.name))
            if key is not None:
                if len(self._records) >= 16:
                    self._records.clear()
                self._records[key] = hit
        return list(hit)

    def _check_clocks(self, h: float) -> None:
        """Every input clock is periodic and its known interval and shift are whole steps."""
        for spec in self.specs.values():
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
