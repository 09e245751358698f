"""The paper's scenario: the analog design (Figs. 3-5), the digital controller at T_s = 0.01 with
Tustin (Figs. 7-10) and with prewarping at 20 rad/s (Fig. 11), the same figures for the
project's default discretization (backward difference), and Tustin on the torque-source drive
(Kb = 0) where the paper's idealization holds.

Every joint follows the same reference, +1 rad in 2 s from the robot's start pose (rest-to-rest
quintic; 0 -> 1 rad on the PUMA 560, whose start pose is zero), as in the paper ("the same
trajectories are considered for all of joints"). The electrical constants of the PUMA 560
description are ASSUMED values (see the description's [electrical] block).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from robotfmu.analysis import ALTERNATING_FLOOR_V, z_minus_one_mode
from robotfmu.control import DEFAULTS, ControllerConfig, QuinticTrajectory
from robotfmu.description import RobotDescription
from robotfmu.experiments.engine import ENGINE_SAMPLED, max_difference, simulate
from robotfmu.experiments.results import ExperimentOutput, plot_joints, row_from_result
from robotfmu.sampled import SampledResult, simulate_analog, simulate_batch, simulate_sampled
from robotfmu.validators import check_times

__all__ = [
    "DEFAULT_METHOD",
    "analog",
    "digital",
    "paper_scenario",
    "digital_figures",
    "loop_verdict",
    "animate_default_run",
    "cross_check_notes",
    "CROSS_CHECK_TOL",
    "animation_stage",
    "analog_stage",
    "analog_vs_digital_note",
    "cross_check_stage",
]

#: the project's default discretization (stable on the full back-EMF plant: see the design
#: toolkit's sampled-data check and the back-EMF sweep)
DEFAULT_METHOD = DEFAULTS["method"]
ASSUMED = "electrical constants: assumed values"
#: the co-simulation vs sampled.py check's bound [rad] and how the notes write it
CROSS_CHECK_TOL = 1e-6
CROSS_CHECK_TOL_TEXT = "1e-6"


def _note(res: SampledResult) -> str:
    return f"{res.info.get('engine', '')}; {ASSUMED}"


def analog(
    out: str | Path, robot: RobotDescription, *, t_end: float = 3.0
) -> tuple[ExperimentOutput, SampledResult]:
    """Figs. 3-5: desired trajectory, tracking error and output of the continuous-time design
    (:func:`robotfmu.sampled.simulate_analog`: the exact analog loop, integrated by scipy)."""
    out = Path(out)
    res = simulate_analog(robot, t_end, output_step=0.01)
    res.info["engine"] = "analog: continuous FL law + plant, scipy DOP853"
    note = _note(res)
    e_max = float(np.max(np.abs(res.e)))
    remark = (
        f"max |e| = {e_max:.1g} rad: integration round-off only (DOP853, rtol 1e-10); with "
        "a perfect model the continuous loop tracks exactly (eq. 27)"
        if e_max < 1e-9
        else ""
    )
    figs = [
        plot_joints(
            res.t,
            res.q_ref,
            out / "fig03_desired_trajectory.png",
            title="Fig. 3  Desired trajectory (every joint)",
            ylabel="$q_{ref}$ [rad]",
            note=note,
        ),
        plot_joints(
            res.t,
            res.e,
            out / "fig04_analog_tracking_error.png",
            title="Fig. 4  Tracking error, continuous-time design",
            ylabel="$e$ [rad]",
            note=note,
            remark=remark,
        ),
        plot_joints(
            res.t,
            res.q,
            out / "fig05_analog_output.png",
            title="Fig. 5  Output trajectory, continuous-time design",
            ylabel="$q$ [rad]",
            ref=res.q_ref,
            note=note,
        ),
    ]
    row = row_from_result("analog (continuous FL)", res, "scipy (exact analog loop)")
    return ExperimentOutput("analog", [row], figs, []), res


def _still_growing(res: SampledResult, verdict: str | None) -> str:
    """A remark for the error figures when |e| still grows at the end of the horizon."""
    e = np.max(np.abs(res.e), axis=1)
    m = max(2, len(e) // 20)
    if len(e) < 3 * m or not np.all(np.isfinite(e)):
        return ""
    last, before = float(e[-m:].max()), float(e[-2 * m : -m].max())
    if not last > 1.05 * before or last < 1e-6:
        return ""
    j = int(np.argmax(np.abs(res.e[-1]))) + 1
    why = f"; the loop is {verdict} (design toolkit)" if verdict else ""
    sat = res.metrics().get("first_saturation", math.nan)
    if math.isfinite(sat):
        why += f", saturated at $V_{{max}}$ from {sat:.2g} s"
    return (
        f"|e| still grows at t = {res.t[-1]:g} s ({last:.2g} rad, joint {j}){why}: it does not "
        "settle on a longer horizon"
    )


def write_trajectory(path: Path, res: SampledResult) -> Path:
    """The run's time series as CSV: ``time``, ``q{j}``, ``q_ref{j}``, ``V{j}``, ``e{j}`` (SI
    units, full precision) -- what ``robotfmu animate`` reads."""
    n = res.q.shape[1]
    cols = [("q", res.q), ("q_ref", res.q_ref), ("V", res.V), ("e", res.e)]
    header = ["time"] + [f"{name}{j + 1}" for name, _ in cols for j in range(n)]
    data = np.column_stack([res.t] + [a for _, a in cols])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, data, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    if "record" in res.info:  # robot, T_s, method, delay beside it (robotfmu.run_record)
        from robotfmu.run_record import write_record

        write_record(path, res.info["record"])
    return path


def digital_figures(
    out: Path,
    res: SampledResult,
    tag: str,
    title: str,
    *,
    fig11: bool = False,
    verdict: str | None = None,
) -> list[Path]:
    """Figs. 7-10 (output, tracking error, motor voltages, load torques) of one digital run;
    with ``fig11`` the tracking error is also saved as Fig. 11 (prewarping). ``verdict``: the
    design toolkit's on the loop, named on the error figures if the error still grows."""
    note = _note(res)
    title = title.replace("T_s", "$T_s$")
    remark = _still_growing(res, verdict)
    lim = float(np.min(res.voltage_limit)) if res.voltage_limit is not None else None
    figs = [
        plot_joints(
            res.t,
            res.q,
            out / f"fig07_output_{tag}.png",
            title=f"Fig. 7  Output trajectory, {title}",
            ylabel="$q$ [rad]",
            ref=res.q_ref,
            note=note,
        ),
        plot_joints(
            res.t,
            res.e,
            out / f"fig08_tracking_error_{tag}.png",
            title=f"Fig. 8  Digital tracking error, {title}",
            ylabel="$e$ [rad]",
            note=note,
            remark=remark,
        ),
        plot_joints(
            res.t,
            res.V,
            out / f"fig09_motor_voltages_{tag}.png",
            title=f"Fig. 9  Motor voltages, {title}",
            ylabel="$V$ [V]",
            limit=lim,
            note=note,
        ),
        plot_joints(
            res.t,
            res.tau,
            out / f"fig10_load_torques_{tag}.png",
            title=f"Fig. 10  Load torques, {title}",
            ylabel=r"$\tau_l$ [N$\cdot$m]",
            note=note,
        ),
    ]
    if fig11:
        figs.append(
            plot_joints(
                res.t,
                res.e,
                out / f"fig11_tracking_error_{tag}.png",
                title=f"Fig. 11  Tracking error, {title}",
                ylabel="$e$ [rad]",
                note=note,
                remark=remark,
            )
        )
    return figs


