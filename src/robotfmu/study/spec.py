"""A study's specification: a base scenario, factors, variants; parsed from TOML (or a dict built
in Python) and validated before any run starts.

A spec file::

    name = "payload"                 # required; the shipped studies are run by this name
    title = "Payload at T_s = 0.01"  # optional
    seed = 1                         # seed of every distribution without its own (default 0)
    samples = 10                     # Monte-Carlo draws per grid point (default 1)
    paired = true                    # draw k is the same at every grid point and variant
    error_limit = 0.008              # [rad] the threshold the figures and the summary use

    [base]                           # the base scenario: any factor, and the base-only fields
    robot = "puma560"
    ts = 0.01
    t_end = 3.0

    [factors]                        # each a list, a range or a distribution (factors.py)
    payload_mass = [0.0, 1.0, 2.0]
    nominal_mass_scale = { start = 0.8, stop = 1.2, num = 5 }
    nominal_km_scale = { distribution = "normal", mean = 1.0, std = 0.05, seed = 7 }

    [[variants]]                     # optional: named overrides of the base, run in turn
    name = "tustin, Kb = 0"
    method = "tustin"
    kb_scale = 0.0

    [figures]
    stability_map = ["payload_mass", "nominal_mass_scale"]

    [margin]                         # optional: the tolerated value of one factor (margin.py)
    factor = "payload_mass"
    range = [0.0, 3.0]
    draws = 20

The runs are the variants x the grid of the lists and ranges (first factor slowest) x
``samples`` draws of the distributions; run i's draws depend only on the spec, the seed and i.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from robotfmu.description import RobotDescription, RobotDescriptionError, load_robot

from .factors import (
    BASE_ONLY,
    FACTORS,
    Distribution,
    Levels,
    factor_def,
    is_raw,
    level_count,
    parse_values,
)
from .margin import MarginSpec, parse_margin

__all__ = ["StudyError", "StudySpec", "Variant", "list_studies", "load_study", "study_from_dict"]

MAX_RUNS = 10_000_000
_TOP = ("name", "title", "description", "seed", "samples", "paired", "error_limit", "base",
        "factors", "variants", "figures", "margin")  # fmt: skip
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


class StudyError(ValueError):
    """A study spec with a missing field or a bad value (the message names both)."""


@dataclass(frozen=True)
class Variant:
    """A named set of base overrides (factor name -> value)."""

    name: str
    values: tuple[tuple[str, Any], ...]


@dataclass(frozen=True, eq=False)
class StudySpec:
    """A validated study. ``base`` holds every factor's base value and the base-only fields;
    ``factors`` the varied ones in spec order; ``variants`` at least one (``base`` if none)."""

    name: str
    title: str
    description: str
    robot: RobotDescription
    base: dict[str, Any]
    factors: dict[str, Levels | Distribution]
    variants: tuple[Variant, ...]
    samples: int
    seed: int
    paired: bool
    error_limit: float
    stability_map: tuple[str, str] | None
    origin: str = "<dict>"
    source_text: str | None = None
    margin: MarginSpec | None = None  # the [margin] search (margin.py), if any

    # -- sizes ---------------------------------------------------------------------------------
    @property
    def grid_size(self) -> int:
        return level_count(list(self.factors.values()))

    @property
    def n_runs(self) -> int:
        return len(self.variants) * self.grid_size * self.samples

    @property
    def grid_factors(self) -> list[str]:
        return [k for k, v in self.factors.items() if isinstance(v, Levels)]

    @property
    def random_factors(self) -> list[str]:
        return [k for k, v in self.factors.items() if isinstance(v, Distribution)]

    @property
    def varied(self) -> list[str]:
        """The factors that differ between runs (the table's factor columns), in order: those
        of ``[factors]``, then those the variants set."""
        out = list(self.factors)
        for v in self.variants:
            out += [k for k, _ in v.values if k not in out]
        return out

    def value_type(self, name: str) -> type:
        """float, int, str or bool: the type of factor ``name``'s values."""
        if is_raw(name):
            values = self._values_of(name)
            if values and all(isinstance(x, bool) for x in values):
                return bool
            return int if values and all(isinstance(x, int) for x in values) else float
        return factor_def(name, self.robot.n).type

    def _values_of(self, name: str) -> list:
        spec = self.factors.get(name)
        if isinstance(spec, Levels):
            out = list(spec.values)
        elif isinstance(spec, Distribution):
            out = list(spec.p.get("values", ()))
        else:
            out = []
        for v in self.variants:
            out += [x for k, x in v.values if k == name]
        if name in self.base:
            out.append(self.base[name])
        return out

    # -- identity ------------------------------------------------------------------------------
    def to_data(self) -> dict[str, Any]:
        """The spec as a TOML-ready table (ranges expanded to their values)."""
        base = {k: v for k, v in self.base.items() if not _is_default(k, v)}
        base["robot"] = self.base["robot"]
        data: dict[str, Any] = {
            "name": self.name,
            "title": self.title,
            "seed": self.seed,
            "samples": self.samples,
            "paired": self.paired,
            "error_limit": self.error_limit,
        }
        if self.description:
            data["description"] = self.description
        data["base"] = {k: list(v) if isinstance(v, tuple) else v for k, v in base.items()}
        data["factors"] = {k: v.to_data() for k, v in self.factors.items()}
        if not (len(self.variants) == 1 and self.variants[0].name == "base"):
            data["variants"] = [{"name": v.name, **dict(v.values)} for v in self.variants]
        if self.stability_map:
            data["figures"] = {"stability_map": list(self.stability_map)}
        if self.margin is not None:
            data["margin"] = self.margin.to_data()
        return data

    def canonical(self) -> str:
        """A JSON text that is equal for two specs exactly when they give the same runs (used
        to refuse resuming a different study into the same folder)."""
        data = self.to_data()
        data.pop("title", None)
        data.pop("description", None)
        data.pop("margin", None)  # not the grid's runs: margin.json identifies the search
        data["base"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.base.items()}
        data["robot_values"] = {
            k: np.asarray(v).tolist() for k, v in sorted(self.robot.joint_values().items())
        }
        data["robot_values"]["gravity"] = self.robot.gravity.tolist()
        data["robot_values"]["convention"] = self.robot.convention
        return json.dumps(data, sort_keys=True, default=_json_default)

    def to_toml(self) -> str:
        """The spec as TOML text (what ``--out``'s ``spec.toml`` holds for a spec built in
        Python; a spec read from a file is copied verbatim)."""
        return _dump_toml(self.to_data())


def _json_default(x: Any) -> Any:
    if isinstance(x, tuple):
        return list(x)
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON: {x!r}")


def _is_default(key: str, value: Any) -> bool:
    if key in FACTORS:
        d = FACTORS[key].default
        return value == d or (d is None and value is None)
    if key in BASE_ONLY:
        return (
            tuple(value) == BASE_ONLY[key][1]
            if key == "payload_com"
            else value == BASE_ONLY[key][1]
        )
    return False


# -- parsing ---------------------------------------------------------------------------------
def study_from_dict(
    data: dict[str, Any], origin: str = "<dict>", root: str | Path | None = None
) -> StudySpec:
    """Validate a spec given as a dict (the TOML layout); StudyError naming field and value.
    ``root``: the folder a relative ``[base] robot`` path is taken from (the spec file's)."""
    from .fmu_tables import flatten_fmu_tables

    try:
        return _parse(flatten_fmu_tables(data), origin, root)
    except StudyError:
        raise
    except (ValueError, RobotDescriptionError) as exc:
        raise StudyError(f"{origin}: {exc}") from None


def _parse(data: dict[str, Any], origin: str, root: str | Path | None = None) -> StudySpec:
    if not isinstance(data, dict):
        raise ValueError(f"a study spec is a table, not {type(data).__name__}")
    unknown = [k for k in data if k not in _TOP]
    if unknown:
        raise ValueError(f"unknown field(s) {unknown}; a spec has {list(_TOP)}")
    name = data.get("name")
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(
            f"name = {name!r}: required, letters, digits, '_', '-', '.' (it names the study)"
        )
    title = data.get("title", name)
    description = data.get("description", "")
    for key, val in (("title", title), ("description", description)):
        if not isinstance(val, str):
            raise ValueError(f"{key} = {val!r}: must be a string")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed = {seed!r}: must be a whole number >= 0")
    samples = data.get("samples", 1)
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ValueError(f"samples = {samples!r}: must be a whole number >= 1")
    paired = data.get("paired", True)
    if not isinstance(paired, bool):
        raise ValueError(f"paired = {paired!r}: must be true or false")
    limit = data.get("error_limit", 0.008)
    if isinstance(limit, bool) or not isinstance(limit, int | float) or not limit > 0:
        raise ValueError(f"error_limit = {limit!r}: must be a number > 0 [rad]")
    if not math.isfinite(limit):
        raise ValueError(f"error_limit = {limit!r}: must be finite")

    base_raw = _table(data, "base")
    base = _parse_base(base_raw)
    robot_path = Path(base["robot"])
    if root is not None and robot_path.suffix == ".toml" and not robot_path.is_absolute():
        if (Path(root) / robot_path).is_file():
            robot_path = Path(root) / robot_path
            base["robot"] = str(robot_path)
    robot = load_robot(base["robot"])
    n = robot.n
    for key, val in base_raw.items():
        if key in BASE_ONLY:
            continue
        if is_raw(key):
            base[key] = parse_values([val], None, f"[base] {key}").values[0]
        else:
            base[key] = factor_def(key, n).check(val, f"[base] {key}")

    factors: dict[str, Levels | Distribution] = {}
    for key, raw in _table(data, "factors").items():
        where = f"[factors] {key}"
        if key in BASE_ONLY:
            raise ValueError(f"{where}: {key!r} is a base-only field ([base] {key} = ...)")
        fdef = None if is_raw(key) else _fdef(key, n, where)
        factors[key] = parse_values(raw, fdef, where)

    variants = _parse_variants(data.get("variants"), factors, n)
    _check_fmu_parameters_in_base(base, variants)
    if samples > 1 and not any(isinstance(v, Distribution) for v in factors.values()):
        raise ValueError(
            f"samples = {samples}: no factor is a distribution, so every sample of a grid point "
            "would be the same run (give a distribution or samples = 1)"
        )

    resolved: dict[str, Any] = {k: f.default for k, f in FACTORS.items()}
    resolved.update(base)
    for key in list(factors) + [k for v in variants for k, _ in v.values]:
        if key.startswith("nominal_") and key not in resolved:
            resolved[key] = 1.0

    stab = _parse_figures(data.get("figures"), factors, variants)
    margin = None
    if "margin" in data:
        parts = {"factors": factors, "variants": variants, "n": n, "error_limit": limit,
                 "base": base}  # fmt: skip
        margin = parse_margin(data["margin"], parts)
    spec = StudySpec(
        name=name,
        title=title,
        description=description,
        robot=robot,
        base=resolved,
        factors=factors,
        variants=variants,
        samples=samples,
        seed=seed,
        paired=paired,
        error_limit=float(limit),
        stability_map=stab,
        origin=origin,
        margin=margin,
    )
    if spec.n_runs > MAX_RUNS:
        raise ValueError(f"{spec.n_runs} runs: a study has at most {MAX_RUNS}")
    _check_times(spec)
    return spec


def _fdef(key: str, n: int, where: str):
    try:
        return factor_def(key, n)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def _table(data: dict, key: str) -> dict:
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise ValueError(f"[{key}] must be a table, not {t!r}")
    return t


def _parse_base(raw: dict) -> dict[str, Any]:
    out: dict[str, Any] = {k: v[1] for k, v in BASE_ONLY.items()}
    for key, (kind, _, unit, _) in BASE_ONLY.items():
        if key not in raw:
            continue
        v, where = raw[key], f"[base] {key}"
        if kind == "str":
            if not isinstance(v, str) or not v:
                raise ValueError(f"{where} = {v!r}: must be a non-empty string")
            if key == "fmi_version" and v not in ("2.0", "3.0"):
                raise ValueError(f"{where} = {v!r}: must be '3.0' or '2.0'")
        elif kind == "vec3":
            if (
                not isinstance(v, list)
                or len(v) != 3
                or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
                or not all(math.isfinite(x) for x in v)
            ):
                raise ValueError(f"{where} = {v!r}: must be 3 finite numbers [{unit}]")
            v = tuple(float(x) for x in v)
        else:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{where} = {v!r}: must be a finite number [{unit}]")
            v = float(v)
            positive = key in ("t_end", "rtol", "atol")
            if (positive and v <= 0) or v < 0:
                raise ValueError(f"{where} = {v!r}: must be {'> 0' if positive else '>= 0'}")
        out[key] = v
    return out


def _parse_variants(raw: Any, factors: dict, n: int) -> tuple[Variant, ...]:
    if raw is None:
        return (Variant("base", ()),)
    if not isinstance(raw, list) or not raw:
        raise ValueError(f"variants = {raw!r}: must be a non-empty list of tables [[variants]]")
    out, names = [], set()
    for i, v in enumerate(raw):
        where = f"variants[{i}]"
        if not isinstance(v, dict):
            raise ValueError(f"{where} = {v!r}: must be a table with a name")
        vname = v.get("name")
        if not isinstance(vname, str) or not vname.strip() or "\n" in vname:
            raise ValueError(f"{where}.name = {vname!r}: every variant needs a name (one line)")
        if vname in names:
            raise ValueError(f"{where}.name = {vname!r}: two variants have this name")
        names.add(vname)
        values = []
        for key, val in v.items():
            if key == "name":
                continue
            w = f"{where} ({vname!r}) {key}"
            if key in BASE_ONLY:
                raise ValueError(f"{w}: {key!r} is common to every run ([base] {key} = ...)")
            if key in factors:
                raise ValueError(f"{w}: [factors] varies {key!r} already; a variant cannot fix it")
            if is_raw(key):
                values.append((key, parse_values([val], None, w).values[0]))
            else:
                values.append((key, _fdef(key, n, w).check(val, w)))
        out.append(Variant(vname, tuple(values)))
    return tuple(out)


def _check_fmu_parameters_in_base(base: dict[str, Any], variants: tuple[Variant, ...]) -> None:
    """An FMU parameter (``plant.*`` / ``controller.*``) a variant sets needs a value in
    ``[base]`` too: the other variants' runs have no default for its table column."""
    for v in variants:
        for key, _ in v.values:
            if is_raw(key) and key not in base:
                others = [w.name for w in variants if key not in dict(w.values)]
                raise ValueError(
                    f"variant {v.name!r} sets the FMU parameter {key!r}, which [base] does not: "
                    f"give its value for the other variants ({others}) as [base] {key} = ..."
                )


def _parse_figures(
    raw: Any, factors: dict, variants: tuple[Variant, ...]
) -> tuple[str, str] | None:
    if raw is None:
        return None
    if not isinstance(raw, dict) or set(raw) - {"stability_map"}:
        raise ValueError(f"[figures] = {raw!r}: takes only stability_map = [factor, factor]")
    pair = raw.get("stability_map")
    if pair is None:
        return None
    if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(x, str) for x in pair)):
        raise ValueError(f"[figures] stability_map = {pair!r}: must be two factor names")
    if pair[0] == pair[1]:
        raise ValueError(f"[figures] stability_map = {pair!r}: needs two different factors")
    for name in pair:
        if name not in factors:
            raise ValueError(
                f"[figures] stability_map: {name!r} is not a factor of [factors] ({list(factors)})"
            )
        fdef = FACTORS.get(name)
        if fdef is not None and fdef.type is str:
            raise ValueError(f"[figures] stability_map: {name!r} is not numeric")
    return (pair[0], pair[1])


