"""The ``robotfmu`` commands' shared option vocabulary, written once (fmpy's spellings):

- ``--out DIR``: always a folder;
- ``--output-file FILE``: the one file a command writes (``export-ssp``, ``animate``,
  ``import-urdf``, ``simulate``);
- ``--stop-time`` [s]: the end of a simulation; ``--step-size`` [s]: the communication step,
  which is the controller's sampling period T_s in every run of this project.

Old spellings (``--t-end``, ``--ts``, ``--out FILE``) are accepted with a one-line deprecation
note on stderr.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["add_deprecated", "add_output_file", "output_file", "refuse_foreign_file"]


class _Deprecated(argparse.Action):
    """An old spelling: stores into the new option's ``dest`` and prints one note."""

    def __init__(self, option_strings, dest, new: str = "", **kw):
        self.new = new
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        print(
            f"{parser.prog}: note: {option_string} is deprecated, use {self.new}",
            file=sys.stderr,
        )
        setattr(namespace, self.dest, values)


def add_deprecated(p: argparse.ArgumentParser, old: str, new: str, dest: str, **kw) -> None:
    """Accept ``old`` as a hidden, deprecated spelling of ``new`` (same ``dest``)."""
    p.add_argument(old, dest=dest, action=_Deprecated, new=new, help=argparse.SUPPRESS, **kw)


def add_output_file(p: argparse.ArgumentParser, metavar: str, default: str) -> None:
    """``--out DIR`` (a folder, as in every command) and ``--output-file FILE``; ``--out FILE``
    (a value ending in the file's suffix) is the old spelling of ``--output-file``."""
    p.add_argument("--out", metavar="DIR", help=f"output folder (the file: {default})")
    p.add_argument("--output-file", metavar=metavar, help=f"output file (default: {default})")


def output_file(args: argparse.Namespace, suffix: str, default: Path) -> Path:
    """The file to write: ``--output-file``; else ``--out DIR``/default's name (``--out`` with
    the file's ``suffix`` is the old spelling: a note); else ``default``."""
    if args.output_file:
        return Path(args.output_file)
    if args.out:
        out = Path(args.out)
        if out.suffix == suffix:
            print(
                f"robotfmu {args.command}: note: --out {args.out} is deprecated for a file "
                f"(--out is a folder in every command), use --output-file {args.out}",
                file=sys.stderr,
            )
            return out
        return out / default.name
    return default


def refuse_foreign_file(path: Path, is_ours, what: str) -> bool:
    """ValueError if ``path`` exists and is not a ``what`` (``is_ours(path)`` False): it is
    never overwritten. True if an earlier output is there (to be replaced)."""
    if path.is_dir() or not path.exists():  # a folder: the writer's own error names it
        return False
    if not is_ours(path):
        raise ValueError(
            f"{path} exists and is not {what}: not overwritten (remove it or give another "
            "--output-file)"
        )
    return True
