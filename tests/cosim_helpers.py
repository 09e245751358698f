"""Helpers shared by the master's tests: bit-for-bit comparison of two runs, the paper pair."""

from __future__ import annotations

import warnings

import numpy as np

from robotfmu.master import CoSimulation, CoSimulationWarning, Result


def assert_same_run(a: Result, b: Result, what: str = "") -> None:
    """Two runs are the same bit for bit: recorded names, times, every value (NaN == NaN),
    tick counts, clock ticks and intervals, and who stopped them."""
    tag = f" ({what})" if what else ""
    assert a.names == b.names, tag
    assert a.time.tobytes() == b.time.tobytes(), f"time differs{tag}"
    for n in a.names:
        assert a[n].dtype == b[n].dtype, f"{n}: dtype {a[n].dtype} != {b[n].dtype}{tag}"
        if a[n].tobytes() != b[n].tobytes():
            diff = np.abs(np.asarray(a[n], float) - np.asarray(b[n], float))
            raise AssertionError(f"{n} differs{tag}: max |diff| {np.nanmax(diff):.3g}")
    assert (a.n_ticks, a.clock_ticks, a.clock_intervals, a.terminated_by) == (
        b.n_ticks,
        b.clock_ticks,
        b.clock_intervals,
        b.terminated_by,
    ), tag


def paper_pair(plant: str, controller: str, *, h=0.01, stop=0.3, plant_values=None, **cv):
    """The plant and the controller FMU connected by name (q, qd -> controller, V -> plant)."""
    sim = CoSimulation(step_size=h, stop_time=stop)
    sim.add_fmu("plant", plant, start_values=plant_values or {})
    sim.add_fmu("controller", controller, start_values=cv)
    sim.connect_by_name("plant", "controller")
    sim.connect_by_name("controller", "plant")
    return sim


def quiet_run(runner, *args, **kwargs) -> Result:
    """``runner(*args, **kwargs)`` with the unconnected-reference-input warning silenced."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CoSimulationWarning)
        return runner(*args, **kwargs)
