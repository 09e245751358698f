"""Reading an FMU's modelDescription.xml for the master (no binary is loaded here).

:func:`read_description` gives the :class:`ModelInfo` of an FMU (``.fmu`` file or extracted
directory): its FMI version, identifiers, every variable (:class:`~.variables.VarInfo`: value
reference, type, causality, variability, start, fmpy accessor, input clock), the input clocks
and the :class:`~.graph.FMUInterface` the scheduler needs (inputs, outputs, declared
dependencies). :func:`describe` adds one instance's name, start values and clock intervals:
the :class:`FmuDescription` that ``add_fmu`` keeps. A modelDescription.xml is read once per
call; on a miss of the cache of :mod:`.mdcache` fmpy parses it, and it is parsed once more here
only if it has what fmpy does not keep (the clocks' intervalDecimal and shiftDecimal, value
names); on a hit it is not parsed at all. Start values are checked by :mod:`.startvalues`.
"""

from __future__ import annotations

import dataclasses
import functools
import io
import os
import pickle
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from fmpy import read_model_description
from lxml import etree

from . import cachedir, mdcache
from .bounds import check_md_size, check_variable_count, md_error_text
from .graph import ConfigurationError, FMUInterface, unknown_name_message
from .startvalues import check_start_values, finite_float, named_start_values
from .value_names import ITEMS_ANNOTATION, value_names_from_xml
from .var_info import ClockInfo, VarInfo, VarTable, access_of, native_code

__all__ = [
    "FmuDescription",
    "ModelInfo",
    "changed_error",
    "describe",
    "open_archive",
    "read_description",
]


@dataclass
class ModelInfo:
    """What the master derives from one modelDescription.xml, independent of the instance
    (cached by :mod:`.mdcache`): the FMI version, the identifiers fmpy loads by, the variables,
    input clocks and interface (named after the instance by :func:`describe`), the value names,
    and fmpy's own variable objects and unit definitions pickled one by one, so that a run
    unpickles only those it gives start values (fmpy's whole model description took 2.3-2.7 ms
    to unpickle when measured, about as long as reading it)."""

    fmi_version: str
    version: int  # 2 or 3
    guid: str
    model_identifier: str
    default_tolerance: float | None
    variables: VarTable
    clocks: dict[str, ClockInfo]
    interface: FMUInterface
    value_names: dict[str, dict[str, int]]
    once_per_process: bool = False  # canBeInstantiatedOnlyOncePerProcess
    # pickle of {name: pickle of fmpy's variable} (XML order): one object to load on a hit
    fmpy_variables: bytes = b""
    fmpy_units: bytes = b""

    def fmpy_names(self) -> list[str]:
        """The names of fmpy's variables, in XML order."""
        return list(self._fmpy_pickles())

    def fmpy_variable(self, name: str) -> Any:
        """fmpy's variable ``name`` (unpickled on first use; fmpy only reads it)."""
        made = self.__dict__.setdefault("_fmpy_made", {})
        if name not in made:
            made[name] = pickle.loads(self._fmpy_pickles()[name])
        return made[name]

    def _fmpy_pickles(self) -> dict[str, bytes]:
        if "_fmpy_pickles_" not in self.__dict__:
            self.__dict__["_fmpy_pickles_"] = pickle.loads(self.fmpy_variables)
        return self.__dict__["_fmpy_pickles_"]

    def __getstate__(self) -> dict[str, Any]:  # what was unpickled on use stays out
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_fmpy_")}


class _StartValuesModel:
    """The part of an fmpy ModelDescription that ``fmpy.simulation.apply_start_values`` reads:
    ``fmiVersion``, ``unitDefinitions`` and, of ``modelVariables``, the variables it is given
    values for (in XML order; the others it skips). Anything else is taken from the whole
    model description (read on first use)."""

    def __init__(self, spec: FmuDescription, names: Mapping[str, Any]) -> None:
        d = spec._derived
        assert d is not None
        self._spec = spec
        self.fmiVersion = d.fmi_version
        self.modelVariables = [d.fmpy_variable(n) for n in d.fmpy_names() if n in names]
        # units matter only for (value, unit) start values
        with_unit = any(isinstance(v, tuple) for v in names.values())
        self.unitDefinitions = pickle.loads(d.fmpy_units) if with_unit else []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._spec.md, name)


