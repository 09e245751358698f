"""Run FMU scenarios that may crash or hang in a child process, under a watchdog.

- :func:`run_scenario` runs one function of ``tests/fmu_scenarios.py`` in a fresh Python and
  returns its JSON result, or says how the child died (signal, sanitizer report, timeout).
- :func:`run_cases` runs a numbered series of cases (a byte-flip sweep, random call sequences)
  in one long-lived child that reports every case; a case that crashes the child or makes no
  progress within ``timeout`` seconds is recorded as a crash or a hang, and a new child goes on
  with the next case. So one bad case costs one restart, not the whole sweep.

The children inherit the environment: under ``LD_PRELOAD`` of libasan (tests/test_sanitizers.py)
they run the sanitizer build, and a sanitizer report (``ERROR: AddressSanitizer``, UBSan's
``runtime error:``) counts as a crash.
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

TESTS = Path(__file__).resolve().parent
_SANITIZER_MARKS = ("ERROR: AddressSanitizer", "runtime error:", "ERROR: LeakSanitizer")


def sanitizer_report(text: str) -> str | None:
    """The first line of a sanitizer report in ``text``, or None."""
    for line in text.splitlines():
        if any(m in line for m in _SANITIZER_MARKS):
            return line.strip()
    return None


def _child_cmd(mode: str, spec_path: Path, start: int = 0) -> list[str]:
    return [sys.executable, str(TESTS / "fmu_scenarios.py"), mode, str(spec_path), str(start)]


@dataclass
class ScenarioOutcome:
    result: dict | None  # the scenario's return value (None if the child died)
    returncode: int | None
    timed_out: bool
    stderr: str
    sanitizer: str | None

    @property
    def ok(self) -> bool:
        return self.result is not None and self.returncode == 0 and not self.sanitizer

    def describe(self) -> str:
        if self.timed_out:
            return "timed out (hang)"
        if self.sanitizer:
            return f"sanitizer report: {self.sanitizer}"
        if self.returncode != 0:
            return f"child died with return code {self.returncode}: {self.stderr[-2000:]}"
        return "ok"


def run_scenario(name: str, tmp_path: Path, timeout: float = 60.0, **kwargs) -> ScenarioOutcome:
    """Run ``fmu_scenarios.<name>(**kwargs)`` in a child Python; JSON in, JSON out."""
    spec = tmp_path / f"scenario_{name}_{os.getpid()}_{time.monotonic_ns()}.json"
    spec.write_text(json.dumps({"name": name, "kwargs": kwargs}))
    try:
        proc = subprocess.run(
            _child_cmd("scenario", spec), capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired as exc:
        err = exc.stderr.decode() if isinstance(exc.stderr, bytes) else (exc.stderr or "")
        return ScenarioOutcome(None, None, True, err, sanitizer_report(err))
    result = None
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            result = json.loads(line[len("RESULT ") :])
    return ScenarioOutcome(
        result, proc.returncode, False, proc.stderr, sanitizer_report(proc.stderr)
    )


@dataclass
class CaseSummary:
    """What happened to every case of a series."""

    n_cases: int = 0
    results: dict[int, dict] = field(default_factory=dict)  # case -> the worker's record
    crashes: dict[int, str] = field(default_factory=dict)  # case -> how the child died
    hangs: list[int] = field(default_factory=list)
    restarts: int = 0

    def count(self, key: str, value) -> int:
        return sum(1 for r in self.results.values() if r.get(key) == value)


def run_cases(spec: dict, tmp_path: Path, timeout: float = 20.0) -> CaseSummary:
    """Run the case series ``spec`` (see fmu_scenarios.series) under a watchdog."""
    spec_path = tmp_path / f"series_{os.getpid()}_{time.monotonic_ns()}.json"
    spec_path.write_text(json.dumps(spec))
    out = CaseSummary()
    start = 0
    total: int | None = None
    while total is None or start < total:
        proc = subprocess.Popen(
            _child_cmd("series", spec_path, start),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            bufsize=1,
        )
        current: int | None = None
        buf = ""
        died_hung = False
        last = time.monotonic()
        assert proc.stdout is not None
        fd = proc.stdout.fileno()
        while True:
            ready, _, _ = select.select([fd], [], [], 0.5)
            if ready:
                chunk = os.read(fd, 65536).decode()
                if not chunk:
                    break
                buf += chunk
                *lines, buf = buf.split("\n")
                for line in lines:
                    tag, _, rest = line.partition(" ")
                    if tag == "N":
                        total = int(rest)
                        out.n_cases = total
                    elif tag == "B":
                        current = int(rest)
                        last = time.monotonic()
                    elif tag == "R":
                        idx, _, rec = rest.partition(" ")
                        out.results[int(idx)] = json.loads(rec)
                        current = None
                        last = time.monotonic()
            elif time.monotonic() - last > timeout:
                died_hung = True
                proc.kill()
                break
        proc.wait()
        err = proc.stderr.read() if proc.stderr else ""
        if proc.stderr:
            proc.stderr.close()
        proc.stdout.close()
        if total is None:
            raise RuntimeError(f"the case worker died before listing its cases:\n{err[-3000:]}")
        if died_hung:
            out.hangs.append(current if current is not None else start)
        elif current is not None:
            out.crashes[current] = sanitizer_report(err) or f"return code {proc.returncode}"
        elif proc.returncode != 0 or sanitizer_report(err):
            # died after its last case (at exit): count it against the last case
            last_case = max(out.results, default=start)
            out.crashes[last_case] = sanitizer_report(err) or f"exit code {proc.returncode}"
        done = [*out.results, *out.crashes, *out.hangs]
        start = max(done, default=start - 1) + 1
        if start < total:
            out.restarts += 1
    return out
