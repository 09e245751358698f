"""What a study can vary: the factor registry, and the three ways to give a factor's values
(a list, a range, a distribution with a seed).

Factors (every one also a ``[base]`` field; units SI):

- ``method`` (tustin, prewarp, backward, matched), ``law`` (fl, pid), ``kp`` [1/s^2], ``kd``
  [1/s], ``prewarp_omega`` [rad/s]: the controller (eq. 22-26);
- ``ts`` [s]: the sampling period, the controller's ``Ts`` and the master's communication step;
- ``delay`` [samples, 0 or 1]: the loop's computation delay (paper Step 3);
- ``encoder_counts`` [counts per motor revolution, 0 = ideal]: the plant's encoder, whose
  quantized position ``q_enc`` is what the controller samples;
- ``velocity`` (difference, measured): the controller's velocity estimate;
- ``duration`` [s], ``goal`` [rad]: the rest-to-rest quintic of every joint (from 0 rad at t = 0);
- ``voltage_limit`` [V]: the amplifier limit V_max of every joint (plant and controller alike;
  unset: the robot description's);
- ``kb_scale``: the motors' back-EMF constant Kb scaled in the plant and in the controller's
  model alike (0 = the paper's torque-source drive);
- ``payload_mass`` [kg]: a payload at the end effector, in the plant only (the controller does
  not know it), centred at ``payload_com`` [m, last link frame] with the inertia of a uniform
  sphere of radius ``payload_radius`` [m] (both base-only);
- ``nominal_mass_scale``, ``nominal_km_scale``, ``nominal_kb_scale``, ``nominal_r_scale``: the
  controller's nominal model against the plant: every link's mass and inertia, every motor's Km,
  Kb, R scaled; ``<name>_j<k>`` (e.g. ``nominal_mass_scale_j3``) scales link / joint k only, on
  top of the all-joint factor;
- ``coulomb_friction_scale``: Coulomb friction in the plant only, the description's Tc+/Tc-
  scaled (0 = off, the default);
- ``plant.<variable>``, ``controller.<variable>``: any FMU parameter by name, set last (checked
  against the built FMUs before any run).

Base-only fields: ``robot``, ``t_end`` [s], ``fmi_version`` ("3.0" or "2.0"), ``payload_com``,
``payload_radius``, ``rtol``, ``atol`` (the plant's integrator; default 1e-8 and 1e-10, the
FMU's own: on the paper scenario max |e| differs from ``robotfmu run``'s rtol 1e-10 by 7e-12 rad
at 0.57 of the cost per run).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robotfmu.control import DEFAULTS, LAWS, METHODS, VELOCITIES
from robotfmu.validators import require_real

__all__ = [
    "BASE_ONLY",
    "FMU_NAMES",
    "DISTRIBUTIONS",
    "Distribution",
    "FACTORS",
    "FactorDef",
    "Levels",
    "factor_def",
    "is_raw",
]


@dataclass(frozen=True)
class FactorDef:
    """One factor: its value type, default (the base scenario's), unit and valid range."""

    name: str
    type: type  # float, int or str
    default: Any
    unit: str
    doc: str
    rule: str = ""  # the valid range in words, e.g. "> 0"
    ok: Callable[[Any], bool] = field(default=lambda v: True, repr=False, compare=False)
    choices: tuple[str, ...] = ()

    def check(self, value: Any, where: str) -> Any:
        """``value`` converted to the factor's type, else ValueError naming ``where`` and it."""
        if self.type is str:
            if not isinstance(value, str) or value not in self.choices:
                raise ValueError(f"{where} = {value!r}: must be one of {list(self.choices)}")
            return value
        require_real(value, where, self.unit, error=ValueError)
        if self.type is int:
            if not float(value).is_integer():
                raise ValueError(f"{where} = {value!r}: must be a whole number")
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"{where} = {value!r}: must be finite")
        if not self.ok(value):
            raise ValueError(f"{where} = {value!r}: must be {self.rule}")
        return value


def _ge0(v: float) -> bool:
    return v >= 0


def _gt0(v: float) -> bool:
    return v > 0


