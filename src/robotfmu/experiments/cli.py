"""CLI of the experiments: ``robotfmu run`` (everything) and ``robotfmu experiment <name>``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from robotfmu.cli_options import add_deprecated
from robotfmu.commands import COMMANDS
from robotfmu.control import DEFAULTS, METHODS
from robotfmu.experiments.defaults import CHECK_HORIZON_S

__all__ = ["add_parser"]


def _common(p: argparse.ArgumentParser, t_end: float = 3.0) -> None:
    p.add_argument("--out", default="out", help="output folder (default: out)")
    p.add_argument("--robot", default="puma560", help="robot description name or TOML path")
    p.add_argument("--step-size", dest="ts", type=float, default=0.01,
                   help="sampling period T_s = the communication step [s] (0.01)")  # fmt: skip
    p.add_argument("--stop-time", dest="t_end", type=float, default=t_end,
                   help=f"horizon [s] ({t_end:g})")  # fmt: skip
    add_deprecated(p, "--ts", "--step-size", "ts", type=float)
    add_deprecated(p, "--t-end", "--stop-time", "t_end", type=float)
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress line inside the stages (shown on stderr only when it is a terminal)",
    )


def _engine(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--engine",
        choices=("auto", "fmu", "sampled"),
        default="fmu",
        help="fmu: build the FMUs if missing and co-simulate them (default; a build failure is "
        "an error); sampled: robotfmu.sampled only; auto: the FMUs if they build, else sampled",
    )
    p.add_argument("--fmu-dir", default="dist", help="where the FMUs are (built if missing)")


def _shown(path: str | Path) -> str:
    """``path`` relative to the working folder when it lies inside it."""
    rel = os.path.relpath(Path(path).resolve())
    return str(path) if rel.startswith("..") else rel


def _cmd_run(args) -> int:
    from robotfmu.experiments.runner import run_all

    verbose = args.verbose
    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs {args.jobs}: must be an integer >= 1")
    try:
        md, csv_path, total = run_all(
            args.out,
            args.robot,
            t_end=args.t_end,
            ts=args.ts,
            engine=args.engine,
            fmu_dir=args.fmu_dir,
            sweeps=not args.no_sweeps,
            quick=args.quick,
            check_horizon=args.check_horizon,
            jobs=args.jobs,
            log=print if verbose else (lambda line: None),
            progress=False if args.quiet else None,
            command=getattr(args, "command_line", None),
        )
    except KeyboardInterrupt:
        print(f"\ninterrupted: nothing written to {_shown(args.out)}", file=sys.stderr)
        return 130
    failed = [n for n in total.notes if "NOT <" in n or "NOT cross-checked" in n]
    for note in total.notes if verbose else failed:
        print(f"  {note}")
    checks = [n for n in total.notes if n.startswith("co-simulation vs sampled.py")]
    if not verbose and checks and not failed:
        print(f"cross-check vs sampled.py: {len(checks)} runs within 1e-6 rad")
    print(f"results: {_shown(md)}, {_shown(csv_path)} ({len(total.rows)} rows)")
    more = "" if verbose else f"; {len(total.notes)} notes in results.md (--verbose prints them)"
    print(f"figures: {len(total.figures)} in {_shown(args.out)}{more}")
    return 1 if failed and any("NOT <" in n for n in failed) else 0


def _load(args):
    from robotfmu.description import load_robot

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    return out, load_robot(args.robot)


def _report(exp, out: Path, stem: str, robot, args, reference: str) -> int:
    from robotfmu.experiments.results import preamble, write_results_table

    for note in exp.notes:
        print(f"  {note}")
    for f in exp.figures + (exp.files or []):
        print(f"wrote {f}")
    if exp.rows:
        text = preamble(
            robot,
            command=getattr(args, "command_line", f"robotfmu experiment {args.experiment}"),
            ts=None if args.experiment == "analog" else args.ts,
            reference=reference,
        )
        md, csv_path = write_results_table(
            exp.rows,
            out,
            stem,
            f"robotfmu experiment {args.experiment}",
            notes=exp.notes,
            figures=exp.figures,
            preamble=text,
        )
        print(f"results table: {md} and {csv_path}")
    return 0


def _cmd_experiment(args) -> int:
    from robotfmu.control import ControllerConfig
    from robotfmu.experiments import paper, sweeps
    from robotfmu.experiments.design_figures import design_figures
    from robotfmu.experiments.results import scenario_reference
    from robotfmu.progress import Progress

    out, robot = _load(args)
    name = args.experiment
    reference = scenario_reference(robot, t_end=args.t_end)
    report = Progress(f"experiment {name}", enabled=False if args.quiet else None)
    with report:
        if name == "analog":
            exp, _ = paper.analog(out, robot, t_end=args.t_end)
        elif name == "digital":
            plant = robot.replace(back_emf_constant=0.0) if args.kb0 else robot
            cfg = ControllerConfig(
                method=args.method, prewarp_omega=args.prewarp_omega, delay=args.delay
            )
            tag = args.method + ("_kb0" if args.kb0 else "")
            exp, _ = paper.digital(
                out,
                plant,
                cfg,
                ts=args.ts,
                t_end=args.t_end,
                engine=args.engine,
                tag=tag,
                fmu_dir=args.fmu_dir,
            )
        elif name == "paper":
            exp = paper.paper_scenario(
                out,
                robot,
                ts=args.ts,
                t_end=args.t_end,
                engine=args.engine,
                fmu_dir=args.fmu_dir,
                progress=report,
            )
        elif name == "backemf":
            exp = sweeps.backemf_sweep(out, robot, ts=args.ts, t_end=args.t_end, progress=report)
        elif name == "ts-sweep":
            exp = sweeps.ts_sweep(out, robot, t_end=args.t_end, progress=report)
        elif name == "pid-speed":
            exp = sweeps.pid_speed(out, robot, ts=args.ts, progress=report)
            reference = scenario_reference(robot, durations="4, 2, 1 and 0.5 s")
        elif name == "design-figures":
            exp = design_figures(out, robot, ts=args.ts)
        else:  # argparse restricts the choices
            raise ValueError(f"unknown experiment {name!r}")
    delayed = name == "digital" and args.delay  # its own table: never over an undelayed one
    stem = f"results_{name}" + (f"_delay{args.delay}" if delayed else "")
    return _report(exp, out, stem, robot, args, reference)


EXPERIMENTS = {
    "analog": "continuous-time design (Figs. 3-5), scipy",
    "digital": "one digital run (Figs. 7-10, 11 for prewarp) on the FMUs or sampled.py",
    "paper": "the paper's scenario: analog + Tustin, prewarp, default, Tustin with Kb = 0",
    "backemf": "max error and peak voltage per discretization vs Kb scale (sampled.py)",
    "ts-sweep": "max error vs T_s from 1 to 20 ms per discretization (sampled.py)",
    "pid-speed": "PID baseline vs feedback linearization at durations 4, 2, 1, 0.5 s",
    "design-figures": "Fig. 6 (Bode) and Fig. 13 (z-plane) from the design toolkit",
}


def add_parser(subparsers) -> None:
    """Register ``run`` and ``experiment`` on the ``robotfmu`` command's subparsers."""
    run = subparsers.add_parser(
        "run",
        help=COMMANDS["run"].help,
        description="Build the FMUs if missing, run the paper's scenario on them (or on "
        "sampled.py if they cannot be built), the design figures and the sweeps; write PNG "
        "figures and results.md / results.csv into --out.",
    )
    _common(run)
    _engine(run)
    run.add_argument("--no-sweeps", action="store_true", help="skip the three sweeps")
    run.add_argument(
        "--quick",
        action="store_true",
        help="a quick look: the five digital runs on the FMUs, their table rows and the default "
        "run's Figs. 7-10; leaves out the analog run (Figs. 3-5, its row), the other runs' "
        "figures, the GIF, the cross-check, the design figures and the sweeps",
    )
    run.add_argument(
        "--check-horizon",
        type=float,
        default=CHECK_HORIZON_S,
        help="seconds of each co-simulated run checked against sampled.py at rtol 1e-10 "
        f"({CHECK_HORIZON_S:g}; 0: skipped)",
    )
    run.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="worker processes for the independent stages (default: one per core; 1: one "
        "after another)",
    )
    run.add_argument(
        "--verbose", action="store_true", help="print each stage's time and every note"
    )
    run.set_defaults(func=_cmd_run)

    exp = subparsers.add_parser(
        "experiment",
        help=COMMANDS["experiment"].help,
        description="Run one experiment: " + "; ".join(f"{k}: {v}" for k, v in EXPERIMENTS.items()),
    )
    exp.add_argument("experiment", choices=sorted(EXPERIMENTS), help="which experiment")
    _common(exp)
    _engine(exp)
    exp.add_argument(
        "--method",
        choices=METHODS,
        default=DEFAULTS["method"],
        help=f"discretization for 'digital' ({DEFAULTS['method']})",
    )
    exp.add_argument(
        "--prewarp-omega",
        type=float,
        default=DEFAULTS["prewarp_omega"],
        help=f"[rad/s] ({DEFAULTS['prewarp_omega']:g})",
    )
    exp.add_argument(
        "--delay", type=int, choices=(0, 1), default=DEFAULTS["delay"], help="samples (0)"
    )
    exp.add_argument("--kb0", action="store_true", help="'digital' on the Kb = 0 plant")
    exp.set_defaults(func=_cmd_experiment)
