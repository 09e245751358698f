"""SSP 1.0 export: the plant + controller system as a System Structure and Parameterization
archive (``.ssp``) that system-level tools load (fmpy.ssp, ecos, libcosim, ...).

Archive layout::

    SystemStructure.ssd             the system: components, connectors, connections,
                                    DefaultExperiment (start, stop, communication step)
    resources/<fmu files>           the FMUs, referenced by the components' ``source``
    resources/<component>.ssv       one SystemStructureParameterValues file per component,
                                    bound by the component's ParameterBinding

What the importers honour (read from their sources, then run):

- ``fmpy.ssp.simulate_ssp`` (fmpy 0.3.32): FMI 1.0/2.0 Co-Simulation only; ignores the
  DefaultExperiment and the ParameterBindings -- pass ``stop_time``, ``step_size`` and
  ``parameter_set`` yourself (:func:`read_experiment`, :func:`fmpy_parameter_set`);
  every *input* connector must be connected; its Boolean parameters are set with
  ``value != 0.0`` on the XML string, i.e. always True (:func:`fmpy_parameter_set` converts).
- ecos (``ecospy`` 0.7.2): FMI 1.0/2.0/3.0 Co-Simulation (FMI 3 instantiated without event
  mode); reads the XML with the literal prefixes ``ssd:``/``ssc:``/``ssv:``; component-level
  ParameterBindings only, grouped by the ParameterSet's ``name`` and applied when
  ``EcosSimulation.init(parameter_set=<name>)`` asks for it; the step size is an argument of
  ``EcosSimulation``, the DefaultExperiment is not used by its Python API.
- libcosim reads the step from the DefaultExperiment annotation ``com.opensimulationplatform``
  (``osp:FixedStepAlgorithm baseStepSize``), which is where this writer puts it.

Entry points: :func:`write_ssp` (generic), :func:`export_ssp` (plant + controller),
:func:`read_experiment`, :func:`fmpy_parameter_set`, :func:`validate_ssp`; CLI
``robotfmu export-ssp`` (:func:`add_parser`).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import tempfile
import warnings
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lxml import etree

from robotfmu.closed_loop import robot_connections  # documented here (docs/using-the-fmus.md)
from robotfmu.master.value_names import named_value, read_value_names

__all__ = [
    "Component",
    "Experiment",
    "PARAMETER_SET_NAME",
    "robot_connections",
    "write_ssp",
    "export_ssp",
    "read_experiment",
    "fmpy_parameter_set",
    "validate_ssp",
    "add_parser",
]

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
def _robot_parameter_names() -> re.Pattern:
    from robotfmu.builder.robot_params import ROBOT_FAMILIES, ROBOT_SCALARS

    fams = "|".join(re.escape(f) for f in ROBOT_FAMILIES)
    scalars = "|".join(ROBOT_SCALARS)
    return re.compile(rf"(?:(?:{fams})\d+|{scalars})")


def _default_parameters(interface: Mapping[str, _Var], all_parameters: bool) -> dict[str, Any]:
    """The FMU's own start values of its parameters: every parameter if ``all_parameters``,
    else those that are not robot-description parameters (initial state, tolerances, gains,
    T_s, reference, ...; the robot's values stay in the FMU's modelDescription)."""
    robot = _robot_parameter_names()
    out: dict[str, Any] = {}
    for v in interface.values():
        if v.causality != "parameter" or v.start is None or v.variability == "constant":
            continue
        if not all_parameters and robot.fullmatch(v.name):
            continue
        out[v.name] = _parse_value(v.type, v.start)
    return out


def _check_steps(
    cparams: Mapping[str, Any], ctrl_if: Mapping[str, _Var], step_size: float, stop_time: float
) -> None:
    """The communication step divides the controller's Ts (else it samples stale measurements)
    and the stop time (else masters disagree on the last step); ValueError otherwise."""
    if not (isinstance(step_size, int | float) and math.isfinite(step_size) and step_size > 0):
        return  # write_ssp reports it
    ts_start = ctrl_if["Ts"].start if "Ts" in ctrl_if else None
    if "Ts" in cparams or ts_start is not None:
        ts = float(_format_value("Real", cparams.get("Ts", ts_start), "controller.Ts"))
        if ts <= 0:
            raise ValueError(f"controller.Ts = {ts!r} s: must be > 0")
        if isinstance(stop_time, int | float) and math.isfinite(stop_time) and 0 < stop_time < ts:
            raise ValueError(
                f"controller.Ts = {ts!r} s is longer than the run (stop_time = {stop_time!r} s): "
                "the controller would tick only once, at t = 0, and the arm never move"
            )
        m = round(ts / step_size)
        if m < 1 or abs(m * step_size - ts) > 1e-9 * ts:
            raise ValueError(
                f"step_size = {step_size!r} s does not divide the controller's sample period "
                f"Ts = {ts!r} s: the controller would sample on stale measurements; give "
                "step_size = Ts / m (m = 1, 2, ...)"
            )
    if isinstance(stop_time, int | float) and math.isfinite(stop_time) and stop_time > 0:
        m = round(stop_time / step_size)
        if m < 1 or abs(m * step_size - stop_time) > 1e-9 * max(1.0, stop_time):
            raise ValueError(
                f"stop_time = {stop_time!r} s is not an integer multiple of step_size = "
                f"{step_size!r} s: give stop_time = m * step_size"
            )


def export_ssp(
    path: str | os.PathLike,
    plant_fmu: str | os.PathLike,
    controller_fmu: str | os.PathLike,
    *,
    stop_time: float = 3.0,
    step_size: float | None = None,
    measured_velocity: bool = False,
    delay: int | None = 1,
    plant_parameters: Mapping[str, Any] | None = None,
    controller_parameters: Mapping[str, Any] | None = None,
    all_parameters: bool = False,
    system_name: str = "robot",
    robot=None,
) -> Path:
    """Write the plant + controller system (the seed paper's Fig. 2) as an SSP 1.0 archive.

    Connections: :func:`robot_connections` (qd too if ``measured_velocity``, which also sets
    the controller's ``velocity_source = 1``). ``delay``: the controller's computation delay
    written to its .ssv, 1 sample by default: then V(t_k) does not depend on q(t_k), so masters
    that exchange after every step (Jacobi: fmpy.ssp, ecos) and masters that feed q(t_k) to the
    controller before reading V(t_k) (the robotfmu master) compute the same run; with
    ``delay=0`` a Jacobi master reads V(t_k) before q(t_k) is set (see docs/using-the-fmus.md);
    None keeps the FMU's own start value. ``step_size`` [s]: the communication step,
    default the controller's sample period ``Ts`` (given ``controller_parameters["Ts"]`` or the
    FMU's start value); a different step makes the controller sample internally at its own
    Ts, which needs a step that divides Ts for every tick to see fresh measurements.
    The .ssv files hold the FMUs' start values of their non-robot parameters (all of them with
    ``all_parameters``), updated by ``plant_parameters`` / ``controller_parameters``.
    ``robot``: the plant FMU's robot description, for a warning when ``q_start`` lies outside
    its joint limits. A plant and a controller of different FMI versions give a warning
    (fmpy.ssp runs FMI 2.0 archives only); a controller ``Ts`` longer than the run an error.
    """
    plant_version, plant_if = _fmu_interface(plant_fmu)
    ctrl_version, ctrl_if = _fmu_interface(controller_fmu)
    if plant_version != ctrl_version:
        warnings.warn(
            f"the plant is FMI {plant_version} and the controller FMI {ctrl_version}: "
            "fmpy.ssp runs FMI 2.0 archives only (ecos runs mixed ones); give both FMUs of "
            "one version unless the importer needs the mix",
            UserWarning,
            stacklevel=2,
        )
    n = 0
    while f"V{n + 1}" in plant_if and f"q{n + 1}" in plant_if:
        n += 1
    if n == 0:
        raise ValueError(f"{plant_fmu}: no inputs V1.. / outputs q1..: not a robotfmu plant")
    for role, fmu, itf, inputs, outputs in (
        ("plant", plant_fmu, plant_if, "V", "q"),
        ("controller", controller_fmu, ctrl_if, "q", "V"),
    ):
        for prefix, causality in ((inputs, "input"), (outputs, "output")):
            v = itf.get(f"{prefix}1")
            if v is not None and v.causality != causality:
                raise ValueError(
                    f"{fmu} as the {role}: {prefix}1 has causality {v.causality!r}, not "
                    f"{causality!r} (plant and controller FMUs swapped?)"
                )
    for j in range(1, n + 1):
        for var in (f"V{j}", f"q{j}") + ((f"qd{j}",) if measured_velocity else ()):
            if var not in ctrl_if:
                raise ValueError(
                    f"{controller_fmu}: no variable {var!r}: not a controller for the "
                    f"{n}-joint plant {Path(plant_fmu).name}"
                )
    cparams = _default_parameters(ctrl_if, all_parameters)
    if measured_velocity:
        if "velocity_source" not in ctrl_if:
            raise ValueError(f"{controller_fmu}: no parameter 'velocity_source'")
        cparams["velocity_source"] = 1
    if delay is not None:
        if "delay" not in ctrl_if:
            raise ValueError(f"{controller_fmu}: no parameter 'delay'")
        cparams["delay"] = delay
    cparams.update(controller_parameters or {})
    pparams = _default_parameters(plant_if, all_parameters)
    pparams.update(plant_parameters or {})
    for role, fmu, params in (
        ("plant", plant_fmu, pparams),
        ("controller", controller_fmu, cparams),
    ):
        names = read_value_names(fmu)  # e.g. controller.method = "backward" -> 2
        for k, v in params.items():
            if isinstance(v, str) and k in names:
                params[k] = named_value(v, names[k], f"{role}.{k}")
    if robot is not None and robot.n == n:
        from robotfmu.joint_limits import warn_outside_limits

        q_start = [
            float(
                _format_value(
                    "Real",
                    pparams.get(f"q_start{j}", plant_if[f"q_start{j}"].start),
                    f"plant.q_start{j}",
                )
            )
            for j in range(1, n + 1)
            if f"q_start{j}" in plant_if
        ]
        if len(q_start) == n:
            warn_outside_limits(robot, q_start, "plant.q_start", stacklevel=3)
    if step_size is None:
        if "Ts" not in cparams and "Ts" in ctrl_if and ctrl_if["Ts"].start is not None:
            cparams["Ts"] = float(ctrl_if["Ts"].start)
        if "Ts" not in cparams:
            raise ValueError(f"{controller_fmu}: no parameter 'Ts': give step_size")
        step_size = float(_format_value("Real", cparams["Ts"], "controller.Ts"))
    _check_steps(cparams, ctrl_if, step_size, stop_time)
    outputs_plant = [
        v
        for v in plant_if.values()
        if v.causality == "output" and not re.fullmatch(r"q\d+", v.name)
    ]
    outputs_ctrl = [
        v for v in ctrl_if.values() if v.causality == "output" and not re.fullmatch(r"V\d+", v.name)
    ]
    comps = [
        Component("plant", plant_fmu, pparams, [v.name for v in outputs_plant]),
        Component("controller", controller_fmu, cparams, [v.name for v in outputs_ctrl]),
    ]
    return write_ssp(
        path,
        comps,
        robot_connections(n, measured_velocity=measured_velocity),
        step_size=step_size,
        stop_time=stop_time,
        system_name=system_name,
        description=f"{n}-joint robot: plant {Path(plant_fmu).name} in closed loop with "
        f"controller {Path(controller_fmu).name} (seed paper Fig. 2)",
    )


# --------------------------------------------------------------------------------------------
# reading back
# --------------------------------------------------------------------------------------------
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
def _parse_assignment(text: str) -> tuple[str, str, str]:
    lhs, eq, value = text.partition("=")
    comp, dot, var = lhs.strip().partition(".")
    if not eq or not dot or comp not in ("plant", "controller") or not var:
        raise ValueError(
            f"--set {text!r}: expected plant.<variable>=<value> or controller.<variable>=<value>"
        )
    return comp, var, value.strip()


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``export-ssp`` on the ``robotfmu`` command's subparsers."""
    p = subparsers.add_parser(
        "export-ssp",
        help="write the plant + controller system as an SSP 1.0 archive (.ssp)",
        description="Write SystemStructure.ssd (plant and controller connected by name, the "
        "communication step), the FMUs under resources/ and the parameter values as .ssv files. "
        "Without --plant/--controller the FMUs of --robot are built first.",
    )
    p.add_argument("--robot", default="puma560", help="robot name or TOML path (default puma560)")
    p.add_argument(
        "--fmi-version",
        choices=("2", "3"),
        default="2",
        help="FMI version of the FMUs to build (default 2: what fmpy.ssp runs)",
    )
    p.add_argument("--plant", help="plant .fmu to use instead of building one")
    p.add_argument("--controller", help="controller .fmu to use instead of building one")
    p.add_argument("--out", help="output .ssp (default dist/<robot>_fmi<version>.ssp)")
    p.add_argument("--stop-time", type=float, default=3.0, help="DefaultExperiment stop [s]")
    p.add_argument(
        "--delay",
        type=int,
        choices=(0, 1),
        default=1,
        help="controller computation delay in samples written to its .ssv (default 1: every "
        "master computes the same run, see docs/using-the-fmus.md)",
    )
    p.add_argument(
        "--step-size", type=float, help="communication step [s] (default: the controller's Ts)"
    )
    p.add_argument(
        "--measured-velocity",
        action="store_true",
        help="connect plant.qd -> controller.qd and set velocity_source = 1",
    )
    p.add_argument(
        "--all-parameters",
        action="store_true",
        help="write every parameter to the .ssv (default: all but the robot's)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="COMP.VAR=VALUE",
        help="a parameter value for the .ssv, e.g. controller.Kp=900 (repeatable)",
    )
    p.set_defaults(func=run)
    return p


def _robot_of(plant_fmu, robot_name: str):
    """The description of ``--robot`` if ``plant_fmu`` is its plant (model identifier), else
    None (then no joint limits are known)."""
    from robotfmu.builder.compile import model_identifier
    from robotfmu.description import load_robot
    from robotfmu.master import read_description

    try:
        robot = load_robot(robot_name)
        ident = read_description(plant_fmu).model_identifier
    except Exception:  # noqa: BLE001 -- export_ssp reports unreadable FMUs itself
        return None
    return robot if ident == model_identifier(robot.name, "plant") else None


def run(args: argparse.Namespace) -> int:
    sets: dict[str, dict[str, str]] = {"plant": {}, "controller": {}}
    for text in args.set:
        comp, var, value = _parse_assignment(text)
        sets[comp][var] = value
    with tempfile.TemporaryDirectory(prefix="robotfmu_ssp_") as tmp:
        plant, controller = args.plant, args.controller
        robot_name = Path(args.robot).stem
        if plant is None or controller is None:
            from robotfmu.builder import build_fmus

            which = [k for k, f in (("plant", plant), ("controller", controller)) if f is None]
            built = build_fmus(
                robot=args.robot, fmi_versions=[args.fmi_version], which=which, out_dir=tmp
            )
            by_kind = {k: p for p in built for k in ("plant", "controller") if f"_{k}_" in p.name}
            plant = plant or by_kind.get("plant")
            controller = controller or by_kind.get("controller")
            if plant is None or controller is None:
                raise RuntimeError("the controller FMU could not be built in this installation")
        out = args.out or f"dist/{robot_name}_fmi{args.fmi_version}.ssp"
        path = export_ssp(
            out,
            plant,
            controller,
            robot=_robot_of(plant, args.robot),
            stop_time=args.stop_time,
            step_size=args.step_size,
            measured_velocity=args.measured_velocity,
            delay=args.delay,
            plant_parameters=sets["plant"],
            controller_parameters=sets["controller"],
            all_parameters=args.all_parameters,
        )
    problems = validate_ssp(path)
    if problems:
        raise RuntimeError(f"{path} does not validate:\n  " + "\n  ".join(problems))
    print(path)
    return 0
