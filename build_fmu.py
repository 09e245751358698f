#!/usr/bin/env python3
"""Build every FMU (plant, controller; FMI 2.0 and 3.0) from fmu_src/ into dist/.

    python build_fmu.py [--robot puma560] [--fmi-version {2,3,both}] [--out dist]
                        [--which {plant,controller,all}]

A thin entry over :mod:`robotfmu.builder` (same as ``robotfmu build``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

try:
    from robotfmu.builder import cli
except ModuleNotFoundError:  # not installed: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parent / "src"))
    from robotfmu.builder import cli


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="build_fmu.py")
    sub = parser.add_subparsers(dest="command")
    cli.add_parser(sub)
    args = parser.parse_args(["build", *(sys.argv[1:] if argv is None else argv)])
    try:
        return cli.run(args)
    except (ValueError, RuntimeError, FileNotFoundError) as exc:
        print(f"build_fmu.py: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
