"""robotfmu's persistent FMU caches (src/robotfmu/master/cachedir.py, mdcache.py, unzip.py)
and fmpy's prototypes derived on first use (fmi_calls._PrototypesOnFirstUse).

A cache must never change a result: a hit gives the same FmuDescription and the same run bit for bit
as a miss and as no cache at all; a corrupt or truncated entry is ignored and written anew; a
changed FMU gets an entry of its own; concurrent writers leave whole entries; the size bound
removes the least recently used entries (never one in use); a fallback folder somebody else
controls is refused. Runs here use engine="python": a fresh cache folder holds no compiled
kernel, and these tests are about loading, not stepping (tests/test_native.py compares the
engines).
"""

from __future__ import annotations

import hashlib
import os
import pickle
import stat
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
from cosim_helpers import assert_same_run, quiet_run

from robotfmu.closed_loop import robot_connections
from robotfmu.master import (
    ConfigurationError,
    CoSimulation,
    cachedir,
    fmi_calls,
    fmu_description,
    mdcache,
    schedule,
    unzip,
)
from robotfmu.master.fmu_description import describe


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """An empty cache folder for this test (the FMU caches on, default bound). The builder's
    object cache is off: an FMU the test is the first to build (the session's build fixture
    builds on first use) writes nothing into the folder."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("ROBOTFMU_CACHE_DIR", str(folder))
    monkeypatch.setenv("ROBOTFMU_OBJECT_CACHE", "0")
    for var in ("ROBOTFMU_FMU_CACHE", "ROBOTFMU_FMU_CACHE_MB"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(cachedir, "_USABLE", {})
    monkeypatch.setattr(mdcache, "RECENT", mdcache.OrderedDict())  # entries loaded in-process
    monkeypatch.setattr(schedule, "SCHEDULES", schedule.OrderedDict())  # and schedules
    return folder


def _pair(plant: str, ctrl: str, stop: float = 0.1, cache: bool = True) -> CoSimulation:
    sim = CoSimulation(step_size=0.01, stop_time=stop)
    sim.add_fmu("plant", plant, start_values={"q_start2": 0.1}, cache=cache)
    sim.add_fmu("controller", ctrl, start_values={"delay": 1, "method": "tustin"}, cache=cache)
    sim.connect_all(robot_connections(6))
    return sim


def _run(sim: CoSimulation):
    return quiet_run(sim.run, record=["plant.q2", "controller.V2"], engine="python")


def _spec_fields(spec) -> tuple:
    return (
        spec.version,
        spec.start_values,
        spec.variables,
        spec.clocks,
        spec.interface,
        spec.guid,
        spec.model_identifier,
        spec.default_tolerance,
        spec.value_names,
        spec.xml_crc,
    )


def _no_fmpy_reads(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("fmpy.read_model_description called on a cache hit")

    monkeypatch.setattr(fmu_description, "read_model_description", refuse)


@pytest.mark.parametrize("version", [3, 2])
def test_cache_hit_equals_miss_and_no_cache(built_fmus, cache, monkeypatch, version):
    """First add_fmu: a miss (fmpy reads the XML, the entry is written, the binaries are
    unzipped into the cache); second: a hit that calls no fmpy reader and unzips nothing.
    Both give the FmuDescription of add_fmu(cache=False) and its run bit for bit."""
    fmus = built_fmus("puma560")
    plant, ctrl = fmus[("plant", version)], fmus[("controller", version)]
    uncached = _pair(plant, ctrl, cache=False)
    assert not cache.exists()  # cache=False touches no cache
    r_none = _run(uncached)
    assert not cache.exists()
    miss = _pair(plant, ctrl)
    r_miss = _run(miss)
    md_entries = sorted(p.name for p in (cache / "md").glob("*.pickle"))
    assert len(md_entries) == 3 and md_entries[-1].startswith("schedule-")  # + the schedule
    entries = [p for p in (cache / "fmus").iterdir() if not p.name.startswith(".")]
    assert len(entries) == 2
    real_reader = fmu_description.read_model_description
    _no_fmpy_reads(monkeypatch)
    calls = []
    monkeypatch.setattr(unzip, "_unzip_entry", lambda *a: calls.append(a))
    hit = _pair(plant, ctrl)
    r_hit = _run(hit)
    assert calls == []
    for name in ("plant", "controller"):
        a, b, c = (s.system.specs[name] for s in (uncached, miss, hit))
        assert _spec_fields(a) == _spec_fields(b) == _spec_fields(c), name
        assert c._md is None  # fmpy's model description was not needed
    assert_same_run(r_none, r_miss, "cache miss")
    assert_same_run(r_none, r_hit, "cache hit")
    monkeypatch.setattr(fmu_description, "read_model_description", real_reader)
    spec = hit.system.specs["controller"]
    assert spec.md.guid == spec.guid  # read on demand


@pytest.mark.parametrize("version", [3, 2])
def test_read_description_equals_fmpy(built_fmus, cache, monkeypatch, version):
    """read_description: fmpy's FMI version, model identifier and, per variable, value
    reference, type, causality, variability and start (clocks apart); a second read is a hit
    that calls no fmpy reader; bad paths are ConfigurationErrors naming the path."""
    from fmpy import read_model_description

    from robotfmu.master import read_description

    path = built_fmus("puma560")[("controller", version)]
    md = read_model_description(path)
    info = read_description(path)
    assert (info.fmi_version, info.model_identifier, info.guid) == (
        md.fmiVersion,
        md.coSimulation.modelIdentifier,
        md.guid,
    )
    want = {
        v.name: (v.valueReference, v.type, v.causality, v.variability, v.start)
        for v in md.modelVariables
        if v.type != "Clock"
    }
    got = {
        n: (v.vr, v.type, v.causality, v.variability, v.start) for n, v in info.variables.items()
    }
    assert got == want and len(got) > 20
    inputs = {v.name for v in md.modelVariables if v.type == "Clock" and v.causality == "input"}
    assert set(info.clocks) == inputs and len(inputs) == (version == 3)
    _no_fmpy_reads(monkeypatch)
    again = read_description(Path(path))
    assert {n: (v.vr, v.type, v.start) for n, v in again.variables.items()} == {
        n: w[:2] + w[4:] for n, w in want.items()
    }
    with pytest.raises(ConfigurationError, match="no such file or directory: .*nothing.fmu"):
        read_description(cache / "nothing.fmu")
    with pytest.raises(ConfigurationError, match="must be a str or os.PathLike"):
        read_description(3)  # type: ignore[arg-type]
    junk = cache / "junk.fmu"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ConfigurationError, match="cannot read the model description of .*junk"):
        read_description(junk)


def test_corrupt_md_entry_is_ignored_and_rewritten(built_fmus, cache):
    """Truncated, garbage, a foreign object and an entry stored under another key: each is
    ignored (the FMU is read again, the same spec) and replaced by a whole entry."""
    ctrl = built_fmus("puma560")[("controller", 3)]
    good = describe("c", ctrl, {}, {})
    (entry,) = (cache / "md").glob("*.pickle")
    whole = entry.read_bytes()
    key = entry.stem

    def sealed(payload: bytes) -> bytes:  # an entry whose checksum is right
        return mdcache._MAGIC + hashlib.sha256(payload).digest() + payload

    other = sealed(pickle.dumps(("0" * 40, good._derived)))
    for bad in (
        whole[: len(whole) // 2],
        b"garbage",
        sealed(b"\x80\x05junk"),
        sealed(pickle.dumps((key, {"not": "Derived"}))),
        other,
        b"",
    ):
        entry.write_bytes(bad)
        mdcache.RECENT.clear()  # as in a new process: only the file
        assert mdcache.load(key, fmu_description.ModelInfo) is None
        again = describe("c", ctrl, {}, {})
        assert _spec_fields(again) == _spec_fields(good)
        assert again._md is not None  # read by fmpy, not from the bad entry
        assert entry.read_bytes() == whole  # rewritten whole
    assert mdcache.load(key, fmu_description.ModelInfo) is not None


def _rezip(src: str, dst: Path, edit) -> Path:
    """A copy of the FMU ``src`` with every member passed through ``edit(name, data)``."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, edit(info.filename, zin.read(info.filename)))
    return dst


