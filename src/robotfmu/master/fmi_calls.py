"""The master's FMI call layer on fmpy's low-level API: load, instantiate, initialize, reset,
terminate and free one FMU instance, route its log messages, and turn a failing call into a
:class:`~.graph.CoSimulationError` that names the instance, the FMI function, the time and the
FMU's log lines.

Both stepping engines go through this layer for everything but the stepping loop itself; the
native engine then calls the same loaded libraries' entry points (with fmpy's instance pointers
and the log callbacks installed here, so FMU log messages reach the same logger).
"""

from __future__ import annotations

import functools
import inspect
import itertools
import time
import types
import typing
import weakref
from collections.abc import Callable, Mapping
from ctypes import byref, c_char_p, c_double, c_int, c_uint
from dataclasses import dataclass, field
from typing import Any

from fmpy import fmi2, fmi3
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from .fmu_description import FmuDescription
from .graph import ConfigurationError, CoSimulationError
from .result import LogRecord
from .unzip import Unzipped
from .var_info import ClockInfo

__all__ = [
    "STATUS",
    "FATAL",
    "Caller",
    "FMU2Slave",
    "FMU3Slave",
    "Instance",
    "LogRouter",
    "Unzipped",
]

STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
FATAL = 4

# fmpy class -> {FMI function name: (C function name, argnames, argtypes, restype)}, each
# derived on first use in this process (:func:`_prototype`)
_C_SIGNATURES: dict[type, dict[str, tuple[str, Any, Any, Any]]] = {}


def _prototype(cls: type, name: str) -> tuple[str, Any, Any, Any]:
    """The ctypes prototype fmpy's ``_FMU._loadFunctions`` gives the FMI function ``name`` of
    the fmpy class ``cls`` (C name, argument names, argument types, result type), derived the
    same way from the annotations of the wrapper method ``cls.<name>``: its parameters without
    ``self``, a ``X | Y`` annotation as ``X``, ``bytes`` and ``int`` results as ``c_char_p`` and
    ``c_int``. :class:`KeyError` if ``cls`` has no such FMI function (as fmpy's dict)."""
    table = _C_SIGNATURES.setdefault(cls, {})
    proto = table.get(name)
    if proto is not None:
        return proto
    prefix = "fmi2" if issubclass(cls, fmi2._FMU2) else "fmi3"
    method = getattr(cls, name, None) if name.startswith(prefix) else None
    if not inspect.isfunction(method):
        raise KeyError(name)
    sig = inspect.signature(types.MethodType(method, _UNBOUND))  # bound: without ``self``
    argnames, argtypes = [], []
    for param in sig.parameters.values():
        argnames.append(param.name)
        ann = param.annotation
        argtypes.append(typing.get_args(ann)[0] if isinstance(ann, types.UnionType) else ann)
    restype = sig.return_annotation
    restype = c_char_p if restype is bytes else c_int if restype is int else restype
    proto = table[name] = (name, argnames, argtypes, restype)
    return proto


_UNBOUND = object()  # the ``self`` a wrapper is bound to for its signature only


class _Prototyped(dict):
    """fmpy's ``_functions`` (FMI function name -> ctypes function of the loaded library),
    each filled on first use with its prototype (:func:`_prototype`): fmpy's own
    ``_loadFunctions`` looks up and types every FMI function (34 for FMI 2, 75 for FMI 3) from
    its wrappers' annotations with ``inspect`` for every instance, while a native run calls
    about ten of them from Python."""

    def __init__(self, dll: Any, cls: type) -> None:
        super().__init__()
        self._dll, self._cls = dll, cls

    def __missing__(self, name: str) -> Any:
        c_name, argnames, argtypes, restype = _prototype(self._cls, name)
        f = getattr(self._dll, c_name)
        f.argnames, f.argtypes, f.restype = argnames, argtypes, restype
        self[name] = f
        return f


