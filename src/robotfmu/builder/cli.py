"""``robotfmu build``: build the plant (and controller) FMUs into dist/."""

from __future__ import annotations

import argparse

__all__ = ["add_parser", "run"]

_VERSIONS = {"2": ("2.0",), "3": ("3.0",), "both": ("2.0", "3.0")}
_WHICH = {"plant": ("plant",), "controller": ("controller",), "all": ("plant", "controller")}


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``build`` on the ``robotfmu`` command's subparsers."""
    p = subparsers.add_parser(
        "build",
        help="build the FMUs (FMI 2.0 / 3.0 Co-Simulation) into an output directory",
        description="Generate modelDescription.xml and the C value-reference header from the "
        "robot description, compile with gcc against fmpy's FMI headers and zip .fmu files "
        "named <robot>_<kind>_fmi<version>.fmu.",
    )
    p.add_argument("--robot", default="puma560", help="robot name or TOML path (default puma560)")
    p.add_argument("--fmi-version", choices=sorted(_VERSIONS), default="both")
    p.add_argument("--out", default="dist", help="output directory (default dist)")
    p.add_argument("--which", choices=sorted(_WHICH), default="all")
    p.add_argument(
        "--sanitize",
        action="store_true",
        help="build with -fsanitize=address,undefined (for testing, not shipping: load with "
        "LD_PRELOAD=$(gcc -print-file-name=libasan.so))",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from .compile import build_fmus, known_specs

    which = _WHICH[args.which]
    missing = [k for k in which if k not in known_specs()]
    paths = build_fmus(
        robot=args.robot,
        fmi_versions=_VERSIONS[args.fmi_version],
        which=which,
        out_dir=args.out,
        sanitize=getattr(args, "sanitize", False),
    )
    for p in paths:
        print(p)
    for k in missing:
        print(f"skipped {k}: its sources are not in this installation")
    if not paths:
        raise RuntimeError("nothing was built")
    return 0
