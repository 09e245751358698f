"""Where an experiment's runs come from: the FMUs through the co-simulation master (the project's
deliverable), or the monolithic sampled-data reference :mod:`robotfmu.sampled` (the cross-check,
and the fast engine for sweeps). Both return a :class:`robotfmu.sampled.SampledResult`.

FMU path: the closed loop of :mod:`robotfmu.closed_loop` (FMUs built into ``fmu_dir`` if
missing, connections, start values from the robot descriptions, recorded signals) run by
``robotfmu.master.cosimulate``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from robotfmu import closed_loop
from robotfmu.control import ControllerConfig
from robotfmu.description import RobotDescription
from robotfmu.run_record import run_record
from robotfmu.sampled import SampledResult, simulate_batch, simulate_sampled
from robotfmu.validators import check_times

__all__ = [
    "BACKENDS",
    "simulate_fmu",
    "simulate",
    "max_difference",
]

#: which implementation runs an experiment: the FMUs, sampled.py, or "auto" (the FMUs if they
#: can be built). Not the master's stepping engines (:data:`robotfmu.master.session.ENGINES`).
BACKENDS = ("auto", "fmu", "sampled")

ENGINE_FMU = "FMU co-simulation (robotfmu.master, FMI {v})"
ENGINE_SAMPLED = "sampled.py (numpy/scipy, ZOH)"


def simulate_fmu(
    plant: RobotDescription,
    controller: ControllerConfig,
    ts: float,
    t_end: float,
    *,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    fmu_dir: str | Path = "dist",
    fmi_version: str = "3.0",
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> SampledResult:
    """The controller FMU and the plant FMU co-simulated by ``robotfmu.master`` at T_s =
    ``ts`` [s] over [0, t_end]; same result layout as :func:`robotfmu.sampled.simulate_sampled`
    (the tick grid t_k = k T_s)."""
    from robotfmu.master import cosimulate

    check_times(ts, t_end)
    loop = closed_loop.prepare(plant, controller, ts, q0=q0, qd0=qd0, rtol=rtol, atol=atol)
    plant_fmu, ctrl_fmu = closed_loop.ensure_fmus(plant, fmu_dir, fmi_version)
    pv, cv = loop.start_values["plant"], loop.start_values["controller"]
    # only set what the built FMUs declare (e.g. no h_max/rtol in a plant that has none)
    known_p, known_c = closed_loop.known_names(plant_fmu), closed_loop.known_names(ctrl_fmu)
    missing = sorted(set(cv) - known_c)
    if missing:
        raise RuntimeError(
            f"the controller FMU {ctrl_fmu} lacks the parameters {missing}: rebuild it "
            "(robotfmu build) or update robotfmu.closed_loop"
        )
    pv = {k: v for k, v in pv.items() if k in known_p}
    res = cosimulate(
        dict(zip(closed_loop.FMU_KINDS, (plant_fmu, ctrl_fmu), strict=True)),
        loop.connections,
        step_size=ts,
        stop_time=t_end,
        start_values={"plant": pv, "controller": cv},
        record=closed_loop.record_names(plant.n),
        strict=True,  # every input is connected or given (the reference inputs: 0)
    )
    arrays = closed_loop.signal_arrays(res, plant.n)
    return SampledResult(
        t=np.asarray(res.time, dtype=float),
        ts=float(ts),
        label=controller.label(),
        voltage_limit=loop.voltage_limit,
        info={
            "engine": ENGINE_FMU.format(v=fmi_version),
            "n_ticks": getattr(res, "n_ticks", len(res.time)),
            "fmus": [str(plant_fmu), str(ctrl_fmu)],
        },
        **arrays,
    )


def simulate(
    plant: RobotDescription,
    controller: ControllerConfig,
    ts: float,
    t_end: float,
    *,
    engine: str = "auto",
    fmu_dir: str | Path = "dist",
    fmi_version: str = "3.0",
    accurate: bool = False,
) -> SampledResult:
    """One run on ``engine``: "fmu", "sampled", or "auto" (the FMUs if they can be built, else
    sampled.py). The sampled engine is the batched RK4 (fast) unless ``accurate`` (scipy DOP853
    at rtol 1e-10). ``result.info["engine"]`` says which one ran, ``result.info["record"]``
    what the run was computed from (:func:`robotfmu.run_record.run_record`)."""
    if engine not in BACKENDS:
        raise ValueError(f"engine = {engine!r}: choose one of {BACKENDS}")
    check_times(ts, t_end)
    if engine == "auto":
        ok, _ = closed_loop.fmu_status()
        engine = "fmu" if ok else "sampled"
    if engine == "fmu":
        res = simulate_fmu(plant, controller, ts, t_end, fmu_dir=fmu_dir, fmi_version=fmi_version)
    elif accurate:
        res = simulate_sampled(plant, controller, ts, t_end)
        res.info["engine"] = ENGINE_SAMPLED + ", DOP853 rtol 1e-10"
    else:
        (res,) = simulate_batch(plant, [controller], ts, t_end, max_step=min(ts, 0.0025))
        res.info["engine"] = ENGINE_SAMPLED + ", RK4"
    res.info["record"] = run_record(
        plant.name, ts, controller.method, controller.delay, t_end, engine=res.info["engine"]
    )
    return res


def max_difference(a: SampledResult, b: SampledResult) -> float:
    """max |q_a - q_b| over the common ticks [rad] (inf if either diverged)."""
    m = min(len(a.t), len(b.t))
    d = np.abs(a.q[:m] - b.q[:m])
    return float(np.max(d)) if np.all(np.isfinite(d)) else math.inf