class _PrototypesOnFirstUse:
    """fmpy's FMU classes with their C prototypes derived on first use, once per process.

    fmpy's ``_loadFunctions`` derives the ctypes prototype of every FMI function from its
    wrapper's annotations (``inspect.getmembers`` and ``inspect.signature``) for every instance:
    constructing one of the project's plant FMUs with it took 1.8 ms (FMI 2) and 3.5 ms (FMI 3)
    when measured, 0.1-0.2 ms without (the library already loaded). Here each function gets
    the same prototype (names, argument types, result type) when fmpy first calls it
    (:class:`_Prototyped`, :func:`_prototype`), so every function is as fmpy makes it
    (tests/test_fmu_cache.py compares all of them). A library that lacks an FMI function fails
    when that function is first looked up (fmpy's own fails on loading), as every instance
    but a process's first did before.
    """

    def _loadFunctions(self) -> None:  # noqa: N802 (fmpy's name)
        self._functions = _Prototyped(self.dll, type(self))  # type: ignore[attr-defined]


class FMU2Slave(_PrototypesOnFirstUse, fmi2.FMU2Slave):
    """fmpy's FMU2Slave (see :class:`_PrototypesOnFirstUse`)."""


class FMU3Slave(_PrototypesOnFirstUse, fmi3.FMU3Slave):
    """fmpy's FMU3Slave (see :class:`_PrototypesOnFirstUse`)."""


@dataclass
class Instance:
    """Run-time state of one FMU instance (fmpy object, log, mode flags of the current run)."""

    spec: FmuDescription
    unzip_dir: str
    fmu: Any = None
    log: list[LogRecord] = field(default_factory=list)
    instantiated: bool = False
    used: bool = False  # initialization was entered since the last (re)instantiation or reset
    terminated: bool = False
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


class Caller:
    """Calls FMU functions and turns failures into :class:`CoSimulationError`.

    ``t``/``k``/``phase`` say where the master is (for the message); with ``profile`` the wall
    time inside each call is added to ``fmu_seconds[instance name]``.
    """

    def __init__(self, profile: bool = False) -> None:
        self.t = 0.0
        self.k = -1
        self.phase = "instantiation"
        self.profile = profile
        self.fmu_seconds: dict[str, float] = {}

    def fail(self, inst: Instance, function: str, exc: BaseException) -> CoSimulationError:
        """The error for ``function`` of ``inst`` failing with ``exc`` (records a fatal status)."""
        status = getattr(exc, "status", None)
        if status is not None:
            inst.failed_status = status
        lines = [str(r) for r in inst.log]
        where = (
            f"at t = {self.t:.10g} s (tick k = {self.k})"
            if self.k >= 0
            else f"at t = {self.t:.10g} s during {self.phase}"
        )
        label = f" with status {status} ({STATUS[status]})" if status in range(6) else ""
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
            msg, instance=inst.name, function=function, time=self.t, status=status, log=lines
        )

    def __call__(self, inst: Instance, function: str, f: Callable[..., Any], *args: Any) -> Any:
        try:
            if not self.profile:
                return f(*args)
            t_call = time.perf_counter()
            try:
                return f(*args)
            finally:
                name = inst.name
                self.fmu_seconds[name] = (
                    self.fmu_seconds.get(name, 0.0) + time.perf_counter() - t_call
                )
        except FMICallException as e:
            raise self.fail(inst, e.function, e) from e
        except CoSimulationError:
            raise
        except Exception as e:  # e.g. "Failed to instantiate FMU"
            raise self.fail(inst, function, e) from e


# fmpy's FMI 2 logger proxy (fmpy.logging.addLoggerProxy) formats the variadic message in C and
# hands it to ONE process-wide Python function, the last one registered. So every FMI 2
# callback structure made here registers the same dispatcher, and each LogRouter is found by the
# componentEnvironment its structure carries (FMI 2.0: the logger's first argument).
_FMI2_ROUTERS: weakref.WeakValueDictionary[int, LogRouter] = weakref.WeakValueDictionary()
_FMI2_IDS = itertools.count(1)


def _fmi2_dispatch(env: Any, instance_name: bytes, status: int, category: bytes, msg: bytes):
    router = _FMI2_ROUTERS.get(env) if env else None
    if router is None:  # an FMU instantiated elsewhere with fmpy's default callbacks
        from fmpy.fmi1 import printLogMessage

        printLogMessage(env, instance_name, status, category, msg)
        return
    name = instance_name.decode("utf-8", "replace") if instance_name else "?"
    router.deliver(router.instances.get(name), router.record(name, status, category, msg))


