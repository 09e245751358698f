"""The FMUs' binaries for x86_64-linux, x86_64-windows and aarch64-linux (issue 18), each run.

The five puma560 FMUs are built once per session with every platform's binary. The project's
own C driver (tests/fmu_driver.c) runs the closed loop on each platform's binaries -- natively,
under wine, under qemu-aarch64 -- and is compared with ``robotfmu.master`` on the same FMUs:
aarch64 and x86_64-linux bit for bit, Windows within 1e-12 rad (mingw-w64's maths differ from
glibc's by an ulp on a few arguments). FMU states serialized on one platform are restored on
another. A missing toolchain or emulator skips these tests with the package to install; under
``CI=true`` it fails them (tests/platform_tools.py).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from platform_tools import (
    WINDOWS_DLLS,
    dll_imports,
    driver_exe,
    driver_input,
    exchanged,
    library,
    objdump,
    parse_output,
    require,
    run_driver,
    skip_or_fail,
    unzip_fmu,
    wine_env,
)

from robotfmu.builder import platforms as pf

ALL = pf.PLATFORM_NAMES
H, N_STEPS, STATE_TICK = 0.01, 300, 150
#: (plant kind, controller kind, FMI version) of the three closed loops the master runs
LOOPS = {
    "fmi2": ("plant", "controller", 2),
    "fmi3_noclock": ("plant", "controller_noclock", 3),
    "fmi3_clocked": ("plant", "controller", 3),
}
#: Windows against the master (x86_64-linux): largest difference allowed over the whole run
WINDOWS_TOL = {"q": 1e-12, "qd": 1e-10, "V": 1e-9}
#: C99 <math.h> functions: the ones a DLL imports from msvcrt.dll could differ on real Windows
MATH_H = {
    *"acos asin atan atan2 cos sin tan cosh sinh tanh exp log log10 pow sqrt ceil floor fabs"
    " fmod frexp ldexp modf".split(),
    *"acosh asinh atanh exp2 expm1 log1p log2 logb cbrt hypot erf erfc lgamma tgamma round"
    " lround trunc rint nearbyint remainder fmin fmax fdim fma copysign nextafter".split(),
}
#: what they import from msvcrt.dll (measured: mingw-w64 links the rest statically)
MSVCRT_MATH = {"plant": set(), "controller": {"tan"}, "controller_noclock": {"tan"}}


@pytest.fixture(scope="session")
def multi_fmus(tmp_path_factory, wine_prefix) -> dict[tuple[str, int], Path]:
    """The five puma560 FMUs with every platform's binary: {(kind, FMI version): path}.
    (``wine_prefix`` first: wine creates its prefix while the compilers run.)"""
    from concurrent.futures import ThreadPoolExecutor

    from robotfmu.builder import build_fmu, known_specs
    from robotfmu.description import load_robot

    require(*ALL)
    out = tmp_path_factory.mktemp("fmus_all_platforms")
    robot = load_robot("puma560")
    jobs = [(spec, v) for spec in known_specs().values() for v in spec.fmi_versions]
    with ThreadPoolExecutor(2) as pool:  # two compilers at a time: the machine's two cores
        paths = list(
            pool.map(lambda job: build_fmu(job[0], robot, job[1], out, platforms="all"), jobs)
        )
    return {(p.stem.split("_", 1)[1].rsplit("_", 1)[0], int(p.stem[-1])): p for p in paths}


@pytest.fixture(scope="session")
def extracted(multi_fmus, tmp_path_factory) -> dict[tuple[str, int], Path]:
    root = tmp_path_factory.mktemp("fmus_all_platforms_unzipped")
    return {key: unzip_fmu(p, root / p.stem) for key, p in multi_fmus.items()}


class _WinePrefix:
    """A private WINEPREFIX, created in the background (``wineboot --init``: ~20 s) from the
    start; :meth:`env` waits for it and gives a wine run's environment. Its wineserver stays
    up to 30 s after the last wine process (``-p30``; its default, 3 s, would make most runs
    of the driver start a new one: ~3 s each)."""

    def __init__(self, path: Path):
        self.path = path
        self.boot = None
        if shutil.which("wineboot") and shutil.which("wineserver"):
            quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
            # (no pipes: the server it leaves running would hold them open)
            subprocess.run(["wineserver", "-p30"], env=wine_env(path), timeout=60, **quiet)
            self.boot = subprocess.Popen(
                ["wineboot", "--init"],
                env=wine_env(path),
                stdin=subprocess.DEVNULL,
                **quiet,
            )

    def env(self) -> dict[str, str]:
        if self.boot is not None:
            self.boot.wait(timeout=600)  # its exit code: the driver's run says what went wrong
            self.boot = None
        return wine_env(self.path)


@pytest.fixture(scope="session")
def wine_prefix(tmp_path_factory):
    """The session's private WINEPREFIX (:class:`_WinePrefix`); at the end the wineserver it
    started is stopped and the prefix (~700 MB) removed."""
    prefix = _WinePrefix(tmp_path_factory.mktemp("wineprefix"))
    yield prefix
    if prefix.boot is not None:
        prefix.boot.kill()
        prefix.boot.wait()
    if shutil.which("wineserver"):
        subprocess.run(["wineserver", "-k"], env=wine_env(prefix.path), capture_output=True)
    shutil.rmtree(prefix.path, ignore_errors=True)


class _Drivers:
    """tests/fmu_driver.c compiled per platform, on first request."""

    def __init__(self, out: Path, prefix: _WinePrefix):
        self.out, self.prefix, self.exes = out, prefix, {}

    def run(self, name: str, stdin: str) -> subprocess.CompletedProcess:
        require(name)
        if name not in self.exes:
            self.exes[name] = driver_exe(name, self.out)
        env = self.prefix.env() if name == "x86_64-windows" else None
        return run_driver(name, self.exes[name], stdin, env)


@pytest.fixture(scope="session")
def drivers(tmp_path_factory, wine_prefix) -> _Drivers:
    return _Drivers(tmp_path_factory.mktemp("drivers"), wine_prefix)


class _Runs:
    """Each loop on each platform, run once by the driver, saving both FMUs' states at
    :data:`STATE_TICK`; the master's run of each loop, once."""

    def __init__(self, extracted, multi_fmus, drivers, tmp: Path):
        self.extracted, self.multi, self.drivers, self.tmp = extracted, multi_fmus, drivers, tmp
        self.cache: dict = {}

    def states(self, loop: str, name: str) -> tuple[Path, Path]:
        d = self.tmp / f"{loop}_{name}"
        d.mkdir(exist_ok=True)
        return d / "plant.state", d / "controller.state"

    def driver(self, loop: str, name: str) -> np.ndarray:
        if (loop, name) not in self.cache:
            plant, ctrl, v = LOOPS[loop]
            ps, cs = self.states(loop, name)
            stdin = driver_input(
                self.extracted[(plant, v)],
                self.extracted[(ctrl, v)],
                name,
                v,
                h=H,
                n_steps=N_STEPS,
                state=("save", STATE_TICK, ps, cs),
            )
            proc = self.drivers.run(name, stdin)
            assert proc.returncode == 0, proc.stderr
            ticks, rows = parse_output(proc.stdout)
            assert list(ticks) == list(range(N_STEPS + 1))
            self.cache[(loop, name)] = rows
        return self.cache[(loop, name)]

    def master(self, loop: str) -> np.ndarray:
        if loop not in self.cache:
            from robotfmu.master import CoSimulation

            plant, ctrl, v = LOOPS[loop]
            sim = CoSimulation(step_size=H, stop_time=N_STEPS * H)
            sim.add_fmu("plant", str(self.multi[(plant, v)]))
            # the external-reference inputs, unused with the default reference_source
            unused = {
                f"{x}{j}": 0.0 for x in ("q_ref_in", "qd_ref_in", "qdd_ref_in") for j in range(1, 7)
            }
            sim.add_fmu("controller", str(self.multi[(ctrl, v)]), start_values=unused)
            sim.connect_by_name("controller", "plant")
            sim.connect_by_name("plant", "controller")
            res = sim.run()
            p2c, c2p = exchanged(6)
            cols = [res[f"plant.{s}"] for s in p2c] + [res[f"controller.{s}"] for s in c2p]
            self.cache[loop] = np.column_stack(cols)
        return self.cache[loop]


