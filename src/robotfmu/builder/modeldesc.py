"""modelDescription.xml (FMI 2.0 and FMI 3.0 Co-Simulation) and FMI 3 buildDescription.xml
from one variable table (:mod:`robotfmu.builder.variables`)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field

from robotfmu.master.value_names import ITEMS_ANNOTATION  # the annotation that names values

from .variables import Variable, with_changes

__all__ = [
    "ModelInfo",
    "model_description_xml",
    "ITEMS_ANNOTATION",
    "build_description_xml",
    "SI_UNITS",
    "LOG_CATEGORIES",
    "fmt",
]

# <LogCategories>: the categories the generic C layer logs with (FMU_LOG_CATEGORIES in
# fmu_src/fmi/fmu_core.c, same order); fmi*SetDebugLogging accepts exactly these.
LOG_CATEGORIES: tuple[tuple[str, str], ...] = (
    ("logStatusWarning", "warnings (status Warning)"),
    ("logStatusDiscard", "status Discard (FMI 2.0 status information not available)"),
    ("logStatusError", "errors (status Error): the function, the variable and the value"),
)

# unit name -> SI base-unit exponents (FMI <BaseUnit> attributes)
SI_UNITS: dict[str, dict[str, int]] = {
    "s": {"s": 1},
    "m": {"m": 1},
    "rad": {"rad": 1},
    "kg": {"kg": 1},
    "A": {"A": 1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "kg.m2": {"kg": 1, "m": 2},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m/s2": {"m": 1, "s": -2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "V/rad": {"kg": 1, "m": 2, "s": -3, "A": -1, "rad": -1},
    "V.s/rad2": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -2},
}


@dataclass(frozen=True)
class ModelInfo:
    """What the XML says about the FMU besides its variables."""

    model_identifier: str
    token: str  # FMI 3 instantiationToken / FMI 2 guid
    description: str = ""
    generation_tool: str = "robotfmu"
    start_time: float = 0.0
    stop_time: float = 10.0
    step_size: float = 0.01
    source_files: tuple[str, ...] = ()  # C files under sources/ (flat)
    author: str = ""
    extra: dict = field(default_factory=dict)


def fmt(value) -> str:
    """A start/min/max value as XML text; floats round-trip exactly (shortest repr)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def _units(table: Sequence[Variable]) -> list[str]:
    used = sorted({v.unit for v in table if v.unit})
    unknown = [u for u in used if u not in SI_UNITS]
    if unknown:
        raise ValueError(f"units without an SI definition in SI_UNITS: {unknown}")
    return used


def _unit_definitions(root: ET.Element, table: Sequence[Variable]) -> None:
    used = _units(table)
    if not used:
        return
    ud = ET.SubElement(root, "UnitDefinitions")
    for u in used:
        unit = ET.SubElement(ud, "Unit", name=u)
        ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in SI_UNITS[u].items()})


def _log_categories(root: ET.Element) -> None:
    lc = ET.SubElement(root, "LogCategories")
    for name, description in LOG_CATEGORIES:
        ET.SubElement(lc, "Category", name=name, description=description)


def _clock_vr(table: Sequence[Variable]) -> int | None:
    for vr, v in enumerate(table):
        if v.type == "Clock":
            return vr
    return None


def _to_text(root: ET.Element) -> str:
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def model_description_xml(
    table: Sequence[Variable], info: ModelInfo, fmi_version: str, *, clock: bool = True
) -> str:
    """The modelDescription.xml text for ``fmi_version`` ``"2.0"`` or ``"3.0"``. ``clock=False``
    (FMI 3.0): leave the table's clock out, as FMI 2.0 does -- no Event Mode, the clocked
    variables become plain discrete ones (the FMU samples itself every period)."""
    if fmi_version == "3.0":
        return _fmi3(table, info, clock)
    if fmi_version == "2.0":
        return _fmi2(table, info)
    raise ValueError(f"fmi_version = {fmi_version!r}: expected '2.0' or '3.0'")


