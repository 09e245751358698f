"""Digests of files remembered across processes by the files' status: the native kernel's
build key (its C source and the FMI headers, :mod:`.engine_native`) and the version of the
master's derivation code in the model-description cache's key (:mod:`.mdcache`).

Each process hashed those files on its first run (about 1.2 ms of it when measured, with the
import that finds the headers). A stamp ``<cache>/stamps/<name>.json`` keeps the digest
with the status of every file it was computed from (device, inode, size, mtime and ctime in
ns); a later process whose files all have the same status takes the digest without reading
them, else it computes it again (and writes a new stamp).

Why the status is enough: every write to a file sets its mtime and ctime to the current time,
and nobody can set a ctime (``os.utime`` sets it to now as well); a file replaced by another
(a rename, a reinstall) has another inode or a later ctime. What the status cannot show is a
second write within the tick of the file system's clock in which the file was hashed (file
times come from a coarse clock; some file systems keep seconds): so a stamp is written only
if every file's ctime was at least :data:`SETTLED_S` old when it was hashed and its status did
not change while it was read (git's "racily clean" rule); until then the digest is computed
every time. Which files are hashed may depend on more than their names (the headers are found
through the installed fmpy): the caller puts what decides it into ``salt`` and the files that
decide it among the inputs (fmpy's ``__init__.py``). A stamp is read like every cache entry
(:func:`.cachedir.read_private`: this user's own regular file); one that cannot be read, is
not this user's or is for another salt is ignored and written anew.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence

from . import cachedir

__all__ = ["SETTLED_S", "remembered_digest"]

#: a file hashed less than this long after its last change [s] is not stamped
SETTLED_S = 2.0


def _status(paths: Sequence[str]) -> list[list[int]] | None:
    try:
        return [
            [st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns]
            for st in map(os.stat, paths)
        ]
    except OSError:
        return None


def remembered_digest(
    name: str, salt: str, inputs: Callable[[], list[str]], digest: Callable[[], str]
) -> str:
    """``digest()`` (a digest of the files ``inputs()`` and of ``salt``), taken from the stamp
    ``name`` if its files have the status they had when it was written (see the module
    docstring); ``digest`` may raise (nothing is stamped then)."""
    folder = cachedir.usable_dir("stamps")
    path = folder / f"{name}.json" if folder is not None else None
    if path is not None:
        data = cachedir.read_private(path)
        try:
            stamp = json.loads(data) if data is not None else None
            files, status, value = stamp["files"], stamp["status"], stamp["digest"]
            names_ok = isinstance(files, list) and all(isinstance(f, str) for f in files)
            if stamp["salt"] == salt and isinstance(value, str) and names_ok:
                if _status(files) == status:
                    return value
        except (ValueError, TypeError, KeyError):
            pass  # not a stamp of this kind: computed and written anew
    files = inputs()
    before = _status(files)
    value = digest()
    if path is None or before is None or _status(files) != before:
        return value
    if any(time.time_ns() - ctime < SETTLED_S * 1e9 for *_, ctime in before):
        return value  # changed just now: a later change in the same tick would not show
    record = {"salt": salt, "files": files, "status": before, "digest": value}
    try:
        cachedir.write_atomic(path, json.dumps(record).encode())
    except OSError:
        pass  # a stamp that cannot be written is no stamp
    return value
