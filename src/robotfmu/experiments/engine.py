"""Where an experiment's runs come from: the FMUs through the co-simulation master (the project's
deliverable), or the monolithic sampled-data reference :mod:`robotfmu.sampled` (the cross-check,
and the fast engine for sweeps). Both return a :class:`robotfmu.sampled.SampledResult`.

FMU path: ``robotfmu.builder.build_fmus`` (built into ``fmu_dir`` if missing) +
``robotfmu.master.cosimulate``: plant ``q{j}``, ``qd{j}`` -> controller; controller ``V{j}`` ->
plant; every number of the plant and of the controller's nominal model is set as an FMU start
value from the robot descriptions, so a run never depends on the start values the FMUs were
built with.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from robotfmu.control import ControllerConfig, QuinticTrajectory
from robotfmu.description import RobotDescription
from robotfmu.joint_limits import warn_outside_limits
from robotfmu.sampled import SampledResult, simulate_batch, simulate_sampled
from robotfmu.validators import tick_count

__all__ = [
    "ENGINES",
    "check_times",
    "reference_inputs_unused",
    "fmu_status",
    "ensure_fmus",
    "controller_start_values",
    "plant_start_values",
    "simulate_fmu",
    "simulate",
]

ENGINES = ("auto", "fmu", "sampled")

ENGINE_FMU = "FMU co-simulation (robotfmu.master, FMI {v})"
ENGINE_SAMPLED = "sampled.py (numpy/scipy, ZOH)"


def check_times(ts: float | None = None, t_end: float | None = None) -> None:
    """Check the sampling period ``ts`` = T_s [s] and the horizon ``t_end`` [s] of a run: both
    finite and > 0, and t_end an integer multiple of T_s (the runs tick at t_k = k T_s up to
    t_end); else a ValueError naming the value. ``None`` skips a check."""
    for name, x in (("T_s (sampling period, ts)", ts), ("t_end (horizon)", t_end)):
        if x is None:
            continue
        if isinstance(x, bool) or not isinstance(x, int | float | np.integer | np.floating):
            raise ValueError(f"{name} = {x!r}: must be a number [s]")
        if not (math.isfinite(x) and x > 0):
            raise ValueError(f"{name} = {x!r} s: must be a finite number > 0")
    if ts is not None and t_end is not None:
        tick_count(ts, t_end, min_ticks=1)


def fmu_status() -> tuple[bool, str]:
    """(True, "") if the master and the builder with a controller FMU are importable; else
    (False, the reason), so ``run`` can fall back to :mod:`robotfmu.sampled`."""
    try:
        import robotfmu.master  # noqa: F401
        from robotfmu.builder.compile import known_specs
    except ImportError as exc:
        return False, f"FMU path not available ({exc})"
    specs = known_specs()
    missing = [k for k in ("plant", "controller") if k not in specs]
    if missing:
        return False, f"FMU path not available: no sources for the {', '.join(missing)} FMU"
    return True, ""


def ensure_fmus(
    robot: RobotDescription,
    fmu_dir: str | Path = "dist",
    fmi_version: str = "3.0",
    progress=None,
) -> tuple[Path, Path]:
    """Paths of the plant and controller FMUs of ``robot`` in ``fmu_dir``; builds the missing
    ones (``robotfmu.builder.build_fmus``; ``progress(fraction, detail)`` before each)."""
    from robotfmu.builder.compile import build_fmus, fmu_filename

    fmu_dir = Path(fmu_dir)
    paths = []
    for i, kind in enumerate(("plant", "controller")):
        path = fmu_dir / fmu_filename(robot.name, kind, fmi_version)
        if not path.is_file():
            if progress is not None:
                progress(i / 2, f"building {path.name}")
            built = build_fmus(robot, fmi_versions=[fmi_version], which=[kind], out_dir=fmu_dir)
            if not built:
                raise RuntimeError(f"cannot build the {kind} FMU: its sources are missing")
            path = built[0]
        paths.append(path)
    return paths[0], paths[1]


def _robot_values(robot: RobotDescription) -> dict[str, float | bool]:
    from robotfmu.builder.robot_params import robot_parameter_values

    return robot_parameter_values(robot)


def plant_start_values(
    plant: RobotDescription,
    q0: np.ndarray,
    qd0: np.ndarray,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> dict[str, float | bool]:
    """Start values of the plant FMU: the robot description, the initial state, tolerances."""
    values = _robot_values(plant)
    for j in range(plant.n):
        values[f"q_start{j + 1}"] = float(q0[j])
        values[f"qd_start{j + 1}"] = float(qd0[j])
    values["rtol"], values["atol"] = float(rtol), float(atol)
    return values


def controller_start_values(
    config: ControllerConfig, nominal: RobotDescription, ts: float
) -> dict[str, float | int | bool]:
    """Start values of the controller FMU for ``config`` (names of fmu_src/controller and
    builder/controller_table.py): nominal model, gains, T_s, method, delay, law, reference."""
    from robotfmu.builder.controller_table import ITEMS

    if not config.saturate:
        raise ValueError("the controller FMU always saturates at V_max: use saturate=True")
    traj = config.trajectory or QuinticTrajectory.for_robot(nominal)
    values: dict[str, float | int | bool] = dict(_robot_values(nominal))
    values.update(reference_inputs_unused(nominal.n))
    values.update(
        {
            "Ts": float(ts),
            "Kp": float(config.kp),
            "Kd": float(config.kd),
            "method": ITEMS["method"].index(config.method),
            "prewarp_omega": float(config.prewarp_omega),
            "delay": int(config.delay),
            "law": ITEMS["law"].index(config.law),
            "velocity_source": ITEMS["velocity_source"].index(config.velocity),
            "reference_source": ITEMS["reference_source"].index("internal"),
            "pid_Kp": float(config.pid_kp),
            "pid_Ki": float(config.pid_ki),
            "pid_Kd": float(config.pid_kd),
        }
    )
    for j in range(nominal.n):
        values[f"ref_start{j + 1}"] = float(traj.start[j])
        values[f"ref_goal{j + 1}"] = float(traj.goal[j])
        values[f"ref_t0{j + 1}"] = float(traj.t_start[j])
        values[f"ref_duration{j + 1}"] = float(traj.duration[j])
    return values


def reference_inputs_unused(n: int) -> dict[str, float]:
    """Start values 0 for the controller's external-reference inputs ``q_ref_in{j}``,
    ``qd_ref_in{j}``, ``qdd_ref_in{j}``, which it reads only with ``reference_source =
    "external"``: given, they are no unconnected inputs to the master."""
    return {
        f"{fam}{j}": 0.0 for fam in ("q_ref_in", "qd_ref_in", "qdd_ref_in") for j in range(1, n + 1)
    }


def _known_names(path: Path) -> set[str]:
    from fmpy import read_model_description

    return {v.name for v in read_model_description(str(path)).modelVariables}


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
    nominal = controller.nominal if controller.nominal is not None else plant
    traj = controller.trajectory or QuinticTrajectory.for_robot(nominal)
    n = plant.n
    q0 = traj(0.0)[0] if q0 is None else np.asarray(q0, dtype=float)
    qd0 = np.zeros(n) if qd0 is None else np.asarray(qd0, dtype=float)
    warn_outside_limits(plant, q0, "the initial position q0 (plant q_start)")
    plant_fmu, ctrl_fmu = ensure_fmus(plant, fmu_dir, fmi_version)
    pv = plant_start_values(plant, q0, qd0, rtol=rtol, atol=atol)
    cv = controller_start_values(controller, nominal, ts)
    # only set what the built FMUs declare (e.g. no h_max/rtol in a plant that has none)
    known_p, known_c = _known_names(plant_fmu), _known_names(ctrl_fmu)
    missing = sorted(set(cv) - known_c)
    if missing:
        raise RuntimeError(
            f"the controller FMU {ctrl_fmu} lacks the parameters {missing}: rebuild it "
            "(robotfmu build) or update robotfmu.experiments.engine"
        )
    pv = {k: v for k, v in pv.items() if k in known_p}
    connections = []
    for j in range(1, n + 1):
        connections += [
            (f"plant.q{j}", f"controller.q{j}"),
            (f"plant.qd{j}", f"controller.qd{j}"),
            (f"controller.V{j}", f"plant.V{j}"),
        ]
    rec = {
        "q": "plant.q",
        "qd": "plant.qd",
        "i": "plant.i",
        "tau": "plant.tau",
        "V": "controller.V",
        "e": "controller.e",
        "q_ref": "controller.q_ref",
        "qd_ref": "controller.qd_ref",
        "qdd_ref": "controller.qdd_ref",
    }
    record = [f"{prefix}{j}" for prefix in rec.values() for j in range(1, n + 1)]
    res = cosimulate(
        {"plant": plant_fmu, "controller": ctrl_fmu},
        connections,
        step_size=ts,
        stop_time=t_end,
        start_values={"plant": pv, "controller": cv},
        record=record,
        strict=True,  # every input is connected or given (the reference inputs: 0)
    )
    arrays = {
        key: np.column_stack(
            [np.asarray(res[f"{prefix}{j}"], dtype=float) for j in range(1, n + 1)]
        )
        for key, prefix in rec.items()
    }
    return SampledResult(
        t=np.asarray(res.time, dtype=float),
        ts=float(ts),
        label=controller.label(),
        voltage_limit=np.minimum(plant.voltage_limit, nominal.voltage_limit),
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
    at rtol 1e-10). ``result.info["engine"]`` says which one ran."""
    if engine not in ENGINES:
        raise ValueError(f"engine = {engine!r}: choose one of {ENGINES}")
    check_times(ts, t_end)
    if engine == "auto":
        ok, _ = fmu_status()
        engine = "fmu" if ok else "sampled"
    if engine == "fmu":
        return simulate_fmu(plant, controller, ts, t_end, fmu_dir=fmu_dir, fmi_version=fmi_version)
    if accurate:
        res = simulate_sampled(plant, controller, ts, t_end)
        res.info["engine"] = ENGINE_SAMPLED + ", DOP853 rtol 1e-10"
        return res
    (res,) = simulate_batch(plant, [controller], ts, t_end, max_step=min(ts, 0.0025))
    res.info["engine"] = ENGINE_SAMPLED + ", RK4"
    return res


def max_difference(a: SampledResult, b: SampledResult) -> float:
    """max |q_a - q_b| over the common ticks [rad] (inf if either diverged)."""
    m = min(len(a.t), len(b.t))
    d = np.abs(a.q[:m] - b.q[:m])
    return float(np.max(d)) if np.all(np.isfinite(d)) else math.inf