_F = FactorDef
_D = DEFAULTS  # robotfmu.control: the controller factors default to its defaults
FACTORS: dict[str, FactorDef] = {
    f.name: f
    for f in (
        _F("method", str, _D["method"], "", "discretization of C(s)", choices=METHODS),
        _F(
            "law",
            str,
            _D["law"],
            "",
            "fl: feedback linearization, pid: the baseline",
            choices=LAWS,
        ),
        _F("kp", float, _D["kp"], "1/s^2", "PD gain Kp of C(s) = Kd s + Kp", ">= 0", _ge0),
        _F("kd", float, _D["kd"], "1/s", "PD gain Kd", ">= 0", _ge0),
        _F(
            "prewarp_omega",
            float,
            _D["prewarp_omega"],
            "rad/s",
            "prewarping frequency",
            "> 0",
            _gt0,
        ),
        _F(
            "ts",
            float,
            _D["ts"],
            "s",
            "sampling period T_s (controller Ts, master step)",
            "> 0",
            _gt0,
        ),
        _F(
            "delay",
            int,
            _D["delay"],
            "samples",
            "computation delay",
            "0 or 1",
            lambda v: v in (0, 1),
        ),
        _F(
            "encoder_counts",
            int,
            0,
            "counts/rev",
            "encoder counts per motor revolution",
            ">= 0",
            lambda v: 0 <= v <= 2**31 - 1,
        ),  # fmt: skip
        _F(
            "velocity",
            str,
            DEFAULTS["velocity"],
            "",
            "velocity estimate",
            choices=VELOCITIES,
        ),  # fmt: skip
        _F("duration", float, 2.0, "s", "duration of every joint's quintic move", "> 0", _gt0),
        _F("goal", float, 1.0, "rad", "goal of every joint's move (from 0 rad)", "finite"),
        _F(
            "voltage_limit",
            float,
            None,
            "V",
            "amplifier limit V_max (unset: the robot's)",
            "> 0",
            _gt0,
        ),  # fmt: skip
        _F("kb_scale", float, 1.0, "1", "back-EMF Kb scale, plant and model alike", ">= 0", _ge0),
        _F(
            "payload_mass",
            float,
            0.0,
            "kg",
            "payload at the end effector (plant only)",
            ">= 0",
            _ge0,
        ),  # fmt: skip
        _F(
            "nominal_mass_scale",
            float,
            1.0,
            "1",
            "controller's link masses and inertias / the plant's",
            ">= 0",
            _ge0,
        ),  # fmt: skip
        _F("nominal_km_scale", float, 1.0, "1", "controller's Km / the plant's", "> 0", _gt0),
        _F("nominal_kb_scale", float, 1.0, "1", "controller's Kb / the plant's", ">= 0", _ge0),
        _F("nominal_r_scale", float, 1.0, "1", "controller's R / the plant's", "> 0", _gt0),
        _F(
            "coulomb_friction_scale",
            float,
            0.0,
            "1",
            "plant's Coulomb friction / the description's (0 = off)",
            ">= 0",
            _ge0,
        ),  # fmt: skip
    )
}

#: fields of ``[base]`` that no factor or variant may change: (type, default, unit, doc)
BASE_ONLY: dict[str, tuple[str, Any, str, str]] = {
    "robot": ("str", "puma560", "", "robot description name or TOML path"),
    "t_end": ("float", 3.0, "s", "horizon of every run (a multiple of every T_s)"),
    "fmi_version": ("str", "3.0", "", "FMI version of the FMU pair: 3.0 or 2.0"),
    "payload_com": ("vec3", (0.0, 0.0, 0.0), "m", "payload centre in the last link's frame"),
    "payload_radius": ("float", 0.0, "m", "payload is a uniform sphere of this radius"),
    "rtol": ("float", 1e-8, "1", "plant integrator relative tolerance (the FMU's default)"),
    "atol": ("float", 1e-10, "1", "plant integrator absolute tolerance (the FMU's default)"),
}

_PER_JOINT = re.compile(r"^(nominal_(?:mass|km|kb|r)_scale)_j(\d+)$")


#: the FMUs whose parameters a spec sets by name, ``plant.<var>`` / ``controller.<var>``
FMU_NAMES = ("plant", "controller")


def is_raw(name: str) -> bool:
    """``plant.<var>`` / ``controller.<var>``: an FMU parameter set by name."""
    head, _, var = name.partition(".")
    return head in FMU_NAMES and bool(var)


def factor_def(name: str, n_joints: int) -> FactorDef:
    """The definition of factor ``name`` for a robot with ``n_joints`` joints; ValueError with
    the known names if there is none."""
    if name in FACTORS:
        return FACTORS[name]
    m = _PER_JOINT.match(name)
    if m:
        base, k = FACTORS[m.group(1)], int(m.group(2))
        if not 1 <= k <= n_joints:
            raise ValueError(
                f"factor {name!r}: joint {k} does not exist (the robot has joints 1..{n_joints})"
            )
        return FactorDef(name, float, 1.0, "1", f"{base.doc}, joint {k} only", base.rule, base.ok)
    import difflib

    close = difflib.get_close_matches(name, list(FACTORS), n=3)
    hint = f"; did you mean {close}?" if close else ""
    raise ValueError(
        f"unknown factor {name!r}{hint} Factors: {sorted(FACTORS)}, <nominal_*_scale>_j<k> "
        "for one joint, plant.<variable> / controller.<variable> for an FMU parameter "
        '(a quoted key "plant.rtol", a dotted key plant.rtol or a [factors.plant] table)'
    )


