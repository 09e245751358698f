"""Compile the C sources of an FMU with gcc and zip it into ``dist/``.

An FMU is described by a :class:`~robotfmu.builder.kinds.FmuKind` (the registry of kinds:
:mod:`robotfmu.builder.kinds`); the builder generates ``fmu_vars.h``/``fmu_vars.c`` and
modelDescription.xml from the kind's variable table, copies the generic FMI layer, the shared
C libraries and the model's sources *flat* into ``sources/`` (exactly what ships in the FMU, so
``fmpy compile`` rebuilds the same thing), compiles them against the FMI headers of the
installed fmpy and zips::

    modelDescription.xml
    binaries/x86_64-linux/<id>.so   (FMI 3)  or  binaries/linux64/<id>.so   (FMI 2)
    [binaries/x86_64-windows/<id>.dll, binaries/aarch64-linux/<id>.so: ``platforms=``]
    sources/*.c *.h [buildDescription.xml (FMI 3)]

The platforms, their toolchains and flags, and the reproducible zip: :mod:`.platforms`.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import robotfmu
from robotfmu.description import RobotDescription, load_robot

from . import platforms as _platforms
from .build_info import BUILD_INFO, build_record, content_key, reuse_key
from .cgen import fmu_vars_c, fmu_vars_h
from .kinds import KINDS, FmuKind, available_kinds
from .modeldesc import ModelInfo, build_description_xml, model_description_xml
from .source_tree import BuildError, fmu_src_dir
from .variables import Variable, check_table

__all__ = [
    "FmuKind",
    "BuildError",
    "fmu_src_dir",
    "fmi_include_dir",
    "known_specs",
    "KINDS",
    "build_fmu",
    "build_fmus",
    "expected_key",
    "fmu_filename",
    "model_identifier",
    "CFLAGS",
    "SANITIZE_CFLAGS",
]

#: the host's flags (:data:`.platforms.COMMON_CFLAGS` and -fPIC)
CFLAGS = (*_platforms.COMMON_CFLAGS, "-fPIC")
#: ``build_fmu(..., sanitize=True)``: AddressSanitizer and UndefinedBehaviorSanitizer (with
#: float-cast-overflow, which gcc's ``undefined`` leaves out), every undefined-behaviour report
#: fatal. The binary needs gcc's libasan loaded first in the process
#: (``LD_PRELOAD=$(gcc -print-file-name=libasan.so)`` when the importer is not instrumented,
#: e.g. Python; tests/test_sanitizers.py shows the environment).
SANITIZE_CFLAGS = (
    "-fsanitize=address,undefined,float-cast-overflow",
    "-fno-omit-frame-pointer",
    "-fno-sanitize-recover=undefined",
    "-g",
)
FMI_VERSIONS = ("2.0", "3.0")


def fmi_include_dir() -> Path:
    """The FMI 2/3 headers shipped inside the installed fmpy package
    (:func:`robotfmu.fmi_headers.fmi_headers_dir`; :class:`BuildError` if missing)."""
    from robotfmu.fmi_headers import fmi_headers_dir

    try:
        return fmi_headers_dir()
    except FileNotFoundError as e:
        raise BuildError(str(e)) from None


def known_specs() -> dict[str, FmuKind]:
    """The FMUs this project builds (:data:`~robotfmu.builder.kinds.REGISTRY`), by kind, those
    whose C sources are in this installation."""
    return available_kinds()


def model_identifier(robot_name: str, kind: str) -> str:
    """A valid C identifier, e.g. ``puma560_plant``."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", f"{robot_name}_{kind}")
    if ident[0].isdigit():
        ident = "_" + ident
    return ident


def fmu_filename(robot_name: str, kind: str, fmi_version: str) -> str:
    """E.g. ``puma560_plant_fmi3.fmu``."""
    return f"{model_identifier(robot_name, kind)}_fmi{fmi_version[0]}.fmu"


def _token(table: Sequence[Variable], ident: str) -> str:
    data = json.dumps(
        [ident, robotfmu.__version__, [repr(v) for v in table]], sort_keys=True
    ).encode()
    h = hashlib.sha256(data).hexdigest()
    return "{" + f"{h[0:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}" + "}"


def _collect_sources(src_root: Path, spec: FmuKind, fmi_version: str) -> dict[str, Path]:
    model_dir = Path(spec.model_dir)
    if not model_dir.is_absolute():
        model_dir = src_root / model_dir
    if not model_dir.is_dir() or not any(model_dir.glob("*.c")):
        raise BuildError(f"{spec.kind}: no C model sources in {model_dir}")
    other_api = "fmi2_api.c" if fmi_version == "3.0" else "fmi3_api.c"
    files: dict[str, Path] = {}
    dirs = [src_root / d for d in spec.shared_dirs] + [model_dir]
    for d in dirs:
        if not d.is_dir():
            continue
        for f in sorted(d.iterdir()):
            if f.suffix not in (".c", ".h") or f.name == other_api:
                continue
            if f.name in ("fmu_vars.h", "fmu_vars.c"):
                raise BuildError(f"{f}: fmu_vars.* are generated; remove the file")
            if f.name in files:
                raise BuildError(
                    f"two source files named {f.name!r} ({files[f.name]} and {f}): sources are "
                    "shipped flat in sources/, base names must be unique"
                )
            files[f.name] = f
    return files


