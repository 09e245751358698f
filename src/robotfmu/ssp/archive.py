"""SSP 1.0 archives: the SSD/SSV documents, the value formats and :func:`write_ssp` (the
generic writer); what the importers honour is said in :mod:`robotfmu.ssp`."""

from __future__ import annotations

import math
import os
import re
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lxml import etree

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
OSP_ANNOTATION = "com.opensimulationplatform"
#: the name of the ParameterSet in every .ssv this module writes (ecos groups sets by name)
PARAMETER_SET_NAME = "default"
_FMU_MIME = "application/x-fmu-sharedlibrary"

# FMI type name (2.0 and 3.0) -> SSP type element
_SSP_TYPE = {
    "Real": "Real",
    "Float64": "Real",
    "Float32": "Real",
    "Integer": "Integer",
    "Enumeration": "Integer",
    "Int8": "Integer",
    "Int16": "Integer",
    "Int32": "Integer",
    "UInt8": "Integer",
    "UInt16": "Integer",
    "UInt32": "Integer",
    "Boolean": "Boolean",
    "String": "String",
}


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


@dataclass(frozen=True)
class Experiment:
    """The DefaultExperiment of an SSP: times in seconds; ``step_size`` from the
    ``com.opensimulationplatform`` annotation (None if absent)."""

    start_time: float
    stop_time: float | None
    step_size: float | None


@dataclass
class Component:
    """One FMU component of the system.

    ``name``: instance name (connections use it); ``fmu``: path of the .fmu file;
    ``parameters``: variable name -> value written to the component's .ssv (Python bool, int,
    float or str; checked against the FMU's variables); ``outputs``: extra output variables to
    declare as connectors (e.g. for fmpy's result table) besides the connected ones.
    """

    name: str
    fmu: str | os.PathLike
    parameters: Mapping[str, Any] = field(default_factory=dict)
    outputs: Sequence[str] = ()


# --------------------------------------------------------------------------------------------
# reading an FMU's interface
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Var:
    name: str
    type: str  # SSP type: Real, Integer, Boolean, String
    causality: str
    variability: str | None
    start: str | None


def _fmu_interface(path: str | os.PathLike) -> tuple[str, dict[str, _Var]]:
    """(fmiVersion, name -> variable) of a Co-Simulation FMU; errors name the file."""
    from robotfmu.master import ConfigurationError, read_description

    if not isinstance(path, str | os.PathLike):
        raise TypeError(f"FMU path = {path!r}: must be a str or os.PathLike (a .fmu file)")
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"FMU {path!r} does not exist (build it with `robotfmu build`)")
    try:
        info = read_description(path)
    except ConfigurationError as exc:  # not a zip, no modelDescription.xml, bad XML, no CS
        raise ValueError(f"{path}: not a readable FMU ({exc})") from exc
    out: dict[str, _Var] = {}
    for v in info.variables.values():
        if v.type not in _SSP_TYPE:  # binaries (clocks are apart): nothing a connector carries
            continue
        out[v.name] = _Var(v.name, _SSP_TYPE[v.type], v.causality, v.variability, v.start)
    return info.fmi_version, out


# --------------------------------------------------------------------------------------------
# values
# --------------------------------------------------------------------------------------------
def _format_value(ssp_type: str, value: Any, where: str) -> str:
    """The XML literal of ``value`` for an SSP type, checked (repr precision for reals)."""
    if isinstance(value, str) and ssp_type in ("Real", "Integer"):
        try:
            value = float(value) if ssp_type == "Real" else int(value)
        except ValueError:
            kind = "a number" if ssp_type == "Real" else "an integer"
            raise ValueError(f"{where} = {value!r}: expected {kind}") from None
    if ssp_type == "Real":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{where} = {value!r}: expected a number")
        x = float(value)
        if not math.isfinite(x):
            raise ValueError(f"{where} = {value!r}: must be finite")
        return repr(x)
    if ssp_type == "Integer":
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{where} = {value!r}: expected an integer")
        if not -(2**31) <= value < 2**31:
            raise ValueError(f"{where} = {value!r}: out of the 32-bit integer range")
        return str(value)
    if ssp_type == "Boolean":
        if isinstance(value, str):
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError(f"{where} = {value!r}: expected true or false")
            value = value.lower() in ("true", "1")
        if not isinstance(value, bool | int):
            raise ValueError(f"{where} = {value!r}: expected true or false")
        return "true" if value else "false"
    return str(value)