@pytest.fixture(scope="session")
def runs(extracted, multi_fmus, drivers, tmp_path_factory) -> _Runs:
    return _Runs(extracted, multi_fmus, drivers, tmp_path_factory.mktemp("states"))


def _split(rows: np.ndarray) -> dict[str, np.ndarray]:
    return {"q": rows[:, 0:6], "qd": rows[:, 6:12], "V": rows[:, 12:18]}


# ---- the build ------------------------------------------------------------------------------


def test_every_fmu_carries_every_platform_it_has_a_name_for(multi_fmus):
    """FMI 3: x86_64-linux, x86_64-windows, aarch64-linux; FMI 2: linux64, win64 (no aarch64
    name in FMI 2.0); one library each, named after the model identifier; the sources' flag
    -ffp-contract=off in buildDescription.xml."""
    assert len(multi_fmus) == 5
    for (kind, v), path in multi_fmus.items():
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
            bins = sorted(n for n in names if n.startswith("binaries/"))
            ident = f"puma560_{kind}"
            if v == 3:
                assert bins == [
                    f"binaries/aarch64-linux/{ident}.so",
                    f"binaries/x86_64-linux/{ident}.so",
                    f"binaries/x86_64-windows/{ident}.dll",
                ]
                bd = z.read("sources/buildDescription.xml").decode()
                assert 'compilerOptions="-ffp-contract=off"' in bd
            else:
                assert bins == [f"binaries/linux64/{ident}.so", f"binaries/win64/{ident}.dll"]
            assert all(i.date_time == (1980, 1, 1, 0, 0, 0) for i in z.infolist())