def _platform_dir(fmi_version: str, platform: str | None = None) -> str | None:
    """``binaries/`` folder of ``platform`` (default: the host's) in an FMI ``fmi_version``
    FMU (None: FMI 2.0 has no name for it)."""
    return _platforms.platform_dir(platform or _platforms.host_platform(), fmi_version)


def compile_sources(
    sources_dir: Path,
    out_so: Path,
    cc: str | None = None,
    extra_cflags: Sequence[str] = (),
    platform: str | None = None,
) -> None:
    """Compile every .c of ``sources_dir`` into the shared library ``out_so`` for ``platform``
    (default: the host's; :func:`.platforms.compile_binary`), ``extra_cflags`` after the common
    flags (e.g. :data:`SANITIZE_CFLAGS`); ``cc`` overrides the platform's compiler."""
    _platforms.compile_binary(
        Path(sources_dir),
        Path(out_so),
        platform or _platforms.host_platform(),
        extra_cflags,
        cc=cc,
        include_dirs=(fmi_include_dir(),),
    )


def _stage(
    spec: FmuKind, robot: RobotDescription, fmi_version: str, src_root: Path
) -> tuple[str, dict[str, bytes], list[Variable]]:
    """The model identifier, every file of the FMU before compiling by its path in the zip
    (modelDescription.xml and sources/, copied and generated) and the variable table."""
    table = check_table(spec.table(robot))
    ident = model_identifier(robot.name, spec.kind)
    token = _token(table, ident)
    files = _collect_sources(src_root, spec, fmi_version)
    src = {name: path.read_bytes() for name, path in files.items()}
    src["fmu_vars.h"] = fmu_vars_h(table, ident, token, robot.n, clock_exposed=spec.clock).encode()
    src["fmu_vars.c"] = fmu_vars_c(table).encode()
    for name, text in (spec.generated_sources() if spec.generated_sources else {}).items():
        if name in files or name.startswith("fmu_vars."):
            raise BuildError(f"{spec.kind}: generated source {name!r} clashes with a file")
        src[name] = text.encode()
    c_files = sorted(n for n in src if n.endswith(".c"))
    info = ModelInfo(
        model_identifier=ident,
        token=token,
        description=f"{robot.title}: {spec.description}".strip(": "),
        generation_tool=f"robotfmu {robotfmu.__version__}",
        stop_time=spec.stop_time,
        step_size=spec.step_size,
        source_files=tuple(c_files),
    )
    staged = {
        "modelDescription.xml": model_description_xml(
            table, info, fmi_version, clock=spec.clock
        ).encode()
    }
    if fmi_version == "3.0":
        src["buildDescription.xml"] = build_description_xml(
            ident, c_files, compiler_options=" ".join(_platforms.SOURCE_CFLAGS)
        ).encode()
    staged.update({f"sources/{n}": b for n, b in src.items()})
    return ident, staged, table


def expected_key(
    spec: FmuKind,
    robot: RobotDescription,
    fmi_version: str,
    fmu_src: str | Path | None = None,
    sanitize: bool = False,
) -> str:
    """The reuse key (:func:`.build_info.reuse_key`) that :func:`build_fmu` would write now."""
    src_root = Path(fmu_src) if fmu_src is not None else fmu_src_dir()
    _, staged, table = _stage(spec, robot, fmi_version, src_root)
    flags = (*CFLAGS, *(SANITIZE_CFLAGS if sanitize else ()))
    return reuse_key(staged, table, (spec.kind, fmi_version, spec.clock), flags)


