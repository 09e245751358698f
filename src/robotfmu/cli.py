"""The ``robotfmu`` command: ``robotfmu <subcommand> --help`` for each.

Subcommands are registered by the modules that implement them (one ``add_parser`` function
each), so this file only wires them together.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# (module, function that adds the subcommand's parser to the subparsers object)
_SUBCOMMANDS = (
    ("robotfmu.design.cli", "add_parser"),
    ("robotfmu.builder.cli", "add_parser"),
    ("robotfmu.experiments.cli", "add_parser"),
    ("robotfmu.ssp", "add_parser"),
    ("robotfmu.urdf", "add_parser"),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="robotfmu",
        description="Discrete feedback-linearization control of an electrically driven robot arm "
        "as FMI components: design, build the FMUs, co-simulate the paper's experiments.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module_name, func in _SUBCOMMANDS:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue  # that part of the package is not there (yet)
            raise
        getattr(module, func)(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, RuntimeError, OSError) as exc:
        print(f"robotfmu {args.command}: error: {_message(exc)}", file=sys.stderr)
        return 2


def _message(exc: BaseException) -> str:
    """The error line: for an OS error on a path, the path, the reason and (for a file in the
    way of a directory) what to do."""
    if not isinstance(exc, OSError) or exc.filename is None or exc.strerror is None:
        return str(exc)
    msg = f"{exc.filename}: {exc.strerror}"
    if isinstance(exc, FileExistsError | NotADirectoryError):
        msg += " (a file is where a directory is needed: give another output path)"
    elif isinstance(exc, IsADirectoryError):
        msg += " (a directory is where a file is needed)"
    return msg


if __name__ == "__main__":
    raise SystemExit(main())