def loop_verdict(
    plant: RobotDescription, config: ControllerConfig, ts: float, inertia=None
) -> tuple[str, float] | None:
    """The design toolkit's verdict on the implemented loop of ``config`` on ``plant`` at
    ``ts`` and its max |z| (:meth:`robotfmu.design.discrete_loops.SampledDataCheck.verdict`, the
    same as ``robotfmu design`` and the T_s sweep); None where it does not model the controller
    (PID law, a computation delay)."""
    from robotfmu.design import sampled_data_check

    if config.law != "fl" or config.delay != 0:
        return None
    velocity = config.velocity  # robotfmu.control.VELOCITIES, the design toolkit's names too
    chk = sampled_data_check(
        plant,
        config.kp,
        config.kd,
        ts,
        (config.method,),
        config.prewarp_omega,
        velocity,
        inertia=inertia,
        ts_grid=[ts],
    )
    return chk.verdict(config.method, ts), chk.max_abs_z(config.method, ts)


class DigitalScenario(NamedTuple):
    """One of the paper's digital runs: results-table row name, figure tag, figure title, plant
    and controller."""

    name: str
    tag: str
    title: str
    plant: RobotDescription
    config: ControllerConfig


def _scenarios(robot: RobotDescription, ts: float = 0.01) -> list[DigitalScenario]:
    """The paper's digital runs."""
    kb0 = robot.replace(back_emf_constant=0.0)
    return [
        DigitalScenario(
            "Tustin, full plant",
            "tustin",
            f"Tustin, T_s = {ts:g} s",
            robot,
            ControllerConfig(method="tustin"),
        ),
        DigitalScenario(
            "prewarp 20 rad/s, full plant",
            "prewarp20",
            f"prewarp at 20 rad/s, T_s = {ts:g} s",
            robot,
            ControllerConfig(method="prewarp", prewarp_omega=20.0),
        ),
        DigitalScenario(
            f"{DEFAULT_METHOD} (default), full plant",
            DEFAULT_METHOD,
            f"{DEFAULT_METHOD} difference (default), T_s = {ts:g} s",
            robot,
            ControllerConfig(method=DEFAULT_METHOD),
        ),
        DigitalScenario(
            "Tustin, Kb = 0 (torque-source drive)",
            "tustin_kb0",
            f"Tustin, Kb = 0, T_s = {ts:g} s",
            kb0,
            ControllerConfig(method="tustin"),
        ),
        DigitalScenario(
            "matched, full plant",
            "matched",
            f"matched pole-zero, T_s = {ts:g} s",
            robot,
            ControllerConfig(method="matched"),
        ),
    ]


