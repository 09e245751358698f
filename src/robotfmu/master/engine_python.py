"""The python stepping engine: the :class:`~.schedule.Plan` executed by a Python loop over fmpy's
wrappers. Slower than the native engine, but it can call Python at every tick: a step callback,
an FMI call logger, profiling of every call.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .event_iteration import MAX_UPDATE_CALLS, unsettled_error
from .fmi_calls import Caller, Instance
from .graph import CoSimulationError, tick_due
from .schedule import Outcome, Plan

__all__ = ["run_python"]


def run_python(
    plan: Plan,
    insts: Sequence[Instance],
    caller: Caller,
    step_callback: Callable[[int, float], bool | None] | None = None,
) -> Outcome:
    """Run ``plan`` over the initialized instances ``insts`` (in ``plan.fmus`` order)."""
    h, t0, n_steps, every = plan.h, plan.t0, plan.n_steps, plan.record_every
    vals: list[Any] = list(plan.slot_init)
    fired = [False] * len(plan.clocks)
    clock_ticks = [0] * len(plan.clocks)

    def bind(op):
        inst = insts[op.fmu]
        f = getattr(inst.fmu, op.method) if op.kind != "tick" else None
        return op.kind, inst, f, op.vrs, op.slots, op.conv, op.clock, op.skip_first

    ops = [bind(op) for op in plan.ops]
    extra = [bind(op) for op in plan.extra]
    clocks = [(insts[c.fmu], c.vr, c.every, c.offset) for c in plan.clocks]
    clocked = [insts[i] for i in plan.clocked_fmus]
    stepping = list(insts)

    n_rec = plan.n_rec
    rec_arrays = [np.zeros(n_rec, dtype=dt) for dt in plan.rec_dtypes]
    rec_keys = list(zip(plan.rec_slots, rec_arrays, strict=True))
    times = np.zeros(n_rec)
    i_rec = 0
    n_done = 0
    terminated_by = None

    for k in range(n_steps + 1):
        t = t0 + k * h
        caller.t, caller.k = t, k
        for c in range(len(fired)):
            fired[c] = False
        for inst in clocked:  # event requested by the last doStep, no clock due
            if inst.pending_event and not inst.in_event_mode:
                caller(inst, "fmi3EnterEventMode", inst.fmu.enterEventMode)
                inst.in_event_mode = True
            inst.pending_event = False
        for kind, inst, f, vrs, slots, conv, clk, skip_first in ops:
            if kind == "get":
                if clk >= 0 and not fired[clk]:
                    continue  # clocked output: held since its last tick
                got = caller(inst, f.__name__, f, vrs)
                for s, val in zip(slots, got, strict=True):
                    vals[s] = val
            elif kind == "set":
                if (clk >= 0 and not fired[clk]) or (skip_first and k == 0):
                    continue
                caller(inst, f.__name__, f, vrs, [conv(vals[s]) for s in slots])
            else:
                cinst, cvr, cevery, coffset = clocks[clk]
                if not tick_due(k, cevery, coffset):
                    continue
                if not inst.in_event_mode:
                    caller(inst, "fmi3EnterEventMode", inst.fmu.enterEventMode)
                    inst.in_event_mode = True
                caller(inst, "fmi3SetClock", inst.fmu.setClock, [cvr], [True])
                fired[clk] = True
                clock_ticks[clk] += 1
        # recorded non-outputs (clocked ones while their clock is active)
        for _kind, inst, f, vrs, slots, _conv, clk, _skip in extra:
            if clk >= 0 and not fired[clk]:
                continue
            got = caller(inst, f.__name__, f, vrs)
            for s, val in zip(slots, got, strict=True):
                vals[s] = val
        for inst in clocked:
            if inst.in_event_mode:
                for _ in range(MAX_UPDATE_CALLS):
                    upd = caller(inst, "fmi3UpdateDiscreteStates", inst.fmu.updateDiscreteStates)
                    if upd[1]:
                        terminated_by = f"{inst.name} (fmi3UpdateDiscreteStates at t = {t} s)"
                    if not upd[0] or upd[1]:
                        break
                else:
                    raise unsettled_error(caller, inst)
                caller(inst, "fmi3EnterStepMode", inst.fmu.enterStepMode)
                inst.in_event_mode = False
        n_done = k + 1
        if k % every == 0 or k == n_steps:
            times[i_rec] = t
            for s, arr in rec_keys:
                val = vals[s]
                arr[i_rec] = (np.nan if arr.dtype.kind == "f" else 0) if val is None else val
            i_rec += 1
        if step_callback is not None and step_callback(k, t) is False:
            terminated_by = f"step_callback at t = {t} s"
        if terminated_by is not None or k == n_steps:
            break
        for inst in stepping:
            if inst.spec.version == 2:
                caller(inst, "fmi2DoStep", inst.fmu.doStep, t, h)
            else:
                ev, term, early, _ = caller(inst, "fmi3DoStep", inst.fmu.doStep, t, h)
                if early:
                    raise early_return_error(inst, t)
                if term:
                    terminated_by = f"{inst.name} (fmi3DoStep at t = {t} s)"
                if ev:
                    inst.pending_event = True
        if terminated_by is not None:
            break  # stop at the last completed exchange
    return Outcome(
        time=times[:i_rec],
        values={n: a[:i_rec] for n, a in zip(plan.rec_names, rec_arrays, strict=True)},
        n_done=n_done,
        clock_ticks=clock_ticks,
        terminated_by=terminated_by,
    )


def early_return_error(inst: Instance, t: float) -> CoSimulationError:
    """fmi3DoStep returned early although the master instantiated without early return."""
    return CoSimulationError(
        f"FMU instance {inst.name!r}: fmi3DoStep returned early at t = {t} s "
        "although early return was not allowed",
        instance=inst.name,
        function="fmi3DoStep",
        time=t,
        log=[str(r) for r in inst.log],
    )
