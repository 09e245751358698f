"""``robotfmu study NAME | PATH.toml | --list``: run a robustness study on Dask."""

from __future__ import annotations

import sys

from robotfmu.commands import COMMANDS

__all__ = ["add_parser"]


def add_parser(sub) -> None:
    p = sub.add_parser(
        "study",
        help=COMMANDS["study"].help,
        description="Run a study: the plant and controller FMUs co-simulated over a grid or a "
        "Monte-Carlo sample of what is uncertain (payload, model mismatch, friction, T_s, "
        "delay, encoder, ...), on a Dask LocalCluster or an existing cluster. Writes runs.csv "
        "(one row per run), spec.toml, summary.md and figures into --out; a rerun into the "
        "same --out skips the runs already there.",
    )
    p.add_argument("study", nargs="?", help="a shipped study's name or the path of a .toml spec")
    p.add_argument("--list", action="store_true", help="list the shipped studies and exit")
    p.add_argument(
        "--limit",
        type=int,
        default=None,
        help="run only the first N grid runs (to try a spec; the [margin] search is skipped)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="LocalCluster worker processes, one thread each (default: one per core)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="use an existing Dask cluster, e.g. tcp://host:8786 (dask-scheduler / "
        "dask-worker); the workers need robotfmu installed",
    )
    p.add_argument("--out", default=None, help="output folder (default: out/study_<name>)")
    p.add_argument("--fmu-dir", default="dist", help="where the FMUs are (built if missing)")
    p.add_argument(
        "--batch", type=int, default=None, help="runs per Dask task (default: automatic)"
    )
    p.add_argument("--no-figures", action="store_true", help="write the table only")
    p.add_argument(
        "--no-margin",
        action="store_true",
        help="skip the spec's [margin] search (margin.csv); it runs after the grid unless "
        "--limit is given, and resumes like the grid",
    )
    p.set_defaults(func=_cmd_study)


def _cmd_study(args) -> int:
    from robotfmu.study.spec import list_studies, load_study

    if args.list:
        for name in list_studies():
            spec = load_study(name)
            print(f"{name:<22} {spec.n_runs:>6} runs  {spec.title}")
        return 0
    if not args.study:
        raise ValueError("give a study name or a .toml path (robotfmu study --list shows them)")
    if args.workers is not None and args.scheduler:
        raise ValueError("--workers and --scheduler exclude each other")
    for opt in ("limit", "workers", "batch"):
        v = getattr(args, opt)
        if v is not None and v < 1:
            raise ValueError(f"--{opt} {v}: must be >= 1")
    spec = load_study(args.study)
    out = args.out or f"out/study_{spec.name}"
    from robotfmu.study.runner import run_study

    client = None
    if args.scheduler:  # a bad address stops here: nothing printed, nothing written
        from robotfmu.study.scheduler import connect_scheduler

        client = connect_scheduler(args.scheduler)
    n = spec.n_runs if args.limit is None else min(args.limit, spec.n_runs)
    search = spec.margin is not None and not args.no_margin and args.limit is None
    what = f" and a margin search of {spec.margin.factor}" if search else ""
    print(f"study {spec.name}: {n} of {spec.n_runs} runs{what} -> {out}", file=sys.stderr)
    try:
        res = run_study(
            spec,
            out,
            limit=args.limit,
            workers=args.workers,
            client=client,
            fmu_dir=args.fmu_dir,
            batch_size=args.batch,
            figures=not args.no_figures,
            margin=not args.no_margin,
        )
    except KeyboardInterrupt:
        print(
            f"\ninterrupted: the table in {out} holds every run finished so far; run the same "
            "command again to resume",
            file=sys.stderr,
        )
        return 130
    finally:
        if client is not None:
            client.close()
    from robotfmu.study.summary import session_line

    print(f"table: {res.table} ({res.done} runs, {res.failed} failed; {session_line(res)})")
    if res.margin is not None:
        mr = res.margin
        print(f"margin: {mr.new} runs in {mr.rounds} rounds, {mr.failed} failed, "
              f"{mr.elapsed_s:.1f} s -> {res.out / 'margin.csv'}")  # fmt: skip
    if res.summary:
        print(f"summary: {res.summary}")
    for f in res.figures:
        print(f"figure: {f}")
    return 0