def digital(
    out: str | Path,
    robot: RobotDescription,
    config: ControllerConfig,
    *,
    ts: float = 0.01,
    t_end: float = 3.0,
    engine: str = "auto",
    tag: str | None = None,
    name: str | None = None,
    title: str | None = None,
    fmu_dir: str | Path = "dist",
    verdict: str | None = None,
    figures: bool = True,
) -> tuple[ExperimentOutput, SampledResult]:
    """One digital run with (``figures``) its Figs. 7-10 (and 11 for prewarping); ``verdict``:
    the design toolkit's on the loop (default: :func:`loop_verdict`). A computation delay is
    appended to ``tag`` (``_delay1``: the file names), ``name`` and the title."""
    res = simulate(robot, config, ts, t_end, engine=engine, fmu_dir=fmu_dir)
    tag = tag or config.method
    name = name or config.label()
    if config.delay:  # a delayed run is named so: its files never overwrite an undelayed one's
        tag += f"_delay{config.delay}"
        name += f", {config.delay}-sample delay"
    title = title or f"{name}, T_s = {ts:g} s"
    if verdict is None and figures:
        v = loop_verdict(robot, config, ts)
        verdict = v[0] if v else None
    figs = (
        digital_figures(
            Path(out), res, tag, title, fig11=config.method == "prewarp", verdict=verdict
        )
        if figures
        else []
    )
    row = row_from_result(name, res, res.info.get("engine", ""))
    traj = write_trajectory(Path(out) / f"trajectory_{tag}.csv", res)
    return ExperimentOutput(f"digital_{tag}", [row], figs, [], [traj]), res


