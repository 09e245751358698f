"""``robotfmu simulate SSP|FMU``: run an SSP archive or a single FMU that the project exported on
the master (:mod:`robotfmu.master`), with fmpy's option names (``--start-values NAME VALUE``,
``--stop-time``, ``--step-size``, ``--output-file``), and write the result as CSV with its run
record beside it (:mod:`robotfmu.run_record`)."""

from __future__ import annotations

import argparse
import tempfile
import warnings
import zipfile
from pathlib import Path

__all__ = ["add_parser", "parse_start_values"]


def parse_start_values(pairs: list[str]) -> dict[str, object]:
    """``NAME VALUE NAME VALUE ...`` -> {name: int | float | str}; a ValueError for an odd
    count. A value that is no number stays a string (a switch's value name such as tustin)."""
    if len(pairs) % 2:
        raise ValueError(
            f"--start-values {' '.join(pairs)}: expected NAME VALUE pairs, got {len(pairs)} words"
        )
    out: dict[str, object] = {}
    for name, text in zip(pairs[::2], pairs[1::2], strict=True):
        value: object = text
        for conv in (int, float):
            try:
                value = conv(text)
                break
            except ValueError:
                continue
        out[name] = value
    return out


def _ssp_system(ssp: Path, tmp: Path):
    """(components {name: fmu path}, connections [(src, dst)], bound parameters, experiment)."""
    from robotfmu.ssp.archive import NS
    from robotfmu.ssp.read import _bound_parameters, _read_xml, read_experiment

    root = _read_xml(ssp, "SystemStructure.ssd")
    comps: dict[str, Path] = {}
    with zipfile.ZipFile(ssp) as zf:
        for c in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
            source = c.get("source", "")
            if source not in zf.namelist():
                raise ValueError(f"{ssp}: component {c.get('name')!r} has no {source!r} inside")
            target = tmp / Path(source).name
            target.write_bytes(zf.read(source))
            comps[c.get("name")] = target
    links = [
        (f"{e.get('startElement')}.{e.get('startConnector')}",
         f"{e.get('endElement')}.{e.get('endConnector')}")
        for e in root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)
    ]  # fmt: skip
    bound = {k: {n: v for n, _, v in rows} for k, rows in _bound_parameters(ssp).items()}
    return comps, links, bound, read_experiment(ssp)


def _run(args: argparse.Namespace) -> int:
    from robotfmu.builder.build_info import read_build_record
    from robotfmu.master import CoSimulation, read_description
    from robotfmu.run_record import run_record

    path = Path(args.model)
    if not path.is_file():
        raise FileNotFoundError(2, "No such file or directory", str(path))
    given = parse_start_values(args.start_values or [])
    with tempfile.TemporaryDirectory(prefix="robotfmu_simulate_") as tmp:
        if path.suffix == ".ssp":
            comps, links, bound, exp = _ssp_system(path, Path(tmp))
            stop, step = exp.stop_time, exp.step_size
            for name in given:
                if name.partition(".")[0] not in comps:
                    raise ValueError(
                        f"--start-values {name}: give COMPONENT.VARIABLE, the components are "
                        + ", ".join(comps)
                    )
        else:
            name = read_description(path).model_identifier
            comps, links, bound = {name: path}, [], {}
            from fmpy import read_model_description

            de = read_model_description(str(path)).defaultExperiment
            stop = de.stopTime if de is not None else None
            step = de.stepSize if de is not None else None
            given = {(k if "." in k else f"{name}.{k}"): v for k, v in given.items()}
        stop = args.stop_time if args.stop_time is not None else stop
        step = args.step_size if args.step_size is not None else step
        if stop is None or step is None:
            raise ValueError(f"{path} gives no stop time or step size: give --stop-time and "
                             "--step-size")  # fmt: skip
        sim = CoSimulation(step_size=float(step), stop_time=float(stop))
        for comp, fmu in comps.items():
            starts = dict(bound.get(comp, {}))
            starts.update(
                {k.partition(".")[2]: v for k, v in given.items() if k.startswith(comp + ".")}
            )
            sim.add_fmu(comp, fmu, start_values=starts)
        for src, dst in links:
            sim.connect(src, dst)
        with warnings.catch_warnings():  # an SSP's unconnected inputs keep their start value
            warnings.filterwarnings("ignore", message=r"\d+ input\(s\) neither connected")
            result = sim.run()
        records = {c: read_build_record(f) for c, f in comps.items()}
    out = Path(args.output_file or path.with_suffix(".csv").name)
    out.parent.mkdir(parents=True, exist_ok=True)
    robot = next((r["robot"] for r in records.values() if r and r.get("kind") == "plant"), None)
    ctrl = next((c for c, r in records.items() if r and r.get("kind", "").startswith("controller")),
                None)  # fmt: skip
    starts = {**bound.get(ctrl, {}), **{k.partition(".")[2]: v for k, v in given.items()
                                         if ctrl and k.startswith(ctrl + ".")}}  # fmt: skip
    record = run_record(robot, float(step), starts.get("method"), starts.get("delay"), float(stop),
                        source=str(path))  # fmt: skip
    result.to_csv(out, record=record)
    print(out)
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``simulate`` on the ``robotfmu`` command's subparsers."""
    p = subparsers.add_parser(
        "simulate",
        help="simulate an SSP archive or one FMU on the master (fmpy's option names)",
        description="Run an .ssp (the FMUs under resources/, its connections, its parameter "
        "sets and DefaultExperiment) or one .fmu on robotfmu.master and write every output as "
        "CSV, the run record (robot, step size, method, delay) beside it as .meta.json.",
    )
    p.add_argument("model", metavar="SSP|FMU", help="an .ssp archive or an .fmu file")
    p.add_argument(
        "--start-values",
        nargs="+",
        metavar="NAME VALUE",
        help="start values as NAME VALUE pairs (in an SSP: COMPONENT.NAME), e.g. "
        "controller.method tustin controller.Kp 900",
    )
    p.add_argument("--stop-time", type=float, help="stop time [s] (default: the model's)")
    p.add_argument("--step-size", type=float, help="communication step [s] (default: the model's)")
    p.add_argument("--output-file", metavar="FILE.csv", help="result CSV (default: MODEL.csv)")
    p.set_defaults(func=_run)
    return p
