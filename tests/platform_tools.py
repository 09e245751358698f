"""The cross-platform test harness: which tools a platform's tests need, the test driver
(tests/fmu_driver.c) compiled and run per platform, and its output parsed.

- :func:`require` skips a test whose tool is missing, with the reason and the Debian packages
  to install; under ``CI=true`` it fails instead (the one place of that rule).
- :func:`driver_exe` compiles the driver for a platform (same flags as the FMUs);
  :func:`run_driver` runs it natively, under ``wine`` (a private ``WINEPREFIX``,
  ``WINEDEBUG=-all``) or under ``qemu-aarch64 -L /usr/aarch64-linux-gnu``.
- :func:`driver_input` writes the driver's stdin for a plant/controller pair;
  :func:`parse_output` turns its hex lines into float64 rows.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from robotfmu.builder import platforms as pf
from robotfmu.fmi_headers import fmi_headers_dir

TESTS = Path(__file__).resolve().parent
DRIVER_SOURCE = TESTS / "fmu_driver.c"
#: the aarch64 sysroot of Debian's libc6-dev-arm64-cross / libc6-arm64-cross
AARCH64_SYSROOT = "/usr/aarch64-linux-gnu"
#: the DLLs a Windows binary may import (the FMUs' and the driver's)
WINDOWS_DLLS = {"KERNEL32.dll", "msvcrt.dll"}


@dataclass(frozen=True)
class Runner:
    """How a platform's programs run here: the command prefix and the Debian packages."""

    command: tuple[str, ...]
    packages: tuple[str, ...]


def runner(name: str) -> Runner:
    """The runner of platform ``name`` on this (x86_64-linux) machine."""
    if name == pf.host_platform():
        return Runner((), ())
    if name == "x86_64-windows":
        return Runner(("wine",), ("wine", "wine64"))
    if name == "aarch64-linux":
        return Runner(("qemu-aarch64", "-L", AARCH64_SYSROOT), ("qemu-user",))
    raise ValueError(f"no runner for {name} on {pf.host_platform()}")


def objdump(name: str) -> str:
    """binutils' objdump for platform ``name`` (the cross one beside the cross gcc)."""
    cc = pf.compiler(name)
    return "objdump" if cc == "gcc" else cc.split("-gcc")[0] + "-objdump"


def missing_tools(name: str) -> str | None:
    """Why platform ``name`` cannot be built and run here (None: it can)."""
    need = [pf.compiler(name), objdump(name), *runner(name).command[:1]]
    absent = [t for t in need if shutil.which(t) is None]
    if name == "aarch64-linux" and not Path(AARCH64_SYSROOT, "lib").is_dir():
        absent.append(AARCH64_SYSROOT)
    if not absent:
        return None
    pkgs = sorted({*pf.packages(name), *runner(name).packages})
    return f"{name}: {', '.join(absent)} not found (apt-get install {' '.join(pkgs)})"


def skip_or_fail(reason: str) -> None:
    """Skip the test with ``reason``; under ``CI=true`` fail it: CI must run every test."""
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"CI=true: this test must run, but {reason}", pytrace=False)
    pytest.skip(reason)


def require(*names: str) -> None:
    """:func:`skip_or_fail` unless every platform in ``names`` can be built and run here."""
    reasons = [r for r in map(missing_tools, names) if r]
    if reasons:
        skip_or_fail("; ".join(reasons))


def driver_exe(name: str, out_dir: Path) -> Path:
    """tests/fmu_driver.c compiled for platform ``name`` into ``out_dir`` (strict flags)."""
    exe = out_dir / ("fmu_driver.exe" if name == "x86_64-windows" else f"fmu_driver_{name}")
    libs = [] if name == "x86_64-windows" else ["-ldl"]
    cmd = [
        pf.compiler(name),
        *pf.COMMON_CFLAGS,
        "-pedantic",
        f"-I{fmi_headers_dir()}",
        str(DRIVER_SOURCE),
        "-static-libgcc",
        "-o",
        str(exe),
        *libs,
    ]
    subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=300)
    return exe


def wine_env(prefix: Path) -> dict[str, str]:
    """The environment of a wine run: a private prefix, no debug output, no GUI."""
    env = dict(
        os.environ, WINEPREFIX=str(prefix), WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml="
    )
    env.pop("DISPLAY", None)
    return env


