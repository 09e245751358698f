"""<ModelStructure> of both FMUs, both FMI versions: every output and every initial unknown
declares its dependencies, and they are the real ones -- found here by perturbing each input
(and, in Initialization Mode, each input and parameter) of the built FMU and watching which
outputs change. An undeclared dependency would let an importer evaluate in the wrong order; a
missing ``dependencies`` attribute means "depends on every known", which made OMSimulator report
the algebraic loop q <-> V between plant and controller at initialization (issue 13, item 12).
"""

from __future__ import annotations

import numpy as np
import pytest
from fmi_helpers import FMICallException, LowLevelFmu, unpack

from robotfmu import ssp


def _declared(md, which: str) -> dict[str, set[str] | None]:
    """Output name -> names of the knowns it depends on (None: no attribute = all)."""
    unknowns = md.outputs if which == "output" else md.initialUnknowns
    out = {}
    for u in unknowns:
        deps = u.dependencies
        out[u.variable.name] = None if deps is None else {d.name for d in deps if d.type != "Clock"}
    return out


def _perturbed(var, value: float) -> float:
    """value changed by 10 % (0 -> 0.1, or -0.1), within the variable's [min, max]."""
    lo = float(var.min) if var.min is not None else -np.inf
    hi = float(var.max) if var.max is not None else np.inf
    for x in (value * 1.1, value * 0.9) if value != 0 else (0.1, -0.1):
        if lo <= x <= hi:
            return x
    raise AssertionError(f"cannot perturb {var.name} = {value} within [{lo}, {hi}]")


def _probe(fmu: LowLevelFmu, knowns: list[str], unknowns: list[str]) -> dict[str, set[str]]:
    """For each known: set it to a perturbed value, read the unknowns, restore it. Returns
    unknown -> the knowns that changed it."""
    base = fmu.get_many(unknowns)
    seen: dict[str, set[str]] = {u: set() for u in unknowns}
    for k in knowns:
        var = fmu.vars[k]
        x0 = fmu.get(k)
        if var.type == "Boolean":
            x1 = not x0
        elif var.type in ("Integer", "Int32"):
            x1 = int(x0) + 1 if var.max is None or int(x0) + 1 <= int(var.max) else 0
        else:
            x1 = _perturbed(var, float(x0))
        try:
            fmu.set(k, x1)
            after = fmu.get_many(unknowns)
        except FMICallException:  # a value the model refuses (e.g. a singular inertia)
            fmu.set(k, x0)
            continue
        for u, a, b in zip(unknowns, base, after, strict=True):
            if a != b:
                seen[u].add(k)
        fmu.set(k, x0)
    return seen


def _check(seen: dict[str, set[str]], declared: dict[str, set[str] | None], what: str) -> None:
    for u, changed in seen.items():
        assert declared[u] is not None, f"{what}: {u} declares no dependencies"
        extra = changed - declared[u]
        assert not extra, f"{what}: {u} changes with {sorted(extra)}, not declared"


def _knowns(md, causalities) -> list[str]:
    return [
        v.name
        for v in md.modelVariables
        if v.causality in causalities and v.type in ("Real", "Float64", "Integer", "Int32")
    ] + [v.name for v in md.modelVariables if v.causality in causalities and v.type == "Boolean"]


# a generic point: moving arm, voltages applied (the plant); every input used (the controller)
_PLANT_START = {
    **{f"q_start{j}": 0.1 * j - 0.3 for j in range(1, 7)},
    **{f"qd_start{j}": 0.3 - 0.1 * j for j in range(1, 7)},
}
_PLANT_INPUTS = {f"V{j}": 2.0 * j - 5.0 for j in range(1, 7)}
_CTRL_START = {"velocity_source": 1, "reference_source": 1}
_CTRL_INPUTS = {  # near the reference, so that no voltage saturates (which hides inputs)
    **{f"q{j}": 0.1 * j for j in range(1, 7)},
    **{f"qd{j}": -0.02 * j for j in range(1, 7)},
    **{f"q_ref_in{j}": 0.1 * j + 1e-4 for j in range(1, 7)},
    **{f"qd_ref_in{j}": 0.04 for j in range(1, 7)},
    **{f"qdd_ref_in{j}": 0.05 for j in range(1, 7)},
}


def _fmus(plant_fmu_paths, controller_fmu_paths, built_fmus):
    noclock = built_fmus.kind("puma560", "controller_noclock")[3]
    return {
        "plant2": (plant_fmu_paths[2], _PLANT_START, _PLANT_INPUTS),
        "plant3": (plant_fmu_paths[3], _PLANT_START, _PLANT_INPUTS),
        "controller2": (controller_fmu_paths[2], _CTRL_START, _CTRL_INPUTS),
        "controller_noclock3": (noclock, _CTRL_START, _CTRL_INPUTS),
    }


