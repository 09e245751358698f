"""The runs of a study: run index -> (variant, factor values), reproducibly.

Run i of ``spec.n_runs`` = variant v (slowest), grid point g (the lists and ranges in spec
order, first slowest), sample s (fastest): i = (v G + g) S + s. A distribution factor's draw
comes from its own stream, ``numpy.random.SeedSequence(seed, spawn_key=(key, crc32(name)))``
with key = s when ``paired`` (the same draws at every grid point and variant: common random
numbers, so differences between grid points are not sampling noise) and key = i otherwise. So
a run's values depend only on the spec, the seed and i: never on the workers or the order in
which runs complete.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .factors import Distribution, Levels, factor_def, is_raw
from .spec import StudyError, StudySpec

__all__ = ["RunPoint", "check_draws", "run_point", "run_points"]


@dataclass(frozen=True)
class RunPoint:
    """One run: its index, variant, sample number and every value of the scenario (the base
    with the variant's and the factors' values applied)."""

    index: int
    variant: str
    sample: int
    values: dict[str, Any]

    def varied(self, spec: StudySpec) -> dict[str, Any]:
        """The values of the table's factor columns."""
        return {k: self.values[k] for k in _layout(spec).varied}


def _stream(spec: StudySpec, name: str, dist: Distribution, key: int) -> np.random.Generator:
    seed = spec.seed if dist.seed is None else dist.seed
    ss = np.random.SeedSequence(seed, spawn_key=(key, zlib.crc32(name.encode())))
    return np.random.default_rng(ss)


@dataclass(frozen=True)
class _Layout:
    """What :func:`run_point` reads of a spec for every run, worked out once per spec."""

    n_runs: int
    grid_size: int
    bases: tuple[dict[str, Any], ...]  # per variant: the base with the variant's values
    sizes: tuple[int, ...]  # the grid lists' lengths, in spec order
    factors: tuple[tuple[str, Levels | Distribution], ...]
    varied: tuple[str, ...]


_LAYOUTS: dict[int, tuple[StudySpec, _Layout]] = {}


def _layout(spec: StudySpec) -> _Layout:
    hit = _LAYOUTS.get(id(spec))
    if hit is None or hit[0] is not spec:
        if len(_LAYOUTS) >= 16:
            _LAYOUTS.clear()
        layout = _Layout(
            n_runs=spec.n_runs,
            grid_size=spec.grid_size,
            bases=tuple({**spec.base, **dict(v.values)} for v in spec.variants),
            sizes=tuple(len(f.values) for f in spec.factors.values() if isinstance(f, Levels)),
            factors=tuple(spec.factors.items()),
            varied=tuple(spec.varied),
        )
        hit = _LAYOUTS[id(spec)] = (spec, layout)
    return hit[1]


def run_point(spec: StudySpec, index: int) -> RunPoint:
    """Run ``index`` (0-based) of ``spec``; its drawn values are checked like the spec's."""
    if isinstance(index, bool) or not isinstance(index, int | np.integer):
        raise TypeError(f"run index {index!r}: must be an integer")
    index = int(index)
    lay = _layout(spec)
    if not 0 <= index < lay.n_runs:
        raise IndexError(f"run index {index}: the study has runs 0..{lay.n_runs - 1}")
    s = index % spec.samples
    rest = index // spec.samples
    g = rest % lay.grid_size
    v = rest // lay.grid_size
    values = dict(lay.bases[v])
    # grid coordinates: mixed radix, the last list fastest
    coords, r = [], g
    for size in reversed(lay.sizes):
        coords.append(r % size)
        r //= size
    coords.reverse()
    it = iter(coords)
    key = s if spec.paired else index
    for name, f in lay.factors:
        if isinstance(f, Levels):
            values[name] = f.values[next(it)]
        else:
            values[name] = drawn(spec, name, f, key, f"[factors] {name} (draw for run {index})")
    return RunPoint(index=index, variant=spec.variants[v].name, sample=s, values=values)


def drawn(spec: StudySpec, name: str, f: Distribution, key: int, where: str) -> Any:
    """Draw ``key`` of factor ``name`` (its own random stream), checked like a value given in
    the spec (a StudyError naming ``where`` and the value otherwise); FMU parameters unchecked."""
    x = f.draw(_stream(spec, name, f, key))
    if is_raw(name):
        return x
    try:
        return factor_def(name, spec.robot.n).check(x, where)
    except ValueError as exc:
        raise StudyError(f"{spec.origin}: {exc}; truncate the distribution with low/high") from None


def run_points(spec: StudySpec, indices: Iterable[int]) -> list[RunPoint]:
    return [run_point(spec, i) for i in indices]


def check_draws(spec: StudySpec, total: int) -> None:
    """Check every drawn value of runs 0..total-1 before anything runs (:func:`run_point`
    raises for a bad one). Only draws of checked (not FMU-parameter) distribution factors can
    fail, and with ``paired`` runs draw the same values at every grid point and variant, so
    then the first ``samples`` runs hold every draw there is."""
    checked = [n for n, f in spec.factors.items() if isinstance(f, Distribution) and not is_raw(n)]
    if not checked:
        return
    for i in range(min(total, spec.samples) if spec.paired else total):
        run_point(spec, i)