def run_driver(
    name: str, exe: Path, stdin: str, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """Run the driver of platform ``name`` (with its runner) on ``stdin``; not checked."""
    return subprocess.run(
        [*runner(name).command, str(exe)],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )


def unzip_fmu(fmu: str | Path, dest: Path) -> Path:
    """The FMU extracted into ``dest`` (returned)."""
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


def library(unzipped: Path, name: str, fmi_version: int) -> Path:
    """The shared library of platform ``name`` in an extracted FMU."""
    folder = pf.platform_dir(name, f"{fmi_version}.0")
    if folder is None:
        raise ValueError(f"FMI {fmi_version}.0 has no binary folder for {name}")
    (lib,) = (unzipped / "binaries" / folder).iterdir()
    return lib


#: the signals the driver exchanges, in its output's column order (after the tick index)
def exchanged(n_joints: int) -> tuple[list[str], list[str]]:
    """(plant -> controller names, controller -> plant names)."""
    p2c = [f"q{j}" for j in range(1, n_joints + 1)] + [f"qd{j}" for j in range(1, n_joints + 1)]
    return p2c, [f"V{j}" for j in range(1, n_joints + 1)]


def driver_input(
    plant: Path,
    controller: Path,
    name: str,
    fmi_version: int,
    *,
    h: float,
    n_steps: int,
    state: tuple[str, int, Path, Path] | None = None,
) -> str:
    """The driver's stdin for the extracted FMUs ``plant`` and ``controller`` (platform
    ``name``'s binaries): the controller is clocked iff its XML declares the clock
    ``sample``; ``state``: ("save" | "load", tick, plant file, controller file)."""
    import fmpy

    mp = fmpy.read_model_description(str(plant))
    mc = fmpy.read_model_description(str(controller))
    vp = {v.name: v.valueReference for v in mp.modelVariables}
    vc = {v.name: v.valueReference for v in mc.modelVariables}
    token = (lambda m: m.guid) if fmi_version == 2 else (lambda m: m.instantiationToken)
    n = sum(1 for k in vp if k.startswith("q") and k[1:].isdigit())
    p2c, c2p = exchanged(n)
    clock = vc.get("sample")
    mode, k, ps, cs = state or ("none", 0, Path("-"), Path("-"))

    def pairs(a: Sequence[int], b: Sequence[int]) -> str:
        return f"{len(a)} " + " ".join(f"{x} {y}" for x, y in zip(a, b, strict=True))

    return "\n".join(
        [
            f"{fmi_version} {int(clock is not None)} {clock or 0} {h!r} {n_steps}",
            f"{library(plant, name, fmi_version)} {token(mp)}",
            f"{library(controller, name, fmi_version)} {token(mc)}",
            pairs([vp[s] for s in p2c], [vc[s] for s in p2c]),
            pairs([vc[s] for s in c2p], [vp[s] for s in c2p]),
            f"{mode} {k} {ps} {cs}",
            "",
        ]
    )


def parse_output(stdout: str) -> tuple[np.ndarray, np.ndarray]:
    """(tick indices, rows of float64 values) from the driver's hex lines."""
    rows = [line.split() for line in stdout.splitlines() if line.strip()]
    ticks = np.array([int(r[0]) for r in rows])
    bits = np.array([[int(x, 16) for x in r[1:]] for r in rows], dtype=np.uint64)
    return ticks, bits.view(np.float64)


def dll_imports(name: str, dll: Path) -> dict[str, set[str]]:
    """The import table of a Windows DLL: {DLL name: {imported functions}} (objdump -p)."""
    text = subprocess.run(
        [objdump(name), "-p", str(dll)], check=True, capture_output=True, text=True
    ).stdout
    out: dict[str, set[str]] = {}
    current: set[str] | None = None
    for line in text.splitlines():
        s = line.strip()
        row = re.fullmatch(r"[0-9a-f]+\s+\d+\s+(\S+)", s)  # "vma  hint  name"
        if s.startswith("DLL Name:"):
            current = out.setdefault(s.split(":", 1)[1].strip(), set())
        elif current is not None and row:
            current.add(row.group(1))
        elif not s:
            current = None
    return out
