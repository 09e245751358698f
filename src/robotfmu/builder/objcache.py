"""Compile an FMU's translation units to objects, in parallel, through a per-user object cache.

:func:`compile_objects` compiles each ``.c`` of a staged ``sources/`` folder with ``-c`` (the
units not cached at once, on a thread pool of compiler processes, one per usable core) and
returns the objects in the order given, for :func:`.platforms.compile_binary` to link. A unit's
object is reused when its key matches: the SHA-256 of the compiler's identity (its resolved path
and ``--version`` output, asked once per process), every flag, the unit's name and its
*preprocessed* text (``cc -E`` with the same flags, in the same folder on the same relative
names: every header it includes counts, the generated ``fmu_vars.h`` and fmpy's FMI headers
too). A cached object was compiled with the same flags, ``-Werror`` among them, so it had no
warnings; a unit that fails to compile leaves no entry.

Entries: ``<cache>/objects/<key>.o`` (:mod:`robotfmu.master.cachedir`: the folder and the
private-folder rule), each the magic line, the SHA-256 of the object and the object, written
atomically (the last rename of concurrent builders wins, all are equal); a builder about to
compile a unit holds an ``flock`` on its key's lock file, so a concurrent builder of the same
unit waits and takes its object instead of compiling it again. An entry whose bytes do not
match its SHA-256 (a flipped bit, a cut file) is ignored and rebuilt; one that is not this
user's private regular file is refused with a warning and rebuilt, never linked. The cache is
kept below ``ROBOTFMU_OBJECT_CACHE_MB`` megabytes (default 200, least recently used removed
first); ``ROBOTFMU_OBJECT_CACHE=0`` (``off``/``false``/``no``) turns it off (every unit is
compiled, the same objects and binaries).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import subprocess
import threading
import warnings
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX: concurrent builders may compile a unit twice (same bytes)
    fcntl = None  # type: ignore[assignment]

__all__ = ["CompileFailure", "Unit", "compile_objects", "compiler_identity", "jobs"]

SUBDIR = "objects"
_MAGIC = b"robotfmu-obj-1\n"  # then the SHA-256 of the object, then the object
_DIGEST = hashlib.sha256().digest_size
_TIMEOUT_S = 300


@dataclass(frozen=True)
class Unit:
    """One translation unit's compile: ``source`` (a file name in ``cwd``) to ``obj``."""

    cc: str
    cflags: tuple[str, ...]
    cwd: Path
    source: str
    obj: Path
    env: Mapping[str, str]

    def command(self) -> list[str]:
        """The compile command (run in :attr:`cwd`)."""
        return [self.cc, *self.cflags, "-c", self.source, "-o", str(self.obj)]


@dataclass(frozen=True)
class CompileFailure:
    """A unit that did not compile: its command and the compiler's messages."""

    command: list[str]
    stderr: str