def test_the_same_sources_give_the_same_fmu_bytes(multi_fmus, tmp_path):
    """Reproducible: built again (another temporary folder, later time) byte for byte."""
    from robotfmu.builder import build_fmus

    (again,) = build_fmus("puma560", ["3.0"], ["plant"], out_dir=tmp_path, platforms="all")
    assert again.read_bytes() == multi_fmus[("plant", 3)].read_bytes()


def test_windows_dlls_import_only_kernel32_and_msvcrt(extracted):
    """No libgcc / winpthread / UCRT DLL; the maths functions taken from msvcrt.dll (those
    that could differ between wine and a real Windows): none in the plant, tan in the
    controller (its prewarped Tustin)."""
    for (kind, v), d in extracted.items():
        dll = library(d, "x86_64-windows", v)
        imports = dll_imports("x86_64-windows", dll)
        assert set(imports) == WINDOWS_DLLS, (dll.name, set(imports))
        assert imports["msvcrt.dll"] & MATH_H == MSVCRT_MATH[kind], dll.name


def _glibc_versions(name: str, lib: Path) -> set[tuple[int, ...]]:
    text = subprocess.run(
        [objdump(name), "-T", str(lib)], check=True, capture_output=True, text=True
    ).stdout
    return {tuple(map(int, m.split("."))) for m in re.findall(r"\(GLIBC_([0-9.]+)\)", text)}


@pytest.mark.parametrize("name", ["x86_64-linux", "aarch64-linux"])
def test_linux_binaries_need_glibc_2_29(extracted, name):
    """The oldest glibc the Linux binaries load on (README): 2.29, from libm's exp."""
    for (_kind, v), d in extracted.items():
        if pf.platform_dir(name, f"{v}.0") is None:
            continue
        assert max(_glibc_versions(name, library(d, name, v))) == (2, 29)


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_shipped_sources_pass_strict_warnings(extracted, cc):
    """sources/ of every FMU: -std=c99 -Wall -Wextra -Werror -pedantic with gcc and clang,
    against fmpy's FMI headers (the builder's own gcc -O3 build adds the optimizer's
    warnings)."""
    from robotfmu.fmi_headers import fmi_headers_dir

    if shutil.which(cc) is None:
        skip_or_fail(f"{cc} not found (apt-get install {cc})")
    for _key, d in extracted.items():
        src = d / "sources"
        cmd = [cc, "-std=c99", "-ffp-contract=off", "-Wall", "-Wextra", "-Werror", "-pedantic"]
        cmd += ["-fsyntax-only", "-I.", f"-I{fmi_headers_dir()}"]
        cmd += sorted(p.name for p in src.glob("*.c"))
        proc = subprocess.run(cmd, cwd=src, capture_output=True, text=True)
        assert proc.returncode == 0 and not proc.stderr, (d.name, proc.stderr)


def test_fmpy_validates_and_loads_the_multi_platform_fmus(multi_fmus):
    """fmpy's validator finds no problem; fmpy picks the host's binary and runs the plant."""
    import fmpy
    from fmpy.validation import validate_fmu

    for path in multi_fmus.values():
        assert validate_fmu(str(path)) == [], path.name
    res = fmpy.simulate_fmu(
        str(multi_fmus[("plant", 3)]),
        stop_time=0.2,
        output_interval=0.01,
        start_values={"V2": 5.0},
        output=["q2"],
    )
    assert abs(res["q2"][-1]) > 1e-4  # the arm moved under 5 V


# ---- the closed loop on every platform ------------------------------------------------------


