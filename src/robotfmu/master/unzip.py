"""The folders a session's FMUs are loaded from: :class:`Unzipped`, with a persistent,
content-addressed cache of unzipped binaries.

Unzipping an FMU's binaries into a temporary folder and removing it again took 1.4 ms per FMU of
this project, each run, when measured (more on slower disks); a cache hit, 0.4 ms. The cache
keeps them unzipped in ``<cache>/fmus/<key>/`` (see :mod:`.cachedir` for the folder, the size
bound and ``ROBOTFMU_FMU_CACHE=0``):

- key: the SHA-256 of every ``binaries/`` member's name, size, CRC-32 and compressed bytes
  (the FMU's other members do not matter: another file with the same binaries shares the
  entry). A changed binary is a new key, so a stale one is never loaded.
- a hit is checked before use: every file is there with the size and CRC-32 the zip declares,
  else the entry is ignored (and replaced when nobody uses it).
- a miss unzips into a temporary folder inside the cache and renames it into place, so a
  process sees a whole entry or none; of processes that unzip the same FMU at once (Dask
  workers), the first rename wins and the others use it.
- a session holds a shared ``flock`` on each entry it loaded from until it closes; the size
  bound removes only entries nobody holds (POSIX; elsewhere only entries unused for a day).
- FMUs with a ``resources/`` folder are not cached (an FMU might write there), nor binaries
  larger than the cache's size bound: they, and every FMU with ``cache=False``, get a
  temporary folder as before. Files are hashed and checked in pieces, never read whole.
- what the CRC-32 check protects against: an entry damaged by accident (a cut or corrupted
  file, a disk error). It does not stop a deliberate swap (a file of the same size and CRC is
  easy to make); that is kept out by the private-folder rule (:func:`.cachedir.not_private`):
  only this user can write the cache, and an entry that is not this user's own or is a
  symbolic link is never loaded from.

Loaded libraries: every instance of the same binaries in this process -- two instances in
one session, two open sessions, two paths with the same binaries -- loads the same library
(the same file: the dynamic loader maps it once), as FMI allows unless the FMU declares
``canBeInstantiatedOnlyOncePerProcess``. Such an FMU gets a temporary copy of its own while
its entry is in use in this process (independent global state), as every FMU did before the
cache.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import stat
import struct
import tempfile
import threading
import time
import uuid
import zipfile
import zlib
from collections import Counter
from pathlib import Path
from typing import IO

from . import cachedir
from .fmu_description import changed_error, open_archive
from .graph import ConfigurationError

__all__ = ["Unzipped", "entry_key"]

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

_TAG = b"robotfmu-unzip-1"
_LOCK = ".lock"
_STALE_TMP_S = 3600.0  # temporary folders of a process that died
_UNLOCKED_MIN_AGE_S = 86400.0  # without flock: prune only entries unused for a day
# entries this process has loaded from (key -> number of Unzipped holding it)
_IN_USE: Counter[str] = Counter()
_IN_USE_LOCK = threading.Lock()


def _needed_at_run_time(member: str) -> bool:
    """What an FMU needs unzipped to run: its binaries and resources (not sources/,
    documentation/, ...: unzipping and removing them would cost more than the run itself)."""
    return member == "modelDescription.xml" or member.startswith(("binaries/", "resources/"))


def _binaries(member: str) -> bool:
    return member.startswith("binaries/")


def _check_members(infos: list[zipfile.ZipInfo], path: str) -> None:
    """An FMU's archive holds files and folders only: a member that is a symbolic link, or a
    name that is a file and also the folder of another member, is refused up front (unzipping
    would write the link as a file and then fail with NotADirectoryError)."""
    names = {i.filename for i in infos}
    for info in infos:
        if stat.S_ISLNK(info.external_attr >> 16):
            raise ConfigurationError(
                f"{path}: the archive member {info.filename!r} is a symbolic link; an FMU "
                "holds files and folders only"
            )
        parts = info.filename.split("/")
        for k in range(1, len(parts)):
            folder = "/".join(parts[:k])
            if folder in names:
                raise ConfigurationError(
                    f"{path}: the archive member {folder!r} is a file, and also the folder of "
                    f"{info.filename!r}; the FMU is damaged"
                )


def _check_names(names: list[str], path: str) -> None:
    """fmpy.extract's checks of member names (forward slashes, no drive or leading slash)."""
    for n in names:
        if "\\" in n or ":" in n or n.startswith("/"):
            raise ConfigurationError(f"{path}: illegal path {n!r} in the FMU")


_CHUNK = 1 << 20  # files are hashed and checked in pieces of 1 MiB, never read whole