_FMI2_LOGGER = fmi2CallbackLoggerTYPE(_fmi2_dispatch)


class LogRouter:
    """The FMUs' logger callbacks: every message goes to its instance's ``log`` and to the
    current ``logger`` callable (settable per run). One FMI 2 callback structure per router
    (messages routed by instance name), one callback per FMI 3 instance."""

    def __init__(self, instances: Mapping[str, Instance]) -> None:
        self.instances = instances
        self.logger: Callable[[LogRecord], None] | None = None
        self.orphans: list[LogRecord] = []
        self._fmi2: Any = None

    @staticmethod
    def record(name: str, status: int, category: bytes, msg: bytes) -> LogRecord:
        return LogRecord(
            name,
            STATUS[status] if 0 <= status < 6 else str(status),
            category.decode("utf-8", "replace") if category else "",
            msg.decode("utf-8", "replace") if msg else "",
        )

    def deliver(self, target: Instance | None, rec: LogRecord) -> None:
        (target.log if target is not None else self.orphans).append(rec)
        if self.logger is not None:
            self.logger(rec)

    def fmi2_callbacks(self) -> Any:
        if self._fmi2 is None:
            from fmpy import calloc, free
            from fmpy.logging import addLoggerProxy

            key = next(_FMI2_IDS)
            _FMI2_ROUTERS[key] = self
            cb = fmi2CallbackFunctions()
            cb.logger = _FMI2_LOGGER
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            cb.componentEnvironment = key
            addLoggerProxy(byref(cb))
            self._fmi2 = cb
        return self._fmi2

    def fmi3_callback(self, inst: Instance) -> Callable[..., None]:
        def log(env: Any, status: int, category: bytes, msg: bytes) -> None:
            self.deliver(inst, self.record(inst.name, status, category, msg))

        return log


