"""The native stepping engine: the :class:`~.schedule.Plan` executed by a C loop
(``native_kernel.c``) that calls the loaded FMUs' own entry points for the whole run.

The FMUs stay what fmpy loaded: the kernel gets fmpy's instance pointers and the addresses of
the entry points in the libraries fmpy opened, so the log callbacks installed at instantiation
still deliver every FMU message to the master's logger. No Python runs per communication step;
the kernel returns to Python after :data:`CHUNK_SECONDS` of wall time, so a Ctrl-C
(KeyboardInterrupt) stops a native run between chunks and the master frees everything as
after any error.

Build: the kernel is compiled with the toolchain the FMU builder uses (gcc, against the FMI
headers inside the installed fmpy) on first use, into a per-user cache keyed by the hash of
its source, the flags and the headers (:mod:`.cachedir`: ``$ROBOTFMU_CACHE_DIR``, else
``$XDG_CACHE_HOME/robotfmu``, else ``~/.cache/robotfmu``). Several processes building at once
(e.g. Dask workers) serialize on a lock file and install the library by an atomic rename, so
each loads a complete file. Without a compiler (and no cached build), ``engine="auto"`` runs
the python engine and says why in ``Result.engine_reason``; ``engine="native"`` is an error.
Built on first use rather than into the wheel: the package stays pure Python (one wheel for
every platform, no build step in ``pip install -e``), the FMU builder needs the same gcc at
run time anyway, and the key covers the FMI headers of the installed fmpy the kernel is
compiled against, so an fmpy upgrade rebuilds it.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from ctypes import (
    POINTER,
    Structure,
    byref,
    c_double,
    c_int,
    c_int32,
    c_int64,
    c_size_t,
    c_uint8,
    c_uint32,
    c_void_p,
)
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from . import cachedir, stamps
from .engine_python import early_return_error
from .event_iteration import MAX_UPDATE_CALLS, unsettled_error
from .fmi_calls import Caller, Instance
from .schedule import Outcome, Plan
from .var_info import NATIVE_BOOL, NATIVE_INT, NATIVE_REAL

__all__ = ["CHUNK_SECONDS", "kernel_library", "kernel_obstacle", "instance_obstacle", "run_native"]

SOURCE = Path(__file__).with_name("native_kernel.c")
CC = "gcc"
CFLAGS = (
    "-std=c99",
    "-O2",
    "-fPIC",
    "-shared",
    "-ffp-contract=off",  # no fused multiply-add: the same doubles as Python's arithmetic
    "-Wall",
    "-Wextra",
    "-Werror",
)
CHUNK_SECONDS = 0.05
_ABI_VERSION = 3
_HEADERS = ("fmi2FunctionTypes.h", "fmi2TypesPlatform.h", "fmi3FunctionTypes.h")
_HEADERS += ("fmi3PlatformTypes.h",)

# kernel enums (native_kernel.c)
_OP = {"get": 0, "set": 1, "tick": 2}
_RUNNING, _ERROR, _EARLY, _BAD_PLAN, _UNSETTLED, _BAD_VALUE = 1, 2, 3, 4, 5, 6
_FN3 = (
    "fmi3GetFloat64",
    "fmi3GetInt32",
    "fmi3GetBoolean",
    "fmi3SetFloat64",
    "fmi3SetInt32",
    "fmi3SetBoolean",
    "fmi3DoStep",
    "fmi3EnterEventMode",
    "fmi3SetClock",
    "fmi3UpdateDiscreteStates",
    "fmi3EnterStepMode",
)
_FN2 = (
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2DoStep",
)
_N_FN = len(_FN3)
assert (NATIVE_REAL, NATIVE_INT, NATIVE_BOOL) == (0, 1, 2)  # kernel's RK_REAL, RK_INT, RK_BOOL


class _Fmu(Structure):
    _fields_ = [
        ("component", c_void_p),
        ("fn", c_void_p * _N_FN),
        ("fmi_version", c_int32),
        ("clocked", c_int32),
    ]


class _Op(Structure):
    _fields_ = [
        ("vr", POINTER(c_uint32)),
        ("slot", POINTER(c_int32)),
        ("kind", c_int32),
        ("fmu", c_int32),
        ("type", c_int32),
        ("clock", c_int32),
        ("n", c_int32),
        ("skip_first", c_int32),
    ]


class _Clock(Structure):
    _fields_ = [("every", c_int64), ("offset", c_int64), ("vr", c_uint32), ("fmu", c_int32)]


_PD = POINTER(c_double)
_PU8 = POINTER(c_uint8)


class _Run(Structure):
    _fields_ = [
        ("fmus", POINTER(_Fmu)),
        ("ops", POINTER(_Op)),
        ("clocks", POINTER(_Clock)),
        ("rec_slot", POINTER(c_int32)),
        ("slots", _PD),
        ("rec", _PD),
        ("rec_time", _PD),
        ("scratch", c_void_p),
        ("in_event_mode", _PU8),
        ("pending_event", _PU8),
        ("fired", _PU8),
        ("clock_ticks", POINTER(c_int64)),
        ("call_seconds", _PD),
        ("step_seconds", _PD),
        ("t0", c_double),
        ("h", c_double),
        ("n_steps", c_int64),
        ("record_every", c_int64),
        ("n_rows", c_int64),
        ("k", c_int64),
        ("i_rec", c_int64),
        ("n_done", c_int64),
        ("n_fmus", c_int32),
        ("n_ops", c_int32),
        ("n_extra", c_int32),
        ("n_clocks", c_int32),
        ("n_rec", c_int32),
        ("profile", c_int32),
        ("n_slots", c_int32),
        ("n_scratch", c_int32),
        ("err_fmu", c_int32),
        ("err_fn", c_int32),
        ("err_status", c_int32),
        ("term_fmu", c_int32),
        ("term_fn", c_int32),
        ("max_updates", c_int32),
        ("err_k", c_int64),
        ("term_k", c_int64),
        ("err_slot", c_int32),
        ("pad_", c_int32),
        ("err_value", c_double),
    ]


class NativeUnavailable(RuntimeError):
    """The native kernel cannot be built or loaded here (the message says why)."""


@functools.cache
def _key(cc: str) -> str:
    """The kernel's build key: a digest of its source, the FMI headers it includes (from the
    installed fmpy), the compiler, its flags and the platform; remembered across processes
    by the files' status (:mod:`.stamps`: fmpy's ``__init__.py`` among them, as the headers
    are found through it)."""
    import fmpy

    salt = repr((cc, CFLAGS, platform.machine(), sys.platform, str(SOURCE), fmpy.__file__))

    def inputs() -> list[str]:
        from robotfmu.fmi_headers import fmi_headers_dir

        inc = fmi_headers_dir()
        return [str(SOURCE), fmpy.__file__, *(str(inc / name) for name in _HEADERS)]

    return stamps.remembered_digest("native_kernel", salt, inputs, lambda: _hashed_key(cc))


def _hashed_key(cc: str) -> str:
    from robotfmu.fmi_headers import fmi_headers_dir

    h = hashlib.sha256()
    h.update(SOURCE.read_bytes())
    h.update(repr((cc, CFLAGS, platform.machine(), sys.platform)).encode())
    inc = fmi_headers_dir()
    for name in _HEADERS:
        h.update((inc / name).read_bytes())
    return h.hexdigest()[:20]


def _compile(cc: str, target: Path) -> None:
    """Compile the kernel into ``target`` (atomically: a temporary file, then a rename)."""
    from robotfmu.fmi_headers import fmi_headers_dir

    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=target.name + ".", suffix=".tmp", dir=target.parent)
    os.close(fd)
    cmd = [cc, *CFLAGS, f"-I{fmi_headers_dir()}", str(SOURCE), "-o", tmp]
    try:
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        except FileNotFoundError:
            raise NativeUnavailable(
                f"C compiler {cc!r} not found and no compiled kernel in {target.parent} "
                "(install gcc, as for building the FMUs)"
            ) from None
        if proc.returncode != 0:
            raise NativeUnavailable(
                f"compiling the native kernel failed:\n  {' '.join(cmd)}\n{proc.stderr.strip()}"
            )
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


_LOADED: dict[str, ctypes.CDLL] = {}
_FAILED: dict[str, str] = {}


def kernel_library(cc: str | None = None, directory: str | os.PathLike | None = None):
    """The loaded kernel, compiled on first use into ``directory`` (default:
    :func:`.cachedir.cache_dir`, else the per-user folder in the temporary directory if the
    cache is not writable and that folder is this user's own);
    :class:`NativeUnavailable` (the message says why) if that is impossible."""
    cc = cc or CC
    where = None
    if directory is None:  # the cache folder follows these: the kernel loaded for them
        env = os.environ
        where = (cc, env.get("ROBOTFMU_CACHE_DIR"), env.get("XDG_CACHE_HOME"), env.get("HOME"))
        lib = _BY_PLACE.get(where)
        if lib is not None:
            return lib
    lib = _kernel_library(cc, directory)
    if where is not None:
        _BY_PLACE[where] = lib
    return lib


#: the kernel loaded for (compiler, $ROBOTFMU_CACHE_DIR, $XDG_CACHE_HOME, $HOME): every run asks
_BY_PLACE: dict[tuple, ctypes.CDLL] = {}


def _kernel_library(cc: str, directory: str | os.PathLike | None):
    try:
        name = f"robotfmu_native_kernel_{_key(cc)}.so"
    except Exception as e:  # no fmpy headers
        raise NativeUnavailable(f"cannot hash the native kernel's sources: {e}") from e
    problems = []
    for i in range(1 if directory is not None else 2):
        if directory is not None:
            folder = Path(directory)
        elif i == 0:
            folder = cachedir.cache_dir()
        else:  # the fallback only if it is this user's own (a library loaded from it runs here)
            fallback = cachedir.private_fallback()
            if fallback is None:
                problems.append(f"{cachedir.fallback_dir()} is not this user's own folder")
                break
            folder = fallback
        target = folder / name
        path = str(target)
        if path in _LOADED:
            return _LOADED[path]
        if path in _FAILED:
            problems.append(_FAILED[path])
            continue
        try:
            cachedir.check_private(folder)  # a library loaded from it runs here
            if not target.is_file():
                _build_locked(cc, target)
            why = cachedir.not_private(target, directory=False)
            if why is not None:
                raise PermissionError(f"{target} {why}: it is not loaded")
            lib = ctypes.CDLL(path)
            lib.rk_abi_version.restype = c_int
            lib.rk_sizeof_run.restype = c_size_t
            if lib.rk_abi_version() != _ABI_VERSION or lib.rk_sizeof_run() != ctypes.sizeof(_Run):
                raise NativeUnavailable(f"{path}: the kernel does not match this robotfmu")
            lib.rk_run.argtypes = [POINTER(_Run), c_double]
            lib.rk_run.restype = c_int
        except NativeUnavailable as e:  # no compiler, a compile error: the same elsewhere
            _FAILED[path] = str(e)
            raise
        except OSError as e:  # not writable, not loadable: try the next folder
            _FAILED[path] = f"cannot build or load the native kernel at {path}: {e}"
            problems.append(_FAILED[path])
            continue
        _LOADED[path] = lib
        return lib
    raise NativeUnavailable("; ".join(problems))


def _build_locked(cc: str, target: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl

        lock = open(str(target) + ".lock", "w")  # noqa: SIM115
    except (ImportError, OSError):
        _compile(cc, target)
        return
    with lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be compiling it
        if not target.is_file():
            _compile(cc, target)


def kernel_obstacle() -> str | None:
    """Why the native kernel is not available (None: it is)."""
    try:
        kernel_library()
    except NativeUnavailable as e:
        return str(e)
    return None


def instance_obstacle(insts: Sequence[Instance]) -> str | None:
    """Why the native engine cannot call these instances (None: it can)."""
    from fmpy.fmi2 import _FMU2
    from fmpy.fmi3 import _FMU3

    for inst in insts:
        fmu = inst.fmu
        if not isinstance(fmu, _FMU2 | _FMU3) or not getattr(fmu, "component", None):
            return f"FMU {inst.name!r} is not an instance of a library loaded by fmpy"
    return None


def _array(values, dtype):
    return np.ascontiguousarray(np.asarray(values, dtype=dtype))


class _PlanArrays:
    """The kernel's read-only view of a plan (its ops, clocks, recorded slots, the slots'
    values before the first tick), built once per plan: a session's runs share their plan."""

    def __init__(self, plan: Plan) -> None:
        self.keep: list[object] = []  # every buffer the structures point into

        def ptr(a: np.ndarray, ctype):
            self.keep.append(a)
            return a.ctypes.data_as(POINTER(ctype))

        all_ops = [*plan.ops, *plan.extra]
        self.ops = (_Op * max(1, len(all_ops)))()
        for i, op in enumerate(all_ops):
            o = self.ops[i]
            o.kind, o.fmu, o.clock, o.n = _OP[op.kind], op.fmu, op.clock, len(op.vrs)
            o.type = op.native if op.native is not None else 0
            o.skip_first = 1 if op.skip_first else 0
            o.vr = ptr(_array(op.vrs or [0], np.uint32), c_uint32)
            o.slot = ptr(_array(op.slots or [0], np.int32), c_int32)
        self.clocks = (_Clock * max(1, len(plan.clocks)))()
        for i, c in enumerate(plan.clocks):
            k = self.clocks[i]
            k.every, k.offset, k.vr, k.fmu = c.every, c.offset, c.vr, c.fmu
        self.rec_slot_ptr = ptr(_array(plan.rec_slots or [0], np.int32), c_int32)
        self.slot_init = _array(
            [np.nan if v is None else float(v) for v in plan.slot_init] or [0.0], float
        )
        self.n_scratch = max([1, *(len(op.vrs) for op in all_ops)])


