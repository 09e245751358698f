"""``robotfmu animate``: its parser (argparse only) and handler, which imports the animation
(:mod:`robotfmu.animation`) when it runs."""

from __future__ import annotations

import argparse
from pathlib import Path

from robotfmu.commands import COMMANDS

__all__ = ["add_parser"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``animate`` on the ``robotfmu`` command's subparsers."""
    from robotfmu.cli_options import add_output_file

    p = subparsers.add_parser(
        "animate",
        help=COMMANDS["animate"].help,
        description="Read a result CSV (robotfmu run's trajectory_*.csv, robotfmu.master's "
        "Result.to_csv, fmpy's write_csv) and write an animated GIF of the arm following it: "
        "the frames' origins from the forward kinematics, the reference as a dashed ghost.",
    )
    p.add_argument("result", metavar="RESULT.csv", help="the result CSV")
    p.add_argument(
        "--robot",
        help="robot name or TOML path (default: the one RESULT.meta.json names, else puma560 "
        "with a warning)",
    )
    add_output_file(p, "FILE.gif", "RESULT.gif next to the CSV")
    p.add_argument(
        "--frames", type=int, default=60, help="frames kept, evenly in time (default 60)"
    )
    p.add_argument("--fps", type=float, help="frames per second (default: real time)")
    p.set_defaults(func=_run)
    return p


def _run(args: argparse.Namespace) -> int:
    from robotfmu.animation import animate_result
    from robotfmu.cli_options import output_file

    out = output_file(args, ".gif", Path(args.result).with_suffix(".gif"))
    path = animate_result(args.result, args.robot, out, max_frames=args.frames, fps=args.fps)
    print(path)
    return 0
