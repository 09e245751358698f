"""Start-up time of the command line, beside fmpy's in the same run (issue 20).

    python bench/cli_speed.py [--repeat 7]

Rows: ``robotfmu --help`` and ``robotfmu <command> --help`` for every subcommand (read from
the parser), ``fmpy --help``, and ``python -c "import robotfmu.master"``. Each is a new Python
process started the same way (``python -c "from <entry point module> import main; main()"``,
the console scripts' code without their launcher), so the rows differ only in what they
import. A round runs every row once, back to back, so they share the machine's load; the
table gives the median (min-max) over ``--repeat`` rounds after one warm-up round and, per
row, the median over the rounds of its ratio to ``fmpy --help`` in the same round.

Targets: every ``robotfmu ... --help`` <= ``fmpy --help``; ``import robotfmu.master``
<= 0.3 s. Run by hand, never in CI; ``uptime`` is printed before and after.

Bytecode: an installation's first import writes robotfmu's ``__pycache__`` (an editable
install is not compiled by pip), so later processes only read it. Where that is switched off
(``PYTHONDONTWRITEBYTECODE``, as on some CI machines) every process would compile robotfmu's
sources again (about 0.1 s more per row); the bench then compiles them once first
(``compileall``, what the first import does elsewhere) and says so. ``--no-compile`` measures
without that.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time


def _subcommands() -> list[str]:
    from robotfmu.cli import build_parser

    (sub,) = (a for a in build_parser()._actions if a.dest == "command")
    return sorted(sub.choices)


def _rows() -> dict[str, str]:
    """Row label -> the code of its ``python -c``."""
    rows = {"robotfmu --help": "from robotfmu.cli import main; main(['--help'])"}
    for cmd in _subcommands():
        rows[f"robotfmu {cmd} --help"] = f"from robotfmu.cli import main; main([{cmd!r}, '--help'])"
    rows["fmpy --help"] = (
        "import sys; sys.argv = ['fmpy', '--help']; from fmpy.cli import main; main()"
    )
    rows["import robotfmu.master"] = "import robotfmu.master"
    return rows


def _time(code: str) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], stdout=subprocess.DEVNULL, check=False)
    return time.perf_counter() - t0


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="rounds after the warm-up (7)")
    ap.add_argument(
        "--no-compile",
        action="store_true",
        help="do not compile robotfmu's sources first where bytecode is not written",
    )
    args = ap.parse_args()
    rows = _rows()
    if sys.flags.dont_write_bytecode or os.environ.get("PYTHONDONTWRITEBYTECODE"):
        if args.no_compile:
            print("bytecode is not written here (PYTHONDONTWRITEBYTECODE): every process "
                  "compiles robotfmu's sources")  # fmt: skip
        else:
            import compileall

            import robotfmu

            compileall.compile_dir(os.path.dirname(robotfmu.__file__), quiet=1)
            print(
                "bytecode is not written here (PYTHONDONTWRITEBYTECODE): robotfmu's sources "
                "compiled once first, as a first import does elsewhere (--no-compile: not)"
            )
    print(f"uptime before: {_uptime()}")
    rounds: list[dict[str, float]] = []
    for r in range(args.repeat + 1):
        times = {label: _time(code) for label, code in rows.items()}
        if r:  # the first round warms the file cache
            rounds.append(times)
    print(f"\n{'':<30} {'median [s]':>10} {'(min-max)':>15} {'x fmpy --help':>14}")
    for label in rows:
        ts = [t[label] for t in rounds]
        ratio = statistics.median(t[label] / t["fmpy --help"] for t in rounds)
        span = f"({min(ts):.2f}-{max(ts):.2f})"
        print(f"{label:<30} {statistics.median(ts):>10.3f} {span:>15} {ratio:>14.2f}")
    print(f"\nuptime after: {_uptime()}")


if __name__ == "__main__":
    main()
