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

A run over [start_time, stop_time] makes N = (stop_time - start_time) / T_s + 1 exchanges.
Nothing here knows about robots: FMUs, variables and connections are given by name.
"""

from __future__ import annotations

import functools
import os
import shutil
import tempfile
import time
import warnings
import zipfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from ctypes import byref
from dataclasses import dataclass, field
from typing import Any
from xml.etree import ElementTree

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave

from .graph import (
    Action,
    AlgebraicLoopError,
    ConfigurationError,
    CoSimulationError,
    FMUInterface,
    build_schedule,
    tick_due,
    ticks_per_interval,
    unconnected_inputs,
    unknown_name_message,
)
from .result import LogRecord, Result
from .value_names import named_value, read_value_names

__all__ = [
    "CoSimulation",
    "CoSimulationError",
    "ConfigurationError",
    "AlgebraicLoopError",
    "CoSimulationWarning",
    "cosimulate",
]

_STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
_FATAL = 4

ConnectionsLike = Iterable[tuple[str, str]] | Mapping[str, str | Sequence[str]]


class CoSimulationWarning(UserWarning):
    """Non-fatal setup problems (e.g. unconnected inputs when not ``strict``)."""


# --------------------------------------------------------------------------------------------
# static description of one FMU instance
# --------------------------------------------------------------------------------------------

_FMI2_ACCESS = {
    "Real": ("getReal", "setReal", float),
    "Integer": ("getInteger", "setInteger", int),
    "Enumeration": ("getInteger", "setInteger", int),
    "Boolean": ("getBoolean", "setBoolean", bool),
    "String": ("getString", "setString", str),
}


def _fmi3_access(vtype: str) -> tuple[str, str, type]:
    if vtype == "Enumeration":
        return "getInt64", "setInt64", int
    conv: type = float if vtype.startswith("Float") else bool if vtype == "Boolean" else int
    if vtype == "String":
        conv = str
    return "get" + vtype, "set" + vtype, conv


_DTYPES = {float: np.float64, int: np.int64, bool: np.bool_}


@dataclass
class _Var:
    name: str
    vr: int
    type: str
    causality: str
    variability: str | None
    clock: str | None  # name of the input clock it belongs to
    getter: str
    setter: str
    conv: type
    scalar: bool


@dataclass
class _Clock:
    name: str
    vr: int
    interval_variability: str | None
    interval: float | None  # from the XML (intervalDecimal) or the user
    shift: float
    user_interval: bool = False


@dataclass
class _FMUSpec:
    name: str
    path: str
    md: Any
    version: int  # 2 or 3
    start_values: dict[str, Any]
    variables: dict[str, _Var]
    clocks: dict[str, _Clock]
    interface: FMUInterface
    debug_logging: bool = False
    validate: bool = False
    query_clock_intervals: bool = True


def _xml_clock_attributes(path: str) -> dict[str, dict[str, str]]:
    """Attributes of every <Clock> element of an FMI 3 modelDescription.xml.

    fmpy's read_model_description does not fill ``intervalDecimal``/``shiftDecimal``.
    """
    if os.path.isdir(path):
        with open(os.path.join(path, "modelDescription.xml"), "rb") as f:
            xml = f.read()
    else:
        with zipfile.ZipFile(path) as z:
            xml = z.read("modelDescription.xml")
    root = ElementTree.fromstring(xml)
    return {e.get("name", ""): dict(e.attrib) for e in root.iter("Clock")}


def _describe(
    name: str, path: str, start_values: Mapping[str, Any], clock_intervals: Mapping[str, float]
) -> _FMUSpec:
    if not (os.path.isfile(path) or os.path.isdir(path)):
        raise ConfigurationError(f"FMU {name!r}: no such file or directory: {path}")
    try:
        md = read_model_description(path, validate=False)
    except Exception as e:
        raise ConfigurationError(
            f"FMU {name!r}: cannot read the model description of {path}: {e}"
        ) from e
    if md.coSimulation is None:
        raise ConfigurationError(f"FMU {name!r} ({path}) has no Co-Simulation interface")
    if md.fmiVersion == "2.0":
        version = 2
    elif md.fmiVersion.startswith("3."):
        version = 3
    else:
        raise ConfigurationError(
            f"FMU {name!r}: FMI version {md.fmiVersion} is not supported (2.0 and 3.0 are)"
        )
    clock_xml = _xml_clock_attributes(path) if version == 3 else {}
    by_vr = {v.valueReference: v for v in md.modelVariables}
    clocks: dict[str, _Clock] = {}
    for v in md.modelVariables:
        if v.type == "Clock" and v.causality == "input":
            a = clock_xml.get(v.name, {})
            iv = a.get("intervalDecimal")
            clocks[v.name] = _Clock(
                name=v.name,
                vr=v.valueReference,
                interval_variability=a.get("intervalVariability", v.intervalVariability),
                interval=float(iv) if iv is not None else None,
                shift=float(a.get("shiftDecimal", 0.0)),
            )
    variables: dict[str, _Var] = {}
    for v in md.modelVariables:
        if v.type == "Clock":
            continue
        clock = None
        for c in v.clocks or []:
            c = by_vr.get(c, c) if isinstance(c, int) else c
            if getattr(c, "name", None) in clocks:
                clock = c.name
                break
        if version == 2:
            getter, setter, conv = _FMI2_ACCESS.get(v.type, ("getReal", "setReal", float))
        else:
            getter, setter, conv = _fmi3_access(v.type)
        variables[v.name] = _Var(
            name=v.name,
            vr=v.valueReference,
            type=v.type,
            causality=v.causality,
            variability=v.variability,
            clock=clock,
            getter=getter,
            setter=setter,
            conv=conv,
            scalar=not v.shape,
        )
    itf = FMUInterface(name=name, clocks=list(clocks))
    for var in variables.values():
        if not var.scalar or var.conv is str:
            continue
        if var.causality == "input":
            itf.inputs.append(var.name)
        elif var.causality == "output":
            itf.outputs.append(var.name)
        if var.clock is not None:
            itf.clock_of[var.name] = var.clock
    for u in md.outputs:
        if u.variable.name in variables:
            deps = u.dependencies
            itf.dependencies[u.variable.name] = (
                None
                if deps is None
                else [d.name for d in deps if d.causality == "input" and d.type != "Clock"]
            )
            itf.clock_dependencies[u.variable.name] = [
                d.name for d in deps or [] if d.type == "Clock" and d.name in clocks
            ]
    for out in itf.outputs:  # not listed in ModelStructure: conservatively depends on all
        itf.dependencies.setdefault(out, None)

    value_names = (
        read_value_names(path) if any(isinstance(x, str) for x in start_values.values()) else {}
    )
    start_values = dict(start_values)
    for key, value in start_values.items():
        if key not in variables:
            raise ConfigurationError(
                unknown_name_message("variable", key, variables, where=f"FMU {name!r} ({path})")
                + " (start_values)"
            )
        if isinstance(value, str) and key in value_names:  # a value given by its name
            where = f"FMU {name!r}: start value {key}"
            value = named_value(value, value_names[key], where, ConfigurationError)
        _check_start_value(variables[key], value, f"FMU {name!r}")
        start_values[key] = value
    for cname, interval in clock_intervals.items():
        if cname not in clocks:
            raise ConfigurationError(
                unknown_name_message("input clock", cname, clocks, where=f"FMU {name!r}")
            )
        c = clocks[cname]
        interval = _finite_float(interval, f"FMU {name!r}: clock_intervals[{cname!r}]")
        if c.interval_variability == "constant" and c.interval is not None:
            if abs(float(interval) - c.interval) > 1e-12 * c.interval:
                raise ConfigurationError(
                    f"FMU {name!r}: clock {cname!r} has intervalVariability='constant' with "
                    f"intervalDecimal={c.interval}; it cannot be run at {interval} s "
                    f"(rebuild the FMU or use a clock with intervalVariability='fixed')"
                )
        c.interval = float(interval)
        c.user_interval = True
    return _FMUSpec(
        name=name,
        path=str(path),
        md=md,
        version=version,
        start_values=dict(start_values),
        variables=variables,
        clocks=clocks,
        interface=itf,
    )


def _finite_float(value: Any, what: str) -> float:
    """``float(value)`` for a finite real number, else :class:`ConfigurationError` naming it."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigurationError(f"{what} = {value!r}: must be a number")
    x = float(value)
    if not np.isfinite(x):
        raise ConfigurationError(f"{what} = {value!r}: must be a finite number")
    return x


