"""The platforms an FMU carries binaries for, their toolchains, and reproducible FMU zips.

Three targets, each compiled with gcc 12 (Debian's native and cross compilers) and the same
flags (:data:`COMMON_CFLAGS`: ``-std=c99``, ``-O3`` (no fast-math: the same numbers as -O2,
about 20 % faster), ``-ffp-contract=off`` so that no target fuses a multiply and an add,
``-static-libgcc``), under the FMI 3 platform tuple and the FMI 2 folder
name (FMI 2.0 has none for aarch64: its FMUs leave that binary out, :data:`FMI2_NOTE`):

=================  ==========  ============================  =================================
FMI 3              FMI 2       compiler                      Debian packages
=================  ==========  ============================  =================================
x86_64-linux       linux64     ``gcc``                       gcc
x86_64-windows     win64       ``x86_64-w64-mingw32-gcc-     gcc-mingw-w64-x86-64-win32
                               win32``
aarch64-linux      (none)      ``aarch64-linux-gnu-gcc``     gcc-aarch64-linux-gnu,
                                                             libc6-dev-arm64-cross
=================  ==========  ============================  =================================

The host's own platform is compiled with ``gcc``; the others with the cross compiler (for
Windows the ``win32``-threads one by name: the ``posix`` one links libwinpthread). Windows
DLLs import KERNEL32.dll and msvcrt.dll only, carry no link timestamp and a fixed image base
(not one hashed from the output path), so the same sources give the same bytes.
"""

from __future__ import annotations

import os
import platform as _pyplatform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from . import objcache
from .source_tree import BuildError

__all__ = [
    "BuildError",
    "Platform",
    "PLATFORMS",
    "PLATFORM_NAMES",
    "COMMON_CFLAGS",
    "SOURCE_CFLAGS",
    "FMI2_NOTE",
    "host_platform",
    "parse_platforms",
    "platform_dir",
    "compiler",
    "packages",
    "check_toolchains",
    "compile_binary",
    "write_zip",
]


#: the flags every target's binary is compiled with (compile and link)
COMMON_CFLAGS = (
    "-std=c99",
    "-O3",
    "-ffp-contract=off",
    "-fvisibility=hidden",
    "-Wall",
    "-Wextra",
    "-Werror",
)
#: what the sources need from whoever compiles them (written into buildDescription.xml)
SOURCE_CFLAGS = ("-ffp-contract=off",)
_COMMON_LDFLAGS = ("-shared", "-static-libgcc")


@dataclass(frozen=True)
class Platform:
    """One target: its FMI 3 platform tuple ``name``, FMI 2 folder ``fmi2_name`` (None: FMI 2
    has no name for it), the cross compiler, the Debian packages that bring it, the shared
    library's suffix, and the flags beyond :data:`COMMON_CFLAGS`."""

    name: str
    fmi2_name: str | None
    cross_cc: str
    packages: tuple[str, ...]
    suffix: str
    cflags: tuple[str, ...]
    ldflags: tuple[str, ...]
    #: (``platform.machine()``, ``sys.platform``) of a host that builds it with plain gcc
    native_on: tuple[str, str]


PLATFORMS: dict[str, Platform] = {
    p.name: p
    for p in (
        Platform(
            "x86_64-linux",
            "linux64",
            "x86_64-linux-gnu-gcc",
            ("gcc-x86-64-linux-gnu",),
            ".so",
            ("-fPIC",),
            ("-lm",),
            ("x86_64", "linux"),
        ),
        Platform(
            "x86_64-windows",
            "win64",
            "x86_64-w64-mingw32-gcc-win32",
            ("gcc-mingw-w64-x86-64-win32",),
            ".dll",
            (),
            ("-Wl,--no-insert-timestamp", "-Wl,--disable-auto-image-base"),
            ("AMD64", "win32"),
        ),
        Platform(
            "aarch64-linux",
            None,
            "aarch64-linux-gnu-gcc",
            ("gcc-aarch64-linux-gnu", "libc6-dev-arm64-cross"),
            ".so",
            ("-fPIC",),
            ("-lm",),
            ("aarch64", "linux"),
        ),
    )
}
PLATFORM_NAMES = tuple(PLATFORMS)
FMI2_NOTE = (
    "FMI 2.0 has no platform name for aarch64-linux: the FMI 2.0 FMUs carry no aarch64 binary"
)


def host_platform() -> str:
    """The platform of this machine (:class:`BuildError` if it is none of :data:`PLATFORMS`)."""
    here = (_pyplatform.machine(), sys.platform)
    for p in PLATFORMS.values():
        if p.native_on == here:
            return p.name
    raise BuildError(
        f"this machine ({here[0]}, {here[1]}) is none of the platforms the FMUs are built for: "
        + ", ".join(PLATFORM_NAMES)
    )