def _raw_sha256(fp: IO[bytes], info: zipfile.ZipInfo) -> bytes:
    """The SHA-256 of the compressed bytes of ``info`` (after its local file header, APPNOTE
    4.3.7), read in pieces."""
    fp.seek(info.header_offset)
    head = fp.read(30)
    if len(head) < 30 or head[:4] != b"PK\x03\x04":
        raise zipfile.BadZipFile(f"bad local header of {info.filename}")
    n_name, n_extra = struct.unpack("<HH", head[26:30])
    fp.seek(info.header_offset + 30 + n_name + n_extra)
    h, left = hashlib.sha256(), info.compress_size
    while left > 0:
        piece = fp.read(min(left, _CHUNK))
        if not piece:
            raise zipfile.BadZipFile(f"{info.filename} is cut short")
        h.update(piece)
        left -= len(piece)
    return h.digest()


def _crc32(path: Path) -> int:
    crc = 0
    with open(path, "rb") as f:
        while piece := f.read(_CHUNK):
            crc = zlib.crc32(piece, crc)
    return crc


def entry_key(z: zipfile.ZipFile, members: list[zipfile.ZipInfo]) -> str:
    """The cache key of ``members`` of the open zip ``z`` (see the module docstring)."""
    h = hashlib.sha256(_TAG)
    fp = z.fp
    assert fp is not None
    for info in sorted(members, key=lambda i: i.filename):
        name = info.filename.encode()
        h.update(struct.pack("<QQQI", len(name), info.file_size, info.compress_size, info.CRC))
        h.update(name)
        h.update(_raw_sha256(fp, info))
    return h.hexdigest()[:40]


def _intact(entry: Path, members: list[zipfile.ZipInfo]) -> bool:
    """Every member is in ``entry`` with its declared size and CRC-32."""
    for info in members:
        f = entry / info.filename
        try:
            if f.stat().st_size != info.file_size:
                return False
            if _crc32(f) != info.CRC:
                return False
        except OSError:
            return False
    return True


class _Held:
    """A cache entry this process loads from, with its shared lock (None without flock)."""

    def __init__(self, key: str, folder: Path, fd: int | None) -> None:
        self.key, self.folder, self.fd = key, folder, fd

    def release(self) -> None:
        with _IN_USE_LOCK:
            _IN_USE[self.key] -= 1
            if _IN_USE[self.key] <= 0:
                del _IN_USE[self.key]
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.close(self.fd)  # releases the flock
            self.fd = None


def _lock_shared(entry: Path) -> int | None | bool:
    """A shared lock on ``entry`` (its fd; None: no flock here), False if there is no entry."""
    if fcntl is None:
        return None if entry.is_dir() else False
    for _ in range(3):
        try:
            fd = os.open(entry / _LOCK, os.O_RDONLY)
        except OSError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_SH)
            # the entry may have been removed (and made again) while this waited
            if os.fstat(fd).st_ino == os.stat(entry / _LOCK).st_ino:
                return fd
        except OSError:
            pass
        os.close(fd)
    return False


def _remove_entry(entry: Path) -> bool:
    """Remove ``entry`` unless someone holds it (renamed aside first: nobody sees a part)."""
    fd = None
    if fcntl is not None:
        try:
            fd = os.open(entry / _LOCK, os.O_RDONLY)
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            if fd is not None:
                os.close(fd)
            return False
    try:
        trash = entry.with_name(f".trash-{uuid.uuid4().hex}")
        os.rename(entry, trash)
        shutil.rmtree(trash, ignore_errors=True)
        return True
    except OSError:
        return False
    finally:
        if fd is not None:
            os.close(fd)


def _entry_size(entry: Path) -> int:
    total = 0
    for dirpath, _, files in os.walk(entry):
        for f in files:
            with contextlib.suppress(OSError):
                total += os.stat(os.path.join(dirpath, f)).st_size
    return total


def _prune(root: Path, keep: Path) -> None:
    entries = []
    now = time.time()
    try:
        with os.scandir(root) as it:
            for e in it:
                if e.name.startswith((".tmp-", ".trash-")):
                    with contextlib.suppress(OSError):
                        if now - e.stat().st_mtime > _STALE_TMP_S:
                            shutil.rmtree(e.path, ignore_errors=True)
                    continue
                with contextlib.suppress(OSError):
                    used = os.stat(os.path.join(e.path, _LOCK)).st_mtime
                    if fcntl is None and now - used < _UNLOCKED_MIN_AGE_S:
                        continue
                    entries.append((Path(e.path), _entry_size(Path(e.path)), used))
    except OSError:
        return
    cachedir.prune(entries, cachedir.fmu_cache_max_bytes(), _remove_entry, keep=keep)