_INT_RANGES = {
    "Integer": (-(2**31), 2**31 - 1),
    "Enumeration": (-(2**31), 2**31 - 1),
    "Int8": (-(2**7), 2**7 - 1),
    "UInt8": (0, 2**8 - 1),
    "Int16": (-(2**15), 2**15 - 1),
    "UInt16": (0, 2**16 - 1),
    "Int32": (-(2**31), 2**31 - 1),
    "UInt32": (0, 2**32 - 1),
    "Int64": (-(2**63), 2**63 - 1),
    "UInt64": (0, 2**64 - 1),
}


def _check_start_value(var: _Var, value: Any, where: str) -> None:
    """A start value that the FMU type takes without silent conversion, else
    :class:`ConfigurationError` naming the variable, its type and the value (fmpy would turn
    1.7 into the Integer 1, 0.5 into the Boolean true, and wrap 2**40 into an Int32)."""
    if not var.scalar or var.conv is str:
        return
    v = value[0] if isinstance(value, tuple) and len(value) == 2 else value  # (value, unit)
    what = f"{where}: start value {var.name} ({var.type}) = {v!r}"
    if var.conv is bool:
        if isinstance(v, str) and v.lower() in ("true", "false"):
            return
        if isinstance(v, bool | np.bool_) or (
            isinstance(v, int | float | np.integer | np.floating) and v in (0, 1)
        ):
            return
        raise ConfigurationError(f"{what}: expected True or False")
    if var.conv is int:
        if var.type not in _INT_RANGES:  # e.g. Binary: left to fmpy
            return
        if isinstance(v, float | np.floating) and np.isfinite(v) and float(v).is_integer():
            v = int(v)
        if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer):
            raise ConfigurationError(f"{what}: expected an integer")
        lo, hi = _INT_RANGES[var.type]
        if not lo <= int(v) <= hi:
            raise ConfigurationError(f"{what}: out of the {var.type} range [{lo}, {hi}]")
        return
    if isinstance(v, bool | np.bool_) or not isinstance(v, int | float | np.integer | np.floating):
        raise ConfigurationError(f"{what}: expected a number")


