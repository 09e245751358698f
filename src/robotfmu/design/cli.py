"""``robotfmu design``: print the design report and save the Bode plot and z-plane as PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

from robotfmu.cli_options import add_deprecated
from robotfmu.commands import COMMANDS
from robotfmu.control import DEFAULTS, METHODS

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``design`` subcommand on an argparse subparsers object."""
    p = subparsers.add_parser(
        "design",
        help=COMMANDS["design"].help,
        description="The paper's design chain (eq. 20-32) plus the sampled-data check of the "
        "loop as implemented. Prints a report; saves bode.png (Fig. 6) and zplane.png (Fig. 13).",
    )
    p.add_argument("--robot", default="puma560", help="robot name or .toml path [puma560]")
    p.add_argument("--kp", type=float, default=None, help="Kp [1/s^2] (with --kd; skips LQR)")
    p.add_argument("--kd", type=float, default=None, help="Kd [1/s] (with --kp; skips LQR)")
    p.add_argument("--q-pos", type=float, default=1e4, help="LQR weight on position [1e4]")
    p.add_argument("--q-vel", type=float, default=0.0, help="LQR weight on velocity [0]")
    p.add_argument("--r", type=float, default=0.01, help="LQR weight R on v [0.01]")
    p.add_argument("--step-size", dest="ts", type=float, default=DEFAULTS["ts"],
                   help="sampling period T_s (the communication step) [s] [0.01]")  # fmt: skip
    add_deprecated(p, "--ts", "--step-size", "ts", type=float)
    p.add_argument(
        "--method",
        choices=METHODS,
        default="tustin",
        help="discretization shown as the idealized loop [tustin]",
    )
    p.add_argument(
        "--prewarp-omega",
        type=float,
        default=DEFAULTS["prewarp_omega"],
        help="prewarping frequency [rad/s] for method prewarp [20]",
    )
    p.add_argument(
        "--poses", type=int, default=200, help="random poses for the D_jj(q) range [200]"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random poses [0]")
    p.add_argument("--out", default="out/design", help="folder for the PNGs [out/design]")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the design, print the report, write the figures; returns the exit code."""
    from robotfmu.design.plots import plot_bode, plot_zplane
    from robotfmu.design.report import design_report, format_report

    lqr_given = (args.q_pos, args.q_vel, args.r) != (1e4, 0.0, 0.01)
    if args.kp is not None and lqr_given:
        raise ValueError("give either --kp/--kd or the LQR weights --q-pos/--q-vel/--r, not both")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)  # a bad --out fails before the report, not after
    rep = design_report(
        robot=args.robot,
        kp=args.kp,
        kd=args.kd,
        q_pos=args.q_pos,
        q_vel=args.q_vel,
        r=args.r,
        ts=args.ts,
        method=args.method,
        prewarp_omega=args.prewarp_omega,
        n_poses=args.poses,
        seed=args.seed,
    )
    print(format_report(rep))
    bode = plot_bode(rep.kp, rep.kd, out / "bode.png")
    zplane = plot_zplane(rep, out / "zplane.png")
    print(f"\nwrote {bode} and {zplane}")
    return 0