@dataclass
class FmuDescription:
    """Everything the master knows about one FMU instance before loading it. ``md``: fmpy's
    ModelDescription (read again from ``path`` on first use when the rest came from the
    cache); ``xml_crc``: CRC-32 and size of the modelDescription.xml described, so that a run
    refuses an FMU that changed since ``add_fmu``."""

    name: str
    path: str
    version: int  # 2 or 3
    start_values: dict[str, Any]
    variables: Mapping[str, VarInfo]  # a VarTable
    clocks: dict[str, ClockInfo]
    interface: FMUInterface
    guid: str = ""
    model_identifier: str = ""
    default_tolerance: float | None = None
    value_names: dict[str, dict[str, int]] = field(default_factory=dict)
    xml_crc: tuple[int, int] | None = None
    md_key: str = ""  # the model description's cache key (:mod:`.mdcache`; "": not cached)
    once_per_process: bool = False  # canBeInstantiatedOnlyOncePerProcess
    debug_logging: bool = False
    validate: bool = False
    query_clock_intervals: bool = True
    cache: bool = True
    _md: Any = field(default=None, repr=False)
    _derived: ModelInfo | None = field(default=None, repr=False)

    @property
    def md(self) -> Any:
        """fmpy's ModelDescription of this FMU."""
        if self._md is None:
            xml, build = read_sources(self.name, self.path)
            if (zlib.crc32(xml), len(xml)) != self.xml_crc:
                raise changed_error(self.name, self.path)
            self._md = _read_md(self.name, self.path, xml, build)
        return self._md

    def start_values_model(self, values: Mapping[str, Any]) -> Any:
        """What to hand ``fmpy.simulation.apply_start_values`` as the model description for
        ``values``: fmpy's own if it is loaded, else the variables it needs from the cache."""
        if self._md is not None or self._derived is None or not self._derived.fmpy_variables:
            return self.md
        return _StartValuesModel(self, values)


def changed_error(name: str, path: str) -> ConfigurationError:
    return ConfigurationError(
        f"FMU {name!r}: {path} changed since add_fmu (its modelDescription.xml differs); "
        "add it again"
    )


def open_archive(path: str) -> zipfile.ZipFile:
    """The FMU archive at ``path``, opened for reading. Member names without zip's UTF-8 flag
    are decoded as ASCII if they are ASCII (zipfile's default, cp437, decodes them to the same
    names): that spares a new process importing the cp437 codec on its first FMU (0.35-0.45 ms
    when measured). An archive with other names is opened with zipfile's default."""
    try:
        return zipfile.ZipFile(path, metadata_encoding="ascii")
    except UnicodeDecodeError:
        return zipfile.ZipFile(path)


def read_sources(name: str, path: str) -> tuple[bytes, bytes | None]:
    """The bytes of modelDescription.xml and of sources/buildDescription.xml (None: absent) of
    the FMU at ``path`` (a .fmu file or an extracted directory); a modelDescription.xml past
    :func:`.bounds.check_md_size`'s bound is refused before it is read (one opening of the
    archive for both)."""
    try:
        if os.path.isdir(path):
            md_path = os.path.join(path, "modelDescription.xml")
            with open(md_path, "rb") as f:
                check_md_size(name, path, os.fstat(f.fileno()).st_size)
                xml = f.read()
            build_path = os.path.join(path, "sources", "buildDescription.xml")
            build = None
            if os.path.isfile(build_path):
                with open(build_path, "rb") as f:
                    build = f.read()
            return xml, build
        with open_archive(path) as z:
            info = z.getinfo("modelDescription.xml")
            check_md_size(name, path, info.file_size)
            xml = z.read(info)
            try:
                build = z.read("sources/buildDescription.xml")
            except KeyError:
                build = None
            return xml, build
    except (OSError, KeyError, zipfile.BadZipFile) as e:
        raise ConfigurationError(
            f"FMU {name!r}: cannot read the model description of {path}: {e}"
        ) from e