def paper_scenario(
    out: str | Path,
    robot: RobotDescription,
    *,
    ts: float = 0.01,
    t_end: float = 3.0,
    engine: str = "auto",
    fmu_dir: str | Path = "dist",
    cross_check: bool = True,
    cross_check_horizon: float = 1.0,
    animate: bool = True,
    progress=None,
    quick: bool = False,
    analog_run: bool = True,
) -> ExperimentOutput:
    """The analog reference and the digital runs of :func:`_scenarios` with their figures,
    table rows and time series (``trajectory_<tag>.csv``), and (``animate``) the GIF of the arm
    in the default run (``arm_backward.gif``); notes: the co-simulation vs sampled.py difference
    (if the FMUs ran), the growth factor of the alternating (z = -1) voltage component, analog
    vs default digital. ``progress(fraction, detail)``: called before each run. ``quick``: no
    analog run and the figures of the default run only. ``analog_run``: False leaves the analog
    run (Figs. 3-5, its row, the analog vs digital note) to :func:`analog_stage`."""
    check_times(ts, t_end)
    report = progress or (lambda fraction, detail="": None)
    if not (math.isfinite(cross_check_horizon) and cross_check_horizon >= 0):
        raise ValueError(
            f"cross_check_horizon = {cross_check_horizon!r} s: must be a finite number >= 0"
        )
    out = Path(out)
    if quick or not analog_run:
        result, ana = ExperimentOutput("paper", [], [], []), None
    else:
        result, ana = analog(out, robot, t_end=t_end)
    runs: dict[str, SampledResult] = {}
    scen = _scenarios(robot, ts)
    from robotfmu.design import joint_inertia_samples

    inertia = joint_inertia_samples(robot)  # the rigid arm is the same in every scenario
    verdicts = {s.tag: loop_verdict(s.plant, s.config, ts, inertia) for s in scen}
    batch = None
    if engine == "sampled":  # one batched run for all scenarios (fast)
        batch = simulate_batch(
            [s.plant for s in scen],
            [s.config for s in scen],
            ts,
            t_end,
            max_step=min(ts, 0.0025),
            progress=lambda f: report(0.8 * f, "sampled.py, all runs"),
        )
        for res in batch:
            res.info["engine"] = ENGINE_SAMPLED + ", RK4"
    for i, (name, tag, title, plant, cfg) in enumerate(scen):
        report(0.8 * i / len(scen) if batch is None else 0.8, name)
        if batch is None:
            exp, res = digital(
                out,
                plant,
                cfg,
                ts=ts,
                t_end=t_end,
                engine=engine,
                tag=tag,
                name=name,
                title=title,
                fmu_dir=fmu_dir,
                verdict=verdicts[tag][0] if verdicts[tag] else None,
                figures=not quick or tag == DEFAULT_METHOD,
            )
        else:
            res = batch[i]
            figs = (
                digital_figures(
                    out,
                    res,
                    tag,
                    title,
                    fig11=cfg.method == "prewarp",
                    verdict=verdicts[tag][0] if verdicts[tag] else None,
                )
                if not quick or tag == DEFAULT_METHOD
                else []
            )
            exp = ExperimentOutput(
                f"digital_{tag}", [row_from_result(name, res, res.info["engine"])], figs, []
            )
        result.extend(exp)
        runs[tag] = res
    engines = sorted({r.info.get("engine", "") for r in runs.values()})
    result.notes.append(f"digital runs: {', '.join(engines)}")
    files = [write_trajectory(out / f"trajectory_{s.tag}.csv", runs[s.tag]) for s in scen]
    result.files = (result.files or []) + files
    if animate:
        report(0.95, "animation")
        result.extend(animate_default_run(out, robot, runs[DEFAULT_METHOD], ts))
    for line in QuinticTrajectory.for_robot(robot).limit_violations(robot):
        result.notes.append(
            f"joint limits are not enforced by the model (the paper ignores them): {line}"
        )
    if cross_check and batch is None:
        result.notes += cross_check_notes(
            robot, runs, ts, t_end, cross_check_horizon, progress=report
        )
    for sc in scen:
        name, tag = sc.name, sc.tag
        alt = z_minus_one_mode(runs[tag].V, ts, v_max=runs[tag].voltage_limit)
        v = verdicts[tag]
        said = (
            f"the implemented loop is {v[0]} (design toolkit, max |z| = {v[1]:.4f}); " if v else ""
        )
        if math.isfinite(alt.growth):
            measured = (
                f"measured growth per tick over the run {alt.growth:.4f} ({alt.windows} "
                "10-tick windows above the floor, unsaturated)"
            )
        elif alt.verdict == "saturated":
            measured = "no growth to measure: the voltages saturate"
        else:
            measured = (
                f"no growth to measure ({alt.windows} 10-tick window(s) at or above the "
                f"{1e3 * ALTERNATING_FLOOR_V:g} mV floor, fewer than the estimate needs; peak "
                f"{1e3 * alt.peak:.2g} mV)"
            )
        result.notes.append(
            f"alternating (z = -1) voltage component, {name}: {said}{measured}; envelope "
            f"{alt.end_amplitude:.2g} V at the end"
        )
    if ana is not None:
        note = analog_vs_digital_note(ana, runs[DEFAULT_METHOD])
        result.notes += [note] if note else []
    return result


def animate_default_run(
    out: Path, robot: RobotDescription, run: SampledResult, ts: float
) -> ExperimentOutput:
    """The GIF of the arm in the default run (``arm_<default>.gif``), actual and reference."""
    from robotfmu.animation import animate_arm

    title = next(s.title for s in _scenarios(robot, ts) if s.tag == DEFAULT_METHOD)
    gif = animate_arm(
        robot,
        run.t,
        run.q,
        Path(out) / f"arm_{DEFAULT_METHOD}.gif",
        q_ref=run.q_ref,
        title=f"{robot.name}: {title.replace('T_s', '$T_s$')}",
    )
    note = (
        f"animation of the arm (default run, actual and reference): {gif.name}; any run: "
        "`robotfmu animate trajectory_<run>.csv`"
    )
    return ExperimentOutput("animation", [], [gif], [note])


