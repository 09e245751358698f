"""The ``robotfmu`` command: ``robotfmu <subcommand> --help`` for each.

Subcommands are registered by the modules that implement them (one ``add_parser`` function
each, :data:`robotfmu.commands.COMMANDS`), so this file only wires them together; it imports
only the module of the command given, the others are listed by name and help line.
"""

from __future__ import annotations

import argparse
import importlib
import math
import shlex
import sys
import warnings
from pathlib import Path

from robotfmu.commands import COMMANDS


def build_parser(command: str | None = "") -> argparse.ArgumentParser:
    """The parser with every subcommand in full (``command=""``), or with only ``command`` in
    full and the others as their name and help line (``command`` None or unknown: none)."""
    parser = argparse.ArgumentParser(
        prog="robotfmu",
        description="Discrete feedback-linearization control of an electrically driven robot arm "
        "as FMI components: design, build the FMUs, co-simulate the paper's experiments.",
    )
    from robotfmu import __version__

    parser.add_argument("--version", action="version", version=f"robotfmu {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    wanted = COMMANDS[command].module if command in COMMANDS else None
    for name, (module_name, help_line) in COMMANDS.items():
        if name in sub.choices:
            continue  # registered by the module of an earlier command
        if command != "" and module_name != wanted:
            sub.add_parser(name, help=help_line, add_help=False)
            continue
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue  # that part of the package is not there (yet)
            raise
        module.add_parser(sub)
    return parser


#: numeric options and their rule, checked before any command runs: the same mistake is
#: worded the same way in every command, naming the option (attribute: option, rule, unit)
_OPTION_RULES: dict[str, tuple[str, str, str]] = {
    "ts": ("--step-size", "> 0", "s"),  # the experiments' T_s (old spelling --ts)
    "t_end": ("--stop-time", "> 0", "s"),  # the experiments' horizon (old spelling --t-end)
    "step_size": ("--step-size", "> 0", "s"),
    "stop_time": ("--stop-time", "> 0", "s"),
    "check_horizon": ("--check-horizon", ">= 0", "s"),
    "prewarp_omega": ("--prewarp-omega", "> 0", "rad/s"),
    "kp": ("--kp", "> 0", "1/s^2"),
    "kd": ("--kd", "> 0", "1/s"),
    "q_pos": ("--q-pos", ">= 0", ""),
    "q_vel": ("--q-vel", ">= 0", ""),
    "r": ("--r", "> 0", ""),
    "poses": ("--poses", ">= 0", ""),
    "frames": ("--frames", ">= 2", ""),
    "fps": ("--fps", "> 0", ""),
}
#: experiments that tick at k T_s up to --t-end (the others do not use both)
_TICKING = {"run", "digital", "paper", "backemf"}


def check_options(args: argparse.Namespace) -> None:
    """ValueError naming the option for a number that breaks its rule (:data:`_OPTION_RULES`),
    and for a --t-end that is not a multiple of --ts where the command ticks at k T_s."""
    for attr, (opt, rule, unit) in _OPTION_RULES.items():
        x = getattr(args, attr, None)
        if x is None:
            continue
        op, bound = rule.split()
        ok = math.isfinite(x) and (x > float(bound) if op == ">" else x >= float(bound))
        if not ok:
            kind = "an integer" if isinstance(x, int) else "a finite number"
            raise ValueError(f"{opt} {x!r}: must be {kind} {rule}" + (f" [{unit}]" if unit else ""))
    which = getattr(args, "experiment", args.command)
    ts, t_end = getattr(args, "ts", None), getattr(args, "t_end", None)
    if which in _TICKING and ts is not None and t_end is not None:
        m = round(t_end / ts)
        if m < 1 or abs(m * ts - t_end) > 1e-9 * max(1.0, t_end):
            raise ValueError(
                f"--stop-time {t_end!r} is not an integer multiple of --step-size {ts!r} "
                f"(t_end / T_s = {t_end / ts:.6g}): the runs tick at t_k = k T_s; give "
                "--stop-time = m * --step-size"
            )


def _new_dirs(args: argparse.Namespace) -> list[Path]:
    """The output folders a command may create that do not exist yet (deepest first)."""
    made: list[Path] = []
    for attr in ("out", "output_file", "fmu_dir"):
        value = getattr(args, attr, None)
        if not value:
            continue
        p = Path(value)
        if attr == "output_file" or p.suffix in (".ssp", ".gif", ".fmu", ".toml"):  # a file
            p = p.parent
        while not p.exists() and p != p.parent:
            made.append(p)
            p = p.parent
    return made


def _remove_if_empty(dirs: list[Path]) -> None:
    for d in dirs:  # deepest first
        try:
            d.rmdir()  # only if empty
        except OSError:
            pass


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # the top-level parser has no option with a value: the first other word is the command
    parser = build_parser(next((a for a in argv if not a.startswith("-")), None))
    args = parser.parse_args(argv)
    args.command_line = " ".join(["robotfmu", *(shlex.quote(a) for a in argv)])
    prefix = f"robotfmu {args.command}"
    new_dirs = _new_dirs(args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        try:
            check_options(args)
            rc = int(args.func(args) or 0)
        except (ValueError, RuntimeError, OSError) as exc:
            _print_warnings(prefix, caught)
            print(f"{prefix}: error: {_message(exc)}", file=sys.stderr)
            _remove_if_empty(new_dirs)  # a failed command leaves no empty --out folder behind
            return 2
    _print_warnings(prefix, caught)
    return rc


def _print_warnings(prefix: str, caught) -> None:
    """Warnings as one line each, ``robotfmu <command>: warning: ...`` (no file/line noise)."""
    seen = set()
    for w in caught:
        text = str(w.message)
        if text not in seen:
            seen.add(text)
            print(f"{prefix}: warning: {text}", file=sys.stderr)
    caught.clear()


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
