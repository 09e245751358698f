"""Hardening of the master's Python side (issue 19, second round): caches that trust no one
else (the private-folder rule for every cache folder and entry, a checksummed md cache),
resource bounds checked up front, the messages of a bad model description, and start values
shown to reach the FMU (not only accepted)."""

from __future__ import annotations

import os
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from cosim_helpers import quiet_run

from robotfmu.master import (
    ConfigurationError,
    CoSimulation,
    cachedir,
    engine_native,
    fmu_description,
    mdcache,
    unzip,
)
from robotfmu.master.fmu_description import describe, open_archive


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """An empty cache folder for this test (the FMU caches on, default bound)."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("ROBOTFMU_CACHE_DIR", str(folder))
    for var in ("ROBOTFMU_FMU_CACHE", "ROBOTFMU_FMU_CACHE_MB"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(cachedir, "_USABLE", {})
    monkeypatch.setattr(mdcache, "RECENT", mdcache.OrderedDict())
    return folder


def _fields(spec) -> tuple:
    return (spec.version, spec.variables, spec.clocks, spec.interface, spec.guid,
            spec.value_names)  # fmt: skip


# --- md cache integrity -------------------------------------------------------------------


def test_every_flipped_bit_of_an_md_entry_is_caught_and_rewritten(built_fmus, cache):
    """One flipped bit anywhere in an entry (header, checksum, the pickle: names, value
    references, numbers) is never loaded: the model description is read again, the same spec
    comes out and the entry is written whole again."""
    plant = built_fmus("puma560")[("plant", 3)]
    good = describe("p", plant, {}, {})
    (entry,) = (cache / "md").glob("*.pickle")
    whole, key = entry.read_bytes(), entry.stem
    positions = sorted({*range(0, len(whole), max(1, len(whole) // 60)), len(whole) - 1})
    for k, pos in enumerate(positions):
        bad = bytearray(whole)
        bad[pos] ^= 1 << (k % 8)
        entry.write_bytes(bytes(bad))
        mdcache.RECENT.clear()  # as in a new process: only the file
        assert mdcache.load(key, fmu_description.ModelInfo) is None, f"bit {k % 8} of byte {pos}"
        again = describe("p", plant, {}, {})
        assert again._md is not None and _fields(again) == _fields(good)
        assert entry.read_bytes() == whole  # rewritten whole


# --- the private-folder rule --------------------------------------------------------------


def test_a_symlinked_or_shared_cache_folder_is_refused_with_its_name(tmp_path, monkeypatch):
    """ROBOTFMU_CACHE_DIR a symbolic link, or writable by others: refused with a warning naming
    the folder and why, and the private fallback is used instead."""
    real = tmp_path / "real"
    real.mkdir(mode=0o700)
    fallback = tmp_path / "fallback"
    monkeypatch.setattr(cachedir, "fallback_dir", lambda: fallback)
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    for folder, why in ((link, "is a symbolic link"), (shared, "can be written by others")):
        monkeypatch.setenv("ROBOTFMU_CACHE_DIR", str(folder))
        monkeypatch.setattr(cachedir, "_USABLE", {})
        with pytest.warns(UserWarning, match=f"cache folder {re.escape(str(folder))}: it {why}"):
            assert cachedir.usable_dir("md") == fallback / "md"
    assert not (real / "md").exists() and not (shared / "md").exists()


def test_a_planted_md_entry_is_never_unpickled(built_fmus, cache, tmp_path):
    """An md entry writable by others, or a symbolic link to one, with a valid header and
    checksum whose unpickling would run code: never loaded (the marker file never appears)."""
    plant = built_fmus("puma560")[("plant", 3)]
    describe("p", plant, {}, {})
    (entry,) = (cache / "md").glob("*.pickle")
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (Path.touch, (marker,))

    mdcache.store(entry.stem, Evil())  # a valid entry (header, checksum) that runs code
    planted = entry.read_bytes()
    elsewhere = tmp_path / "elsewhere.pickle"
    elsewhere.write_bytes(planted)
    for make in ("writable", "symlink"):
        entry.unlink()
        if make == "writable":
            entry.write_bytes(planted)
            entry.chmod(0o666)
        else:
            entry.symlink_to(elsewhere)
        mdcache.RECENT.clear()
        assert mdcache.load(entry.stem, fmu_description.ModelInfo) is None
        assert not marker.exists()
    entry.unlink()
    entry.write_bytes(planted)  # the user's own file: loaded (what the rule protects is the folder)
    entry.chmod(0o600)
    mdcache.load(entry.stem, fmu_description.ModelInfo)
    assert marker.exists()


def test_the_kernel_is_not_loaded_from_a_shared_folder(tmp_path):
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    with pytest.raises(engine_native.NativeUnavailable, match="can be written by others"):
        engine_native.kernel_library(directory=shared)
    assert list(shared.iterdir()) == []  # nothing compiled into it


def _tiny_fmu(path: Path, payload: bytes) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", "<x/>")
        z.writestr("binaries/linux64/m.so", payload)
    return path


def test_a_symlinked_or_foreign_unzip_entry_is_not_loaded_from(cache, tmp_path):
    """An entry ``fmus/<key>`` that is a symbolic link (to a folder with the very binaries, or
    to a file) or writable by others: the FMU is unzipped into a temporary folder instead;
    no NotADirectoryError."""
    payload = os.urandom(3000)
    path = _tiny_fmu(tmp_path / "m.fmu", payload)
    u = unzip.Unzipped()
    entry = Path(u.folder(str(path), "m"))
    u.cleanup()
    assert entry.parent == cache / "fmus"
    planted = tmp_path / "planted"
    entry.rename(planted)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    for target in (planted, a_file, None):
        if entry.is_symlink():
            entry.unlink()
        if target is None:
            planted.rename(entry)
            entry.chmod(0o777)
        else:
            entry.symlink_to(target)
        u = unzip.Unzipped()
        folder = Path(u.folder(str(path), "m"))
        assert folder.parent != cache / "fmus"
        assert (folder / "binaries/linux64/m.so").read_bytes() == payload
        u.cleanup()


def test_a_binary_larger_than_the_cache_bound_is_not_cached(cache, tmp_path, monkeypatch):
    monkeypatch.setenv("ROBOTFMU_FMU_CACHE_MB", "0.002")  # 2000 bytes
    path = _tiny_fmu(tmp_path / "big.fmu", os.urandom(5000))
    u = unzip.Unzipped()
    folder = Path(u.folder(str(path), "m"))
    assert folder.parent != cache / "fmus"
    assert not (cache / "fmus").exists() or list((cache / "fmus").iterdir()) == []
    u.cleanup()
    assert not folder.exists()


# --- resource bounds ----------------------------------------------------------------------


def test_step_count_and_recording_are_bounded_up_front(built_fmus):
    plant = built_fmus("puma560")[("plant", 3)]
    with pytest.raises(ConfigurationError, match=r"1e\+11 communication steps; one run has at"):
        CoSimulation(step_size=0.01, stop_time=1e9)
    with pytest.raises(ConfigurationError, match=r"at step_size 1e-300 s has 1e\+300 commun"):
        CoSimulation(step_size=1e-300, stop_time=1.0)
    with pytest.raises(ConfigurationError, match="at step_size 5e-324 s has inf communication"):
        CoSimulation(step_size=5e-324, stop_time=1e300)
    sim = CoSimulation(step_size=0.001, stop_time=1e5)  # 1e8 steps: allowed
    sim.add_fmu("plant", plant, start_values={f"V{j}": 0.0 for j in range(1, 7)})
    n_out = len(sim.system.specs["plant"].interface.outputs)  # ... but not recording each of them
    with pytest.raises(ConfigurationError, match=rf"records 100000001 rows of {n_out} variable"):
        sim.run()
    with sim.session() as s:
        with pytest.raises(ConfigurationError, match=r"records 100000001 rows of 1 variable"):
            s.run(record=["plant.q2"])
        assert len(s.run(stop_time=0.01, record=["plant.q2"]).time) == 11  # a normal run


def _fmu_with_xml(path: Path, xml: bytes) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", xml)
    return path


def test_archive_member_names_are_zipfiles_own(tmp_path):
    """open_archive decodes member names as zipfile does: ASCII names, UTF-8 flagged names and
    names in zip's historical cp437 (no UTF-8 flag) give zipfile's own names."""
    path = tmp_path / "names.fmu"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", b"<a/>")
        z.writestr("binaries/x\u00e9.so", b"lib")  # written with the UTF-8 flag
    with open_archive(str(path)) as z:
        assert z.namelist() == ["modelDescription.xml", "binaries/x\u00e9.so"]
    data = bytearray(path.read_bytes())
    for sig, at in ((b"PK\x03\x04", 6), (b"PK\x01\x02", 8)):  # clear the flag: cp437 then
        for m in re.finditer(re.escape(sig), bytes(data)):
            flags = int.from_bytes(data[m.start() + at : m.start() + at + 2], "little")
            data[m.start() + at : m.start() + at + 2] = (flags & ~0x800).to_bytes(2, "little")
    path.write_bytes(bytes(data))
    with zipfile.ZipFile(path) as z:
        theirs = z.namelist()
    assert theirs[1] == "binaries/x\u00e9.so".encode().decode("cp437") != "binaries/x\u00e9.so"
    with open_archive(str(path)) as z:
        assert z.namelist() == theirs
        assert z.read(theirs[1]) == b"lib"


def test_huge_model_descriptions_are_refused_before_parsing(tmp_path, monkeypatch):
    def no_fmpy(*a, **k):
        raise AssertionError("fmpy was asked to parse it")

    monkeypatch.setattr(fmu_description, "read_model_description", no_fmpy)
    big = _fmu_with_xml(tmp_path / "big.fmu", b"<a>" + b" " * (64 * 2**20) + b"</a>")
    with pytest.raises(ConfigurationError, match=r"has 67108871 bytes; robotfmu reads at most"):
        describe("big", str(big), {}, {}, cache=False)
    many = b"".join(b'<V name="v%d" valueReference="%d"/>' % (i, i) for i in range(100_001))
    wide = _fmu_with_xml(tmp_path / "wide.fmu", b"<fmiModelDescription>" + many + b"</fmi>")
    with pytest.raises(ConfigurationError, match=r"declares about 100001 variables"):
        describe("wide", str(wide), {}, {}, cache=False)


def test_a_reference_to_no_variable_is_named(built_fmus, tmp_path):
    """An FMI 3 ModelStructure output whose valueReference no variable has: the message says
    so and names the reference (fmpy's own error is a bare KeyError: "... of X: 1")."""
    ctrl = built_fmus("puma560")[("controller", 3)]
    with zipfile.ZipFile(ctrl) as z:
        xml = z.read("modelDescription.xml").decode()
    bad, n = re.subn(r'(<Output valueReference=")\d+', r"\g<1>987654", xml, count=1)
    assert n == 1
    path = _fmu_with_xml(tmp_path / "bad.fmu", bad.encode())
    with pytest.raises(ConfigurationError, match=r"bad.fmu: it refers to valueReference 987654, "
                       "which no variable has"):  # fmt: skip
        describe("c", str(path), {}, {}, cache=False)


# --- start values reach the FMU -----------------------------------------------------------


def test_start_values_as_strings_and_with_units_reach_the_fmu(built_fmus):
    """("0.5", "rad")-style and "true"/"false" start values are applied, not only accepted:
    q_start2 = (0.5, "rad") starts joint 2 at 0.5; coulomb_friction = "true" changes the
    motion (the friction acts) and "false" gives the default run bit for bit."""
    plant = built_fmus("puma560")[("plant", 3)]
    volts = {f"V{j}": 2.0 for j in range(1, 7)}

    def run(**extra):
        sim = CoSimulation(step_size=0.01, stop_time=0.2)
        sim.add_fmu("plant", plant, start_values={**volts, **extra})
        return quiet_run(sim.run, record=["plant.q2", "plant.q1"], engine="python")

    default = run()
    assert run(q_start2=(0.5, "rad"))["plant.q2"][0] == 0.5
    off, on = run(coulomb_friction="false"), run(coulomb_friction="true")
    np.testing.assert_array_equal(off["plant.q1"], default["plant.q1"])
    assert np.max(np.abs(on["plant.q1"] - off["plant.q1"])) > 1e-6
    np.testing.assert_array_equal(run(coulomb_friction=True)["plant.q1"], on["plant.q1"])


def test_a_symlink_member_of_an_fmu_is_refused_with_its_name(cache, tmp_path):
    """A zip member that is a symbolic link (``binaries/linux64`` -> elsewhere) with the
    binary below it: a ConfigurationError naming the member, not a NotADirectoryError from
    unzipping (cached or not)."""
    path = tmp_path / "link.fmu"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", "<x/>")
        link = zipfile.ZipInfo("binaries/linux64")
        link.external_attr = (0o120777 << 16) | 0x20  # S_IFLNK | rwx
        z.writestr(link, "/tmp")
        z.writestr("binaries/linux64/m.so", b"\0" * 100)
    for cached in (True, False):
        u = unzip.Unzipped()
        with pytest.raises(ConfigurationError, match="member 'binaries/linux64' is a symbolic"):
            u.folder(str(path), "m", cache=cached)
        u.cleanup()
    plain = tmp_path / "clash.fmu"
    with zipfile.ZipFile(plain, "w") as z:
        z.writestr("binaries/linux64", "a file")
        z.writestr("binaries/linux64/m.so", b"\0" * 100)
    with pytest.raises(ConfigurationError, match="'binaries/linux64' is a file, and also the"):
        unzip.Unzipped().folder(str(plain), "m", cache=False)