# -- how a factor's values are given --------------------------------------------------------------
@dataclass(frozen=True)
class Levels:
    """A grid axis: the values of a list or of an expanded range."""

    values: tuple[Any, ...]

    def to_data(self) -> list:
        return list(self.values)


#: distribution -> (required parameters, optional parameters)
DISTRIBUTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "uniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ("low", "high")),
    "lognormal": (("mean", "sigma"), ("low", "high")),
    "integers": (("low", "high"), ()),
    "choice": (("values",), ("p",)),
}
_MAX_REJECT = 1000  # draws a truncated normal may reject before the spec is called wrong


@dataclass(frozen=True)
class Distribution:
    """A random factor: ``kind`` in :data:`DISTRIBUTIONS` with its parameters, drawn once per
    run from its own stream (``seed``: None = the study's seed). ``normal`` and ``lognormal``
    (of the log: mean, sigma) may be truncated to [low, high] (redrawn until inside)."""

    kind: str
    params: tuple[tuple[str, Any], ...]
    seed: int | None = None

    @property
    def p(self) -> dict[str, Any]:
        return dict(self.params)

    def draw(self, rng: np.random.Generator) -> Any:
        p = self.p
        if self.kind == "uniform":
            return float(rng.uniform(p["low"], p["high"]))
        if self.kind == "integers":
            return int(rng.integers(p["low"], p["high"], endpoint=True))
        if self.kind == "choice":
            values = list(p["values"])
            return values[int(rng.choice(len(values), p=p.get("p")))]
        lo, hi = p.get("low", -math.inf), p.get("high", math.inf)
        for _ in range(_MAX_REJECT):
            if self.kind == "normal":
                x = float(rng.normal(p["mean"], p["std"]))
            else:
                x = float(rng.lognormal(p["mean"], p["sigma"]))
            if lo <= x <= hi:
                return x
        raise ValueError(
            f"{self.kind} distribution {p}: no draw inside [low, high] in {_MAX_REJECT} tries"
        )

    def to_data(self) -> dict:
        out: dict[str, Any] = {"distribution": self.kind}
        for k, v in self.params:
            out[k] = list(v) if isinstance(v, tuple) else v
        if self.seed is not None:
            out["seed"] = self.seed
        return out


#: the most values of one grid axis (a range's num, or the values its step gives)
MAX_AXIS = 100_001


def parse_values(raw: Any, fdef: FactorDef | None, where: str) -> Levels | Distribution:
    """A factor's values from the spec: a list, a table ``{values = [...]}``, a range table
    ``{start, stop, num}`` / ``{start, stop, step}`` (``log = true``: geometric) or a
    distribution table ``{distribution = "normal", mean, std, seed}``. ``fdef`` None: an FMU
    parameter (checked later against the FMU)."""
    check = _checker(fdef)
    if isinstance(raw, list):
        return _levels(raw, check, where)
    if not isinstance(raw, dict):
        raise ValueError(
            f"{where} = {raw!r}: give a list [..], a range {{start, stop, num}} or a "
            "distribution {distribution = ..}"
        )
    keys = set(raw)
    if "distribution" in keys:
        return _distribution(raw, fdef, check, where)
    if keys == {"values"}:
        return _levels(raw["values"], check, where)
    if {"start", "stop"} <= keys:
        return _range(raw, check, where)
    raise ValueError(
        f"{where} = {raw!r}: a table needs 'values', 'start'/'stop' (with 'num' or 'step') or "
        "'distribution'"
    )


def _checker(fdef: FactorDef | None) -> Callable[[Any, str], Any]:
    if fdef is not None:
        return fdef.check

    def raw_check(v: Any, where: str) -> Any:
        if isinstance(v, bool):
            return v
        if not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"{where} = {v!r}: an FMU parameter takes a finite number or a bool")
        return v

    return raw_check


def _levels(values: Any, check, where: str) -> Levels:
    if not isinstance(values, list) or not values:
        raise ValueError(f"{where} = {values!r}: a list needs at least one value")
    out = tuple(check(v, f"{where}[{i}]") for i, v in enumerate(values))
    if len(set(out)) != len(out):
        raise ValueError(f"{where} = {values!r}: a value is repeated (each run would be twice)")
    return Levels(out)


def _number(raw: dict, key: str, where: str) -> float:
    v = raw[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"{where}.{key} = {v!r}: must be a finite number")
    return float(v)


