"""The build record inside every FMU this project builds: ``documentation/robotfmu_build.json``.

It holds the robot, the kind, the FMI version, the compiler flags, a **content key** (the
SHA-256 over every file that goes into the FMU before compiling -- modelDescription.xml and all
of ``sources/``, the generated ones included -- and the flags: this exact build) and a **reuse
key** (:func:`reuse_key`: the variables and C sources, not the description's values, which
every run sets as start values). An FMU in ``--fmu-dir`` is reused only if its reuse key is the
one a build would have now (:func:`stale_reason`), so a description with another joint count or
changed sources is rebuilt, a study's payload or Kb variant is not.

Why ``documentation/``: FMI 2.0 and FMI 3.0 both define it as an optional folder of free-form
files (FMI 3.0's ``extra/`` does not exist in FMI 2.0), importers do not read it, the master does
not unzip it (an FMU with ``resources/`` is unzipped on every run), and modelDescription.xml
stays byte-identical (a vendor annotation would change it and every cache keyed by it).
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = [
    "BUILD_INFO",
    "content_key",
    "reuse_key",
    "build_record",
    "read_build_record",
    "stale_reason",
]

#: the member of the FMU's zip that holds the record
BUILD_INFO = "documentation/robotfmu_build.json"


def content_key(files: Mapping[str, bytes], flags: Sequence[str]) -> str:
    """SHA-256 (hex) over the files (name -> bytes, relative to the FMU's root) and the flags."""
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(f"{name}\0{hashlib.sha256(files[name]).hexdigest()}\n".encode())
    h.update(json.dumps(list(flags)).encode())
    return h.hexdigest()


def reuse_key(files: Mapping[str, bytes], table, what: Sequence, flags: Sequence[str]) -> str:
    """SHA-256 (hex) over what a run cannot change through start values: ``what`` (kind, FMI
    version, clock), the variables' names, types, causalities, variabilities and clocks, the C
    sources except the generated variable table (``fmu_vars.*``, which holds the start values)
    and the flags. Two descriptions that differ only in values (masses, lengths, Kb ...) give
    the same key: every run sets the robot's values as start values."""
    h = hashlib.sha256(json.dumps([list(what), list(flags)]).encode())
    for v in table:
        h.update(json.dumps([v.name, v.type, v.causality, v.variability, v.clocked]).encode())
    for name in sorted(files):
        if name.startswith("sources/") and not name.startswith("sources/fmu_vars."):
            h.update(f"{name}\0{hashlib.sha256(files[name]).hexdigest()}\n".encode())
    return h.hexdigest()


def build_record(
    key: str, reuse: str, *, robot: str, kind: str, fmi_version: str, flags, version: str
) -> str:
    """The record's JSON text."""
    rec = {
        "generator": f"robotfmu {version}",
        "robot": robot,
        "kind": kind,
        "fmi_version": fmi_version,
        "cflags": list(flags),
        "content_key": key,
        "reuse_key": reuse,
    }
    return json.dumps(rec, indent=2) + "\n"


def read_build_record(fmu: str | Path) -> dict | None:
    """The record of an FMU (file or extracted folder), or None (not built by robotfmu, or
    before the records)."""
    try:
        if Path(fmu).is_dir():
            data = (Path(fmu) / BUILD_INFO).read_bytes()
        else:
            with zipfile.ZipFile(fmu) as zf:
                data = zf.read(BUILD_INFO)
        rec = json.loads(data)
    except (OSError, KeyError, zipfile.BadZipFile, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def stale_reason(fmu: str | Path, expected_key: str) -> str | None:
    """None if the FMU file has the variables, C sources and flags a build would have now (its
    reuse key is ``expected_key``); else why not, in words."""
    rec = read_build_record(fmu)
    if rec is None:
        return "it has no robotfmu build record (built elsewhere or by an older robotfmu)"
    if rec.get("reuse_key") != expected_key:
        return (
            f"its variables or C sources are not those of a build now (built for robot "
            f"{rec.get('robot')!r}, reuse key {str(rec.get('reuse_key'))[:12]}..., now "
            f"{expected_key[:12]}...)"
        )
    return None