def instantiate(
    inst: Instance,
    caller: Caller,
    router: LogRouter,
    call_logger: Callable[[str], None] | None,
) -> None:
    """Load the shared library of ``inst`` and instantiate it (Co-Simulation; FMI 3 with event
    mode iff it has input clocks, no early return)."""
    spec = inst.spec
    caller.phase = "instantiation"
    inst.log.clear()
    inst.failed_status = None
    inst.used = inst.terminated = False
    common = dict(
        guid=spec.guid,
        unzipDirectory=inst.unzip_dir,
        modelIdentifier=spec.model_identifier,
        instanceName=inst.name,
        fmiCallLogger=call_logger,
    )
    cls = FMU2Slave if spec.version == 2 else FMU3Slave
    inst.fmu = caller(inst, "loading the shared library", functools.partial(cls, **common))
    if spec.version == 2:
        caller(
            inst,
            "fmi2Instantiate",
            functools.partial(
                inst.fmu.instantiate,
                callbacks=router.fmi2_callbacks(),
                loggingOn=spec.debug_logging,
            ),
        )
    else:
        cb = router.fmi3_callback(inst)
        inst.keepalive = [cb]
        caller(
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


def initialize(
    inst: Instance,
    caller: Caller,
    start_values: Mapping[str, Any],
    tolerance: float | None,
    start_time: float,
    stop_time: float,
) -> None:
    """Set up the experiment, apply ``start_values`` (in Instantiated and Initialization Mode,
    as fmpy.simulate_fmu does) and leave Initialization Mode; FMI 3 user clock intervals are
    set with fmi3SetIntervalDecimal. ``tolerance`` None: the FMU's default experiment."""
    from fmpy.simulation import (
        apply_start_values,
        settable_in_initialization_mode,
        settable_in_instantiated,
    )

    spec, fmu = inst.spec, inst.fmu
    tol = spec.default_tolerance if tolerance is None else tolerance
    pending = dict(start_values)
    md = spec.start_values_model(pending) if pending else None
    inst.used = True
    caller.phase = "setting start values (instantiated)"

    def apply(settable):
        nonlocal pending
        if not pending:
            return
        try:
            pending = apply_start_values(fmu, md, pending, settable=settable)
        except FMICallException:
            raise
        except Exception as e:  # conversion errors etc.
            raise ConfigurationError(f"FMU {inst.name!r}: start values: {e}") from e

    if spec.version == 2:
        caller(inst, "fmi2SetupExperiment", fmu.setupExperiment, tol, start_time, stop_time)
        caller(inst, "fmi2SetXXX (start values)", apply, settable_in_instantiated)
        caller.phase = "initialization"
        caller(inst, "fmi2EnterInitializationMode", fmu.enterInitializationMode)
        caller.phase = "setting start values (initialization mode)"
        caller(inst, "fmi2SetXXX (start values)", apply, settable_in_initialization_mode)
        caller.phase = "initialization"
        caller(inst, "fmi2ExitInitializationMode", fmu.exitInitializationMode)
    else:
        caller(inst, "fmi3SetXXX (start values)", apply, settable_in_instantiated)
        caller.phase = "initialization"
        caller(
            inst,
            "fmi3EnterInitializationMode",
            lambda: fmu.enterInitializationMode(
                tolerance=tol, startTime=start_time, stopTime=stop_time
            ),
        )
        caller.phase = "setting start values (initialization mode)"
        caller(inst, "fmi3SetXXX (start values)", apply, settable_in_initialization_mode)
        for c in spec.clocks.values():
            if c.user_interval and c.interval_variability != "constant":
                caller(
                    inst,
                    "fmi3SetIntervalDecimal",
                    fmu.setIntervalDecimal,
                    (c_uint * 1)(c.vr),
                    (c_double * 1)(c.interval),
                )
        caller.phase = "initialization"
        caller(inst, "fmi3ExitInitializationMode", fmu.exitInitializationMode)
    if pending:
        raise ConfigurationError(
            f"FMU {inst.name!r}: start values could not be set (not settable before or "
            f"during initialization: constant or calculated?): {', '.join(pending)}"
        )


def ask_interval(inst: Instance, c: ClockInfo, caller: Caller) -> float | None:
    """fmi3GetIntervalDecimal in the Event Mode after initialization (None: not known)."""
    vrs, iv, q = (c_uint * 1)(c.vr), (c_double * 1)(), (c_int * 1)()
    try:
        caller(inst, "fmi3GetIntervalDecimal", inst.fmu.getIntervalDecimal, vrs, iv, q)
    except CoSimulationError as e:
        e.args = (
            e.args[0] + "\n(if the FMU does not implement fmi3GetIntervalDecimal, pass "
            "add_fmu(..., query_clock_intervals=False))",
        )
        raise
    if q[0] == 0 or not iv[0] > 0:  # fmi3IntervalNotYetKnown
        return None
    return float(iv[0])


def terminate(inst: Instance) -> None:
    """fmi*Terminate after a run (not after a failed call, and at most once); never raises."""
    if inst.fmu is None or not inst.instantiated or not inst.used:
        return
    if inst.failed_status is None and not inst.terminated:
        try:
            inst.fmu.terminate()
        except Exception:
            pass
    inst.terminated = True


def free(inst: Instance) -> None:
    """Terminate (if due) and free the instance and its library (also after errors: after a
    Fatal status only the library is unloaded); never raises."""
    fmu = inst.fmu
    if fmu is None:
        return
    try:
        if inst.instantiated:
            if inst.failed_status is None and not inst.terminated:
                try:
                    fmu.terminate()
                except Exception:
                    pass
            if inst.failed_status != FATAL:
                try:
                    fmu.freeInstance()  # frees the library too
                    return
                except Exception:
                    pass
        fmu.freeLibrary()
    except Exception:
        pass
    finally:
        inst.fmu = None
        inst.instantiated = False


def reset(
    inst: Instance,
    caller: Caller,
    router: LogRouter,
    call_logger: Callable[[str], None] | None,
) -> None:
    """Bring a used instance back to Instantiated: fmi*Reset, or -- if that fails or the
    instance returned Fatal -- free it and instantiate it again."""
    inst.log.clear()
    if inst.fmu is not None and inst.instantiated and inst.failed_status != FATAL:
        try:
            inst.fmu.reset()
            inst.failed_status = None
            inst.used = inst.terminated = False
            inst.log.clear()  # messages of the reset belong to no run
            return
        except Exception:
            pass
    free(inst)
    instantiate(inst, caller, router, call_logger)
