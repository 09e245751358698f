"""``robotfmu run``: every experiment of the paper in one go, into one output folder."""

from __future__ import annotations

import math
import os
import shutil
import tempfile
import time
from pathlib import Path

from robotfmu.closed_loop import ensure_fmus, fmu_status
from robotfmu.description import RobotDescription, load_robot
from robotfmu.experiments.defaults import CHECK_HORIZON_S
from robotfmu.experiments.engine import BACKENDS
from robotfmu.experiments.results import (
    ExperimentOutput,
    preamble,
    scenario_reference,
    write_results_table,
)
from robotfmu.experiments.stages import Stage, default_jobs, run_stages
from robotfmu.validators import check_times

__all__ = ["run_all", "plan_stages"]

#: the back-EMF sweep's Kb scales in `robotfmu run`
BACKEMF_SCALES = (0.0, 0.1, 0.2, 0.35, 0.5, 0.75, 1.0)


def plan_stages(
    out: Path,
    robot: RobotDescription,
    *,
    t_end: float,
    ts: float,
    engine: str,
    fmu_dir: str | Path,
    sweeps: bool,
    quick: bool,
    design: bool,
    check_horizon: float,
) -> list[Stage]:
    """The stages of the main job on ``engine`` ("fmu" or "sampled"), each writing into ``out``.
    ``quick``: the five digital runs (table rows, the default run's Figs. 7-10) only."""
    from robotfmu.experiments import paper
    from robotfmu.experiments import sweeps as sw
    from robotfmu.experiments.design_figures import design_figures

    common = {"robot": robot, "fmu_dir": fmu_dir}
    scenario = {**common, "ts": ts, "t_end": t_end, "engine": engine}
    stages = [
        Stage(
            f"paper scenario (Figs. {'7-10' if quick else '3-5, 7-11'}; engine {engine})",
            paper.paper_scenario,
            {
                **scenario,
                "out": out,
                "cross_check": False,
                "animate": False,
                "quick": quick,
                "analog_run": False,
            },  # fmt: skip
            weight=3.0,
        )
    ]
    if quick:
        return stages
    stages.insert(
        0, Stage("analog run (Figs. 3-5)", paper.analog_stage, {**scenario, "out": out}, 3.0)
    )
    stages.append(Stage("animation", paper.animation_stage, {**scenario, "out": out}, weight=2.0))
    if engine == "fmu":
        stages.append(
            Stage(
                "cross-check vs sampled.py",
                paper.cross_check_stage,
                {**common, "ts": ts, "t_end": t_end, "horizon": check_horizon},
                weight=2.0,
            )
        )
    if design:
        stages.insert(
            0,
            Stage(
                "design figures (Figs. 6, 13)",
                design_figures,
                {"out": out, "robot": robot, "ts": ts},
            ),
        )
    if sweeps:
        on = {**common, "out": out, "engine": engine}
        stages += [
            Stage(
                "back-EMF sweep",
                sw.backemf_sweep,
                {**on, "scales": BACKEMF_SCALES, "ts": ts, "t_end": t_end},
                1.5,
            ),
            Stage("PID baseline at rising speeds", sw.pid_speed, {**on, "ts": ts}, 1.0),
            Stage("max error vs T_s", sw.ts_sweep, {**on, "t_end": 3.0}, 2.0),
        ]
    return stages


PAPER = ("paper",)  # the name of paper_scenario's output without the analog run


def _merged(outputs: list[ExperimentOutput], notes: list[str]) -> ExperimentOutput:
    """The stages' outputs as one, in the order of a serial run: the analog row and figures
    before the digital ones and its note last, the animation after the engine line, the
    cross-checks before the z = -1 notes."""
    by_name = {o.name: o for o in outputs}
    total = ExperimentOutput("all", [], [], notes)
    analog = by_name.get("analog")
    for o in outputs:
        if o.name in ("animation", "cross_check", "analog"):
            continue
        if o.name == "paper" and analog is not None:  # its row and figures first, note last
            o.rows[0:0], o.figures[0:0] = analog.rows, analog.figures
            o.notes += analog.notes
        if o.name in PAPER and "animation" in by_name:  # the paper scenario's output
            o.notes[1:1] = by_name["animation"].notes
            o.figures += by_name["animation"].figures
        if o.name in PAPER and "cross_check" in by_name:
            at = next(
                (i for i, x in enumerate(o.notes) if x.startswith("alternating (z = -1)")),
                len(o.notes),
            )
            o.notes[at:at] = by_name["cross_check"].notes
        total.extend(o)
    return total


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
    check_horizon: float = CHECK_HORIZON_S,
    jobs: int | None = None,
    log=print,
    progress: bool | None = None,
    command: str | None = None,
) -> tuple[Path, Path, ExperimentOutput]:
    """Build the FMUs if missing (engine "auto"/"fmu"; both at once), then run the stages of
    :func:`plan_stages` -- the paper's scenario, the GIF of the arm, the cross-check against
    sampled.py over the first ``check_horizon`` seconds [s] (0: skipped, and said so), the
    design figures and (``sweeps``) the back-EMF, T_s and PID-speed sweeps, all on the same
    engine -- in ``jobs`` worker processes (None: one per core; 1: one after another here).
    Files go to a staging folder beside ``out`` and move into ``out`` only when every stage is
    done: an error or Ctrl-C leaves ``out`` as it was. ``quick``: see :func:`plan_stages`.
    ``log(line)``: the stage times. ``progress``: one line for all stages on stderr (None: only
    if stderr is a terminal). ``command``: how the table says it was made. Returns the table
    paths and everything collected."""
    from robotfmu.progress import Progress

    check_times(ts, t_end)
    if not (math.isfinite(check_horizon) and check_horizon >= 0):
        raise ValueError(f"check_horizon = {check_horizon!r} s: must be a finite number >= 0")
    if engine not in BACKENDS:
        raise ValueError(f"engine = {engine!r}: choose one of {BACKENDS}")
    jobs = default_jobs() if jobs is None else jobs
    robot = load_robot(robot) if isinstance(robot, str) else robot
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out}: is a file, not a directory")
    notes: list[str] = []
    if engine in ("auto", "fmu"):
        ok, why = fmu_status()
        if ok:
            try:
                t0 = time.perf_counter()
                with Progress("FMUs", enabled=progress) as report:
                    ensure_fmus(robot, fmu_dir, "3.0", progress=report)
                log(f"FMUs ready in {fmu_dir} ({time.perf_counter() - t0:.1f} s)")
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
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        stages = plan_stages(
            staging,
            robot,
            t_end=t_end,
            ts=ts,
            engine=engine,
            fmu_dir=fmu_dir,
            sweeps=sweeps,
            quick=quick,
            design=design,
            check_horizon=check_horizon,
        )
        t0 = time.perf_counter()
        with Progress("  stages", enabled=progress) as report:
            outputs = run_stages(
                stages,
                jobs=jobs,
                progress=report,
                on_done=lambda st, dt: log(f"  {st.title}: {dt:.1f} s"),
            )
        log(
            f"{len(stages)} stages on {min(jobs, len(stages))} process(es): "
            f"{time.perf_counter() - t0:.1f} s"
        )
        total = _merged(outputs, notes)
        out.mkdir(parents=True, exist_ok=True)
        for f in staging.iterdir():
            os.replace(f, out / f.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    total.figures = [out / Path(f).name for f in total.figures]
    total.files = [out / Path(f).name for f in total.files or []]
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