def build_fmu(
    spec: FmuKind,
    robot: RobotDescription,
    fmi_version: str,
    out_dir: str | Path = "dist",
    fmu_src: str | Path | None = None,
    sanitize: bool = False,
    extra_cflags: Sequence[str] = (),
    platforms: str | Iterable[str] | None = None,
) -> Path:
    """Build one FMU; returns the path of the .fmu file.

    ``platforms``: the binaries it carries (:func:`.platforms.parse_platforms`: ``"host"``, the
    default, ``"all"`` or names; FMI 2.0 FMUs leave out aarch64-linux, which FMI 2.0 has no
    name for). ``sanitize=True`` compiles with :data:`SANITIZE_CFLAGS` (AddressSanitizer and
    UndefinedBehaviorSanitizer, for the CI's hardening run, not for shipping; host only);
    ``extra_cflags`` are added to the compiler's command line (compile and link)."""
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version = {fmi_version!r}: expected one of {FMI_VERSIONS}")
    if fmi_version not in spec.fmi_versions:
        raise ValueError(
            f"the {spec.kind} FMU is built for FMI {', '.join(spec.fmi_versions)} only, not "
            f"{fmi_version}"
        )
    targets = _platforms.parse_platforms(platforms)
    if sanitize and targets != (_platforms.host_platform(),):
        raise ValueError("sanitize=True builds the host's binary only, not " + ", ".join(targets))
    if all(_platform_dir(fmi_version, n) is None for n in targets):
        raise ValueError(f"{_platforms.FMI2_NOTE}: nothing to build for {', '.join(targets)}")
    _platforms.check_toolchains(targets)
    src_root = Path(fmu_src) if fmu_src is not None else fmu_src_dir()
    ident, staged, table = _stage(spec, robot, fmi_version, src_root)
    flags = (*(SANITIZE_CFLAGS if sanitize else ()), *extra_cflags)
    key = content_key(staged, (*CFLAGS, *flags))
    staged[BUILD_INFO] = build_record(
        key,
        reuse_key(staged, table, (spec.kind, fmi_version, spec.clock), (*CFLAGS, *flags)),
        robot=robot.name,
        kind=spec.kind,
        fmi_version=fmi_version,
        flags=(*CFLAGS, *flags),
        version=robotfmu.__version__,
    ).encode()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / fmu_filename(robot.name, spec.kind, fmi_version)
    with tempfile.TemporaryDirectory(prefix=f"{ident}_fmi{fmi_version[0]}_") as tmp:
        root = Path(tmp)
        for name, data in staged.items():
            (root / name).parent.mkdir(parents=True, exist_ok=True)
            (root / name).write_bytes(data)
        sources = root / "sources"
        for name in targets:
            folder = _platform_dir(fmi_version, name)
            if folder is None:
                continue
            bindir = root / "binaries" / folder
            bindir.mkdir(parents=True)
            lib = bindir / f"{ident}{_platforms.PLATFORMS[name].suffix}"
            compile_sources(sources, lib, extra_cflags=flags, platform=name)
        _platforms.write_zip(root, target)
    return target


def build_fmus(
    robot: str | RobotDescription = "puma560",
    fmi_versions: Iterable[str] = FMI_VERSIONS,
    which: Iterable[str] = KINDS,
    out_dir: str | Path = "dist",
    fmu_src: str | Path | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    sanitize: bool = False,
    platforms: str | Iterable[str] | None = None,
) -> list[Path]:
    """Build the FMUs of ``robot`` (a name, a TOML path or a description) for every FMI version
    in ``fmi_versions`` (``"2.0"``, ``"3.0"``) that a kind in ``which`` (:data:`KINDS`) is built
    for; a kind whose sources are not there is skipped. ``progress(k, total, file name)`` is
    called before each build; ``sanitize``, ``platforms``: see :func:`build_fmu` (every
    toolchain is checked before the first build). Returns the .fmu paths."""
    # a single "plant" / "3.0" means that one (not the characters of the string)
    which = (which,) if isinstance(which, str) else tuple(which)
    fmi_versions = (fmi_versions,) if isinstance(fmi_versions, str | int) else fmi_versions
    if Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(out_dir))
    targets = _platforms.parse_platforms(platforms)
    _platforms.check_toolchains(targets)
    desc = robot if isinstance(robot, RobotDescription) else load_robot(robot)
    specs = known_specs()
    # FMI 2.0 has no name for aarch64-linux: no FMI 2.0 FMU if that is the only platform
    versions = [
        v
        for v in map(_norm_version, fmi_versions)
        if any(_platform_dir(v, n) is not None for n in targets)
    ]
    if not versions:
        raise ValueError(f"{_platforms.FMI2_NOTE}: nothing to build for {', '.join(targets)}")
    for kind in which:
        if kind not in KINDS:
            raise ValueError(
                f"unknown FMU kind {kind!r}: expected one of " + ", ".join(map(repr, KINDS))
            )
    jobs = [
        (specs[kind], v)
        for kind in which
        if kind in specs
        for v in versions
        if v in specs[kind].fmi_versions
    ]
    if not jobs and any(k in specs for k in which):
        kinds = ", ".join(f"{k} (FMI {'/'.join(specs[k].fmi_versions)})" for k in which)
        raise ValueError(f"nothing to build: {kinds} for FMI {', '.join(versions)}")
    out: list[Path] = []
    for k, (spec, v) in enumerate(jobs):
        if progress is not None:
            progress(k, len(jobs), fmu_filename(desc.name, spec.kind, v))
        out.append(
            build_fmu(
                spec,
                desc,
                v,
                out_dir=out_dir,
                fmu_src=fmu_src,
                sanitize=sanitize,
                platforms=targets,
            )
        )
    return out


def _norm_version(v: str) -> str:
    v = str(v)
    if v in ("2", "2.0"):
        return "2.0"
    if v in ("3", "3.0"):
        return "3.0"
    raise ValueError(f"FMI version {v!r}: expected '2.0' or '3.0'")
