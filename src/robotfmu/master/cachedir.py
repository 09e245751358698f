"""robotfmu's per-user cache directory and what its caches share: where it is, atomic writes,
a size bound, the switch that turns the FMU caches off, and the in-process memos' helpers.

The directory: ``$ROBOTFMU_CACHE_DIR``, else ``$XDG_CACHE_HOME/robotfmu``, else
``~/.cache/robotfmu``; if that cannot be used, ``<tmp>/robotfmu-<uid>``. What is loaded from a
cache runs as this user (a pickle, a kernel library, an FMU's binaries), so every cache folder
and entry must be private (:func:`not_private`: this user's own, writable by nobody else, no
symbolic link); a folder that is not is refused with a warning naming it and why. The master's
three caches live there: the compiled native kernel (:mod:`.engine_native`), what the master
derives from a modelDescription.xml (``md/``, :mod:`.mdcache`) and the unzipped binaries of
FMUs (``fmus/``, :mod:`.unzip`); and the stamps of the digests in their keys (``stamps/``,
:mod:`.stamps`). The FMU builder keeps its compiled objects in ``objects/``
(:mod:`robotfmu.builder.objcache`: ``ROBOTFMU_OBJECT_CACHE=0`` turns it off,
``ROBOTFMU_OBJECT_CACHE_MB`` bounds it, default 200).

``ROBOTFMU_FMU_CACHE=0`` (or ``off``/``false``/``no``) turns the two FMU caches off (every run
reads the model descriptions with fmpy and unzips into temporary folders, as without them);
``add_fmu(..., cache=False)`` does so for one FMU. Each FMU cache is kept below
``ROBOTFMU_FMU_CACHE_MB`` megabytes (default 200): after each new entry the least recently used
ones are removed.
"""

from __future__ import annotations

import os
import stat
import tempfile
import threading
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

__all__ = [
    "DEFAULT_MAX_MB",
    "cache_dir",
    "check_private",
    "fallback_dir",
    "fmu_cache_enabled",
    "fmu_cache_max_bytes",
    "memo_get",
    "memo_put",
    "not_private",
    "object_cache_enabled",
    "object_cache_max_bytes",
    "private_enough",
    "private_fallback",
    "prune",
    "read_private",
    "refusal",
    "usable_dir",
    "write_atomic",
]

DEFAULT_MAX_MB = 200
_OFF = ("0", "off", "false", "no")