def jobs() -> int:
    """How many compilers run at once: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


_IDENTITY: dict[tuple[str, str | None], bytes] = {}
_IDENTITY_LOCK = threading.Lock()


def compiler_identity(cc: str, env: Mapping[str, str]) -> bytes:
    """The resolved path of ``cc`` (on ``env``'s PATH) and its ``--version`` output, asked once
    per process; :class:`FileNotFoundError` if there is no such compiler."""
    where = (cc, env.get("PATH"))
    with _IDENTITY_LOCK:
        if where not in _IDENTITY:
            found = shutil.which(cc, path=env.get("PATH"))
            if found is None:
                raise FileNotFoundError(cc)
            proc = subprocess.run(
                [found, "--version"], capture_output=True, env=dict(env), timeout=60
            )
            _IDENTITY[where] = os.path.realpath(found).encode() + b"\n" + proc.stdout
        return _IDENTITY[where]


def _run(cmd: list[str], unit: Unit) -> subprocess.CompletedProcess:
    return subprocess.run(
        cmd, capture_output=True, timeout=_TIMEOUT_S, env=dict(unit.env), cwd=unit.cwd
    )


def unit_key(unit: Unit, identity: bytes) -> str | None:
    """The cache key of ``unit`` (module docstring); None if it cannot be preprocessed (its
    compile then says why)."""
    proc = _run([unit.cc, *unit.cflags, "-E", unit.source], unit)
    if proc.returncode != 0:
        return None
    h = hashlib.sha256()
    for part in (identity, "\0".join(unit.cflags).encode(), unit.source.encode(), proc.stdout):
        h.update(len(part).to_bytes(8, "little") + part)
    return h.hexdigest()[:40]


def _compile(unit: Unit) -> CompileFailure | None:
    proc = _run(unit.command(), unit)
    if proc.returncode != 0:
        unit.obj.unlink(missing_ok=True)
        return CompileFailure(unit.command(), proc.stderr.decode(errors="replace"))
    return None


def _load(entry: Path, warn: bool = True) -> bytes | None:
    """The object of ``entry`` if it is a private file whose object matches its SHA-256; a
    file there that is not private is refused (with a warning if ``warn``)."""
    from robotfmu.master import cachedir

    data = cachedir.read_private(entry)  # never someone else's file, never a symlink
    if data is None:
        if warn and os.path.lexists(entry):
            why = cachedir.not_private(entry, directory=False)
            warnings.warn(
                f"robotfmu does not use the object cache entry {entry}: it {why}; "
                "it is compiled again",
                stacklevel=2,
            )
        return None
    obj = data[len(_MAGIC) + _DIGEST :]
    digest = data[len(_MAGIC) : len(_MAGIC) + _DIGEST]
    if not data.startswith(_MAGIC) or hashlib.sha256(obj).digest() != digest:
        return None  # not an entry of this version, or its bytes changed: compiled again
    with contextlib.suppress(OSError):
        os.utime(entry)  # last use, for the size bound
    return obj


def _store(entry: Path, obj: bytes) -> None:
    """Write ``obj`` as ``entry`` (atomically), then prune; never raises."""
    from robotfmu.master import cachedir

    try:
        cachedir.write_atomic(entry, _MAGIC + hashlib.sha256(obj).digest() + obj)
    except OSError:
        return
    cachedir.prune_files(entry.parent, ".o", cachedir.object_cache_max_bytes(), keep=entry)


@contextlib.contextmanager
def _key_lock(folder: Path, key: str) -> Iterator[None]:
    """An exclusive ``flock`` for compiling ``key`` (one lock file per first two hex digits);
    nothing if it cannot be had (then a unit may be compiled twice: the same bytes)."""
    if fcntl is None:
        yield
        return
    try:
        flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0)
        fd = os.open(folder / f"lock-{key[:2]}", flags, 0o600)
    except OSError:
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the flock


def _cached_compile(unit: Unit, folder: Path, identity: bytes) -> CompileFailure | None:
    """Compile ``unit`` (and store its object), or write its cached object."""
    key = unit_key(unit, identity)
    if key is None:
        return _compile(unit)
    entry = folder / f"{key}.o"
    obj = _load(entry)
    if obj is None:
        with _key_lock(folder, key):
            obj = _load(entry, warn=False)  # another builder may have compiled it meanwhile
            if obj is None:
                failure = _compile(unit)
                if failure is None:
                    _store(entry, unit.obj.read_bytes())
                return failure
    unit.obj.write_bytes(obj)
    return None


def _cache_folder() -> Path | None:
    from robotfmu.master import cachedir

    return cachedir.usable_dir(SUBDIR) if cachedir.object_cache_enabled() else None


def compile_objects(
    cc: str,
    cflags: Sequence[str],
    cwd: Path,
    sources: Sequence[str],
    out_dir: Path,
    env: Mapping[str, str],
) -> tuple[list[Path], list[CompileFailure]]:
    """Compile each of ``sources`` (names in ``cwd``) with ``cflags`` into ``out_dir``,
    through the object cache when it is on: the objects in the order of ``sources`` and the
    units that failed (in that order too). :class:`FileNotFoundError` without ``cc``."""
    folder = _cache_folder()
    identity = compiler_identity(cc, env) if folder is not None else b""
    units = [
        Unit(cc, tuple(cflags), Path(cwd), s, Path(out_dir) / f"{k:03d}_{Path(s).stem}.o", env)
        for k, s in enumerate(sources)
    ]

    def one(unit: Unit) -> CompileFailure | None:
        if folder is None:
            return _compile(unit)
        return _cached_compile(unit, folder, identity)

    with ThreadPoolExecutor(max_workers=min(jobs(), max(1, len(units)))) as pool:
        results = list(pool.map(one, units))
    return [u.obj for u in units], [r for r in results if r is not None]
