"""Digests remembered by the files' status (robotfmu.master.stamps): taken from the stamp only
while every file has the status it was hashed with; a changed, replaced or just-written file,
another salt and a damaged or foreign stamp all mean hashing again."""

from __future__ import annotations

import hashlib
import os

import pytest

from robotfmu.master import cachedir, engine_native, mdcache, stamps


@pytest.fixture
def stamp_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBOTFMU_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(cachedir, "_USABLE", {})
    monkeypatch.setattr(stamps, "SETTLED_S", 0.0)  # the test's files were written just now
    return tmp_path / "cache" / "stamps"


def _digester(files):
    calls = []

    def digest():
        calls.append(1)
        h = hashlib.sha256()
        for f in files:
            h.update(open(f, "rb").read())
        return h.hexdigest()

    def remembered(salt="s"):
        return stamps.remembered_digest("t", salt, lambda: [str(f) for f in files], digest)

    return remembered, calls


def test_a_stamp_stands_while_the_files_keep_their_status(stamp_dir, tmp_path):
    a, b = tmp_path / "a.c", tmp_path / "b.h"
    a.write_bytes(b"int x;")
    b.write_bytes(b"#define Y 1")
    remembered, calls = _digester([a, b])
    first = remembered()
    assert (stamp_dir / "t.stamp").is_file()
    assert remembered() == remembered() == first and len(calls) == 1
    b.write_bytes(b"#define Y 22")  # another size
    assert remembered() != first and len(calls) == 2
    c = tmp_path / "c.h"
    c.write_bytes(b"#define Y 33")  # the same size, another file renamed over b
    os.replace(c, b)
    third = remembered()
    assert len(calls) == 3 and third == hashlib.sha256(b"int x;#define Y 33").hexdigest()
    assert remembered(salt="other") == third and len(calls) == 4  # another salt
    a.unlink()
    with pytest.raises(FileNotFoundError):
        remembered()


def test_files_changed_just_now_are_not_stamped(stamp_dir, tmp_path, monkeypatch):
    monkeypatch.setattr(stamps, "SETTLED_S", 1e9)
    a = tmp_path / "a.c"
    a.write_bytes(b"int x;")
    remembered, calls = _digester([a])
    assert remembered() == remembered()
    assert len(calls) == 2 and not (stamp_dir / "t.stamp").exists()


@pytest.mark.parametrize("damage", ["garbage", "cut", "numbers", "symlink", "group-writable"])
def test_a_damaged_or_foreign_stamp_is_ignored_and_rewritten(stamp_dir, tmp_path, damage):
    a = tmp_path / "a.c"
    a.write_bytes(b"int x;")
    remembered, calls = _digester([a])
    good = remembered()
    stamp = stamp_dir / "t.stamp"
    text = stamp.read_text()
    if damage == "garbage":
        stamp.write_bytes(b"\x00{not json")
    elif damage == "cut":  # the file's line lost
        stamp.write_text(text[: text.rindex("\n")])
    elif damage == "numbers":  # a status number that is no number
        stamp.write_text(text.replace(f" {a}", f"x {a}"))
    elif damage == "symlink":
        elsewhere = tmp_path / "elsewhere.stamp"
        elsewhere.write_text(text.replace(good, "0" * 64))
        stamp.unlink()
        stamp.symlink_to(elsewhere)
    else:
        stamp.write_text(text.replace(good, "0" * 64))
        stamp.chmod(0o664)
    assert remembered() == good and len(calls) == 2
    assert not stamp.is_symlink() and good in stamp.read_text()
    assert remembered() == good and len(calls) == 2


def test_the_remembered_keys_are_the_hashed_ones(stamp_dir):
    engine_native._key.cache_clear()
    mdcache._code_version.cache_clear()
    try:
        for _ in range(2):  # hashed and stamped, then from the stamps
            assert engine_native._key(engine_native.CC) == engine_native._hashed_key(
                engine_native.CC
            )
            assert mdcache._code_version() == mdcache._hashed()
            engine_native._key.cache_clear()
            mdcache._code_version.cache_clear()
        assert {p.name for p in stamp_dir.iterdir()} == {"native_kernel.stamp", "md_code.stamp"}
    finally:
        engine_native._key.cache_clear()
        mdcache._code_version.cache_clear()
