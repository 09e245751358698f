"""The FMU-level tests and the fuzz tests again, on FMUs built with -fsanitize=address,undefined
(``build_fmu(..., sanitize=True)``), in a child pytest: 0 sanitizer reports allowed.

The child is plain CPython with gcc's libasan in ``LD_PRELOAD`` (an instrumented FMU needs the
ASan runtime first in the process), followed by libstdc++ (ASan intercepts ``__cxa_throw`` and
must find the real one when it starts: without it the first C++ exception of an uninstrumented
extension -- matplotlib's ft2font at import -- stops the process with "CHECK failed:
real___cxa_throw"), and these options:

- ``detect_leaks=0``: CPython, numpy and fmpy keep allocations alive until exit by design
  (interned objects, module state, arenas); LeakSanitizer would report those at exit, none of
  them the FMU's. (The FMUs' memory is freed by fmi*FreeInstance, states included.)
- ``log_path``: every ASan report goes to a file in a fresh directory, so a report from any
  process -- the child pytest or the case workers it starts (tests/fmu_isolation.py) -- is
  found; UBSan (gcc's libubsan ignores ``log_path``) reports on stderr, which the child pytest
  does not capture (``-s``) and the case workers pass on as a crash. A report fails the test.
- ``halt_on_error=1`` (ASan) and ``-fno-sanitize-recover=undefined`` (UBSan, compiled in): the
  first error ends the process with a nonzero exit code.
- faulthandler off, so that a SIGSEGV reaches ASan's handler (which reports it).

Left out of the child run: the tests that rebuild an FMU from its shipped sources with
``fmpy compile`` (a normal build, and CMake would run under the preload) and the valgrind test
(valgrind and ASan do not mix; it checks the normal build).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from fmu_isolation import sanitizer_report

TESTS = Path(__file__).resolve().parent
IN_CHILD = os.environ.get("ROBOTFMU_TEST_SANITIZE") == "1"
FMU_TESTS = (
    "test_fmi_layer.py",
    "test_plant_fmu.py",
    "test_controller_fmu.py",
    "test_fmu_hardening.py",
)
SKIP_IN_CHILD = "not rebuilt and not uninitialised"

pytestmark = pytest.mark.skipif(IN_CHILD, reason="already the sanitizer run")


def _gcc_lib(name: str) -> str:
    path = subprocess.run(
        ["gcc", f"-print-file-name={name}"], capture_output=True, text=True, check=True
    ).stdout.strip()
    if not os.path.isabs(path) or not os.path.exists(path):
        pytest.skip(f"gcc's {name} not found ({path!r}): install gcc's runtime libraries")
    return path


def sanitizer_env(log_dir: Path) -> dict[str, str]:
    """The environment of a Python process that loads sanitizer-built FMUs."""
    env = dict(os.environ)
    env["LD_PRELOAD"] = f"{_gcc_lib('libasan.so')} {_gcc_lib('libstdc++.so')}"
    env["ASAN_OPTIONS"] = f"detect_leaks=0:halt_on_error=1:exitcode=86:log_path={log_dir}/asan"
    env["UBSAN_OPTIONS"] = f"print_stacktrace=1:halt_on_error=1:log_path={log_dir}/ubsan"
    env["ROBOTFMU_TEST_SANITIZE"] = "1"
    env["PYTHONFAULTHANDLER"] = ""
    return env


def _reports(log_dir: Path) -> str:
    return "\n".join(p.read_text(errors="replace")[:3000] for p in sorted(log_dir.glob("*")))


_CANARY = r"""
#include <stdlib.h>
#include <string.h>
int heap_overflow(int n) { char *p = malloc(8); memset(p, 1, 8); int v = p[n]; free(p); return v; }
int float_to_int(double x) { return (int)x; }
"""


@pytest.mark.parametrize(
    ("call", "report"),
    [("heap_overflow(8)", "heap-buffer-overflow"), ("float_to_int(1e300)", "runtime error")],
)
def test_the_sanitizer_environment_catches_errors(tmp_path, call, report):
    """The canary: a library built with the FMUs' sanitizer flags, called from Python in the
    same environment, with an out-of-bounds read and an undefined float-to-int conversion:
    each is reported (in the log directory) and ends the process with an error."""
    from robotfmu.builder.compile import SANITIZE_CFLAGS

    src = tmp_path / "canary.c"
    src.write_text(_CANARY)
    lib = tmp_path / "canary.so"
    subprocess.run(
        ["gcc", "-shared", "-fPIC", *SANITIZE_CFLAGS, str(src), "-o", str(lib)], check=True
    )
    logs = tmp_path / "logs"
    logs.mkdir()
    name = call.split("(")[0]
    code = f"import ctypes; lib = ctypes.CDLL({str(lib)!r}); lib.{name}.argtypes = "
    code += "[ctypes.c_double]" if name == "float_to_int" else "[ctypes.c_int]"
    code += f"; print(lib.{call})"
    proc = subprocess.run(
        [sys.executable, "-c", code], env=sanitizer_env(logs), capture_output=True, text=True
    )
    assert proc.returncode != 0
    assert report in _reports(logs) + proc.stderr


def test_fmu_tests_under_address_and_undefined_behaviour_sanitizers(
    tmp_path, pytestconfig, tmp_path_factory
):
    """The child shares this run's :func:`conftest.shared_root` (its numpy references; its
    FMU builds are its own)."""
    from conftest import SHARED_ENV, shared_root

    logs = tmp_path / "logs"
    logs.mkdir()
    env = sanitizer_env(logs)
    env[SHARED_ENV] = str(shared_root(pytestconfig, tmp_path_factory))
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        "-q",
        "-p",
        "no:cacheprovider",
        "-p",
        "no:faulthandler",
        "-n",
        "0",  # one process (pyproject's addopts start pytest-xdist workers)
        "-s",
        "-k",
        SKIP_IN_CHILD,
        "--basetemp",
        str(tmp_path / "child"),
        *(str(TESTS / f) for f in FMU_TESTS),
    ]
    proc = subprocess.run(
        cmd, env=env, capture_output=True, text=True, timeout=1800, cwd=TESTS.parent
    )
    reports = _reports(logs) + "\n".join(
        line for line in proc.stderr.splitlines() if sanitizer_report(line)
    )
    tail = proc.stdout[-4000:] + proc.stderr[-2000:]
    assert not reports.strip(), f"sanitizer reports:\n{reports}\n{tail}"
    assert proc.returncode == 0, tail
    assert " passed" in proc.stdout and "failed" not in proc.stdout.splitlines()[-1]
    print(proc.stdout.splitlines()[-1])
