#!/usr/bin/env python3
"""Build every FMU (plant, controller: FMI 2.0 and 3.0; the FMI 3.0 controller without the
clock) from fmu_src/ into dist/.

    python build_fmu.py [--robot puma560] [--fmi-version {2,3,both}] [--out dist]
                        [--which KIND|all] [--quiet]
                        [--platforms {host,all,x86_64-linux,x86_64-windows,aarch64-linux,...}]

A thin entry over :mod:`robotfmu.builder` (the same as ``robotfmu build``); the kinds are
:data:`robotfmu.builder.kinds.REGISTRY`.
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
    parser = cli.configure(
        argparse.ArgumentParser(prog="build_fmu.py", description=cli.DESCRIPTION)
    )
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return cli.run(args)
    except (ValueError, RuntimeError, OSError) as exc:
        from robotfmu.cli import _message  # the same wording as `robotfmu build`

        print(f"build_fmu.py: error: {_message(exc)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
