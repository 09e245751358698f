"""``robotfmu build`` (and ``python build_fmu.py``): build the FMUs into dist/."""

from __future__ import annotations

import argparse

from robotfmu.commands import COMMANDS

from .kinds import KINDS, REGISTRY
from .platforms import PLATFORM_NAMES

__all__ = ["add_parser", "configure", "run", "DESCRIPTION"]

_VERSIONS = {"2": ("2.0",), "3": ("3.0",), "both": ("2.0", "3.0")}
_WHICH = {**{k: (k,) for k in KINDS}, "all": KINDS}
DESCRIPTION = (
    "Generate modelDescription.xml and the C value-reference header from the robot "
    "description, compile with gcc against fmpy's FMI headers and zip .fmu files named "
    "<robot>_<kind>_fmi<version>.fmu: the plant and the controller (FMI 2.0 and 3.0) and the "
    "FMI 3.0 controller without the clock (controller_noclock, for importers that cannot load "
    "an FMU with a <Clock>; docs/using-the-fmus.md says which build to use where)."
)


def configure(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of the build command (shared by ``robotfmu build`` and build_fmu.py)."""
    p.add_argument("--robot", default="puma560", help="robot name or TOML path (default puma560)")
    p.add_argument(
        "--fmi-version",
        choices=sorted(_VERSIONS),
        default="both",
        help="FMI version of the FMUs: 2, 3 or both (default both; controller_noclock is 3.0 only)",
    )
    p.add_argument("--out", default="dist", help="output directory (default dist)")
    p.add_argument(
        "--which",
        choices=sorted(_WHICH),
        default="all",
        help="which FMUs: "
        + ", ".join(k.summary or k.kind for k in REGISTRY.values())
        + " or all (default)",
    )
    p.add_argument(
        "--platforms",
        default="host",
        metavar="NAMES",
        help="the binaries each FMU carries: comma-separated "
        + ", ".join(PLATFORM_NAMES)
        + ", or all, or host (default); FMI 2.0 FMUs carry no aarch64-linux binary "
        "(FMI 2.0 has no platform name for it)",
    )
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress line (shown on stderr only when it is a terminal)",
    )
    p.add_argument(
        "--sanitize",
        action="store_true",
        help="build with -fsanitize=address,undefined (for testing, not shipping: load with "
        "LD_PRELOAD=$(gcc -print-file-name=libasan.so))",
    )
    p.set_defaults(func=run)
    return p


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``build`` on the ``robotfmu`` command's subparsers."""
    p = subparsers.add_parser(
        "build",
        help=COMMANDS["build"].help,
        description=DESCRIPTION,
    )
    return configure(p)


def run(args: argparse.Namespace) -> int:
    from robotfmu.progress import Progress

    from .compile import build_fmus, known_specs
    from .platforms import FMI2_NOTE, parse_platforms

    which = _WHICH[args.which]
    platforms = parse_platforms(getattr(args, "platforms", "host"))
    missing = [k for k in which if k not in known_specs()]
    with Progress("build", enabled=False if args.quiet else None, interval=0.0) as report:
        paths = build_fmus(
            robot=args.robot,
            fmi_versions=_VERSIONS[args.fmi_version],
            which=which,
            out_dir=args.out,
            progress=lambda k, n, name: report(k / n, f"{k + 1}/{n} {name}"),
            sanitize=getattr(args, "sanitize", False),
            platforms=platforms,
        )
    for p in paths:
        print(p)
    if "aarch64-linux" in platforms and "2.0" in _VERSIONS[args.fmi_version]:
        print(f"note: {FMI2_NOTE}")
    for k in missing:
        print(f"skipped {k}: its sources are not in this installation")
    if not paths:
        raise RuntimeError("nothing was built")
    return 0
