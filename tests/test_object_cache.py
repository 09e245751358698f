"""The FMU builder's object cache (robotfmu.builder.objcache): a unit is compiled once per key,
a changed header recompiles exactly the units that include it, a damaged or foreign entry is
never linked, and the binaries are the same bytes with the cache, without it and as one
``cc *.c`` call. The compiler is a wrapper script that logs each call (and whether it saw
``LD_PRELOAD``) before running gcc; most tests build a tiny library of three units, one real
FMU build runs at -O0."""

from __future__ import annotations

import os
import stat
import subprocess
import threading
from pathlib import Path

import pytest

from robotfmu.builder import objcache
from robotfmu.builder import platforms as pf
from robotfmu.builder.source_tree import BuildError

HOST = pf.host_platform()
UNITS = {
    "a.c": '#include "x.h"\nint fa(void) { return X + 1; }\n',
    "b.c": '#include "y.h"\nint fb(void) { return Y * 2; }\n',
    "c.c": "int fc(int k) { return k - 3; }\n",
    "x.h": "#define X 40\n",
    "y.h": "#define Y 21\n",
}


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """An empty cache folder of this test's own, the object cache on, unbounded."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("ROBOTFMU_CACHE_DIR", str(folder))
    for var in ("ROBOTFMU_OBJECT_CACHE", "ROBOTFMU_OBJECT_CACHE_MB"):
        monkeypatch.delenv(var, raising=False)
    return folder / objcache.SUBDIR


class Wrapper:
    """A ``cc`` that logs its arguments, then runs gcc."""

    def __init__(self, folder: Path):
        self.log = folder / "cc.log"
        self.path = folder / "cc"
        self.path.write_text(
            f'#!/bin/sh\necho "$* ${{LD_PRELOAD+LD_PRELOAD}}" >> {self.log}\nexec gcc "$@"\n'
        )
        self.path.chmod(0o755)

    def calls(self) -> list[str]:
        return self.log.read_text().splitlines() if self.log.exists() else []

    def compiled(self) -> list[str]:
        """The units compiled (``-c``) since the last :meth:`reset`, sorted."""
        return sorted(c.split(" -c ")[1].split()[0] for c in self.calls() if " -c " in c)

    def reset(self) -> None:
        self.log.unlink(missing_ok=True)


@pytest.fixture
def cc(tmp_path) -> Wrapper:
    return Wrapper(tmp_path)


@pytest.fixture
def sources(tmp_path) -> Path:
    d = tmp_path / "sources"
    d.mkdir()
    for name, text in UNITS.items():
        (d / name).write_text(text)
    return d


def build(sources: Path, cc: Wrapper, out: Path) -> bytes:
    out.parent.mkdir(parents=True, exist_ok=True)
    pf.compile_binary(sources, out, HOST, cc=str(cc.path))
    return out.read_bytes()


def entries(cache: Path) -> list[Path]:
    return sorted(cache.glob("*.o"))


def test_a_second_build_compiles_nothing_and_gives_the_same_bytes(sources, cc, cache, tmp_path):
    first = build(sources, cc, tmp_path / "1" / "lib.so")
    assert cc.compiled() == ["a.c", "b.c", "c.c"]
    assert len(entries(cache)) == 3
    cc.reset()
    assert build(sources, cc, tmp_path / "2" / "lib.so") == first
    assert cc.compiled() == []
    assert sum(" -E " in c for c in cc.calls()) == 3  # each unit's key: its preprocessed text


def test_a_changed_header_recompiles_exactly_its_units(sources, cc, cache, tmp_path):
    first = build(sources, cc, tmp_path / "1" / "lib.so")
    (sources / "x.h").write_text("#define X 41\n")
    cc.reset()
    changed = build(sources, cc, tmp_path / "2" / "lib.so")
    assert cc.compiled() == ["a.c"]
    assert changed != first
    (sources / "x.h").write_text(UNITS["x.h"])  # back: every object cached
    cc.reset()
    assert build(sources, cc, tmp_path / "3" / "lib.so") == first
    assert cc.compiled() == []


def test_another_flag_is_another_key(sources, cc, cache, tmp_path):
    build(sources, cc, tmp_path / "1" / "lib.so")
    cc.reset()
    pf.compile_binary(sources, tmp_path / "lib.so", HOST, ("-O0",), cc=str(cc.path))
    assert cc.compiled() == ["a.c", "b.c", "c.c"]


def _flip(entry: Path) -> None:
    data = bytearray(entry.read_bytes())
    data[-100] ^= 0x01
    entry.write_bytes(bytes(data))


def _cut(entry: Path) -> None:
    entry.write_bytes(entry.read_bytes()[:-100])


def _garbage(entry: Path) -> None:
    entry.write_bytes(b"\x7fELF not an entry")


@pytest.mark.parametrize("damage", [_flip, _cut, _garbage], ids=["flipped", "cut", "garbage"])
def test_a_damaged_entry_is_compiled_again_never_linked(sources, cc, cache, tmp_path, damage):
    first = build(sources, cc, tmp_path / "1" / "lib.so")
    for entry in entries(cache):
        damage(entry)
    cc.reset()
    assert build(sources, cc, tmp_path / "2" / "lib.so") == first
    assert cc.compiled() == ["a.c", "b.c", "c.c"]
    cc.reset()  # ... and written anew: the next build takes them
    assert build(sources, cc, tmp_path / "3" / "lib.so") == first
    assert cc.compiled() == []


def _writable_by_group(entry: Path) -> None:
    _flip(entry)  # were it linked, the binary would differ
    entry.chmod(entry.stat().st_mode | stat.S_IWGRP)


def _symlink(entry: Path) -> None:
    target = entry.with_name("elsewhere")
    entry.rename(target)
    _flip(target)
    entry.symlink_to(target)


@pytest.mark.parametrize("foreign", [_writable_by_group, _symlink], ids=["group-w", "symlink"])
def test_an_entry_that_is_not_private_is_refused_with_a_warning(
    sources, cc, cache, tmp_path, foreign
):
    first = build(sources, cc, tmp_path / "1" / "lib.so")
    for entry in entries(cache):
        foreign(entry)
    cc.reset()
    with pytest.warns(UserWarning, match="does not use the object cache entry .*: it "):
        again = build(sources, cc, tmp_path / "2" / "lib.so")
    assert again == first
    assert cc.compiled() == ["a.c", "b.c", "c.c"]
    for entry in entries(cache):  # replaced by private files
        st = os.lstat(entry)
        assert stat.S_ISREG(st.st_mode) and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def test_the_cache_off_writes_nothing_and_gives_the_same_bytes(
    sources, cc, cache, tmp_path, monkeypatch
):
    cached = build(sources, cc, tmp_path / "1" / "lib.so")
    monkeypatch.setenv("ROBOTFMU_OBJECT_CACHE", "off")
    for entry in entries(cache):
        entry.unlink()
    cc.reset()
    assert build(sources, cc, tmp_path / "2" / "lib.so") == cached
    assert cc.compiled() == ["a.c", "b.c", "c.c"]
    assert not any(" -E " in c for c in cc.calls())
    assert entries(cache) == []


def test_the_same_bytes_as_one_compiler_call(sources, cc, cache, tmp_path):
    """One ``gcc`` call on every .c (the builder before the cache) links the same library."""
    p = pf.PLATFORMS[HOST]
    out = tmp_path / "1" / "lib.so"
    out.parent.mkdir()
    cmd = ["gcc", *pf.COMMON_CFLAGS, *p.cflags, "-I.", "a.c", "b.c", "c.c"]
    cmd += ["-shared", "-static-libgcc", "-o", str(out), *p.ldflags]
    subprocess.run(cmd, check=True, cwd=sources)
    assert build(sources, cc, tmp_path / "2" / "lib.so") == out.read_bytes()


def test_a_compile_error_names_the_file_and_leaves_no_entry(sources, cc, cache, tmp_path):
    (sources / "d.c").write_text("int fd(void) { return }\n")
    (sources / "e.c").write_text("int fe(void) { int unused; return 0; }\n")  # -Werror
    with pytest.raises(BuildError, match=r"compiling lib\.so failed \(x86_64-linux\)") as e:
        build(sources, cc, tmp_path / "lib.so")
    msg = str(e.value)
    assert "d.c:1:" in msg and "-c d.c" in msg
    assert "e.c:1:" in msg and "-Werror" in msg and "unused" in msg
    assert "-c a.c" not in msg  # only the failed units' commands
    assert len(entries(cache)) == 3  # a, b, c; nothing of d or e
    assert not (tmp_path / "lib.so").exists()


def test_the_compiler_runs_without_ld_preload(sources, cc, cache, tmp_path, monkeypatch):
    monkeypatch.setenv("LD_PRELOAD", "")
    build(sources, cc, tmp_path / "lib.so")
    assert cc.calls() and not any("LD_PRELOAD" in c for c in cc.calls())


def test_concurrent_builders_compile_each_unit_once(sources, cc, cache, tmp_path):
    """Builders of the same units at once (threads here, processes alike: the lock is an
    ``flock`` per open file) wait for each other's object rather than compile it again."""
    outs = [tmp_path / str(k) / "lib.so" for k in range(4)]
    threads = [threading.Thread(target=build, args=(sources, cc, out)) for out in outs]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert cc.compiled() == ["a.c", "b.c", "c.c"]
    assert len({out.read_bytes() for out in outs}) == 1


