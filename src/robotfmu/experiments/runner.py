"""``robotfmu run``: every experiment of the paper in one go, into one output folder."""

from __future__ import annotations

import math
import time
from pathlib import Path

from robotfmu.closed_loop import ensure_fmus, fmu_status
from robotfmu.description import RobotDescription, load_robot
from robotfmu.experiments.engine import BACKENDS
from robotfmu.experiments.results import (
    ExperimentOutput,
    preamble,
    scenario_reference,
    write_results_table,
)
from robotfmu.validators import check_times

__all__ = ["run_all"]

QUICK_TS_MS = (1, 2, 5, 10, 20)


def run_all(
    out: str | Path = "out",
    robot: RobotDescription | str = "puma560",
    *,
    t_end: float = 3.0,
    ts: float = 0.01,
    engine: str = "auto",
    fmu_dir: str | Path = "dist",
    sweeps: bool = True,
    quick: bool = False,
    design: bool = True,
    check_horizon: float = 1.0,
    log=print,
    progress: bool | None = None,
    command: str | None = None,
) -> tuple[Path, Path, ExperimentOutput]:
    """Build the FMUs if missing (engine "auto"/"fmu"), run the paper's scenario, the design
    figures and (``sweeps``) the back-EMF, T_s and PID-speed sweeps; write PNGs, the GIF of the
    arm and ``results.md``/``results.csv`` into ``out``. ``quick``: fewer sweep points;
    ``check_horizon`` [s]: how much of each co-simulated run is checked against sampled.py at
    rtol 1e-10 (the slow part of a run: its cost grows with the horizon). ``progress``: a
    progress line inside each stage on stderr (None: only if stderr is a terminal).
    ``command``: how the table says it was made. Returns the table paths and everything
    collected."""
    from robotfmu.experiments import paper
    from robotfmu.experiments import sweeps as sw
    from robotfmu.experiments.design_figures import design_figures
    from robotfmu.progress import Progress

    check_times(ts, t_end)
    if not (math.isfinite(check_horizon) and check_horizon >= 0):
        raise ValueError(f"check_horizon = {check_horizon!r} s: must be a finite number >= 0")
    if engine not in BACKENDS:
        raise ValueError(f"engine = {engine!r}: choose one of {BACKENDS}")
    robot = load_robot(robot) if isinstance(robot, str) else robot
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    notes: list[str] = []
    if engine in ("auto", "fmu"):
        ok, why = fmu_status()
        if ok:
            try:
                with Progress("FMUs", enabled=progress) as report:
                    ensure_fmus(robot, fmu_dir, "3.0", progress=report)
                engine = "fmu"
            except Exception as exc:  # build failure: fall back if allowed, say so
                if engine == "fmu":
                    raise
                why = f"FMU build failed ({exc})"
                ok = False
        if not ok:
            if engine == "fmu":
                raise RuntimeError(why)
            notes.append(f"{why}: the paper's scenario ran on sampled.py instead")
            log(f"note: {why}; using sampled.py")
            engine = "sampled"
    total = ExperimentOutput("all", [], [], notes)
    steps = []
    if design:
        steps.append(
            ("design figures (Figs. 6, 13)", lambda report: design_figures(out, robot, ts=ts))
        )
    steps.append(
        (
            f"paper scenario (Figs. 3-5, 7-11; engine {engine})",
            lambda report: paper.paper_scenario(
                out,
                robot,
                ts=ts,
                t_end=t_end,
                engine=engine,
                fmu_dir=fmu_dir,
                cross_check_horizon=check_horizon,
                progress=report,
            ),
        )
    )
    if sweeps:
        scales = (0.0, 0.25, 0.5, 0.75, 1.0) if quick else (0.0, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0)
        steps += [
            (
                "back-EMF sweep",
                lambda report: sw.backemf_sweep(
                    out, robot, scales=scales, ts=ts, t_end=t_end, progress=report
                ),
            ),
            (
                "PID baseline at rising speeds",
                lambda report: sw.pid_speed(out, robot, ts=ts, progress=report),
            ),
            (
                "max error vs T_s",
                lambda report: sw.ts_sweep(
                    out,
                    robot,
                    t_end=t_end if quick else 3.0,
                    progress=report,
                    **({"ts_ms": QUICK_TS_MS} if quick else {}),
                ),
            ),
        ]
    for title, step in steps:
        t0 = time.perf_counter()
        log(f"running {title} ...")
        with Progress(f"  {title}", enabled=progress) as report:
            total.extend(step(report))
        log(f"  done in {time.perf_counter() - t0:.1f} s")
    text = preamble(
        robot,
        command=command
        or (
            "robotfmu run"
            + ("" if robot.name == "puma560" else f" --robot {robot.name}")
            + f" --out {out}"
        ),
        ts=ts,
        reference=scenario_reference(robot, t_end=t_end),
    )
    md, csv_path = write_results_table(
        total.rows,
        out,
        "results",
        "robotfmu results: the paper's experiments",
        notes=total.notes,
        figures=total.figures,
        preamble=text,
    )
    return md, csv_path, total