def test_changed_fmu_gets_a_new_entry(built_fmus, cache, tmp_path):
    """Another modelDescription.xml is another md entry (and its own spec); another binary is
    another unzip entry; an FMU rewritten after add_fmu is refused by the run, not loaded."""
    plant = built_fmus("puma560")[("plant", 3)]
    a = describe("p", plant, {}, {})

    def new_default(name, data):  # a comment after the root element: other bytes, same model
        return data + b"<!-- changed -->\n" if name == "modelDescription.xml" else data

    changed = _rezip(plant, tmp_path / "changed.fmu", new_default)
    b = describe("p", str(changed), {}, {})
    assert len(list((cache / "md").glob("*.pickle"))) == 2
    assert a._md is not None and b._md is not None  # both were misses
    assert b.xml_crc != a.xml_crc

    u = unzip.Unzipped()
    try:
        f1 = u.folder(plant, "p")
    finally:
        u.cleanup()
    relinked = _rezip(
        plant, tmp_path / "relinked.fmu", lambda n, d: d + b"\0" if n.startswith("binaries/") else d
    )
    u = unzip.Unzipped()
    try:
        f2 = u.folder(str(relinked), "p")
    finally:
        u.cleanup()
    assert Path(f1).parent == Path(f2).parent == cache / "fmus" and f1 != f2

    sim = CoSimulation(step_size=0.01, stop_time=0.02)
    target = tmp_path / "plant.fmu"
    target.write_bytes(Path(plant).read_bytes())
    sim.add_fmu("plant", str(target))
    target.write_bytes(changed.read_bytes())
    with pytest.raises(ConfigurationError, match="changed since add_fmu"):
        quiet_run(sim.run, engine="python")


