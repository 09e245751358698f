"""A persistent, content-addressed cache of what the master derives from a
modelDescription.xml (:class:`~.fmu_description.ModelInfo`): reading the project's FMUs with
fmpy and deriving the variables, clocks and interface took 6-7 ms per FMU when measured,
loading an entry 0.3 ms (and nothing for an entry this process loaded already,
:data:`RECENT`); writing one (pickling fmpy's variables one by one) adds about 3 ms to the
first run.

Key: the SHA-256 of the modelDescription.xml bytes and of ``sources/buildDescription.xml`` (fmpy
reads it into an FMI 3 model description), of the versions of fmpy and Python and of the source
of the derivation code (this module, :mod:`.fmu_description`, :mod:`.variables`, :mod:`.graph`,
:mod:`.value_names`): a
changed FMU, an fmpy upgrade or an edited robotfmu gets a new entry. fmpy stays the parser: a
miss calls ``fmpy.read_model_description`` on the very bytes the key was computed from.

The evaluation orders of configurations of cached FMUs are entries too
(``schedule-<digest>``, :func:`.schedule.schedule_of`).

Entries: ``<cache>/md/<key>.pickle`` (see :mod:`.cachedir` for the folder, the size bound and
``ROBOTFMU_FMU_CACHE=0``), written atomically (concurrent processes, e.g. Dask workers, each
write a complete file; the last rename wins, all are equal). An entry holds the SHA-256 of its
pickle, checked before unpickling: an entry whose bytes changed (a flipped bit, a cut file),
that cannot be unpickled or is not the expected object for its key is ignored and written
anew. The cache is
per user and loading it runs pickle, so it is trusted as the native kernel's library next to it
is (:func:`.cachedir.usable_dir` takes a fallback folder only if it is the user's own).
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import sys
from collections import OrderedDict
from pathlib import Path
from typing import Any

from . import cachedir, stamps

__all__ = ["cache_key", "load", "store"]

_MAGIC = b"robotfmu-md-2\n"  # then the SHA-256 of the pickle, then the pickle
_DIGEST = hashlib.sha256().digest_size
RECENT_SIZE = 16
#: the entries this process loaded or wrote last, by (file, key): a repeated ``add_fmu`` of the
#: same FMU does not unpickle it again (a file that changed is another key)
RECENT: OrderedDict[tuple[str, str], Any] = OrderedDict()
_CODE = ("mdcache.py", "fmu_description.py", "var_info.py", "graph.py", "value_names.py")


@functools.cache
def _code_version() -> bytes:
    """A digest of the derivation code (:data:`_CODE`) and of the versions of fmpy, Python
    and pickle; remembered across processes by the files' status (:mod:`.stamps`)."""
    import fmpy

    here = Path(__file__).parent
    files = [str(here / name) for name in _CODE]
    salt = repr((fmpy.__version__, sys.version_info[:2], pickle.HIGHEST_PROTOCOL, files))
    hexed = stamps.remembered_digest("md_code", salt, lambda: files, lambda: _hashed().hex())
    return bytes.fromhex(hexed)


def _hashed() -> bytes:
    import fmpy

    h = hashlib.sha256()
    here = Path(__file__).parent
    for name in _CODE:
        h.update((here / name).read_bytes())
    h.update(repr((fmpy.__version__, sys.version_info[:2], pickle.HIGHEST_PROTOCOL)).encode())
    return h.digest()


def cache_key(xml: bytes, build_xml: bytes | None) -> str:
    """The entry name of a model description (see the module docstring)."""
    h = hashlib.sha256(_code_version())
    for part in (xml, build_xml):
        h.update(b"-" if part is None else len(part).to_bytes(8, "little") + part)
    return h.hexdigest()[:40]


def _folder() -> Path | None:
    return cachedir.usable_dir("md")


def load(key: str, expected: type) -> Any | None:
    """The cached object of ``key`` if it is an ``expected`` stored under this key (and mark it
    used), else None (no entry, or one that is unreadable, corrupt or foreign). The
    :data:`RECENT` entries of this process are kept loaded: callers share them and must not
    change them."""
    folder = _folder()
    if folder is None:
        return None
    path = folder / f"{key}.pickle"
    recent = cachedir.memo_get(RECENT, (str(path), key))
    if isinstance(recent, expected):
        return recent
    data = cachedir.read_private(path)  # never someone else's file, never a symlink
    if data is None:
        return None
    payload = memoryview(data)[len(_MAGIC) + _DIGEST :]
    digest = data[len(_MAGIC) : len(_MAGIC) + _DIGEST]
    if not data.startswith(_MAGIC) or hashlib.sha256(payload).digest() != digest:
        return None  # not an entry of this version, or its bytes changed: written anew
    try:
        stored_key, obj = pickle.loads(payload)
    except Exception:  # truncated, garbage, classes that changed: ignore it
        return None
    if stored_key != key or not isinstance(obj, expected):
        return None
    try:
        os.utime(path)  # last use, for the size bound
    except OSError:
        pass
    return cachedir.memo_put(RECENT, (str(path), key), obj, RECENT_SIZE)


def store(key: str, obj: Any) -> None:
    """Write ``obj`` as the entry of ``key`` (atomically), then keep the cache within its size
    bound; never raises (a cache that cannot be written is no cache)."""
    folder = _folder()
    if folder is None:
        return
    path = folder / f"{key}.pickle"
    try:
        payload = pickle.dumps((key, obj), protocol=pickle.HIGHEST_PROTOCOL)
        cachedir.write_atomic(path, _MAGIC + hashlib.sha256(payload).digest() + payload)
    except Exception:
        return
    cachedir.prune_files(folder, ".pickle", cachedir.fmu_cache_max_bytes(), keep=path)
    cachedir.memo_put(RECENT, (str(path), key), obj, RECENT_SIZE)