def _range(raw: dict, check, where: str) -> Levels:
    extra = set(raw) - {"start", "stop", "num", "step", "log"}
    if extra:
        raise ValueError(
            f"{where}: unknown range key(s) {sorted(extra)} (start, stop, num|step, log)"
        )
    start, stop = _number(raw, "start", where), _number(raw, "stop", where)
    log = raw.get("log", False)
    if not isinstance(log, bool):
        raise ValueError(f"{where}.log = {log!r}: must be true or false")
    if ("num" in raw) == ("step" in raw):
        raise ValueError(f"{where}: a range needs exactly one of 'num' and 'step'")
    if "num" in raw:
        num = raw["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise ValueError(f"{where}.num = {num!r}: must be a whole number >= 1")
        if num > MAX_AXIS:
            raise ValueError(f"{where}.num = {num}: a grid axis has at most {MAX_AXIS} values")
        if log:
            if start <= 0 or stop <= 0:
                raise ValueError(f"{where}: a log range needs start, stop > 0, not {start}, {stop}")
            xs = np.geomspace(start, stop, num)
        else:
            xs = np.linspace(start, stop, num)
    else:
        if log:
            raise ValueError(f"{where}: 'log' goes with 'num', not with 'step'")
        step = _number(raw, "step", where)
        if step <= 0 or stop < start:
            raise ValueError(
                f"{where}: step = {step} must be > 0 and stop = {stop} >= start = {start}"
            )
        m = math.floor((stop - start) / step + 1e-9)
        if m + 1 > MAX_AXIS:
            raise ValueError(f"{where}: {m + 1} values; a grid axis has at most {MAX_AXIS}")
        xs = start + step * np.arange(m + 1)
    values = [round(float(x), 12) if abs(x) > 1e-300 else 0.0 for x in xs]
    return _levels(values, check, where)


def _distribution(raw: dict, fdef: FactorDef | None, check, where: str) -> Distribution:
    kind = raw["distribution"]
    if kind not in DISTRIBUTIONS:
        raise ValueError(f"{where}.distribution = {kind!r}: must be one of {list(DISTRIBUTIONS)}")
    need, opt = DISTRIBUTIONS[kind]
    keys = set(raw) - {"distribution", "seed"}
    missing = [k for k in need if k not in keys]
    if missing:
        raise ValueError(f"{where}: a {kind} distribution needs {list(need)}; missing {missing}")
    extra = sorted(keys - set(need) - set(opt))
    if extra:
        raise ValueError(
            f"{where}: unknown key(s) {extra} for a {kind} distribution "
            f"(takes {list(need) + list(opt)} and seed)"
        )
    seed = raw.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ValueError(f"{where}.seed = {seed!r}: must be a whole number >= 0")
    if fdef is not None and fdef.type is str and kind != "choice":
        raise ValueError(f"{where}: {fdef.name!r} takes names: use distribution = 'choice'")
    params: dict[str, Any] = {}
    if kind == "choice":
        values = _levels(raw["values"], check, f"{where}.values").values
        params["values"] = values
        if "p" in raw:
            p = raw["p"]
            if (
                not isinstance(p, list)
                or len(p) != len(values)
                or not all(isinstance(x, int | float) and x >= 0 for x in p)
                or abs(sum(p) - 1.0) > 1e-9
            ):
                raise ValueError(
                    f"{where}.p = {p!r}: {len(values)} probabilities >= 0 that sum to 1"
                )
            params["p"] = tuple(float(x) for x in p)
        return Distribution(kind, tuple(params.items()), seed)
    for k in need + opt:
        if k in raw:
            params[k] = _number(raw, k, where)
    if kind in ("uniform", "integers"):
        if params["high"] < params["low"]:
            raise ValueError(f"{where}: high = {params['high']} is below low = {params['low']}")
        if kind == "integers":
            for k in ("low", "high"):
                if not params[k].is_integer():
                    raise ValueError(f"{where}.{k} = {raw[k]!r}: must be a whole number")
                params[k] = int(params[k])
        else:  # both ends are possible values: check them
            check(params["low"], f"{where}.low")
            check(params["high"], f"{where}.high")
    else:
        scale = "std" if kind == "normal" else "sigma"
        if params[scale] <= 0:
            raise ValueError(f"{where}.{scale} = {params[scale]}: must be > 0")
        if params.get("low", -math.inf) > params.get("high", math.inf):
            raise ValueError(f"{where}: high = {params['high']} is below low = {params['low']}")
    if fdef is not None and fdef.type is int and kind not in ("integers", "choice"):
        raise ValueError(
            f"{where}: {fdef.name!r} is a whole number: use distribution = 'integers' or 'choice'"
        )
    return Distribution(kind, tuple(params.items()), seed)


def level_count(values: Sequence[Levels | Distribution]) -> int:
    """Number of grid points spanned by the Levels among ``values``."""
    return math.prod(len(v.values) for v in values if isinstance(v, Levels))
