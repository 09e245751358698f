"""Benchmark of the main job: ``robotfmu run --out out`` and ``robotfmu run --quick`` from an
empty ``dist/`` and an empty FMU cache, as a new user meets them.

    python bench/main_job.py [--jobs N] [--keep DIR]

Each run is a new process in a new temporary folder with ``ROBOTFMU_CACHE_DIR`` pointing to a
new folder inside it, so the FMUs are built (not taken from a cache) and every import is paid.
Prints the wall time of each and ``uptime`` before and after (the numbers depend on the load of
the machine: the targets, 20 s and 8 s, are for a 2-core machine at load <= 1). Run by hand,
not in CI.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:  # no uptime command
        return "load " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def timed_run(extra: list[str], jobs: int | None, keep: Path | None) -> float:
    """Wall time [s] of ``robotfmu run --out out EXTRA`` in a fresh folder (empty dist/ and
    cache); raises if the command fails."""
    with tempfile.TemporaryDirectory(prefix="robotfmu_bench_") as tmp:
        env = {**os.environ, "ROBOTFMU_CACHE_DIR": str(Path(tmp) / "cache")}
        cmd = [sys.executable, "-m", "robotfmu.cli", "run", "--out", "out", "--quiet", *extra]
        cmd += ["--jobs", str(jobs)] if jobs else []
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stdout}\n{proc.stderr}")
        if keep is not None:
            dest = keep / ("quick" if "--quick" in extra else "full")
            shutil.rmtree(dest, ignore_errors=True)
            shutil.copytree(Path(tmp) / "out", dest)
        return wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, help="robotfmu run --jobs (default: one per core)")
    ap.add_argument("--keep", type=Path, help="copy each run's out/ to KEEP/full, KEEP/quick")
    args = ap.parse_args()
    print(f"before: {_uptime()}")
    full = timed_run([], args.jobs, args.keep)
    print(f"robotfmu run --out out          (empty dist/ and cache): {full:6.1f} s")
    quick = timed_run(["--quick"], args.jobs, args.keep)
    print(f"robotfmu run --out out --quick  (empty dist/ and cache): {quick:6.1f} s")
    print(f"after:  {_uptime()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
