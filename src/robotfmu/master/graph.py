"""Evaluation order of one co-simulation tick, derived from the connection graph.

Pure Python (no FMU is loaded here), so the ordering, the algebraic-loop detection and the
unconnected-input report are unit-testable on their own.

Within one tick t_k the master performs three kinds of *actions*:

- ``get``: read output variables of an FMU (non-clocked outputs every tick, clocked outputs
  only when their clock ticks; otherwise the last value is held),
- ``set``: write non-clocked input variables of an FMU from the values of their sources,
- ``tick``: activate an input clock of a clocked FMI 3 FMU (Event Mode, ``fmi3SetClock``) and
  write the clocked inputs of that clock.

The dependency graph has one node per output variable, one per non-clocked input variable and
one per input clock. Edges: source output -> connected input (or -> the clock node when the
input is clocked); input -> output of the same FMU where the FMU declares a direct dependency
(``<ModelStructure><Output dependencies=...>``; no attribute = depends on all inputs); clock ->
each output clocked by it. A cycle in this graph is an algebraic loop (direct feedthrough all the
way round), reported with the variable names on it. A topological order of the acyclic graph,
grouped into stages, is the evaluation order.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

__all__ = [
    "AlgebraicLoopError",
    "ConfigurationError",
    "CoSimulationError",
    "CoSimulationWarning",
    "Action",
    "FMUInterface",
    "build_schedule",
    "find_cycle",
    "unconnected_inputs",
    "tick_due",
    "ticks_per_interval",
    "unknown_name_message",
]


class CoSimulationError(RuntimeError):
    """A co-simulation failed: an FMU call returned an error, or the setup is invalid.

    Attributes (set when the error comes from an FMU call): ``instance`` (FMU instance name),
    ``function`` (FMI function, e.g. ``"fmi2DoStep"``), ``time`` [s], ``status`` (FMI status code)
    and ``log`` (the FMU's log lines, newest last).
    """

    def __init__(
        self,
        message: str,
        *,
        instance: str | None = None,
        function: str | None = None,
        time: float | None = None,
        status: int | None = None,
        log: Sequence[str] = (),
    ) -> None:
        super().__init__(message)
        self.instance = instance
        self.function = function
        self.time = time
        self.status = status
        self.log = list(log)


class CoSimulationWarning(UserWarning):
    """Non-fatal setup problems (e.g. unconnected inputs when not ``strict``)."""


class ConfigurationError(CoSimulationError, ValueError):
    """The co-simulation setup is invalid (unknown name, bad connection, bad step size ...)."""


class AlgebraicLoopError(ConfigurationError):
    """A cycle of direct feedthrough between FMUs; ``cycle`` lists the variables on it."""

    def __init__(self, message: str, cycle: Sequence[str]) -> None:
        super().__init__(message)
        self.cycle = list(cycle)


@dataclass
class FMUInterface:
    """What the scheduler needs to know about one FMU instance.

    ``inputs``/``outputs`` are variable names; ``clock_of`` maps a clocked variable to the name
    of its input clock; ``dependencies`` maps an output to the inputs it depends on directly
    (``None`` = not declared, i.e. all inputs, as the FMI standard says); ``clock_dependencies``
    maps a non-clocked output to the input clocks it depends on (it is read after their tick);
    ``clocks`` are the input clocks the master ticks.
    """

    name: str
    inputs: list[str] = field(default_factory=list)
    outputs: list[str] = field(default_factory=list)
    clocks: list[str] = field(default_factory=list)
    clock_of: dict[str, str] = field(default_factory=dict)
    dependencies: dict[str, list[str] | None] = field(default_factory=dict)
    clock_dependencies: dict[str, list[str]] = field(default_factory=dict)

    def output_depends_on_clocks(self, output: str) -> list[str]:
        """Input clocks a (non-clocked) output depends on: read it after those ticks."""
        if self.dependencies.get(output, None) is None and output not in self.clock_of:
            return list(self.clocks)
        return [c for c in self.clock_dependencies.get(output, []) if c in self.clocks]

    def output_depends_on(self, output: str) -> list[str]:
        """Inputs of this FMU that ``output`` depends on directly (feedthrough)."""
        deps = self.dependencies.get(output)
        if deps is None:
            return list(self.inputs)
        return [d for d in deps if d in self.inputs]


@dataclass(frozen=True)
class Action:
    """One batched step of a tick: ``kind`` in {"get", "set", "tick"} on FMU ``fmu``.

    For "get"/"set" ``names`` are variable names; for "tick" ``names`` is a single clock name.
    """

    kind: str
    fmu: str
    names: tuple[str, ...]


Node = tuple[str, str, str]  # (kind, fmu, name), kind in {"out", "in", "clk"}


def _node_label(node: Node) -> str:
    kind, fmu, name = node
    return f"{fmu}.{name}" + (" (clock tick)" if kind == "clk" else "")


def _graph(
    interfaces: Mapping[str, FMUInterface], connections: Iterable[tuple[str, str, str, str]]
) -> dict[Node, list[Node]]:
    """Adjacency lists; ``connections`` are (src_fmu, src_var, dst_fmu, dst_var)."""
    succ: dict[Node, list[Node]] = {}

    def add(n: Node) -> Node:
        succ.setdefault(n, [])
        return n

    def edge(a: Node, b: Node) -> None:
        add(a)
        add(b)
        if b not in succ[a]:
            succ[a].append(b)

    def input_node(itf: FMUInterface, var: str) -> Node:
        clock = itf.clock_of.get(var)
        return ("clk", itf.name, clock) if clock is not None else ("in", itf.name, var)

    for itf in interfaces.values():
        for c in itf.clocks:
            add(("clk", itf.name, c))
        for v in itf.inputs:
            if v not in itf.clock_of:
                add(("in", itf.name, v))
        for out in itf.outputs:
            o = add(("out", itf.name, out))
            oclock = itf.clock_of.get(out)
            target = ("clk", itf.name, oclock) if oclock is not None else o
            if oclock is not None:
                edge(target, o)
            for dep in itf.output_depends_on(out):
                src = input_node(itf, dep)
                if src != target:
                    edge(src, target)
            if oclock is None:
                for c in itf.output_depends_on_clocks(out):
                    edge(("clk", itf.name, c), o)
    for sf, sv, df, dv in connections:
        edge(("out", sf, sv), input_node(interfaces[df], dv))
    return succ


def find_cycle(succ: Mapping[Node, Sequence[Node]]) -> list[Node] | None:
    """A cycle in the directed graph ``succ`` (list of nodes, first == last), or None."""
    white, grey, black = 0, 1, 2
    color = dict.fromkeys(succ, white)
    for root in succ:
        if color[root] != white:
            continue
        stack: list[tuple[Node, int]] = [(root, 0)]
        path: list[Node] = [root]
        color[root] = grey
        while stack:
            node, i = stack[-1]
            nxt = succ.get(node, ())
            if i < len(nxt):
                stack[-1] = (node, i + 1)
                m = nxt[i]
                c = color.get(m, white)
                if c == grey:
                    return path[path.index(m) :] + [m]
                if c == white:
                    color[m] = grey
                    stack.append((m, 0))
                    path.append(m)
            else:
                color[node] = black
                stack.pop()
                path.pop()
    return None


def build_schedule(
    interfaces: Mapping[str, FMUInterface], connections: Iterable[tuple[str, str, str, str]]
) -> list[Action]:
    """Evaluation order of one tick as a list of batched actions.

    Raises :class:`AlgebraicLoopError` naming the variables of a feedthrough cycle.
    Every output of every FMU is read once per tick (so all outputs can be recorded); every
    connected non-clocked input is written once; every input clock gets a "tick" action (the
    master skips it on ticks where the clock is not due).
    """
    connections = list(connections)
    succ = _graph(interfaces, connections)
    cycle = find_cycle(succ)
    if cycle is not None:
        names = [_node_label(n) for n in cycle]
        raise AlgebraicLoopError(
            "algebraic loop (a cycle of direct feedthrough, declared in the FMUs' "
            "ModelStructure or through a clock tick): " + " -> ".join(names),
            cycle=names,
        )
    connected_inputs = {(df, dv) for _, _, df, dv in connections}
    indeg = dict.fromkeys(succ, 0)
    for a in succ:
        for b in succ[a]:
            indeg[b] += 1
    # layered Kahn: nodes of one layer do not depend on each other -> batch them per FMU
    order = {name: i for i, name in enumerate(interfaces)}
    layer = [n for n in succ if indeg[n] == 0]
    actions: list[Action] = []
    while layer:
        groups: dict[tuple[str, str], list[str]] = {}
        for kind, fmu, name in layer:
            if kind == "in" and (fmu, name) not in connected_inputs:
                continue  # unconnected input: keeps its start value
            if kind == "clk":
                actions.append(Action("tick", fmu, (name,)))
            else:
                groups.setdefault(("get" if kind == "out" else "set", fmu), []).append(name)
        for (kind, fmu), names in sorted(
            groups.items(), key=lambda kv: (kv[0][0] != "get", order[kv[0][1]])
        ):
            actions.append(Action(kind, fmu, tuple(names)))
        nxt = []
        for n in layer:
            for m in succ[n]:
                indeg[m] -= 1
                if indeg[m] == 0:
                    nxt.append(m)
        layer = nxt
    return actions


def unconnected_inputs(
    interfaces: Mapping[str, FMUInterface],
    connections: Iterable[tuple[str, str, str, str]],
    given: Mapping[str, Iterable[str]] | None = None,
) -> list[str]:
    """Inputs ("fmu.var") that are neither connected nor given a start value."""
    connected = {(df, dv) for _, _, df, dv in connections}
    given = given or {}
    missing = []
    for itf in interfaces.values():
        set_by_user = set(given.get(itf.name, ()))
        for v in itf.inputs:
            if (itf.name, v) not in connected and v not in set_by_user:
                missing.append(f"{itf.name}.{v}")
    return missing


def ticks_per_interval(interval: float, step_size: float, what: str = "clock interval") -> int:
    """m with interval = m * step_size (m >= 1 integer), else :class:`ConfigurationError`.

    Relative tolerance 1e-9: 0.01 / 0.001 passes although it is 9.999999999999998 in floats.
    """
    if not (interval > 0 and step_size > 0):
        raise ConfigurationError(
            f"{what} {interval!r} s and step size {step_size!r} s must be positive"
        )
    ratio = interval / step_size
    m = round(ratio)
    if m < 1 or abs(ratio - m) > 1e-9 * max(1.0, ratio):
        raise ConfigurationError(
            f"{what} {interval!r} s is not an integer multiple of the communication step size "
            f"{step_size!r} s (ratio {ratio:.12g}); choose step_size = interval / m"
        )
    return m


def tick_due(k: int, every: int, offset: int = 0) -> bool:
    """True if a clock with period ``every`` ticks and shift ``offset`` (in steps) fires at k."""
    return k >= offset and (k - offset) % every == 0


def unknown_name_message(kind: str, name: str, candidates: Iterable[str], where: str = "") -> str:
    """'unknown <kind> <name> [in <where>]; closest: a, b, c' (difflib.get_close_matches)."""
    candidates = list(candidates)
    close = difflib.get_close_matches(name, candidates, n=5, cutoff=0.5)
    msg = f"unknown {kind} {name!r}" + (f" in {where}" if where else "")
    if close:
        msg += "; closest names: " + ", ".join(close)
    elif candidates:
        shown = ", ".join(candidates[:10]) + (" ..." if len(candidates) > 10 else "")
        msg += f"; available: {shown}"
    else:
        msg += f"; there are no {kind}s"
    return msg