def _possible(spec: StudySpec, name: str) -> list:
    return spec._values_of(name) if name in spec.varied else [spec.base[name]]


def _check_times(spec: StudySpec) -> None:
    """Every possible T_s divides t_end; prewarping keeps omega T_s < pi."""
    from robotfmu.validators import tick_count

    t_end = spec.base["t_end"]
    fixed = dict(spec.margin.fixed) if spec.margin else {}
    ts_values = _possible(spec, "ts") + ([fixed["ts"]] if "ts" in fixed else [])
    if spec.margin and spec.margin.factor == "ts":
        ts_values += [spec.margin.low, spec.margin.high]
    where = "[factors] ts" if "ts" in spec.factors else "ts"
    if isinstance(spec.factors.get("ts"), Distribution) and spec.factors["ts"].kind != "choice":
        raise ValueError(
            f"{where}: T_s must divide t_end = {t_end} s; draw it with distribution = 'choice'"
        )
    for ts in ts_values:
        try:
            tick_count(ts, t_end, min_ticks=10)
        except ValueError as exc:
            raise ValueError(f"{where} = {ts!r} s: {exc} (and at least 10 ticks)") from None
    methods = _possible(spec, "method")
    omegas = _possible(spec, "prewarp_omega")
    if spec.margin and spec.margin.factor == "prewarp_omega":
        omegas = omegas + [spec.margin.high]
    if "prewarp" in methods:
        bad = [(w, ts) for w in omegas for ts in ts_values if not w * ts < math.pi]
        if bad:
            w, ts = bad[0]
            raise ValueError(
                f"prewarp_omega = {w} rad/s with ts = {ts} s: prewarping needs omega T_s < pi"
            )