def _parse_value(ssp_type: str, literal: str) -> Any:
    if ssp_type == "Real":
        return float(literal)
    if ssp_type == "Integer":
        return int(literal)
    if ssp_type == "Boolean":
        return literal.strip().lower() in ("true", "1")
    return literal


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
def _ssv_document(parameters: Sequence[tuple[str, str, str]], description: str) -> bytes:
    root = etree.Element(
        _q("ssv", "ParameterSet"),
        nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]},
        version="1.0",
        name=PARAMETER_SET_NAME,
        description=description,
        generationTool=_generation_tool(),
    )
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    for name, ssp_type, literal in parameters:
        p = etree.SubElement(params, _q("ssv", "Parameter"), name=name)
        etree.SubElement(p, _q("ssv", ssp_type), value=literal)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _generation_tool() -> str:
    import robotfmu

    return f"robotfmu {robotfmu.__version__}"


def _check_name(name: str, what: str) -> None:
    if not name or "." in name or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
        raise ValueError(f"{what} {name!r}: use letters, digits and '_' (no dots)")


def write_ssp(
    path: str | os.PathLike,
    components: Sequence[Component],
    connections: Iterable[tuple[str, str]],
    *,
    step_size: float,
    stop_time: float,
    start_time: float = 0.0,
    system_name: str = "system",
    description: str = "",
) -> Path:
    """Write an SSP 1.0 archive and return its path.

    ``connections``: ``("controller.V1", "plant.V1")`` pairs, source output -> sink input,
    checked against the FMUs (existence, causality, type); every connected variable becomes a
    connector. ``step_size`` [s] (the communication step, > 0) and ``start_time``/``stop_time``
    [s] go into the DefaultExperiment. Each component gets ``resources/<name>.ssv`` with its
    ``parameters`` (checked: the variable exists and is a parameter or an input).
    """
    if not (step_size > 0 and math.isfinite(step_size)):
        raise ValueError(f"step_size = {step_size!r} s: must be finite and > 0")
    if not (math.isfinite(start_time) and math.isfinite(stop_time) and stop_time > start_time):
        raise ValueError(
            f"start_time = {start_time!r} s, stop_time = {stop_time!r} s: need start < stop"
        )
    if not components:
        raise ValueError("an SSP system needs at least one component")
    _check_name(system_name, "system name")
    comps: dict[str, Component] = {}
    interfaces: dict[str, dict[str, _Var]] = {}
    versions: dict[str, str] = {}
    for c in components:
        _check_name(c.name, "component name")
        if c.name in comps:
            raise ValueError(f"component name {c.name!r} is used twice")
        comps[c.name] = c
        versions[c.name], interfaces[c.name] = _fmu_interface(c.fmu)

    connectors: dict[str, dict[str, str]] = {n: {} for n in comps}  # comp -> var -> kind
    links: list[tuple[str, str, str, str]] = []
    sinks: set[str] = set()
    for src, dst in connections:
        (sc, sv), (dc, dv) = _split(src, comps), _split(dst, comps)
        a, b = _lookup(interfaces, sc, sv, src), _lookup(interfaces, dc, dv, dst)
        if a.causality != "output":
            raise ValueError(f"connection {src} -> {dst}: {src} is not an output ({a.causality})")
        if b.causality != "input":
            raise ValueError(f"connection {src} -> {dst}: {dst} is not an input ({b.causality})")
        if a.type != b.type:
            raise ValueError(f"connection {src} -> {dst}: types differ ({a.type} vs {b.type})")
        if dst in sinks:
            raise ValueError(f"input {dst} is connected twice")
        sinks.add(dst)
        connectors[sc][sv] = "output"
        connectors[dc][dv] = "input"
        links.append((sc, sv, dc, dv))
    for c in comps.values():
        for name in c.outputs:
            v = _lookup(interfaces, c.name, name, f"{c.name}.{name}")
            if v.causality != "output":
                raise ValueError(f"{c.name}.{name} is not an output ({v.causality})")
            connectors[c.name].setdefault(name, "output")

    ssv_files: dict[str, bytes] = {}
    for c in comps.values():
        rows = []
        for name, value in c.parameters.items():
            v = _lookup(interfaces, c.name, name, f"{c.name}.{name}")
            if v.causality not in ("parameter", "input"):
                raise ValueError(
                    f"{c.name}.{name}: causality {v.causality!r} cannot be parameterized "
                    "(only parameters and inputs)"
                )
            rows.append((name, v.type, _format_value(v.type, value, f"{c.name}.{name}")))
        if rows:
            ssv_files[c.name] = _ssv_document(rows, f"parameter values of {c.name}")

    root = etree.Element(
        _q("ssd", "SystemStructureDescription"),
        nsmap={"ssd": NS["ssd"], "ssc": NS["ssc"], "ssv": NS["ssv"], "osp": NS["osp"]},
        version="1.0",
        name=system_name,
        generationTool=_generation_tool(),
    )
    if description:
        root.set("description", description)
    system = etree.SubElement(root, _q("ssd", "System"), name=system_name)
    if description:
        system.set("description", description)
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    fmu_names: dict[str, str] = {}
    for c in comps.values():
        fname = Path(c.fmu).name
        for other, oname in fmu_names.items():
            if oname == fname and Path(comps[other].fmu).resolve() != Path(c.fmu).resolve():
                raise ValueError(
                    f"components {other!r} and {c.name!r}: two different FMUs named {fname!r}"
                )
        fmu_names[c.name] = fname
        comp = etree.SubElement(
            elements,
            _q("ssd", "Component"),
            name=c.name,
            type=_FMU_MIME,
            source=f"resources/{fname}",
        )
        if connectors[c.name]:
            cons = etree.SubElement(comp, _q("ssd", "Connectors"))
            order = {"input": 0, "output": 1}
            for var, kind in sorted(
                connectors[c.name].items(), key=lambda kv: (order[kv[1]], _natural(kv[0]))
            ):
                con = etree.SubElement(cons, _q("ssd", "Connector"), name=var, kind=kind)
                etree.SubElement(con, _q("ssc", interfaces[c.name][var].type))
        if c.name in ssv_files:
            binds = etree.SubElement(comp, _q("ssd", "ParameterBindings"))
            etree.SubElement(
                binds,
                _q("ssd", "ParameterBinding"),
                type="application/x-ssp-parameter-set",
                source=f"resources/{c.name}.ssv",
            )
    if links:
        conns = etree.SubElement(system, _q("ssd", "Connections"))
        for sc, sv, dc, dv in links:
            etree.SubElement(
                conns,
                _q("ssd", "Connection"),
                startElement=sc,
                startConnector=sv,
                endElement=dc,
                endConnector=dv,
            )
    exp = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(float(start_time)))
    exp.set("stopTime", repr(float(stop_time)))
    anns = etree.SubElement(exp, _q("ssd", "Annotations"))
    ann = etree.SubElement(anns, _q("ssc", "Annotation"), type=OSP_ANNOTATION)
    alg = etree.SubElement(ann, _q("osp", "Algorithm"))
    etree.SubElement(alg, _q("osp", "FixedStepAlgorithm"), baseStepSize=repr(float(step_size)))
    ssd = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)

    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"the output {path} is a directory: give the path of a .ssp file")
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(path.name + ".part")
    with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        written: set[str] = set()
        for c in comps.values():
            arc = f"resources/{fmu_names[c.name]}"
            if arc not in written:
                zf.write(os.fspath(c.fmu), arc)
                written.add(arc)
        for name, data in ssv_files.items():
            zf.writestr(f"resources/{name}.ssv", data)
    os.replace(part, path)
    return path


def _natural(name: str) -> tuple:
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name))


def _split(qualified: str, comps: Mapping[str, Any]) -> tuple[str, str]:
    comp, dot, var = qualified.partition(".")
    if not dot or not var:
        raise ValueError(f"{qualified!r}: expected '<component>.<variable>'")
    if comp not in comps:
        raise ValueError(f"{qualified!r}: no component {comp!r} (have {sorted(comps)})")
    return comp, var


def _lookup(interfaces: Mapping[str, Mapping[str, _Var]], comp: str, var: str, q: str) -> _Var:
    from robotfmu.master.graph import unknown_name_message

    try:
        return interfaces[comp][var]
    except KeyError:
        msg = unknown_name_message("variable", var, interfaces[comp], where=comp)
        raise ValueError(f"{q}: {msg}") from None


# --------------------------------------------------------------------------------------------
# the robot system
# --------------------------------------------------------------------------------------------