def cache_dir() -> Path:
    """Where robotfmu keeps its caches (per user; see the module docstring)."""
    env = os.environ.get("ROBOTFMU_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "robotfmu"


def fallback_dir() -> Path:
    """A per-user folder under the temporary directory, if the cache is not writable."""
    uid = os.getuid() if hasattr(os, "getuid") else "user"
    return Path(tempfile.gettempdir()) / f"robotfmu-{uid}"


def _switched_on(var: str) -> bool:
    return os.environ.get(var, "").strip().lower() not in _OFF


def _max_bytes(var: str) -> int:
    try:
        mb = float(os.environ.get(var, DEFAULT_MAX_MB))
    except ValueError:
        mb = DEFAULT_MAX_MB
    return max(0, int(mb * 1e6))


def fmu_cache_enabled() -> bool:
    """False if ``$ROBOTFMU_FMU_CACHE`` turns the FMU caches off."""
    return _switched_on("ROBOTFMU_FMU_CACHE")


def fmu_cache_max_bytes() -> int:
    """The size bound of each FMU cache [bytes] (``$ROBOTFMU_FMU_CACHE_MB``, default 200)."""
    return _max_bytes("ROBOTFMU_FMU_CACHE_MB")


def object_cache_enabled() -> bool:
    """False if ``$ROBOTFMU_OBJECT_CACHE`` turns the builder's object cache off."""
    return _switched_on("ROBOTFMU_OBJECT_CACHE")


def object_cache_max_bytes() -> int:
    """The size bound of the object cache [bytes] (``$ROBOTFMU_OBJECT_CACHE_MB``, default
    200)."""
    return _max_bytes("ROBOTFMU_OBJECT_CACHE_MB")


def _why(st: os.stat_result, directory: bool) -> str | None:
    if stat.S_ISLNK(st.st_mode):
        return "is a symbolic link"
    if directory and not stat.S_ISDIR(st.st_mode):
        return "is not a folder"
    if not directory and not stat.S_ISREG(st.st_mode):
        return "is not a regular file"
    if hasattr(os, "getuid"):
        if st.st_uid != os.getuid():
            return f"belongs to user id {st.st_uid}, not to this user ({os.getuid()})"
        if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
            return f"can be written by others (mode {stat.S_IMODE(st.st_mode):o})"
    return None


def not_private(path: Path, directory: bool = True) -> str | None:
    """Why ``path`` breaks the private-folder rule (a folder, or with ``directory`` False a
    regular file, of this user, writable by nobody else, not a symbolic link), e.g. "is a
    symbolic link"; None if it keeps it (POSIX; elsewhere only the kind is checked)."""
    try:
        st = os.lstat(path)
    except OSError as e:
        return f"cannot be read ({e.strerror})"
    return _why(st, directory)


def private_enough(path: Path) -> bool:
    """``path`` is a directory of this user that nobody else can write, not a symbolic link."""
    return not_private(path) is None


def read_private(path: Path) -> bytes | None:
    """The bytes of the cache entry ``path`` if it is a private regular file (not followed if
    a symbolic link), else None (missing, or someone else's: never loaded)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return None
    with os.fdopen(fd, "rb") as f:
        if _why(os.fstat(fd), directory=False) is not None:
            return None
        return f.read()


def refusal(folder: Path, why: str) -> str:
    """The message for a cache folder that breaks the private-folder rule."""
    return (
        f"robotfmu does not use the cache folder {folder}: it {why}; what is loaded from a "
        "cache runs as this user, so it must be this user's own, writable by nobody else and "
        "no symbolic link (fix its owner or mode, or set ROBOTFMU_CACHE_DIR)"
    )


def private_fallback() -> Path | None:
    """:func:`fallback_dir`, created (mode 0700) if missing, if it is this user's own and
    nobody else can write it; else None (someone else made it: what is loaded from a cache
    runs as this user, so a folder another user controls is refused)."""
    folder = fallback_dir()
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
    except OSError:
        return None
    usable = private_enough(folder) and os.access(folder, os.R_OK | os.W_OK | os.X_OK)
    return folder if usable else None


_USABLE: dict[tuple, Path | None] = {}


def usable_dir(sub: str) -> Path | None:
    """The folder ``sub`` of the cache (created), else of the private fallback; None if neither
    can be used (the answer is kept for the process, per folder asked for)."""
    env = os.environ
    key = (sub, env.get("ROBOTFMU_CACHE_DIR"), env.get("XDG_CACHE_HOME"), env.get("HOME"))
    if key not in _USABLE:
        _USABLE[key] = _find_usable(sub)
    return _USABLE[key]


def _find_usable(sub: str) -> Path | None:
    # the fallback is looked at only if the cache cannot be used: finding the temporary
    # directory writes a probe file into it (tempfile.gettempdir, 0.3-4 ms on a first run)
    for use_fallback in (False, True):
        try:
            if use_fallback:
                base = private_fallback()
                if base is None:
                    continue
            else:
                base = cache_dir()
                base.mkdir(mode=0o700, parents=True, exist_ok=True)
            folder = base / sub
            why = not_private(base)
            if why is None:
                folder.mkdir(mode=0o700, exist_ok=True)
                why = not_private(folder)
            if why is not None:
                warnings.warn(refusal(base if not_private(base) else folder, why), stacklevel=4)
                continue
            if os.access(folder, os.R_OK | os.W_OK | os.X_OK):
                return folder
        except OSError:
            continue
    return None


def check_private(folder: Path) -> None:
    """Create ``folder`` (mode 0700) if missing; :class:`PermissionError` with
    :func:`refusal`'s message if it breaks the private-folder rule."""
    folder.mkdir(mode=0o700, parents=True, exist_ok=True)
    why = not_private(folder)
    if why is not None:
        raise PermissionError(refusal(folder, why))


_MEMO_LOCK = threading.Lock()  # the in-process memos may be used from several threads


def memo_get(memo: OrderedDict, key: Any) -> Any:
    """The value of ``key`` in the in-process memo ``memo`` (marked recent), else None."""
    with _MEMO_LOCK:
        value = memo.get(key)
        if value is not None:
            memo.move_to_end(key)
        return value


def memo_put(memo: OrderedDict, key: Any, value: Any, size: int = 16) -> Any:
    """Keep ``value`` under ``key`` in ``memo`` (the ``size`` most recent); returns it."""
    with _MEMO_LOCK:
        memo[key] = value
        memo.move_to_end(key)
        while len(memo) > size:
            memo.popitem(last=False)
    return value


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename: a reader sees the old
    file, the new one or none, never a part (several processes may write the same entry)."""
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def prune(
    entries: Iterable[tuple[Path, int, float]],
    max_bytes: int,
    remove: Callable[[Path], bool],
    keep: Path | None = None,
) -> None:
    """Remove the least recently used of ``entries`` ((path, size [bytes], last use [s])) until
    their total is at most ``max_bytes``; ``keep`` (the entry just written) stays. ``remove``
    returns False to decline (an entry in use); never raises."""
    entries = sorted(entries, key=lambda e: e[2])
    total = sum(size for _, size, _ in entries)
    for path, size, _ in entries:
        if total <= max_bytes:
            break
        if keep is not None and path == keep:
            continue
        try:
            if remove(path):
                total -= size
        except OSError:
            continue


def prune_files(folder: Path, suffix: str, max_bytes: int, keep: Path | None = None) -> None:
    """:func:`prune` of the files of ``folder`` whose names end with ``suffix`` (their sizes and
    modification times; never following a symlink): what the md and the object caches keep
    below their bounds. Removing a file does not disturb a process that opened it (POSIX);
    never raises."""
    entries = []
    try:
        with os.scandir(folder) as it:
            for e in it:
                if e.name.endswith(suffix):
                    st = e.stat(follow_symlinks=False)
                    entries.append((Path(e.path), st.st_size, st.st_mtime))
    except OSError:
        return

    def remove(path: Path) -> bool:
        os.unlink(path)
        return True

    prune(entries, max_bytes, remove, keep=keep)