# ---- FMI 3.0 ----------------------------------------------------------------------------------
def _items(parent: ET.Element, v: Variable, fmi_version: str) -> None:
    if not v.items:
        return
    ann = ET.SubElement(parent, "Annotations")
    if fmi_version == "3.0":
        box = ET.SubElement(ann, "Annotation", type=ITEMS_ANNOTATION)
    else:
        box = ET.SubElement(ann, "Tool", name=ITEMS_ANNOTATION)
    items = ET.SubElement(box, "Items")  # FMI 2.0 <Tool> holds one element
    for value, name in enumerate(v.items):
        ET.SubElement(items, "Item", name=name, value=str(value))


def _initial_deps(v: Variable, index: dict[str, int]) -> str | None:
    """The ``dependencies`` text of an initial unknown (None: depends on every known)."""
    if v.initial_depends_on is None:
        return None
    return " ".join(str(i) for i in sorted(index[d] for d in v.initial_depends_on if d in index))


def _fmi3(table: Sequence[Variable], info: ModelInfo, clock: bool = True) -> str:
    if not clock:  # as FMI 2.0: no clock, clocked variables become plain discrete ones
        table = with_changes(table, clocked=False)
    clock_vr = _clock_vr(table) if clock else None
    names = {v.name: vr for vr, v in enumerate(table)}
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "3.0",
            "modelName": info.model_identifier,
            "description": info.description,
            "instantiationToken": info.token,
            "generationTool": info.generation_tool,
            "variableNamingConvention": "flat",
        },
    )
    cs = {
        "modelIdentifier": info.model_identifier,
        "canHandleVariableCommunicationStepSize": "true",
        "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true",
        "providesIntermediateUpdate": "false",
    }
    if clock_vr is not None:
        # with earlyReturnAllowed, fmi3DoStep returns early at a tick of the clock
        cs["mightReturnEarlyFromDoStep"] = "true"
        cs["hasEventMode"] = "true"
    ET.SubElement(root, "CoSimulation", cs)
    _unit_definitions(root, table)
    _log_categories(root)
    ET.SubElement(
        root,
        "DefaultExperiment",
        startTime=fmt(info.start_time),
        stopTime=fmt(info.stop_time),
        stepSize=fmt(info.step_size),
    )
    mv = ET.SubElement(root, "ModelVariables")
    for vr, v in enumerate(table):
        if v.type == "Clock" and not clock:
            continue
        a = {"name": v.name, "valueReference": str(vr)}
        if v.description:
            a["description"] = v.description
        a["causality"] = v.causality
        if v.type == "Clock":
            p = table[names[v.interval_parameter]]
            a["intervalVariability"] = "fixed"
            a["intervalDecimal"] = fmt(float(p.start))
            ET.SubElement(mv, "Clock", a)
            continue
        a["variability"] = v.variability
        if v.clocked:
            if clock_vr is None:
                raise ValueError(f"variable {v.name!r} is clocked but the table has no clock")
            a["clocks"] = str(clock_vr)
        if v.has_start:
            a["start"] = fmt(v.start)
        if v.type != "Boolean":
            if v.min is not None:
                a["min"] = fmt(v.min if v.type == "Float64" else int(v.min))
            if v.max is not None:
                a["max"] = fmt(v.max if v.type == "Float64" else int(v.max))
        if v.unit and v.type == "Float64":
            a["unit"] = v.unit
        _items(ET.SubElement(mv, v.type, a), v, "3.0")
    ms = ET.SubElement(root, "ModelStructure")
    for vr, v in enumerate(table):
        if v.causality != "output":
            continue
        a = {"valueReference": str(vr)}
        deps = _deps(v, table)
        if deps is not None:
            if v.clocked and clock_vr is not None and clock_vr not in deps:
                deps = sorted([*deps, clock_vr])
            a["dependencies"] = " ".join(str(d) for d in deps)
        ET.SubElement(ms, "Output", a)
    for vr, v in enumerate(table):
        if v.causality == "output" and not v.clocked:
            a = {"valueReference": str(vr)}
            deps = _initial_deps(v, names)
            if deps is not None:
                a["dependencies"] = deps
            ET.SubElement(ms, "InitialUnknown", a)
    return _to_text(root)