_PLAN_ARRAYS: dict[int, tuple[Plan, _PlanArrays]] = {}
_FUNCTIONS: dict[int, tuple[object, list[int]]] = {}


def _functions(fmu, version: int) -> list[int]:
    """The addresses of the FMI functions the kernel calls in ``fmu``'s library (in
    :data:`_FN2` / :data:`_FN3` order), looked up once per loaded FMU."""
    hit = _FUNCTIONS.get(id(fmu))
    if hit is None or hit[0] is not fmu:
        if len(_FUNCTIONS) >= 32:
            _FUNCTIONS.clear()
        addrs = [
            c_void_p.from_buffer(getattr(fmu.dll, name)).value
            for name in (_FN2 if version == 2 else _FN3)
        ]
        hit = _FUNCTIONS[id(fmu)] = (fmu, addrs)
    return hit[1]


def _static(plan: Plan) -> _PlanArrays:
    """:class:`_PlanArrays` of ``plan`` (engines only read a plan), remembered for the last
    few plans (held, so that their ids stay theirs)."""
    hit = _PLAN_ARRAYS.get(id(plan))
    if hit is None or hit[0] is not plan:
        if len(_PLAN_ARRAYS) >= 32:
            _PLAN_ARRAYS.clear()
        hit = _PLAN_ARRAYS[id(plan)] = (plan, _PlanArrays(plan))
    return hit[1]