def _has_binary(name: str, loop: str) -> bool:
    return pf.platform_dir(name, f"{LOOPS[loop][2]}.0") is not None


@pytest.mark.parametrize(
    ("loop", "name"), [(lp, n) for lp in LOOPS for n in ALL if _has_binary(n, lp)]
)
def test_driver_on_each_platform_matches_the_master(runs, loop, name):
    """The driver's closed loop (the master's same-step exchange, FMI 3 clock through Event
    Mode) on each platform's binaries against robotfmu.master on the host's: x86_64-linux and
    aarch64-linux bit for bit, x86_64-windows within :data:`WINDOWS_TOL`."""
    ref = runs.master(loop)
    got = runs.driver(loop, name)
    assert got.shape == ref.shape == (N_STEPS + 1, 18)
    assert np.all(np.abs(ref[-1, :6] - 1.0) < 0.01)  # the move arrived: a real trajectory
    if name == "x86_64-windows":
        for sig, diff in _split(np.abs(got - ref)).items():
            assert diff.max() <= WINDOWS_TOL[sig], (sig, diff.max())
    else:
        np.testing.assert_array_equal(got, ref)


def test_readme_and_docs_print_the_measured_differences(runs):
    """README's platform table and docs/using-the-fmus.md print the largest differences these
    runs measure (puma560, every loop a platform has): 0 on Linux, Windows' to its order."""
    from doc_claims import DOCS, README, check_order, same_order, table

    worst = {
        n: {
            sig: max(
                _split(np.abs(runs.driver(lp, n) - runs.master(lp)))[sig].max()
                for lp in LOOPS
                if _has_binary(n, lp)
            )
            for sig in ("q", "qd", "V")
        }
        for n in ALL
    }
    rows = table(README, "| platform (FMI 3 / FMI 2 folder)")
    assert rows["`x86_64-linux` / `linux64`"][-1] == "0" == rows["`aarch64-linux` / none"][-1]
    assert all(v == 0 for n in ("x86_64-linux", "aarch64-linux") for v in worst[n].values())
    win = rows["`x86_64-windows` / `win64`"][-1]
    assert win.endswith(" rad") and same_order(worst["x86_64-windows"]["q"], win.split()[0])
    w = worst["x86_64-windows"]
    check_order(
        DOCS,
        "Windows DLLs within {} rad (q), {} rad/s (q̇) and {} V (V)",
        w["q"],
        w["qd"],
        w["V"],
    )


# ---- FMU states across platforms ------------------------------------------------------------

RING = [
    ("x86_64-linux", "aarch64-linux"),
    ("aarch64-linux", "x86_64-windows"),
    ("x86_64-windows", "x86_64-linux"),
]


@pytest.mark.parametrize(
    ("loop", "src", "dst"),
    [("fmi3_clocked", *pair) for pair in RING]
    + [("fmi2", *pair) for pair in RING[2:]]
    + [("fmi2", "x86_64-linux", "x86_64-windows")],
)
def test_state_saved_on_one_platform_continues_on_another(runs, loop, src, dst):
    """Both FMUs' states serialized at tick 150 on ``src``, restored on ``dst``: serialized
    again there they are the same bytes, and the run continues as ``src``'s did (bit for bit
    between the Linux platforms, within :data:`WINDOWS_TOL` when Windows computes a part)."""
    full = runs.driver(loop, src)
    ps, cs = runs.states(loop, src)
    plant, ctrl, v = LOOPS[loop]
    stdin = driver_input(
        runs.extracted[(plant, v)],
        runs.extracted[(ctrl, v)],
        dst,
        v,
        h=H,
        n_steps=N_STEPS,
        state=("load", STATE_TICK, ps, cs),
    )
    proc = runs.drivers.run(dst, stdin)
    assert proc.returncode == 0, proc.stderr
    for f in (ps, cs):
        assert Path(f"{f}.again").read_bytes() == f.read_bytes()
    ticks, rows = parse_output(proc.stdout)
    assert list(ticks) == list(range(STATE_TICK, N_STEPS + 1))
    rest = full[STATE_TICK:]
    if "x86_64-windows" in (src, dst):
        for sig, diff in _split(np.abs(rows - rest)).items():
            assert diff.max() <= WINDOWS_TOL[sig], (sig, diff.max())
    else:
        np.testing.assert_array_equal(rows, rest)