def _deps(v: Variable, table: Sequence[Variable]) -> list[int] | None:
    if v.depends_on is None:
        return None
    names = {w.name: vr for vr, w in enumerate(table)}
    return sorted(names[d] for d in v.depends_on)


# ---- FMI 2.0 ----------------------------------------------------------------------------------
_FMI2_TYPE = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean"}


def _fmi2(table: Sequence[Variable], info: ModelInfo) -> str:
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": info.model_identifier,
            "guid": info.token,
            "description": info.description,
            "generationTool": info.generation_tool,
            "variableNamingConvention": "flat",
            "numberOfEventIndicators": "0",
        },
    )
    cs = ET.SubElement(
        root,
        "CoSimulation",
        {
            "modelIdentifier": info.model_identifier,
            "canHandleVariableCommunicationStepSize": "true",
            "canGetAndSetFMUstate": "true",
            "canSerializeFMUstate": "true",
            "canNotUseMemoryManagementFunctions": "true",
        },
    )
    if info.source_files:
        sf = ET.SubElement(cs, "SourceFiles")
        for f in info.source_files:
            ET.SubElement(sf, "File", name=f)
    # FMI 2 has no clocks: the clock is left out, clocked variables become ordinary ones
    rows = [(vr, v) for vr, v in enumerate(table) if v.type != "Clock"]
    _unit_definitions(root, [v for _, v in rows])
    _log_categories(root)
    ET.SubElement(
        root,
        "DefaultExperiment",
        startTime=fmt(info.start_time),
        stopTime=fmt(info.stop_time),
        stepSize=fmt(info.step_size),
    )
    index = {v.name: k + 1 for k, (_, v) in enumerate(rows)}
    mv = ET.SubElement(root, "ModelVariables")
    for vr, v in rows:
        a = {"name": v.name, "valueReference": str(vr)}
        if v.description:
            a["description"] = v.description
        a["causality"] = v.causality
        a["variability"] = v.variability
        sv = ET.SubElement(mv, "ScalarVariable", a)
        t = {}
        if v.has_start:
            t["start"] = fmt(v.start)
        if v.type != "Boolean":
            if v.min is not None:
                t["min"] = fmt(v.min if v.type == "Float64" else int(v.min))
            if v.max is not None:
                t["max"] = fmt(v.max if v.type == "Float64" else int(v.max))
        if v.unit and v.type == "Float64":
            t["unit"] = v.unit
        ET.SubElement(sv, _FMI2_TYPE[v.type], t)
        _items(sv, v, "2.0")
    ms = ET.SubElement(root, "ModelStructure")
    outs = [(vr, v) for vr, v in rows if v.causality == "output"]
    if outs:
        oe = ET.SubElement(ms, "Outputs")
        for _, v in outs:
            a = {"index": str(index[v.name])}
            if v.depends_on is not None:
                deps = sorted(index[d] for d in v.depends_on if d in index)
                a["dependencies"] = " ".join(str(i) for i in deps)
            ET.SubElement(oe, "Unknown", a)
        ie = ET.SubElement(ms, "InitialUnknowns")
        for _, v in outs:
            a = {"index": str(index[v.name])}
            deps = _initial_deps(v, index)
            if deps is not None:
                a["dependencies"] = deps
            ET.SubElement(ie, "Unknown", a)
    return _to_text(root)


# ---- FMI 3 buildDescription.xml ---------------------------------------------------------------
def build_description_xml(
    model_identifier: str, source_files: Sequence[str], compiler_options: str = ""
) -> str:
    """sources/buildDescription.xml: the C files (flat under sources/), the include dir and the
    ``compilerOptions`` the sources need (if any)."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=model_identifier)
    attrs = {"language": "C99"}
    if compiler_options:
        attrs["compilerOptions"] = compiler_options
    sfs = ET.SubElement(bc, "SourceFileSet", attrs)
    for f in source_files:
        ET.SubElement(sfs, "SourceFile", name=f)
    ET.SubElement(sfs, "IncludeDirectory", name=".")
    return _to_text(root)
