"""The schedule of one run, precomputed for both stepping engines.

:func:`build_plan` turns the evaluation order of one tick (:func:`.graph.build_schedule`), the
connections, the clocks' tick pattern and the record list into a :class:`Plan`: a flat list of
operations over numbered *value slots*, batched per FMU, type and clock. Every variable the
master reads has one slot (its value at the current tick, or the held value of a clocked
variable whose clock did not tick); an input is written from the slot of its source.

Per tick k (t_k = start_time + k T_s), both engines execute, in this order:

1. ``fmi3EnterEventMode`` for clocked FMUs whose last doStep asked for event handling;
2. ``ops``: ``tick`` activates an input clock that is due at k (``fmi3EnterEventMode`` unless in
   Event Mode, ``fmi3SetClock``), ``get`` reads a batch into slots, ``set`` writes a batch from
   slots; a get/set guarded by a clock runs only at ticks of that clock;
3. ``extra``: reads of recorded variables that are not outputs (after every set);
4. for FMUs in Event Mode: ``fmi3UpdateDiscreteStates`` until no update is needed, then
   ``fmi3EnterStepMode``;
5. record (every ``record_every``-th tick and the last), then ``doStep`` every FMU over
   [t_k, t_k + T_s] (not after the last tick).

Exchange schemes (the order of ``ops``):

- ``same-step``: the evaluation order of the connection graph: an output at t_k reaches the
  inputs that depend on it at t_k (read q(t_k), tick the controller with it, pass V(t_k) on);
- ``jacobi`` (ecos, fmpy.ssp): every output at t_k is read before any input at t_k is written:
  first the due clocks are activated, then all gets, then all sets (a clocked FMU's clocked
  outputs are read with its held clocked inputs, which are then written before
  ``fmi3UpdateDiscreteStates``). ``initial_exchange=False`` skips the sets at k = 0: the
  connected inputs keep their start values over the first step (fmpy.ssp's 0.0).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import cachedir, mdcache
from .cachedir import memo_get, memo_put
from .fmu_description import FmuDescription
from .graph import Action, ConfigurationError, build_schedule
from .startvalues import initial_value
from .var_info import VarInfo

__all__ = [
    "EXCHANGES",
    "PLANS",
    "ClockSlot",
    "Op",
    "Outcome",
    "Plan",
    "SCHEDULES",
    "build_plan",
    "configuration_key",
    "schedule_of",
    "record_rows",
]

EXCHANGES = ("same-step", "jacobi")
#: plans by configuration and run settings (only of FMUs described through the cache: their
#: model descriptions' keys name them; engines only read a plan)
PLANS: OrderedDict[tuple, Plan] = OrderedDict()


#: evaluation orders by configuration (see :func:`configuration_key`)
SCHEDULES: OrderedDict[tuple, list[Action]] = OrderedDict()


def configuration_key(
    specs: Mapping[str, FmuDescription], connections: Sequence[tuple[str, str, str, str]]
) -> tuple[bool, tuple]:
    """What the evaluation order (and, with a run's settings, the plan) depends on: the FMU
    instances and the connections. ``shared``: every FMU came through the model-description
    cache, so the key names them by content (instance name, cache key, :mod:`.mdcache`) and
    holds for every CoSimulation of this process; else it names the spec objects of one."""
    shared = all(s.md_key for s in specs.values())
    fmus = tuple((n, s.md_key if shared else id(s)) for n, s in specs.items())
    return shared, (fmus, tuple(connections))


def schedule_of(
    specs: Mapping[str, FmuDescription],
    connections: Sequence[tuple[str, str, str, str]],
    local: OrderedDict[tuple, list[Action]],
) -> list[Action]:
    """:func:`.graph.build_schedule` of this configuration, kept in :data:`SCHEDULES` (shared
    keys) or in ``local`` (the memo of the one CoSimulation the specs belong to). A shared
    key's schedule is also an entry of the model-description cache (:mod:`.mdcache`; its key
    is a digest of the FMUs' cache keys, which cover the scheduling code, and the
    connections): a new process's first run reads it (0.1 ms) instead of deriving it (0.7 ms
    when measured)."""
    shared, key = configuration_key(specs, connections)
    memo = SCHEDULES if shared else local
    actions = memo_get(memo, key)
    if actions is not None:
        return actions
    stored = None
    if shared and cachedir.fmu_cache_enabled():  # and across processes: an entry of md/
        stored = "schedule-" + hashlib.sha256(repr(key).encode()).hexdigest()[:40]
        actions = mdcache.load(stored, list)
        if actions is not None and all(isinstance(a, Action) for a in actions):
            return memo_put(memo, key, actions)
    interfaces = {n: s.interface for n, s in specs.items()}
    actions = build_schedule(interfaces, connections)
    if stored is not None:
        mdcache.store(stored, actions)
    return memo_put(memo, key, actions)


_DTYPES = {float: np.float64, int: np.int64, bool: np.bool_}


@dataclass
class Op:
    """One batched FMI call of a tick. ``kind``: "get" (``vrs`` -> ``slots``), "set"
    (``slots`` -> ``vrs``) or "tick" (activate clock ``clock``). ``clock``: index into
    :attr:`Plan.clocks` guarding a get/set (-1: none); ``method``: fmpy's accessor name;
    ``native``: the native engine's type code (None: not exchangeable natively);
    ``skip_first``: a set that is not done at k = 0."""

    kind: str
    fmu: int
    clock: int = -1
    vrs: list[int] = field(default_factory=list)
    slots: list[int] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    method: str = ""
    conv: type = float
    native: int | None = None
    skip_first: bool = False


@dataclass
class ClockSlot:
    """An input clock of FMU ``fmu``: ticks at k = offset + m * every (m = 0, 1, ...)."""

    fmu: int
    name: str
    vr: int
    every: int
    offset: int


@dataclass
class Plan:
    """Everything a stepping engine needs for one run (see the module docstring)."""

    fmus: list[str]
    ops: list[Op]
    extra: list[Op]
    clocks: list[ClockSlot]
    slot_names: list[str]  # "fmu.var" per slot
    slot_native: list[int | None]
    slot_init: list[Any]  # value before the first read (clocked: XML start, else None)
    rec_names: list[str]
    rec_slots: list[int]
    rec_dtypes: list[Any]
    t0: float
    h: float
    n_steps: int
    record_every: int
    exchange: str
    clocked_fmus: list[int]  # FMUs with input clocks (Event Mode ticks)

    @property
    def n_rec(self) -> int:
        return record_rows(self.n_steps, self.record_every)

    def native_obstacle(self) -> str | None:
        """Why the native engine cannot run this plan (None: it can)."""
        for op in (*self.ops, *self.extra):
            if op.kind == "tick":
                continue
            if op.native is None:
                return (
                    f"{self.fmus[op.fmu]}.{op.names[0]} is of a type the native engine does "
                    "not exchange (it handles Real/Float64, Integer/Int32/Enumeration (FMI 2) "
                    "and Boolean)"
                )
            if op.kind == "set":
                for s, name in zip(op.slots, op.names, strict=True):
                    if self.slot_native[s] != op.native:
                        return (
                            f"the connection {self.slot_names[s]} -> {self.fmus[op.fmu]}.{name} "
                            "converts between types (the python engine converts as Python "
                            "does)"
                        )
        return None


@dataclass
class Outcome:
    """What a stepping engine returns: the recorded rows, the ticks done, per-clock tick counts,
    who stopped the run early (None: it ran to stop_time) and the engine's timing [s]."""

    time: np.ndarray
    values: dict[str, np.ndarray]
    n_done: int
    clock_ticks: list[int]
    terminated_by: str | None
    timing: dict[str, float] = field(default_factory=dict)