def _split(qualified: str) -> tuple[str, str]:
    if not isinstance(qualified, str) or "." not in qualified:
        raise ConfigurationError(
            f"variable {qualified!r} must be written 'instance.variable', e.g. 'plant.V1'"
        )
    inst, var = qualified.split(".", 1)
    return inst, var


# --------------------------------------------------------------------------------------------
# run-time state of one FMU instance
# --------------------------------------------------------------------------------------------


@dataclass
class _Instance:
    spec: _FMUSpec
    unzip_dir: str
    fmu: Any = None
    log: list[LogRecord] = field(default_factory=list)
    instantiated: bool = False
    failed_status: int | None = None
    in_event_mode: bool = False
    pending_event: bool = False
    clock_interval: dict[str, float] = field(default_factory=dict)  # [s], this run
    clock_every: dict[str, int] = field(default_factory=dict)  # ticks per clock period
    clock_offset: dict[str, int] = field(default_factory=dict)  # first tick (shift / T_s)
    keepalive: list[Any] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.spec.name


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
        self.step_size = _finite_float(step_size, "step_size")
        self.start_time = _finite_float(start_time, "start_time")
        self.stop_time = _finite_float(stop_time, "stop_time")
        if self.step_size <= 0:
            raise ConfigurationError(f"step_size = {step_size!r} s: must be > 0")
        if relative_tolerance is not None:
            tol = _finite_float(relative_tolerance, "relative_tolerance")
            if tol <= 0:
                raise ConfigurationError(
                    f"relative_tolerance = {relative_tolerance!r}: must be > 0 (or None)"
                )
        self.relative_tolerance = relative_tolerance
        if self.stop_time < self.start_time:
            raise ConfigurationError(f"stop_time {stop_time} s is before start_time {start_time} s")
        self.n_steps = (
            0
            if self.stop_time == self.start_time
            else ticks_per_interval(
                self.stop_time - self.start_time, self.step_size, "simulated time span"
            )
        )
        self._specs: dict[str, _FMUSpec] = {}
        self._connections: list[tuple[str, str, str, str]] = []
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
        or ``clock_intervals`` is used).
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
        spec = _describe(name, path, start_values or {}, clock_intervals or {})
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

    def _lookup(self, qualified: str, role: str) -> tuple[str, _Var]:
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
        """Evaluation order of one tick (raises :class:`AlgebraicLoopError` on a loop)."""
        return build_schedule({n: s.interface for n, s in self._specs.items()}, self._connections)

    def unconnected_inputs(self) -> list[str]:
        """Inputs ("fmu.var") neither connected nor given a start value."""
        return unconnected_inputs(
            {n: s.interface for n, s in self._specs.items()},
            self._connections,
            {n: s.start_values for n, s in self._specs.items()},
        )

    # ---------------------------------------------------------------- run
    def run(
        self,
        record: Sequence[str] | None = None,
        *,
        record_every: int = 1,
        strict: bool = False,
        step_callback: Callable[[int, float], bool | None] | None = None,
        logger: Callable[[LogRecord], None] | None = None,
        fmi_call_logger: Callable[[str], None] | bool | None = None,
        profile: bool = False,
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
        (``Result.timing``, seconds; includes fmpy's ctypes wrappers in the FMU share).

        An FMU call that fails raises :class:`CoSimulationError` naming the instance, the FMI
        function, the time and the FMU's log; the FMUs are terminated and freed in any case.
        """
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
        actions = self.schedule()
        h = self.step_size
        for spec in self._specs.values():
            for c in spec.clocks.values():
                if c.interval_variability not in (None, "constant", "fixed", "calculated"):
                    raise ConfigurationError(
                        f"FMU {spec.name!r}: input clock {c.name!r} has intervalVariability="
                        f"{c.interval_variability!r}; this master ticks periodic clocks only "
                        "(constant, fixed, calculated)"
                    )
                if c.interval is not None:  # fail before loading anything
                    ticks_per_interval(c.interval, h, f"{spec.name}.{c.name} interval")
                if c.shift != 0:
                    ticks_per_interval(c.shift, h, f"{spec.name}.{c.name} shift")

        # record list
        if record is None:
            rec_vars = [(n, v) for n, s in self._specs.items() for v in s.interface.outputs]
        else:
            rec_vars = []
            for q in record:
                inst, var = self._lookup(q, "variable")
                if var.conv is str:
                    raise ConfigurationError(f"{q} is a String variable; it cannot be recorded")
                rec_vars.append((inst, var.name))

        missing = self.unconnected_inputs()
        if missing:
            msg = (
                f"{len(missing)} input(s) neither connected nor given a start value (they keep "
                "the FMU's default start): " + ", ".join(missing)
            )
            if strict:
                raise ConfigurationError(msg)
            warnings.warn(msg, CoSimulationWarning, stacklevel=2)

        calls: list[str] = []
        call_logger: Callable[[str], None] | None
        if fmi_call_logger is True:
            call_logger = calls.append
        elif callable(fmi_call_logger):
            call_logger = fmi_call_logger
        else:
            call_logger = None

        insts: dict[str, _Instance] = {}
        tmpdirs: list[str] = []
        unzip_cache: dict[str, str] = {}
        state = {"t": self.start_time, "k": -1, "phase": "instantiation"}

        def fail(inst: _Instance, function: str, exc: BaseException) -> CoSimulationError:
            status = getattr(exc, "status", None)
            if status is not None:
                inst.failed_status = status
            lines = [str(r) for r in inst.log]
            where = (
                f"at t = {state['t']:.10g} s (tick k = {state['k']})"
                if state["k"] >= 0
                else f"at t = {state['t']:.10g} s during {state['phase']}"
            )
            label = f" with status {status} ({_STATUS[status]})" if status in range(6) else ""
            msg = f"FMU instance {inst.name!r}: {function} failed{label} {where}"
            if not isinstance(exc, FMICallException):
                msg += f": {exc}"
            if lines:
                shown = lines[-20:]
                msg += "\nFMU log" + (" (last 20 lines)" if len(lines) > 20 else "") + ":\n  "
                msg += "\n  ".join(shown)
            else:
                msg += "\n(the FMU logged nothing; try add_fmu(..., debug_logging=True))"
            return CoSimulationError(
                msg,
                instance=inst.name,
                function=function,
                time=state["t"],
                status=status,
                log=lines,
            )

        fmu_seconds: dict[str, float] = dict.fromkeys(self._specs, 0.0)

        def call(inst: _Instance, function: str, f: Callable[..., Any], *args: Any) -> Any:
            try:
                if not profile:
                    return f(*args)
                t_call = time.perf_counter()
                try:
                    return f(*args)
                finally:
                    fmu_seconds[inst.name] += time.perf_counter() - t_call
            except FMICallException as e:
                raise fail(inst, e.function, e) from e
            except CoSimulationError:
                raise
            except Exception as e:  # e.g. "Failed to instantiate FMU"
                raise fail(inst, function, e) from e

        def make_call_logger(name: str) -> Callable[[str], None] | None:
            if call_logger is None:
                return None
            return lambda m: call_logger(f"[{name}] {m}")

        # one FMI 2 logger for all instances: messages are routed by instance name
        def fmi2_log(env: Any, instance_name: bytes, status: int, category: bytes, msg: bytes):
            iname = instance_name.decode("utf-8", "replace") if instance_name else "?"
            rec = LogRecord(
                iname,
                _STATUS[status] if 0 <= status < 6 else str(status),
                category.decode("utf-8", "replace") if category else "",
                msg.decode("utf-8", "replace") if msg else "",
            )
            target = insts.get(iname)
            (target.log if target is not None else orphan_log).append(rec)
            if logger is not None:
                logger(rec)

        orphan_log: list[LogRecord] = []
        fmi2_callbacks = None

        def fmi3_logger(inst: _Instance) -> Callable[..., None]:
            def log(env: Any, status: int, category: bytes, msg: bytes) -> None:
                rec = LogRecord(
                    inst.name,
                    _STATUS[status] if 0 <= status < 6 else str(status),
                    category.decode("utf-8", "replace") if category else "",
                    msg.decode("utf-8", "replace") if msg else "",
                )
                inst.log.append(rec)
                if logger is not None:
                    logger(rec)

            return log

        try:
            # ---------------- instantiate and initialize
            for name, spec in self._specs.items():
                src = os.path.abspath(spec.path)
                if os.path.isdir(src):
                    unzip = src
                elif src in unzip_cache:
                    unzip = unzip_cache[src]
                else:
                    unzip = extract(src, unzipdir=tempfile.mkdtemp(prefix=f"robotfmu_{name}_"))
                    tmpdirs.append(unzip)
                    unzip_cache[src] = unzip
                inst = _Instance(spec=spec, unzip_dir=unzip)
                insts[name] = inst
                md = spec.md
                state["phase"] = "instantiation"
                common = dict(
                    guid=md.guid,
                    unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name,
                    fmiCallLogger=make_call_logger(name),
                )
                cls = FMU2Slave if spec.version == 2 else FMU3Slave
                inst.fmu = call(
                    inst, "loading the shared library", functools.partial(cls, **common)
                )
                if spec.version == 2:
                    if fmi2_callbacks is None:
                        fmi2_callbacks = fmi2CallbackFunctions()
                        fmi2_callbacks.logger = fmi2CallbackLoggerTYPE(fmi2_log)
                        from fmpy import calloc, free

                        fmi2_callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                        fmi2_callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
                        from fmpy.logging import addLoggerProxy

                        addLoggerProxy(byref(fmi2_callbacks))
                    call(
                        inst,
                        "fmi2Instantiate",
                        functools.partial(
                            inst.fmu.instantiate,
                            callbacks=fmi2_callbacks,
                            loggingOn=spec.debug_logging,
                        ),
                    )
                else:
                    cb = fmi3_logger(inst)
                    inst.keepalive.append(cb)
                    call(
                        inst,
                        "fmi3InstantiateCoSimulation",
                        functools.partial(
                            inst.fmu.instantiate,
                            loggingOn=spec.debug_logging,
                            eventModeUsed=bool(spec.clocks),
                            earlyReturnAllowed=False,
                            logMessage=cb,
                        ),
                    )
                inst.instantiated = True
                self.active_instances.append(name)
                self._initialize(inst, call, state)

            # ---------------- clock intervals: the FMU's answer, else the XML / the user's
            for inst in insts.values():
                for c in inst.spec.clocks.values():
                    interval = c.interval
                    if c.interval_variability != "constant" and inst.spec.query_clock_intervals:
                        asked = self._ask_interval(inst, c, call)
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
                    if inst.clock_every[c.name] > self.n_steps > 0:
                        warnings.warn(
                            f"FMU {inst.name!r}: clock {c.name!r} has the interval {interval:g} s,"
                            f" longer than the run ({self.stop_time - self.start_time:g} s): it "
                            "ticks only once, at the start",
                            CoSimulationWarning,
                            stacklevel=2,
                        )
                if inst.spec.clocks:
                    inst.in_event_mode = True  # the Event Mode after fmi3ExitInitializationMode

            t_loop = time.perf_counter()
            fmu_seconds.update(dict.fromkeys(fmu_seconds, 0.0))  # count the loop only
            result = self._loop(
                insts, actions, rec_vars, record_every, step_callback, call, state, calls
            )
            if profile:
                total = time.perf_counter() - t_loop
                result.timing = {
                    "loop_total": total,
                    "fmu_total": sum(fmu_seconds.values()),
                    "master_overhead": total - sum(fmu_seconds.values()),
                    **{f"fmu:{n}": v for n, v in fmu_seconds.items()},
                }
            return result
        finally:
            self._free(insts)
            for d in tmpdirs:
                shutil.rmtree(d, ignore_errors=True)

    # ------------------------------------------------------------------ internals
    def _initialize(self, inst: _Instance, call: Callable[..., Any], state: dict) -> None:
        from fmpy.simulation import (
            apply_start_values,
            settable_in_initialization_mode,
            settable_in_instantiated,
        )

        spec, fmu, md = inst.spec, inst.fmu, inst.spec.md
        tol = self.relative_tolerance
        if tol is None and md.defaultExperiment is not None:
            if md.defaultExperiment.tolerance is not None:
                tol = float(md.defaultExperiment.tolerance)
        pending = dict(spec.start_values)
        state["phase"] = "setting start values (instantiated)"

        def apply(settable):
            nonlocal pending
            try:
                pending = apply_start_values(fmu, md, pending, settable=settable)
            except FMICallException:
                raise
            except Exception as e:  # conversion errors etc.
                raise ConfigurationError(f"FMU {inst.name!r}: start values: {e}") from e

        if spec.version == 2:
            call(
                inst,
                "fmi2SetupExperiment",
                fmu.setupExperiment,
                tol,
                self.start_time,
                self.stop_time,
            )
            call(inst, "fmi2SetXXX (start values)", apply, settable_in_instantiated)
            state["phase"] = "initialization"
            call(inst, "fmi2EnterInitializationMode", fmu.enterInitializationMode)
            state["phase"] = "setting start values (initialization mode)"
            call(inst, "fmi2SetXXX (start values)", apply, settable_in_initialization_mode)
            state["phase"] = "initialization"
            call(inst, "fmi2ExitInitializationMode", fmu.exitInitializationMode)
        else:
            call(inst, "fmi3SetXXX (start values)", apply, settable_in_instantiated)
            state["phase"] = "initialization"
            call(
                inst,
                "fmi3EnterInitializationMode",
                lambda: fmu.enterInitializationMode(
                    tolerance=tol, startTime=self.start_time, stopTime=self.stop_time
                ),
            )
            state["phase"] = "setting start values (initialization mode)"
            call(inst, "fmi3SetXXX (start values)", apply, settable_in_initialization_mode)
            for c in spec.clocks.values():
                if c.user_interval and c.interval_variability != "constant":
                    from ctypes import c_double, c_uint

                    call(
                        inst,
                        "fmi3SetIntervalDecimal",
                        fmu.setIntervalDecimal,
                        (c_uint * 1)(c.vr),
                        (c_double * 1)(c.interval),
                    )
            state["phase"] = "initialization"
            call(inst, "fmi3ExitInitializationMode", fmu.exitInitializationMode)
        if pending:
            raise ConfigurationError(
                f"FMU {inst.name!r}: start values could not be set (not settable before or "
                f"during initialization: constant or calculated?): {', '.join(pending)}"
            )

    @staticmethod
    def _ask_interval(inst: _Instance, c: _Clock, call: Callable[..., Any]) -> float | None:
        """fmi3GetIntervalDecimal in the Event Mode after initialization (None: not known)."""
        from ctypes import c_double, c_int, c_uint

        vrs, iv, q = (c_uint * 1)(c.vr), (c_double * 1)(), (c_int * 1)()
        try:
            call(inst, "fmi3GetIntervalDecimal", inst.fmu.getIntervalDecimal, vrs, iv, q)
        except CoSimulationError as e:
            e.args = (
                e.args[0] + "\n(if the FMU does not implement fmi3GetIntervalDecimal, pass "
                "add_fmu(..., query_clock_intervals=False))",
            )
            raise
        if q[0] == 0 or not iv[0] > 0:  # fmi3IntervalNotYetKnown
            return None
        return float(iv[0])

    def _loop(
        self,
        insts: dict[str, _Instance],
        actions: list[Action],
        rec_vars: list[tuple[str, str]],
        record_every: int,
        step_callback: Callable[[int, float], bool | None] | None,
        call: Callable[..., Any],
        state: dict,
        calls: list[str],
    ) -> Result:
        h, t0, n_steps = self.step_size, self.start_time, self.n_steps
        store: dict[tuple[str, str], Any] = {}
        src_of = {(df, dv): (sf, sv) for sf, sv, df, dv in self._connections}
        fired: set[tuple[str, str]] = set()  # (fmu, clock) ticked at this k
        # clocked variables hold their XML start (else 0) until their clock first ticks
        for inst in insts.values():
            md_vars = {v.name: v for v in inst.spec.md.modelVariables}
            for var in inst.spec.variables.values():
                if var.clock is not None and var.scalar and var.conv is not str:
                    start = md_vars[var.name].start
                    try:
                        store[(inst.name, var.name)] = var.conv(
                            float(start) if start not in (None, "") else 0
                        )
                    except (TypeError, ValueError):
                        store[(inst.name, var.name)] = var.conv(0)
        clock_ticks = {f"{i.name}.{c}": 0 for i in insts.values() for c in i.spec.clocks}

        def groups(inst: _Instance, names: Iterable[str], setter: bool):
            """[(bound method, vrs, names, conv, clock)] batched per type and clock."""
            out: dict[tuple[str, str | None], list[_Var]] = {}
            for n in names:
                v = inst.spec.variables[n]
                out.setdefault((v.setter if setter else v.getter, v.clock), []).append(v)
            return [
                (getattr(inst.fmu, m), [v.vr for v in vs], [v.name for v in vs], vs[0].conv, clk)
                for (m, clk), vs in out.items()
            ]

        # compile the schedule into closures over batched calls
        compiled: list[tuple[str, _Instance, Any]] = []
        for a in actions:
            inst = insts[a.fmu]
            if a.kind == "get":
                compiled.append(("get", inst, groups(inst, a.names, setter=False)))
            elif a.kind == "set":
                compiled.append(("set", inst, groups(inst, a.names, setter=True)))
            else:
                clk = inst.spec.clocks[a.names[0]]
                clocked_inputs = [
                    v
                    for v in inst.spec.interface.inputs
                    if inst.spec.variables[v].clock == clk.name and (a.fmu, v) in src_of
                ]
                compiled.append(("tick", inst, (clk, groups(inst, clocked_inputs, setter=True))))

        # extra reads for recorded variables that are not outputs
        outputs = {(n, v) for n, i in insts.items() for v in i.spec.interface.outputs}
        extra: dict[str, list[str]] = {}
        for n, v in rec_vars:
            if (n, v) not in outputs:
                extra.setdefault(n, []).append(v)
        extra_groups = [(insts[n], groups(insts[n], vs, setter=False)) for n, vs in extra.items()]

        n_rec = len(range(0, n_steps + 1, record_every)) + (1 if n_steps % record_every else 0)
        rec = {}
        for n, v in rec_vars:
            var = insts[n].spec.variables[v]
            rec[f"{n}.{v}"] = np.zeros(n_rec, dtype=_DTYPES.get(var.conv, np.float64))
        rec_keys = [((n, v), rec[f"{n}.{v}"]) for n, v in rec_vars]
        times = np.zeros(n_rec)
        i_rec = 0
        n_done = 0
        terminated_by = None
        clocked = [i for i in insts.values() if i.spec.clocks]
        stepping = list(insts.values())

        for k in range(n_steps + 1):
            t = t0 + k * h
            state["t"], state["k"] = t, k
            fired.clear()
            for inst in clocked:  # event requested by the last doStep, no clock due
                if inst.pending_event and not inst.in_event_mode:
                    call(inst, "fmi3EnterEventMode", inst.fmu.enterEventMode)
                    inst.in_event_mode = True
                inst.pending_event = False
            for kind, inst, payload in compiled:
                if kind == "get":
                    for f, vrs, names, _conv, clk in payload:
                        if clk is not None and (inst.name, clk) not in fired:
                            continue  # clocked output: held since its last tick
                        vals = call(inst, f.__name__, f, vrs)
                        for nm, val in zip(names, vals, strict=True):
                            store[(inst.name, nm)] = val
                elif kind == "set":
                    for f, vrs, names, conv, _clk in payload:
                        vals = [conv(store[src_of[(inst.name, nm)]]) for nm in names]
                        call(inst, f.__name__, f, vrs, vals)
                else:
                    clk, setters = payload
                    if not tick_due(k, inst.clock_every[clk.name], inst.clock_offset[clk.name]):
                        continue
                    if not inst.in_event_mode:
                        call(inst, "fmi3EnterEventMode", inst.fmu.enterEventMode)
                        inst.in_event_mode = True
                    call(inst, "fmi3SetClock", inst.fmu.setClock, [clk.vr], [True])
                    fired.add((inst.name, clk.name))
                    clock_ticks[f"{inst.name}.{clk.name}"] += 1
                    for f, vrs, names, conv, _clk in setters:
                        vals = [conv(store[src_of[(inst.name, nm)]]) for nm in names]
                        call(inst, f.__name__, f, vrs, vals)
            # recorded non-outputs (clocked ones while their clock is active)
            for inst, gs in extra_groups:
                for f, vrs, names, _conv, clk in gs:
                    if clk is not None and (inst.name, clk) not in fired:
                        continue
                    vals = call(inst, f.__name__, f, vrs)
                    for nm, val in zip(names, vals, strict=True):
                        store[(inst.name, nm)] = val
            for inst in clocked:
                if inst.in_event_mode:
                    while True:
                        upd = call(inst, "fmi3UpdateDiscreteStates", inst.fmu.updateDiscreteStates)
                        if upd[1]:
                            terminated_by = f"{inst.name} (fmi3UpdateDiscreteStates at t = {t} s)"
                        if not upd[0] or upd[1]:
                            break
                    call(inst, "fmi3EnterStepMode", inst.fmu.enterStepMode)
                    inst.in_event_mode = False
            n_done = k + 1
            if k % record_every == 0 or k == n_steps:
                times[i_rec] = t
                for key, arr in rec_keys:
                    val = store.get(key)
                    if val is None and key in src_of:
                        val = store.get(src_of[key])
                    arr[i_rec] = (np.nan if arr.dtype.kind == "f" else 0) if val is None else val
                i_rec += 1
            if step_callback is not None and step_callback(k, t) is False:
                terminated_by = f"step_callback at t = {t} s"
            if terminated_by is not None or k == n_steps:
                break
            for inst in stepping:
                if inst.spec.version == 2:
                    call(inst, "fmi2DoStep", inst.fmu.doStep, t, h)
                else:
                    ev, term, early, _ = call(inst, "fmi3DoStep", inst.fmu.doStep, t, h)
                    if early:
                        raise CoSimulationError(
                            f"FMU instance {inst.name!r}: fmi3DoStep returned early at t = {t} s "
                            "although early return was not allowed",
                            instance=inst.name,
                            function="fmi3DoStep",
                            time=t,
                            log=[str(r) for r in inst.log],
                        )
                    if term:
                        terminated_by = f"{inst.name} (fmi3DoStep at t = {t} s)"
                    if ev:
                        inst.pending_event = True
            if terminated_by is not None:
                break  # stop at the last completed exchange
        if terminated_by is not None:
            warnings.warn(
                f"co-simulation stopped early by {terminated_by}", CoSimulationWarning, stacklevel=3
            )
        values = {k: v[:i_rec] for k, v in rec.items()}
        return Result(
            time=times[:i_rec],
            values=values,
            step_size=h,
            start_time=t0,
            stop_time=self.stop_time,
            n_ticks=n_done,
            clock_ticks=clock_ticks,
            clock_intervals={
                f"{i.name}.{c}": v for i in insts.values() for c, v in i.clock_interval.items()
            },
            logs={n: list(i.log) for n, i in insts.items()},
            fmi_calls=calls,
            terminated_by=terminated_by,
        )

    def _free(self, insts: Mapping[str, _Instance]) -> None:
        """Terminate and free every instance (also after errors); never raises."""
        for inst in reversed(list(insts.values())):
            fmu = inst.fmu
            if fmu is None:
                continue
            try:
                if inst.instantiated:
                    if inst.failed_status is None:
                        try:
                            fmu.terminate()
                        except Exception:
                            pass
                    if inst.failed_status != _FATAL:
                        try:
                            fmu.freeInstance()  # frees the library too
                            continue
                        except Exception:
                            pass
                fmu.freeLibrary()
            except Exception:
                pass
            finally:
                if inst.name in self.active_instances:
                    self.active_instances.remove(inst.name)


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