def test_the_size_bound_removes_the_least_recently_used(sources, cc, cache, tmp_path, monkeypatch):
    build(sources, cc, tmp_path / "1" / "lib.so")
    size = max(e.stat().st_size for e in entries(cache))
    monkeypatch.setenv("ROBOTFMU_OBJECT_CACHE_MB", str(1.5 * size / 1e6))
    (sources / "c.c").write_text("int fc(int k) { return k - 4; }\n")
    build(sources, cc, tmp_path / "2" / "lib.so")
    assert len(entries(cache)) == 1  # the one just written


def test_jobs_are_the_usable_cores():
    assert objcache.jobs() == len(os.sched_getaffinity(0))


def test_an_fmu_built_again_compiles_nothing_same_bytes_cache_on_or_off(
    cc, cache, tmp_path, monkeypatch
):
    """A real FMU (planar2's plant, FMI 3.0, at -O0 for a quick compile)."""
    from robotfmu.builder import compile as bc
    from robotfmu.builder.compile import build_fmu, known_specs
    from robotfmu.description import load_robot

    real = bc.compile_sources
    monkeypatch.setattr(
        bc, "compile_sources", lambda *a, **k: real(*a, **{**k, "cc": str(cc.path)})
    )
    spec, robot = known_specs()["plant"], load_robot("planar2")
    fmus, compiled = {}, {}
    for name, on in (("cold", "1"), ("warm", "1"), ("off", "0")):
        monkeypatch.setenv("ROBOTFMU_OBJECT_CACHE", on)
        cc.reset()
        fmus[name] = build_fmu(spec, robot, "3.0", tmp_path / name, extra_cflags=("-O0",))
        compiled[name] = cc.compiled()
    assert "plant_model.c" in compiled["cold"] and "fmi3_api.c" in compiled["cold"]
    assert compiled["warm"] == [] and compiled["off"] == compiled["cold"]
    assert len({p.read_bytes() for p in fmus.values()}) == 1