@pytest.mark.parametrize("name", ["plant2", "plant3", "controller2", "controller_noclock3"])
def test_initial_unknown_dependencies_are_the_real_ones(
    plant_fmu_paths, controller_fmu_paths, built_fmus, name
):
    path, start, inputs = _fmus(plant_fmu_paths, controller_fmu_paths, built_fmus)[name]
    md, _ = unpack(path)
    declared = _declared(md, "initial")
    assert set(declared) == {v.name for v in md.modelVariables if v.causality == "output"}
    fmu = LowLevelFmu(path)
    try:
        fmu.enter_init()
        for k, v in {**start, **inputs}.items():
            fmu.set(k, v)
        seen = _probe(fmu, _knowns(md, ("input", "parameter")), list(declared))
    finally:
        fmu.free()
    _check(seen, declared, f"{name} in Initialization Mode")
    if name.startswith("plant"):
        # tight where the physics says so: q, qd from the initial state only, i{j} from V{j}
        assert seen["q2"] == {"q_start2"} and seen["qd1"] == {"qd_start1"}
        assert {"V3", "qd_start3", "Kb3", "R3"} <= seen["i3"] and "V2" not in seen["i3"]
        assert {f"V{j}" for j in range(1, 7)} <= seen["tau2"]
    else:  # the controller's outputs hold 0 until the first tick (after initialization)
        assert all(not s for s in seen.values()) and declared["V1"] == set()


@pytest.mark.parametrize("name", ["plant2", "plant3", "controller2", "controller_noclock3"])
def test_output_dependencies_are_the_real_ones(
    plant_fmu_paths, controller_fmu_paths, built_fmus, name
):
    path, start, inputs = _fmus(plant_fmu_paths, controller_fmu_paths, built_fmus)[name]
    md, _ = unpack(path)
    declared = _declared(md, "output")
    fmu = LowLevelFmu(path)
    try:
        fmu.initialize(**start)
        fmu.do_step(0.0, 0.01)  # the plant moves; the controller's tick at 0.01 is pending
        for k, v in inputs.items():
            fmu.set(k, v)
        seen = _probe(fmu, list(inputs), list(declared))
    finally:
        fmu.free()
    _check(seen, declared, f"{name} at a communication point")
    _check_tight(seen, declared)


def _check_tight(seen, declared) -> None:
    """Every declared input changes some output of its family (V1..V6, ...): per output, an
    entry of D(q) can vanish at a pose, so tightness is checked per family."""
    for fam in {u.rstrip("0123456789") for u in declared}:
        members = [u for u in declared if u.rstrip("0123456789") == fam]
        want = set().union(*(declared[u] for u in members))
        assert set().union(*(seen[u] for u in members)) == want, fam


def test_clocked_controller_outputs_in_event_mode(controller_fmu_paths):
    """FMI 3.0 with the clock: each clocked output depends on the clock and on exactly the
    inputs it declares (probed while the clock is active)."""
    path = controller_fmu_paths[3]
    md, _ = unpack(path)
    declared = _declared(md, "output")
    assert md.initialUnknowns == []  # clocked outputs are no initial unknowns
    assert all(
        any(d.type == "Clock" for d in u.dependencies) for u in md.outputs
    )  # ... and depend on the clock
    fmu = LowLevelFmu(path, event_mode=True)
    try:
        fmu.initialize(**_CTRL_START)
        fmu.fmu.setClock([fmu.vr("sample")], [True])
        for k, v in _CTRL_INPUTS.items():
            fmu.set(k, v)
        seen = _probe(fmu, list(_CTRL_INPUTS), list(declared))
    finally:
        fmu.free()
    _check(seen, declared, "the clocked controller in Event Mode")
    _check_tight(seen, declared)
    assert "qd_ref_in1" not in declared["V1"] and "q6" in declared["V1"]  # D^(q) couples joints


@pytest.mark.parametrize("version", [2, 3])
def test_no_algebraic_loop_plant_controller_at_initialization(
    plant_fmu_paths, controller_fmu_paths, built_fmus, version
):
    """The graph an importer builds for Initialization Mode (OMSimulator does): the pair
    connected as robotfmu.ssp.robot_connections has no cycle -- it had q <-> V."""
    ctrl = (
        controller_fmu_paths[2]
        if version == 2
        else built_fmus.kind("puma560", "controller_noclock")[3]
    )
    edges: dict[str, set[str]] = {}
    for inst, path in (("plant", plant_fmu_paths[version]), ("controller", ctrl)):
        md, _ = unpack(path)
        inputs = [f"{inst}.{v.name}" for v in md.modelVariables if v.causality == "input"]
        for u, deps in _declared(md, "initial").items():
            edges[f"{inst}.{u}"] = (
                set(inputs) if deps is None else {f"{inst}.{d}" for d in deps}
            )  # an initial unknown <- the knowns it reads
    for src, dst in ssp.robot_connections(6, measured_velocity=True):
        edges.setdefault(dst, set()).add(src)  # an input <- the output connected to it
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        if state.get(node) == 1:
            raise AssertionError("algebraic loop: " + " <- ".join([*path, node]))
        if state.get(node) == 2:
            return
        state[node] = 1
        for nxt in edges.get(node, ()):
            visit(nxt, [*path, node])
        state[node] = 2

    for node in list(edges):
        visit(node, [])
