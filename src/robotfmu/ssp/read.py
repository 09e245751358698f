"""Reading an SSP archive back: the experiment, the parameter set fmpy.ssp needs, schema
validation."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import Any

from lxml import etree

from .archive import NS, OSP_ANNOTATION, PARAMETER_SET_NAME, Experiment, _parse_value


def _read_xml(ssp: str | os.PathLike, member: str) -> etree._Element:
    with zipfile.ZipFile(ssp) as zf:
        try:
            data = zf.read(member)
        except KeyError:
            raise ValueError(f"{ssp}: the archive has no {member}") from None
    return etree.fromstring(data)


def read_experiment(ssp: str | os.PathLike) -> Experiment:
    """The DefaultExperiment of an .ssp: start, stop and the OSP fixed step (None if absent)."""
    root = _read_xml(ssp, "SystemStructure.ssd")
    exp = root.find("ssd:DefaultExperiment", NS)
    if exp is None:
        return Experiment(0.0, None, None)
    stop = exp.get("stopTime")
    step = None
    for ann in exp.findall("ssd:Annotations/ssc:Annotation", NS):
        if ann.get("type") == OSP_ANNOTATION:
            alg = ann.find("osp:Algorithm/osp:FixedStepAlgorithm", NS)
            if alg is not None and alg.get("baseStepSize") is not None:
                step = float(alg.get("baseStepSize"))
    return Experiment(float(exp.get("startTime", 0.0)), None if stop is None else float(stop), step)


def _bound_parameters(ssp: str | os.PathLike) -> dict[str, list[tuple[str, str, Any]]]:
    """component -> [(name, ssp type, value)] from the components' ParameterBindings."""
    root = _read_xml(ssp, "SystemStructure.ssd")
    out: dict[str, list[tuple[str, str, Any]]] = {}
    for comp in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        rows: list[tuple[str, str, Any]] = []
        for b in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            src = b.get("source")
            pset = (
                _read_xml(ssp, src)
                if src is not None
                else b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            )
            for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
                for t in ("Real", "Integer", "Boolean", "String"):
                    e = p.find(f"ssv:{t}", NS)
                    if e is not None:
                        rows.append((p.get("name"), t, _parse_value(t, e.get("value"))))
                        break
        out[comp.get("name")] = rows
    return out


def fmpy_parameter_set(ssp: str | os.PathLike):
    """The components' bound parameter values as an ``fmpy.ssp.ssd.ParameterSet`` for
    ``fmpy.ssp.simulate_ssp(..., parameter_set=...)`` (which does not apply the SSD's
    ParameterBindings itself): names prefixed with the component (``plant.q_start1``), values
    typed (a Boolean as 0.0/1.0, which fmpy's ``value != 0.0`` maps correctly)."""
    from fmpy.ssp.ssd import Parameter, ParameterSet

    pset = ParameterSet(name=PARAMETER_SET_NAME)
    for comp, rows in _bound_parameters(ssp).items():
        for name, t, value in rows:
            if t == "Boolean":
                value = 1.0 if value else 0.0
            pset.parameters.append(Parameter(name=f"{comp}.{name}", type=t, value=value))
    return pset


def _schema(name: str) -> etree.XMLSchema:
    import fmpy

    path = Path(fmpy.__file__).parent / "ssp" / "schema" / name
    return etree.XMLSchema(etree.parse(str(path)))


def validate_ssp(ssp: str | os.PathLike) -> list[str]:
    """Validate the .ssd and every .ssv of an archive against the SSP 1.0 XML schemas shipped
    with fmpy (``fmpy/ssp/schema``), and check that every referenced file is in the archive.
    Returns the problems (empty: valid)."""
    problems: list[str] = []
    with zipfile.ZipFile(ssp) as zf:
        names = set(zf.namelist())
    if "SystemStructure.ssd" not in names:
        return [f"{ssp}: no SystemStructure.ssd"]
    ssd = _read_xml(ssp, "SystemStructure.ssd")
    schema = _schema("SystemStructureDescription.xsd")
    if not schema.validate(ssd):
        problems += [f"SystemStructure.ssd:{e.line}: {e.message}" for e in schema.error_log]
    ssv_schema = _schema("SystemStructureParameterValues.xsd")
    for comp in ssd.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        src = comp.get("source")
        if src not in names:
            problems.append(f"component {comp.get('name')}: source {src!r} not in the archive")
        for b in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            bsrc = b.get("source")
            if bsrc is None:
                continue
            if bsrc not in names:
                problems.append(f"component {comp.get('name')}: {bsrc!r} not in the archive")
                continue
            doc = _read_xml(ssp, bsrc)
            if not ssv_schema.validate(doc):
                problems += [f"{bsrc}:{e.line}: {e.message}" for e in ssv_schema.error_log]
    return problems


# --------------------------------------------------------------------------------------------
# CLI: robotfmu export-ssp
# --------------------------------------------------------------------------------------------