def test_a_damaged_state_is_refused_on_another_platform(runs, tmp_path):
    """A state saved on x86_64-linux with one payload byte changed, restored under wine: the
    FMU refuses it (checksum) and says so; the driver exits with 3."""
    runs.driver("fmi3_clocked", "x86_64-linux")
    ps, cs = runs.states("fmi3_clocked", "x86_64-linux")
    blob = bytearray(ps.read_bytes())
    blob[-9] ^= 0x01
    bad = tmp_path / "plant.state"
    bad.write_bytes(bytes(blob))
    plant, ctrl, v = LOOPS["fmi3_clocked"]
    stdin = driver_input(
        runs.extracted[(plant, v)],
        runs.extracted[(ctrl, v)],
        "x86_64-windows",
        v,
        h=H,
        n_steps=N_STEPS,
        state=("load", STATE_TICK, bad, cs),
    )
    proc = runs.drivers.run("x86_64-windows", stdin)
    assert proc.returncode == 3, proc.stderr
    assert "serialized state refused" in proc.stderr
    assert re.search(r"checksum|CRC", proc.stderr, re.I), proc.stderr


# ---- bad input ------------------------------------------------------------------------------


def test_unknown_platform_is_an_error_listing_the_valid_ones():
    from robotfmu.builder import build_fmus

    with pytest.raises(ValueError, match="unknown platform 'arm64-linux'") as e:
        build_fmus("puma560", platforms="x86_64-linux,arm64-linux")
    for name in ALL:
        assert name in str(e.value)


def test_missing_toolchain_names_the_package_and_leaves_no_output(tmp_path, monkeypatch, capsys):
    """``robotfmu build --platforms all`` without the aarch64 cross compiler: exit 2, the
    message names the Debian packages, --out is not created."""
    from robotfmu import cli

    real = shutil.which
    monkeypatch.setattr(
        pf.shutil, "which", lambda c: None if c.startswith("aarch64-linux-gnu-") else real(c)
    )
    out = tmp_path / "dist"
    rc = cli.main(["build", "--platforms", "all", "--out", str(out), "--quiet"])
    assert rc == 2
    assert "apt-get install gcc-aarch64-linux-gnu libc6-dev-arm64-cross" in capsys.readouterr().err
    assert not out.exists()


def test_missing_toolchain_message(monkeypatch):
    monkeypatch.setattr(pf.shutil, "which", lambda c: None)
    with pytest.raises(pf.BuildError) as e:
        pf.check_toolchains(["x86_64-windows", "aarch64-linux"])
    msg = str(e.value)
    pkgs = "gcc-aarch64-linux-gnu gcc-mingw-w64-x86-64-win32 libc6-dev-arm64-cross"
    assert f"apt-get install {pkgs}" in msg
    assert "x86_64-windows ('x86_64-w64-mingw32-gcc-win32' not found)" in msg


def test_sanitize_is_for_the_host_binary_only():
    from robotfmu.builder import build_fmu, known_specs
    from robotfmu.description import load_robot

    with pytest.raises(ValueError, match="host's binary only"):
        build_fmu(
            known_specs()["plant"], load_robot("puma560"), "3.0", sanitize=True, platforms="all"
        )


def test_fmi2_build_note_for_aarch64(tmp_path, capsys):
    """An FMI 2.0 build asked for aarch64-linux says that FMI 2.0 has no name for it."""
    from robotfmu import cli

    args = ["build", "--which", "plant", "--fmi-version", "2", "--out", str(tmp_path)]
    assert cli.main([*args, "--platforms", "host,aarch64-linux", "--quiet"]) == 0
    assert "FMI 2.0 has no platform name for aarch64-linux" in capsys.readouterr().out
    with zipfile.ZipFile(tmp_path / "puma560_plant_fmi2.fmu") as z:
        assert [n for n in z.namelist() if n.startswith("binaries/")] == [
            "binaries/linux64/puma560_plant.so"
        ]


def test_a_missing_tool_skips_here_and_fails_under_ci(monkeypatch):
    """The one rule of tests/platform_tools.py: skip with the reason, fail under CI=true."""
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="wine not found"):
        skip_or_fail("wine not found")
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI=true: this test must run, but wine"):
        skip_or_fail("wine not found")


def test_fmi2_for_aarch64_alone_is_an_error(tmp_path):
    """FMI 2.0 has no platform name for aarch64-linux: an FMI 2.0 build for it alone builds
    nothing and says why."""
    from robotfmu.builder import build_fmus

    with pytest.raises(ValueError, match="FMI 2.0 has no platform name for aarch64-linux"):
        build_fmus("puma560", ["2.0"], ["plant"], out_dir=tmp_path, platforms="aarch64-linux")
    assert list(tmp_path.iterdir()) == []