# -- TOML out -------------------------------------------------------------------------------------
def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        x = float(v)
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {v!r} as TOML")


def _toml_key(k: str) -> str:
    return k if re.match(r"^[A-Za-z0-9_-]+$", k) else json.dumps(k)


def _dump_toml(data: dict[str, Any]) -> str:
    lines = []
    for k, v in data.items():
        if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict)):
            if v is not None:
                lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"]
            lines += [f"{_toml_key(a)} = {_toml_value(b)}" for a, b in v.items() if b is not None]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines += ["", f"[[{k}]]"]
                lines += [f"{_toml_key(a)} = {_toml_value(b)}" for a, b in item.items()]
    return "\n".join(lines) + "\n"


# -- loading ---------------------------------------------------------------------------------
def _shipped():
    return resources.files("robotfmu.study") / "specs"


def list_studies() -> list[str]:
    """Names of the studies shipped with the package (``robotfmu study --list``)."""
    return sorted(p.name[:-5] for p in _shipped().iterdir() if p.name.endswith(".toml"))


def load_study(name_or_path: str | Path) -> StudySpec:
    """A shipped study by name, or a TOML file by path; StudyError if it is neither or bad."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise StudyError(f"study spec file {str(path)!r} not found")
        text, origin = path.read_text(encoding="utf-8"), str(path)
    else:
        res = _shipped() / f"{name_or_path}.toml"
        if not res.is_file():
            raise StudyError(
                f"unknown study {str(name_or_path)!r}; shipped studies: {list_studies()} "
                "(or give the path of a .toml spec)"
            )
        text, origin = res.read_text(encoding="utf-8"), f"{name_or_path}.toml"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{origin}: not valid TOML: {exc}") from None
    spec = study_from_dict(data, origin, root=path.parent if path.is_file() else None)
    return _with_source(spec, text)


def _with_source(spec: StudySpec, text: str) -> StudySpec:
    from dataclasses import replace

    return replace(spec, source_text=text)
