"""``robotfmu animate``: its parser (argparse only) and handler, which imports the animation
(:mod:`robotfmu.animation`) when it runs."""

from __future__ import annotations

import argparse

from robotfmu.commands import COMMANDS

__all__ = ["add_parser"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``animate`` on the ``robotfmu`` command's subparsers."""
    p = subparsers.add_parser(
        "animate",
        help=COMMANDS["animate"].help,
        description="Read a result CSV (robotfmu run's trajectory_*.csv, robotfmu.master's "
        "Result.to_csv, fmpy's write_csv) and write an animated GIF of the arm following it: "
        "the frames' origins from the forward kinematics, the reference as a dashed ghost.",
    )
    p.add_argument("result", metavar="RESULT.csv", help="the result CSV")
    p.add_argument("--robot", default="puma560", help="robot name or TOML path (default puma560)")
    p.add_argument("--out", help="output GIF (default: RESULT.gif next to the CSV)")
    p.add_argument(
        "--frames", type=int, default=60, help="frames kept, evenly in time (default 60)"
    )
    p.add_argument("--fps", type=float, help="frames per second (default: real time)")
    p.set_defaults(func=_run)
    return p


def _run(args: argparse.Namespace) -> int:
    from robotfmu.animation import animate_result

    path = animate_result(args.result, args.robot, args.out, max_frames=args.frames, fps=args.fps)
    print(path)
    return 0