def _read_md(name: str, path: str, xml: bytes, build: bytes | None) -> Any:
    """fmpy's ModelDescription of exactly these bytes (an in-memory FMU of the two files)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        z.writestr("modelDescription.xml", xml)
        if build is not None:
            z.writestr("sources/buildDescription.xml", build)
    buf.seek(0)
    try:
        return read_model_description(buf, validate=False)
    except Exception as e:
        raise ConfigurationError(
            f"FMU {name!r}: cannot read the model description of {path}: {md_error_text(e)}"
        ) from e


def derive(name: str, path: str, md: Any, xml: bytes, *, pickled: bool) -> ModelInfo:
    """:class:`ModelInfo` of fmpy's model description ``md`` read from ``xml``; ``pickled``:
    also pickle fmpy's variables and units for the cache."""
    if md.coSimulation is None:
        raise ConfigurationError(f"FMU {name!r} ({path}) has no Co-Simulation interface")
    if md.fmiVersion == "2.0":
        version = 2
    elif md.fmiVersion.startswith("3."):
        version = 3
    else:
        raise ConfigurationError(
            f"FMU {name!r}: FMI version {md.fmiVersion} is not supported (2.0 and 3.0 are)"
        )
    # what fmpy does not keep: the clocks' intervalDecimal/shiftDecimal, the value names (lxml,
    # fmpy's parser: about twice as fast as ElementTree here); most FMUs have neither
    root = None
    if b"<Clock" in xml or ITEMS_ANNOTATION.encode() in xml:
        root = etree.fromstring(xml, etree.XMLParser(resolve_entities=False, no_network=True))
    clocks_in_xml = root.iter("Clock") if root is not None else ()
    clock_xml = {e.get("name", ""): dict(e.attrib) for e in clocks_in_xml}
    by_vr = {v.valueReference: v for v in md.modelVariables}
    clocks: dict[str, ClockInfo] = {}
    for v in md.modelVariables:
        if v.type == "Clock" and v.causality == "input":
            a = clock_xml.get(v.name, {})
            iv = a.get("intervalDecimal")
            clocks[v.name] = ClockInfo(
                name=v.name,
                vr=v.valueReference,
                interval_variability=a.get("intervalVariability", v.intervalVariability),
                interval=float(iv) if iv is not None else None,
                shift=float(a.get("shiftDecimal", 0.0)),
            )
    variables: dict[str, VarInfo] = {}
    for v in md.modelVariables:
        if v.type == "Clock":
            continue
        clock = None
        for c in v.clocks or []:
            c = by_vr.get(c, c) if isinstance(c, int) else c
            if getattr(c, "name", None) in clocks:
                clock = c.name
                break
        getter, setter, conv = access_of(version, v.type)
        variables[v.name] = VarInfo(
            name=v.name,
            vr=v.valueReference,
            type=v.type,
            causality=v.causality,
            variability=v.variability,
            clock=clock,
            getter=getter,
            setter=setter,
            conv=conv,
            scalar=not v.shape,
            start=v.start,
            native=native_code(version, v.type) if not v.shape else None,
        )
    itf = FMUInterface(name=name, clocks=list(clocks))
    for var in variables.values():
        if not var.scalar or var.conv is str:
            continue
        if var.causality == "input":
            itf.inputs.append(var.name)
        elif var.causality == "output":
            itf.outputs.append(var.name)
        if var.clock is not None:
            itf.clock_of[var.name] = var.clock
    for u in md.outputs:
        if u.variable.name in variables:
            deps = u.dependencies
            itf.dependencies[u.variable.name] = (
                None
                if deps is None
                else [d.name for d in deps if d.causality == "input" and d.type != "Clock"]
            )
            itf.clock_dependencies[u.variable.name] = [
                d.name for d in deps or [] if d.type == "Clock" and d.name in clocks
            ]
    for out in itf.outputs:  # not listed in ModelStructure: conservatively depends on all
        itf.dependencies.setdefault(out, None)
    de = md.defaultExperiment
    tol = de.tolerance if de is not None else None
    derived = ModelInfo(
        fmi_version=md.fmiVersion,
        version=version,
        guid=md.guid,
        model_identifier=md.coSimulation.modelIdentifier,
        default_tolerance=float(tol) if tol is not None else None,
        variables=VarTable.of(variables),
        clocks=clocks,
        interface=itf,
        value_names=value_names_from_xml(root) if root is not None else {},
        once_per_process=bool(md.coSimulation.canBeInstantiatedOnlyOncePerProcess),
    )
    if pickled:
        dump = functools.partial(pickle.dumps, protocol=pickle.HIGHEST_PROTOCOL)
        derived.fmpy_variables = dump({v.name: dump(v) for v in md.modelVariables})
        derived.fmpy_units = dump(md.unitDefinitions)
    return derived