def test_cache_off_by_environment(built_fmus, cache, monkeypatch):
    """ROBOTFMU_FMU_CACHE=0: nothing is written, the FMUs are unzipped into temporary
    folders that the run removes, the run is the same."""
    fmus = built_fmus("puma560")
    plant, ctrl = fmus[("plant", 2)], fmus[("controller", 2)]
    r_on = _run(_pair(plant, ctrl))
    monkeypatch.setenv("ROBOTFMU_FMU_CACHE", "0")
    import shutil

    shutil.rmtree(cache)
    made = []
    real = unzip.tempfile.mkdtemp
    monkeypatch.setattr(unzip.tempfile, "mkdtemp", lambda **k: made.append(real(**k)) or made[-1])
    r_off = _run(_pair(plant, ctrl))
    assert not cache.exists()
    assert made and not any(os.path.exists(d) for d in made)
    assert_same_run(r_on, r_off)


def test_unzip_entry_checked_before_use(cache, tmp_path):
    """A cached binary that was truncated or edited is not loaded: the entry is unzipped anew;
    FMUs with resources/ are not cached; binaries in use in this process are shared, except for
    an FMU with canBeInstantiatedOnlyOncePerProcess (a temporary copy: globals of its own)."""
    path = tmp_path / "m.fmu"
    payload = os.urandom(5000)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", "<x/>")
        z.writestr("binaries/linux64/m.so", payload)
        z.writestr("sources/m.c", "int x;")
    u = unzip.Unzipped()
    folder = Path(u.folder(str(path), "m"))
    assert folder.parent == cache / "fmus"
    so = folder / "binaries" / "linux64" / "m.so"
    assert so.read_bytes() == payload and not (folder / "sources").exists()
    v = unzip.Unzipped()  # in use by u: the same entry (one loaded library, as FMI allows)
    assert Path(v.folder(str(path), "m")) == folder
    v.cleanup()
    assert so.exists()  # the entry stays
    v = unzip.Unzipped()  # ... unless the FMU can be instantiated only once per process
    other = Path(v.folder(str(path), "m", once_per_process=True))
    assert (
        other.parent != cache / "fmus" and (other / "binaries/linux64/m.so").read_bytes() == payload
    )
    v.cleanup()
    assert not other.exists()
    u.cleanup()
    for damage in (payload[:100], payload[:-1] + bytes([payload[-1] ^ 1])):
        so.write_bytes(damage)
        w = unzip.Unzipped()
        assert Path(w.folder(str(path), "m")) == folder
        assert so.read_bytes() == payload
        w.cleanup()
    res = tmp_path / "r.fmu"
    with zipfile.ZipFile(res, "w") as z:
        z.writestr("modelDescription.xml", "<x/>")
        z.writestr("binaries/linux64/r.so", b"r")
        z.writestr("resources/t.csv", b"1")
    w = unzip.Unzipped()
    fr = Path(w.folder(str(res), "r"))
    assert fr.parent != cache / "fmus" and (fr / "resources/t.csv").read_bytes() == b"1"
    w.cleanup()
    assert not fr.exists()


