"""Digests of files remembered across processes by the files' status: the native kernel's
build key (its C source and the FMI headers, :mod:`.engine_native`) and the version of the
master's derivation code in the model-description cache's key (:mod:`.mdcache`).

Each process hashed those files on its first run (about 1.2 ms of it when measured, with the
import that finds the headers). A stamp ``<cache>/stamps/<name>.stamp`` keeps the digest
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

import os
import time
from collections.abc import Callable, Sequence

from . import cachedir

__all__ = ["SETTLED_S", "remembered_digest"]

#: a file hashed less than this long after its last change [s] is not stamped
SETTLED_S = 2.0
# a stamp: this line, the digest, the salt, then one line per file: its five status numbers
# and its name (plain text: reading one needs no parser module imported)
_MAGIC = "robotfmu-stamp-1"


def _status(paths: Sequence[str]) -> list[tuple[int, ...]] | None:
    try:
        return [
            (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
            for st in map(os.stat, paths)
        ]
    except OSError:
        return None


def _read(path: os.PathLike, salt: str) -> str | None:
    """The digest of the stamp at ``path`` if it is for ``salt`` and its files still have
    the status it holds, else None."""
    data = cachedir.read_private(path)
    if data is None:
        return None
    try:
        magic, digest, stamped_salt, *lines = data.decode().split("\n")
        if magic != _MAGIC or stamped_salt != salt or not digest or not lines:
            return None
        files, status = [], []
        for line in lines:
            *numbers, name = line.split(" ", 5)
            if len(numbers) != 5 or not name:
                return None
            status.append(tuple(int(x) for x in numbers))
            files.append(name)
    except ValueError:  # not text, not numbers: written anew
        return None
    return digest if _status(files) == status else None


def remembered_digest(
    name: str, salt: str, inputs: Callable[[], list[str]], digest: Callable[[], str]
) -> str:
    """``digest()`` (a digest of the files ``inputs()`` and of ``salt``, one line of text),
    taken from the stamp ``name`` if its files have the status they had when it was written
    (see the module docstring); ``digest`` may raise (nothing is stamped then)."""
    folder = cachedir.usable_dir("stamps")
    path = folder / f"{name}.stamp" if folder is not None else None
    if path is not None:
        value = _read(path, salt)
        if value is not None:
            return value
    files = inputs()
    before = _status(files)
    value = digest()
    if path is None or before is None or _status(files) != before:
        return value
    if any(time.time_ns() - ctime < SETTLED_S * 1e9 for *_, ctime in before):
        return value  # changed just now: a later change in the same tick would not show
    if any("\n" in text for text in (value, salt, *files)):
        return value  # not one line each: not stamped
    lines = [_MAGIC, value, salt]
    lines += [" ".join(map(str, st)) + " " + f for st, f in zip(before, files, strict=True)]
    try:
        cachedir.write_atomic(path, "\n".join(lines).encode())
    except OSError:
        pass  # a stamp that cannot be written is no stamp
    return value