def _load(name: str, path: str, cache: bool) -> tuple[ModelInfo, bytes, str, Any]:
    """(model info, modelDescription.xml bytes, cache key, fmpy's model description or None on
    a cache hit) of the FMU at ``path``."""
    if not (os.path.isfile(path) or os.path.isdir(path)):
        raise ConfigurationError(f"FMU {name!r}: no such file or directory: {path}")
    xml, build = read_sources(name, path)  # its size checked first
    check_variable_count(name, path, xml)
    use_cache = cache and cachedir.fmu_cache_enabled()
    key = mdcache.cache_key(xml, build) if use_cache else ""
    derived = mdcache.load(key, ModelInfo) if use_cache else None
    md = None
    if derived is None:
        md = _read_md(name, path, xml, build)
        derived = derive(name, path, md, xml, pickled=use_cache)
        if use_cache:
            mdcache.store(key, derived)
    return derived, xml, key, md


def read_description(path: str | os.PathLike, *, cache: bool = True) -> ModelInfo:
    """The :class:`ModelInfo` of the Co-Simulation FMU at ``path`` (a .fmu file or an extracted
    directory): ``fmi_version``, ``model_identifier``, ``guid``, ``variables`` by name (each
    with ``vr``, ``type``, ``causality``, ``variability``, ``start`` as in the XML; input clocks
    are in ``clocks``). Read through the cache of :mod:`.mdcache` unless ``cache`` is False or
    ``$ROBOTFMU_FMU_CACHE`` turns it off; the object may be shared: do not change it. An
    unreadable file or one without a Co-Simulation interface raises
    :class:`~.graph.ConfigurationError` naming it."""
    if not isinstance(path, str | os.PathLike):
        raise ConfigurationError(
            f"FMU path = {path!r}: must be a str or os.PathLike (a .fmu file or an extracted "
            "FMU directory)"
        )
    path = os.fspath(path)
    return _load(os.path.basename(os.path.normpath(path)), path, cache)[0]


def describe(
    name: str,
    path: str,
    start_values: Mapping[str, Any],
    clock_intervals: Mapping[str, float],
    *,
    cache: bool = True,
) -> FmuDescription:
    """The :class:`FmuDescription` of instance ``name`` of the FMU at ``path``
    (:func:`read_description`), with the user's start values and clock intervals checked
    against it (:class:`ConfigurationError` naming the FMU and the variable)."""
    derived, xml, key, md = _load(name, path, cache)
    # ``derived`` may be shared (:func:`.mdcache.load` keeps recent entries): copy what differs
    interface = dataclasses.replace(derived.interface, name=name)
    clocks = {n: dataclasses.replace(c) for n, c in derived.clocks.items()}
    variables = derived.variables
    start_values = named_start_values(derived.value_names, start_values, f"FMU {name!r}")
    start_values = check_start_values(
        variables, start_values, f"FMU {name!r}", f"FMU {name!r} ({path})"
    )
    for cname, interval in clock_intervals.items():
        if cname not in clocks:
            raise ConfigurationError(
                unknown_name_message("input clock", cname, clocks, where=f"FMU {name!r}")
            )
        c = clocks[cname]
        interval = finite_float(interval, f"FMU {name!r}: clock_intervals[{cname!r}]")
        if c.interval_variability == "constant" and c.interval is not None:
            if abs(float(interval) - c.interval) > 1e-12 * c.interval:
                raise ConfigurationError(
                    f"FMU {name!r}: clock {cname!r} has intervalVariability='constant' with "
                    f"intervalDecimal={c.interval}; it cannot be run at {interval} s "
                    f"(rebuild the FMU or use a clock with intervalVariability='fixed')"
                )
        c.interval = float(interval)
        c.user_interval = True
    return FmuDescription(
        name=name,
        path=str(path),
        version=derived.version,
        start_values=dict(start_values),
        variables=variables,
        clocks=clocks,
        interface=interface,
        guid=derived.guid,
        model_identifier=derived.model_identifier,
        default_tolerance=derived.default_tolerance,
        value_names=derived.value_names,
        xml_crc=(zlib.crc32(xml), len(xml)),
        md_key=key,
        once_per_process=derived.once_per_process,
        cache=cache,
        _md=md,
        _derived=derived,
    )