_WRITER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    from robotfmu.master import mdcache, fmu_description, unzip
    fmu, out = sys.argv[1], Path(sys.argv[2])
    xml, build = fmu_description.read_sources("c", fmu)
    key = mdcache.cache_key(xml, build)
    md = fmu_description._read_md("c", fmu, xml, build)
    obj = fmu_description.derive("c", fmu, md, xml, pickled=True)
    u = unzip.Unzipped()
    folder = u.folder(fmu, "c")
    seen = set()
    entry = None
    for i in range(300):
        mdcache.store(key, obj)
        entry = entry or next(Path(folder).parent.parent.joinpath("md").glob("*.pickle"))
        seen.add(entry.read_bytes())
    u.cleanup()
    out.write_text(str(len(seen)) + " " + folder)
    """
)


def test_concurrent_writers_leave_whole_entries(built_fmus, cache, tmp_path):
    """Two processes describe and unzip the same FMU into one empty cache at once, each
    rewriting the md entry 300 times while reading it: every read sees the one whole entry,
    both use the same unzip entry, no temporary file or folder is left."""
    ctrl = built_fmus("puma560")[("controller", 3)]
    env = {**os.environ, "ROBOTFMU_CACHE_DIR": str(cache)}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _WRITER, ctrl, str(tmp_path / f"out{i}")],
            env=env,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    for p in procs:
        assert p.wait(timeout=120) == 0, p.stderr.read()
    outs = [(tmp_path / f"out{i}").read_text().split(" ", 1) for i in range(2)]
    assert [n for n, _ in outs] == ["1", "1"]  # one distinct content ever read
    assert outs[0][1] == outs[1][1]
    (entry,) = (cache / "md").iterdir()
    assert mdcache.load(entry.stem, fmu_description.ModelInfo) is not None
    assert [p.name for p in (cache / "fmus").iterdir()] == [Path(outs[0][1]).name]


def test_size_bound_removes_least_recently_used(cache, tmp_path, monkeypatch):
    """With a bound of 12 kB and entries of 5 kB: after each new unzip entry the least recently
    used ones go until the rest fit; an entry a session holds stays; md entries likewise."""
    monkeypatch.setenv("ROBOTFMU_FMU_CACHE_MB", "0.012")
    fmus = []
    for i in range(4):
        p = tmp_path / f"f{i}.fmu"
        with zipfile.ZipFile(p, "w") as z:
            z.writestr("modelDescription.xml", "<x/>")
            z.writestr(f"binaries/linux64/f{i}.so", os.urandom(5000))
        fmus.append(str(p))
    held = unzip.Unzipped()
    f0 = Path(held.folder(fmus[0], "f0"))  # held during the rest
    folders = [f0]
    for i, p in enumerate(fmus[1:3], 1):
        u = unzip.Unzipped()
        folders.append(Path(u.folder(p, f"f{i}")))
        u.cleanup()
        os.utime(folders[-1] / unzip._LOCK, (1000.0 + i, 1000.0 + i))  # f1 older than f2
    os.utime(f0 / unzip._LOCK, (1.0, 1.0))  # the oldest, but held
    # total 15 kB > 12 kB: f1 (the oldest not held) was removed when f2 was written
    assert [f.exists() for f in folders] == [True, False, True]
    u = unzip.Unzipped()
    f3 = Path(u.folder(fmus[3], "f3"))
    u.cleanup()
    assert [f.exists() for f in (*folders, f3)] == [True, False, False, True]
    held.cleanup()
    assert not any(p.name.startswith((".tmp-", ".trash-")) for p in (cache / "fmus").iterdir())

    monkeypatch.setenv("ROBOTFMU_FMU_CACHE_MB", "0.0025")
    for i in range(4):
        mdcache.store(f"{i:040d}", b"x" * 1000)
        os.utime(cache / "md" / f"{i:040d}.pickle", (100.0 + i, 100.0 + i))
    assert sorted(p.stem[-1] for p in (cache / "md").iterdir()) == ["2", "3"]


def test_fallback_folder_must_be_private(tmp_path, monkeypatch):
    """The cache cannot be written: the fallback in the temporary directory is used only if it
    is this user's own and nobody else can write it; else no cache at all (and the FMUs load
    from temporary folders as without cache)."""
    blocked = tmp_path / "file"
    blocked.write_text("not a folder")
    monkeypatch.setenv("ROBOTFMU_CACHE_DIR", str(blocked / "cache"))
    fallback = tmp_path / "fallback"
    monkeypatch.setattr(cachedir, "fallback_dir", lambda: fallback)
    monkeypatch.setattr(cachedir, "_USABLE", {})
    fallback.mkdir(mode=0o777)
    fallback.chmod(0o777)  # world-writable: refused
    assert cachedir.private_fallback() is None and cachedir.usable_dir("md") is None
    if os.getuid() == 0:  # another user's folder, even without write bits for others
        fallback.chmod(0o700)
        os.chown(fallback, 1, 1)
        monkeypatch.setattr(cachedir, "_USABLE", {})
        assert cachedir.private_fallback() is None and cachedir.usable_dir("md") is None
        os.chown(fallback, 0, 0)
    fallback.chmod(0o700)
    monkeypatch.setattr(cachedir, "_USABLE", {})
    assert cachedir.private_fallback() == fallback
    assert cachedir.usable_dir("md") == fallback / "md"
    assert stat.S_IMODE(os.stat(fallback).st_mode) == 0o700


@pytest.mark.parametrize("version", [2, 3])
def test_prototypes_on_first_use_equal_fmpys(built_fmus, tmp_path, monkeypatch, version):
    """Every instance gets exactly the ctypes prototypes fmpy's own _loadFunctions derives
    (every FMI function: name, argument names and types, result), each on first use, derived
    once per process."""
    from fmpy import extract, fmi2, fmi3, read_model_description

    path = built_fmus("puma560")[("plant", version)]
    md = read_model_description(path)
    folder = extract(path, unzipdir=str(tmp_path / "x"))
    kw = dict(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier)
    monkeypatch.setattr(fmi_calls, "_C_SIGNATURES", {})
    ours = fmi_calls.FMU2Slave if version == 2 else fmi_calls.FMU3Slave
    theirs = fmi2.FMU2Slave if version == 2 else fmi3.FMU3Slave
    reference = theirs(**kw)
    first, second = ours(**kw), ours(**kw)
    assert len(first._functions) == len(second._functions) == 0  # typed on first use
    for fmu in (first, second):
        for name, f in reference._functions.items():
            g = fmu._functions[name]
            assert (g.__name__, g.argnames, g.argtypes, g.restype) == (
                f.__name__,
                f.argnames,
                f.argtypes,
                f.restype,
            ), name
        assert fmu._functions.keys() == reference._functions.keys()
    assert fmi_calls._C_SIGNATURES[ours].keys() == reference._functions.keys()
    assert len(reference._functions) >= (34 if version == 2 else 60)
    other = "fmi3DoStep" if version == 2 else "fmi2DoStep"
    for missing in ("fmi3NoSuchFunction", "fmi2NoSuchFunction", other, "freeLibrary"):
        with pytest.raises(KeyError):
            second._functions[missing]
    for fmu in (reference, first, second):
        fmu.freeLibrary()


def test_schedules_and_plans_kept_per_configuration(tmp_path, cache, monkeypatch):
    """The evaluation order is kept per configuration: the same FMUs and connections in a new
    CoSimulation reuse it (by the model descriptions' cache keys; in a new process from its
    md/ entry, a damaged one derived again), other connections or an FMU added with
    cache=False do not; a session's runs with the same settings share one plan
    and runs with other settings get their own; canBeInstantiatedOnlyOncePerProcess is read."""
    from master_fakes import install_fakes

    from robotfmu.master.graph import build_schedule

    fakes = install_fakes(monkeypatch, tmp_path / "fakes")
    schedule.SCHEDULES.clear()  # (memos only: clearing them changes no result)
    schedule.PLANS.clear()

    def loop(connections, cache=True):
        sim = CoSimulation(step_size=0.01, stop_time=0.05)
        sim.add_fmu("plant", fakes["integrator"], start_values={"w": 0.0}, cache=cache)
        sim.add_fmu("ctrl", fakes["sampler"], cache=cache)
        sim.connect(connections)
        return sim

    a, b = loop({"plant.x": "ctrl.e", "ctrl.v": "plant.u"}), loop({"ctrl.v": "plant.u"})
    sa, sb = a.schedule(), b.schedule()
    assert len(schedule.SCHEDULES) == 2 and sa != sb
    again = loop({"plant.x": "ctrl.e", "ctrl.v": "plant.u"})
    assert again.schedule() == sa and len(schedule.SCHEDULES) == 2
    for sim in (a, b):
        interfaces = {n: s.interface for n, s in sim.system.specs.items()}
        assert sim.schedule() == build_schedule(interfaces, sim.system.connections)
    uncached = loop({"plant.x": "ctrl.e", "ctrl.v": "plant.u"}, cache=False)
    assert uncached.schedule() == sa and len(schedule.SCHEDULES) == 2  # kept in the sim only
    # across processes: each shared schedule is an md/ entry, read instead of derived
    entries = sorted((cache / "md").glob("schedule-*.pickle"))
    assert len(entries) == 2
    schedule.SCHEDULES.clear()
    mdcache.RECENT.clear()  # as in a new process: only the files
    monkeypatch.setattr(schedule, "build_schedule", None)  # not called
    assert loop({"plant.x": "ctrl.e", "ctrl.v": "plant.u"}).schedule() == sa
    assert loop({"ctrl.v": "plant.u"}).schedule() == sb
    for entry in entries:  # a damaged entry: derived again and rewritten
        entry.write_bytes(entry.read_bytes()[:-3] + b"xyz")
    schedule.SCHEDULES.clear()
    mdcache.RECENT.clear()
    monkeypatch.setattr(schedule, "build_schedule", build_schedule)
    assert loop({"plant.x": "ctrl.e", "ctrl.v": "plant.u"}).schedule() == sa
    loaded = [mdcache.load(entry.stem, list) for entry in entries]
    assert sorted(loaded, key=lambda x: x is None) == [sa, None]  # sb's is still damaged
    with a.session() as s:
        r1 = quiet_run(s.run, engine="python")
        r2 = quiet_run(s.run, engine="python")
        r3 = quiet_run(s.run, engine="python", stop_time=0.03)
    assert len(schedule.PLANS) == 2
    assert_same_run(r1, r2)
    assert r3.n_ticks == 4 and r1.n_ticks == 6
    assert not a.system.specs["plant"].once_per_process
    # the loaded entry is shared in this process: one FMU's clock interval is not another's
    fast = CoSimulation(step_size=0.01, stop_time=0.05)
    fast.add_fmu("ctrl", fakes["sampler"], clock_intervals={"tick": 0.03})
    fast.add_fmu("ctrl2", fakes["sampler"])
    (c3,), (c2,) = (fast.system.specs[n].clocks.values() for n in ("ctrl", "ctrl2"))
    assert (c3.interval, c3.user_interval, c2.interval, c2.user_interval) == (0.03, 1, 0.02, 0)
    assert [fast.system.specs[n].interface.name for n in ("ctrl", "ctrl2")] == ["ctrl", "ctrl2"]
    assert fast.system.specs["ctrl"]._derived is fast.system.specs["ctrl2"]._derived
    xml = (fakes["integrator"] / "modelDescription.xml").read_text()
    once = tmp_path / "once"
    once.mkdir()
    (once / "modelDescription.xml").write_text(
        xml.replace("<CoSimulation ", '<CoSimulation canBeInstantiatedOnlyOncePerProcess="true" ')
    )
    assert describe("p", str(once), {}, {}).once_per_process