def run_native(
    plan: Plan, insts: Sequence[Instance], caller: Caller, *, profile: bool = False
) -> Outcome:
    """Run ``plan`` over the initialized instances ``insts`` (in ``plan.fmus`` order) in C."""
    lib = kernel_library()
    keep: list[object] = []  # every buffer the kernel points into

    def ptr(a: np.ndarray, ctype):
        keep.append(a)
        return a.ctypes.data_as(POINTER(ctype))

    st = _static(plan)
    keep.append(st)
    n_fmus = len(insts)
    fmus = (_Fmu * n_fmus)()
    for i, inst in enumerate(insts):
        f = fmus[i]
        v = inst.spec.version
        comp = inst.fmu.component
        f.component = comp.value if isinstance(comp, c_void_p) else comp
        addrs = _functions(inst.fmu, v)
        f.fn[: len(addrs)] = addrs
        f.fmi_version = v
        f.clocked = 1 if inst.spec.clocks else 0

    n_rec_rows, n_rec = plan.n_rec, len(plan.rec_slots)
    slots = st.slot_init.copy()
    rec = np.zeros((n_rec_rows, max(1, n_rec)))
    rec_time = np.zeros(max(1, n_rec_rows))
    scratch = np.zeros(st.n_scratch, dtype=np.float64)
    in_event = _array([inst.in_event_mode for inst in insts], np.uint8)
    pending = _array([inst.pending_event for inst in insts], np.uint8)
    fired = np.zeros(max(1, len(plan.clocks)), dtype=np.uint8)
    ticks = np.zeros(max(1, len(plan.clocks)), dtype=np.int64)
    call_s, step_s = np.zeros(n_fmus), np.zeros(n_fmus)

    run = _Run()
    run.fmus, run.ops, run.clocks = fmus, st.ops, st.clocks
    run.rec_slot = st.rec_slot_ptr
    run.slots, run.rec, run.rec_time = (
        ptr(slots, c_double),
        ptr(rec, c_double),
        ptr(rec_time, c_double),
    )
    keep.append(scratch)
    run.scratch = scratch.ctypes.data
    run.in_event_mode, run.pending_event = ptr(in_event, c_uint8), ptr(pending, c_uint8)
    run.fired, run.clock_ticks = ptr(fired, c_uint8), ptr(ticks, c_int64)
    run.call_seconds, run.step_seconds = ptr(call_s, c_double), ptr(step_s, c_double)
    run.t0, run.h, run.n_steps, run.record_every = plan.t0, plan.h, plan.n_steps, plan.record_every
    run.n_fmus, run.n_ops, run.n_extra = n_fmus, len(plan.ops), len(plan.extra)
    run.n_clocks, run.n_rec, run.profile = len(plan.clocks), n_rec, 1 if profile else 0
    run.n_rows, run.n_slots, run.n_scratch = n_rec_rows, len(slots), len(scratch)
    run.term_fmu = run.err_fmu = -1
    run.max_updates = MAX_UPDATE_CALLS
    keep.append(fmus)

    t_begin = time.perf_counter()
    try:
        while True:  # a KeyboardInterrupt lands between two chunks
            rc = lib.rk_run(byref(run), CHUNK_SECONDS)
            if rc != _RUNNING:
                break
    finally:
        for i, inst in enumerate(insts):
            inst.in_event_mode, inst.pending_event = bool(in_event[i]), bool(pending[i])
    wall = time.perf_counter() - t_begin

    if rc == _BAD_PLAN:
        raise RuntimeError("robotfmu internal error: the native kernel refused the run's plan")
    if rc in (_ERROR, _EARLY, _UNSETTLED, _BAD_VALUE):
        inst = insts[run.err_fmu]
        caller.k = int(run.err_k)
        caller.t = plan.t0 + caller.k * plan.h
        if rc == _EARLY:
            raise early_return_error(inst, caller.t)
        if rc == _UNSETTLED:
            raise unsettled_error(caller, inst)
        names = _FN2 if inst.spec.version == 2 else _FN3
        function = names[run.err_fn]
        if rc == _BAD_VALUE:
            slot = int(run.err_slot)
            raise caller.fail(
                inst,
                function,
                ValueError(
                    f"{plan.slot_names[slot]} = {run.err_value!r} is not an integer in the "
                    "Int32 range: not set (the native engine converts only exact values)"
                ),
            )
        raise caller.fail(inst, function, FMICallException(function, int(run.err_status)))

    terminated_by = None
    if run.term_fmu >= 0:
        inst = insts[run.term_fmu]
        t = plan.t0 + int(run.term_k) * plan.h
        terminated_by = f"{inst.name} ({_FN3[run.term_fn]} at t = {t} s)"
    i_rec = int(run.i_rec)
    values = {
        name: np.ascontiguousarray(rec[:i_rec, j], dtype=dt)
        for j, (name, dt) in enumerate(zip(plan.rec_names, plan.rec_dtypes, strict=True))
    }
    timing: dict[str, float] = {}
    if profile:
        fmu_total = float(call_s.sum() + step_s.sum())
        timing = {
            "loop_total": wall,
            "fmu_total": fmu_total,
            "master_overhead": wall - fmu_total,
            **{f"fmu:{inst.name}": float(call_s[i] + step_s[i]) for i, inst in enumerate(insts)},
            **{f"do_step:{inst.name}": float(step_s[i]) for i, inst in enumerate(insts)},
        }
    return Outcome(
        time=rec_time[:i_rec].copy(),
        values=values,
        n_done=int(run.n_done),
        clock_ticks=[int(x) for x in ticks[: len(plan.clocks)]],
        terminated_by=terminated_by,
        timing=timing,
    )