def record_rows(n_steps: int, record_every: int) -> int:
    """Rows recorded over ticks 0..n_steps: every ``record_every``-th tick and the last."""
    return len(range(0, n_steps + 1, record_every)) + (1 if n_steps % record_every else 0)


def build_plan(
    specs: Mapping[str, FmuDescription],
    connections: Sequence[tuple[str, str, str, str]],
    actions: Sequence[Action],
    rec_vars: Sequence[tuple[str, str]],
    clock_every: Mapping[tuple[str, str], int],
    clock_offset: Mapping[tuple[str, str], int],
    *,
    t0: float,
    h: float,
    n_steps: int,
    record_every: int = 1,
    exchange: str = "same-step",
    initial_exchange: bool = True,
) -> Plan:
    """The :class:`Plan` of one run; ``clock_every``/``clock_offset`` map (fmu, clock) to the
    clock's period and first tick in communication steps."""
    if exchange not in EXCHANGES:
        raise ConfigurationError(
            f"exchange = {exchange!r}: must be one of {', '.join(map(repr, EXCHANGES))}"
        )
    names = list(specs)
    index = {n: i for i, n in enumerate(names)}
    src_of = {(df, dv): (sf, sv) for sf, sv, df, dv in connections}
    clocks: list[ClockSlot] = []
    clock_index: dict[tuple[str, str], int] = {}
    for n, spec in specs.items():
        for c in spec.clocks.values():
            clock_index[(n, c.name)] = len(clocks)
            clocks.append(
                ClockSlot(
                    index[n], c.name, c.vr, clock_every[(n, c.name)], clock_offset[(n, c.name)]
                )
            )

    slot_of: dict[tuple[str, str], int] = {}
    slot_names: list[str] = []
    slot_native: list[int | None] = []
    slot_init: list[Any] = []

    def slot(fmu: str, var: VarInfo) -> int:
        key = (fmu, var.name)
        if key not in slot_of:
            slot_of[key] = len(slot_names)
            slot_names.append(f"{fmu}.{var.name}")
            slot_native.append(var.native)
            slot_init.append(initial_value(var) if var.clock is not None else None)
        return slot_of[key]

    def batches(fmu: str, var_names: Sequence[str], kind: str) -> list[Op]:
        """Ops batched per accessor and clock, in order of first appearance."""
        spec = specs[fmu]
        groups: dict[tuple[str, str | None], list[VarInfo]] = {}
        for nm in var_names:
            v = spec.variables[nm]
            groups.setdefault((v.setter if kind == "set" else v.getter, v.clock), []).append(v)
        ops = []
        for (method, clk), vs in groups.items():
            op = Op(
                kind,
                index[fmu],
                clock=-1 if clk is None else clock_index[(fmu, clk)],
                vrs=[v.vr for v in vs],
                names=[v.name for v in vs],
                method=method,
                conv=vs[0].conv,
                native=vs[0].native,
            )
            if kind == "get":
                op.slots = [slot(fmu, v) for v in vs]
            else:
                op.slots = [
                    slot(src_of[(fmu, v.name)][0], _var(specs, src_of[(fmu, v.name)])) for v in vs
                ]
            ops.append(op)
        return ops

    # slots of every output first (they are read every tick, sources before their targets)
    ticks: list[Op] = []
    gets: list[Op] = []
    sets: list[Op] = []
    ordered: list[Op] = []
    for a in actions:
        if a.kind == "get":
            ops = batches(a.fmu, a.names, "get")
            gets += ops
            ordered += ops
        elif a.kind == "set":
            ops = batches(a.fmu, a.names, "set")
            sets += ops
            ordered += ops
        else:
            spec = specs[a.fmu]
            clk = a.names[0]
            tick = Op("tick", index[a.fmu], clock=clock_index[(a.fmu, clk)], names=[clk])
            clocked_inputs = [
                v
                for v in spec.interface.inputs
                if spec.variables[v].clock == clk and (a.fmu, v) in src_of
            ]
            ops = batches(a.fmu, clocked_inputs, "set")
            ticks.append(tick)
            sets += ops
            ordered += [tick, *ops]
    if exchange == "same-step":
        ops = ordered
    else:
        for op in sets:
            op.skip_first = not initial_exchange
        ops = [*ticks, *gets, *sets]

    # extra reads for recorded variables that are not outputs
    outputs = {(n, v) for n, s in specs.items() for v in s.interface.outputs}
    extra_names: dict[str, list[str]] = {}
    for n, v in rec_vars:
        if (n, v) not in outputs and v not in extra_names.get(n, []):
            extra_names.setdefault(n, []).append(v)
    extra = [op for n, vs in extra_names.items() for op in batches(n, vs, "get")]

    rec_slots = [slot_of[(n, v)] for n, v in rec_vars]
    rec_dtypes = [_DTYPES.get(specs[n].variables[v].conv, np.float64) for n, v in rec_vars]
    return Plan(
        fmus=names,
        ops=ops,
        extra=extra,
        clocks=clocks,
        slot_names=slot_names,
        slot_native=slot_native,
        slot_init=slot_init,
        rec_names=[f"{n}.{v}" for n, v in rec_vars],
        rec_slots=rec_slots,
        rec_dtypes=rec_dtypes,
        t0=t0,
        h=h,
        n_steps=n_steps,
        record_every=record_every,
        exchange=exchange,
        clocked_fmus=[index[n] for n, s in specs.items() if s.clocks],
    )


def _var(specs: Mapping[str, FmuDescription], key: tuple[str, str]) -> VarInfo:
    return specs[key[0]].variables[key[1]]