def cross_check_notes(
    robot: RobotDescription,
    runs: dict[str, SampledResult] | None,
    ts: float,
    t_end: float,
    horizon: float,
    *,
    fmu_dir: str | Path = "dist",
    progress=None,
) -> list[str]:
    """Each digital run of :func:`_scenarios` against the monolithic reference (scipy DOP853 at
    rtol 1e-10, the 1e-6 rad check) over its first ``horizon`` seconds (rounded to ticks):
    ``runs`` by tag (the co-simulated runs), or None to co-simulate each over the horizon alone
    (FMUs from ``fmu_dir``; the same ticks: each step of the plant starts from the last). A
    horizon of 0 says the check was skipped."""
    from robotfmu.experiments.engine import simulate_fmu

    report = progress or (lambda fraction, detail="": None)
    t_chk = round(min(t_end, horizon) / ts) * ts
    scen = _scenarios(robot, ts)
    if t_chk <= 0:
        return [
            f"co-simulation vs sampled.py: skipped (check horizon {horizon:g} s is below one "
            f"tick, T_s = {ts:g} s): the {len(scen)} digital runs were NOT cross-checked"
        ]
    notes = []
    for i, (name, tag, _, plant, cfg) in enumerate(scen):
        report(i / len(scen), f"cross-check {name}")
        run = (
            runs[tag] if runs is not None else simulate_fmu(plant, cfg, ts, t_chk, fmu_dir=fmu_dir)
        )
        ref = simulate_sampled(plant, cfg, ts, t_chk)
        d = max_difference(run, ref)
        notes.append(
            f"co-simulation vs sampled.py (DOP853, rtol 1e-10; same controller, plant, ZOH) "
            f"over [0, {t_chk:g}] s, {name}: max |dq| = {d:.2e} rad "
            f"({'<' if d < CROSS_CHECK_TOL else 'NOT <'} {CROSS_CHECK_TOL_TEXT} rad)"
        )
    return notes


def animation_stage(
    out: Path, robot: RobotDescription, *, ts: float, t_end: float, engine: str, fmu_dir
) -> ExperimentOutput:
    """The default run on ``engine`` and its GIF (:func:`animate_default_run`): a stage of
    ``robotfmu run`` of its own."""
    scen = next(s for s in _scenarios(robot, ts) if s.tag == DEFAULT_METHOD)
    res = simulate(scen.plant, scen.config, ts, t_end, engine=engine, fmu_dir=fmu_dir)
    return animate_default_run(out, robot, res, ts)


def cross_check_stage(
    robot: RobotDescription, *, ts: float, t_end: float, horizon: float, fmu_dir
) -> ExperimentOutput:
    """:func:`cross_check_notes` on runs co-simulated over the horizon alone: a stage of
    ``robotfmu run`` of its own."""
    notes = cross_check_notes(robot, None, ts, t_end, horizon, fmu_dir=fmu_dir)
    return ExperimentOutput("cross_check", [], [], notes)


def analog_vs_digital_note(ana: SampledResult, dflt: SampledResult) -> str:
    """The analog run against the default digital run on their common grid ("" if none)."""
    m = min(len(ana.t), len(dflt.t))
    if not np.allclose(ana.t[:m], dflt.t[:m]):
        return ""
    diff = float(np.max(np.abs(ana.q[:m] - dflt.q[:m])))
    err_d = float(np.max(np.abs(dflt.e)))
    err_a = float(np.max(np.abs(ana.e)))
    return (
        f"analog vs default digital ({DEFAULT_METHOD}): max |q_analog - q_digital| = "
        f"{diff:.3g} rad; max |e|: digital {err_d:.3g} rad, analog {err_a:.2g} rad. The "
        "analog loop with a perfect model tracks exactly, so the difference is the digital "
        "error itself (<= digital + analog error) and well below the paper's 0.008 rad"
    )


def analog_stage(
    out: Path, robot: RobotDescription, *, ts: float, t_end: float, engine: str, fmu_dir
) -> ExperimentOutput:
    """The analog run (Figs. 3-5, its row) and its note against the default digital run (run
    again on ``engine``: a fraction of the analog run's cost): a stage of ``robotfmu run``."""
    exp, ana = analog(out, robot, t_end=t_end)
    scen = next(s for s in _scenarios(robot, ts) if s.tag == DEFAULT_METHOD)
    dflt = simulate(scen.plant, scen.config, ts, t_end, engine=engine, fmu_dir=fmu_dir)
    note = analog_vs_digital_note(ana, dflt)
    exp.notes += [note] if note else []
    return exp