def parse_platforms(names: str | Iterable[str] | None) -> tuple[str, ...]:
    """``"host"`` (or None), ``"all"`` or comma-separated platform names -> the platforms in
    :data:`PLATFORM_NAMES` order; an unknown name is a :class:`ValueError` listing the valid
    ones."""
    if names is None:
        names = "host"
    items = names.split(",") if isinstance(names, str) else list(names)
    items = [str(s).strip() for s in items]
    chosen: set[str] = set()
    for s in items:
        if s == "all":
            chosen.update(PLATFORM_NAMES)
        elif s == "host":
            chosen.add(host_platform())
        elif s in PLATFORMS:
            chosen.add(s)
        else:
            raise ValueError(
                f"unknown platform {s!r}: expected a comma-separated list of "
                + ", ".join(PLATFORM_NAMES)
                + ", or 'all', or 'host'"
            )
    if not chosen:
        raise ValueError("no platform given: expected " + ", ".join(PLATFORM_NAMES))
    return tuple(n for n in PLATFORM_NAMES if n in chosen)


def platform_dir(name: str, fmi_version: str) -> str | None:
    """The folder under ``binaries/`` (None: FMI 2.0 has no name for this platform)."""
    p = PLATFORMS[name]
    return p.name if fmi_version == "3.0" else p.fmi2_name


def compiler(name: str) -> str:
    """The C compiler command for platform ``name``: gcc on its own host, else the cross one."""
    try:
        return "gcc" if name == host_platform() else PLATFORMS[name].cross_cc
    except BuildError:
        return PLATFORMS[name].cross_cc


def packages(name: str) -> tuple[str, ...]:
    """The Debian packages that bring platform ``name``'s compiler on this machine."""
    return ("gcc",) if compiler(name) == "gcc" else PLATFORMS[name].packages


def check_toolchains(names: Iterable[str]) -> None:
    """:class:`BuildError` naming the Debian packages to install if a platform's compiler is
    not on PATH (checked before anything is built)."""
    missing = [n for n in names if shutil.which(compiler(n)) is None]
    if missing:
        pkgs = sorted({pkg for n in missing for pkg in packages(n)})
        raise BuildError(
            "no C compiler for "
            + ", ".join(f"{n} ({compiler(n)!r} not found)" for n in missing)
            + ": install it with: apt-get install "
            + " ".join(pkgs)
        )


def compile_binary(
    sources_dir: Path,
    out_lib: Path,
    name: str,
    extra_cflags: Sequence[str] = (),
    cc: str | None = None,
    include_dirs: Sequence[Path] = (),
) -> None:
    """Compile every .c of ``sources_dir`` into the shared library ``out_lib`` for platform
    ``name`` (``extra_cflags`` after the common flags, compile and link): each unit to an
    object (in parallel, through the object cache of :mod:`.objcache`), then one link. The
    compiler runs in ``sources_dir`` on relative file names, so no temporary path reaches the
    binary: the bytes are those of a one-call ``cc *.c -o lib`` build."""
    p = PLATFORMS[name]
    cc = cc or compiler(name)
    c_files = sorted(f.name for f in Path(sources_dir).glob("*.c"))
    cflags = [*COMMON_CFLAGS, *p.cflags, *extra_cflags]
    includes = ["-I.", *(f"-I{d}" for d in include_dirs)]
    # the compiler never runs under the caller's LD_PRELOAD (e.g. a sanitizer runtime)
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    with tempfile.TemporaryDirectory(prefix="robotfmu-objects-") as tmp:
        try:
            objects, failures = objcache.compile_objects(
                cc, [*cflags, *includes], Path(sources_dir), c_files, Path(tmp), env
            )
            if failures:
                raise _compile_error(out_lib, name, failures)
            link = [cc, *cflags, *map(str, objects), *_COMMON_LDFLAGS, *extra_cflags]
            link += ["-o", str(Path(out_lib).resolve()), *p.ldflags]
            proc = subprocess.run(
                link, capture_output=True, text=True, timeout=300, env=env, cwd=sources_dir
            )
        except FileNotFoundError:
            raise BuildError(
                f"C compiler {cc!r} for {name} not found: install it with: apt-get install "
                + " ".join(packages(name))
            ) from None
    if proc.returncode != 0:
        raise _compile_error(out_lib, name, [objcache.CompileFailure(link, proc.stderr)])


def _compile_error(
    out_lib: Path, name: str, failures: Sequence[objcache.CompileFailure]
) -> BuildError:
    """The :class:`BuildError` of a failed build: each failed command and its messages."""
    text = "\n".join(f"  {' '.join(f.command)}\n{f.stderr.strip()}" for f in failures)
    return BuildError(f"compiling {Path(out_lib).name} failed ({name}):\n{text}")


#: every zip entry's timestamp (the earliest a zip can hold): the .fmu depends on content only
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def write_zip(root: Path, target: Path) -> None:
    """Zip every file under ``root`` into ``target`` reproducibly: sorted entry names, a fixed
    timestamp and mode, deflate; written to ``target.part`` first and moved in place, so a
    failure leaves no partial .fmu."""
    root = Path(root)
    target = Path(target)
    tmp = target.with_name(target.name + ".part")
    try:
        with zipfile.ZipFile(tmp, "w") as zf:
            for path in sorted(p for p in root.rglob("*") if p.is_file()):
                info = zipfile.ZipInfo(path.relative_to(root).as_posix(), date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                info.create_system = 3  # Unix, whatever machine writes it
                zf.writestr(info, path.read_bytes())
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