def _from_cache(z: zipfile.ZipFile, members: list[zipfile.ZipInfo], private: bool) -> _Held | None:
    """The cache entry of ``members`` (unzipped now if missing), held; None: no usable cache,
    or ``private`` and the entry is in use in this process (the caller unzips a copy)."""
    root = cachedir.usable_dir("fmus")
    if root is None:
        return None
    key = entry_key(z, members)
    if private and _IN_USE[key] > 0:
        return None
    entry = root / key
    if os.path.lexists(entry) and cachedir.not_private(entry) is not None:
        return None  # not made by this user (or a symlink): never loaded from
    for attempt in range(2):
        fd = _lock_shared(entry)
        if fd is not False:
            if _intact(entry, members):
                with contextlib.suppress(OSError):
                    os.utime(entry / _LOCK)  # last use, for the size bound
                with _IN_USE_LOCK:
                    _IN_USE[key] += 1
                return _Held(key, entry, fd)
            if fd is not None:
                os.close(fd)
            if not _remove_entry(entry):  # corrupt but held by someone: leave it
                return None
        if attempt == 0:
            _unzip_entry(z, members, root, entry)
    return None


def _unzip_entry(
    z: zipfile.ZipFile, members: list[zipfile.ZipInfo], root: Path, entry: Path
) -> None:
    """Unzip ``members`` into a temporary folder in ``root`` and rename it to ``entry`` (if
    another process got there first, its entry is used and this one removed)."""
    try:  # the cache folder may have been removed meanwhile: then no entry
        tmp = Path(tempfile.mkdtemp(prefix=f".tmp-{entry.name[:8]}-", dir=root))
    except OSError:
        return
    try:
        z.extractall(tmp, members=members)  # checks every CRC-32 while unzipping
        (tmp / _LOCK).touch()
        try:
            os.rename(tmp, entry)
        except OSError:  # an entry exists (made by another process meanwhile)
            pass
        else:
            _prune(root, keep=entry)
    except OSError:
        pass
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


class Unzipped:
    """The folders the FMUs of a session are loaded from (see the module docstring):
    cache entries, and temporary folders for FMUs that are not cached. Temporary: FMUs without
    resources/ whose binaries do not collide share one folder (``binaries/<platform>/<model
    id>.so`` side by side), others get a folder of their own; an extracted FMU directory is
    used as it is. :meth:`cleanup` releases the entries and removes the temporary folders."""

    def __init__(self) -> None:
        self.folders: list[str] = []
        self._held: list[_Held] = []
        self._shared: str | None = None
        self._shared_files: set[str] = set()
        self._by_path: dict[str, str] = {}

    def folder(
        self,
        path: str,
        name: str,
        *,
        cache: bool = True,
        xml_crc: tuple[int, int] | None = None,
        once_per_process: bool = False,
    ) -> str:
        """The folder of the FMU at ``path`` (instance ``name``: a temporary folder's prefix).
        ``cache``: may come from the cache; ``xml_crc``: (CRC-32, size) of the
        modelDescription.xml that was described (a different one: :class:`ConfigurationError`,
        the FMU changed since ``add_fmu``); ``once_per_process``: the FMU's
        canBeInstantiatedOnlyOncePerProcess (a copy of its own if its entry is in use)."""
        src = os.path.abspath(path)
        if os.path.isdir(src):
            return src
        if src in self._by_path:
            return self._by_path[src]
        with open_archive(src) as z:
            infos = [i for i in z.infolist() if not i.is_dir()]
            names = [i.filename for i in infos]
            _check_names(names, src)
            _check_members(infos, src)
            if xml_crc is not None:
                md = next((i for i in infos if i.filename == "modelDescription.xml"), None)
                if md is None or (md.CRC, md.file_size) != xml_crc:
                    raise changed_error(name, path)
            binaries = [i for i in infos if _binaries(i.filename)]
            resources = any(n.startswith("resources/") for n in names)
            held = None
            fits = sum(i.file_size for i in binaries) <= cachedir.fmu_cache_max_bytes()
            if cache and not resources and binaries and fits and cachedir.fmu_cache_enabled():
                held = _from_cache(z, binaries, once_per_process)
            if held is not None:
                self._held.append(held)
                folder = str(held.folder)
            elif resources or self._shared_files & {i.filename for i in binaries}:
                folder = tempfile.mkdtemp(prefix=f"robotfmu_{name}_")
                self.folders.append(folder)
                z.extractall(folder, members=[n for n in names if _needed_at_run_time(n)])
            else:
                if self._shared is None:
                    self._shared = tempfile.mkdtemp(prefix="robotfmu_fmus_")
                    self.folders.append(self._shared)
                z.extractall(self._shared, members=binaries)
                self._shared_files.update(i.filename for i in binaries)
                folder = self._shared
        self._by_path[src] = folder
        return folder

    def cleanup(self) -> None:
        """Release the cache entries and remove every temporary folder; never raises."""
        for h in self._held:
            h.release()
        self._held.clear()
        for d in self.folders:
            shutil.rmtree(d, ignore_errors=True)
        self.folders.clear()
        self._shared = None
        self._shared_files.clear()
        self._by_path.clear()
