"""Discretization of the PD compensator C(s) = Kd s + Kp (eq. 25) into

    C(z) = (b0 z + b1) / (z + a1),   i.e.   u_k = b0 e_k + b1 e_{k-1} - a1 u_{k-1}

(first order and causal; the difference equation is what the controller FMU evaluates every
tick). python-control refuses to discretize an improper transfer function, so the substitutions
are done here by hand. Methods (T = T_s [s]):

- ``"tustin"``: s = (2/T)(z - 1)/(z + 1): b0 = Kp + 2Kd/T, b1 = Kp - 2Kd/T, a1 = 1;
  at T = 0.01: (9944.27 z - 7944.27)/(z + 1) (eq. 26);
- ``"prewarp"``: Tustin with prewarping at omega [rad/s] (Fig. 11, omega = 20 rad/s):
  s = c (z - 1)/(z + 1) with c = omega / tan(omega T / 2) (requires omega T < pi);
  b0 = Kp + c Kd, b1 = Kp - c Kd, a1 = 1;
- ``"backward"``: backward difference s = (z - 1)/(T z):
  C(z) = ((Kp + Kd/T) z - Kd/T)/z, i.e. b0 = Kp + Kd/T, b1 = -Kd/T, a1 = 0;
- ``"matched"``: matched pole-zero. The finite zero s = -Kp/Kd maps to z = exp(-(Kp/Kd) T); the
  pole at s = infinity (C is improper) is mapped to z = 0 (NOT to z = -1 as some texts do for
  zeros at infinity: a pole at z = -1 would cancel the ZOH plant's zero at z = -1 exactly like
  Tustin does). The gain k is matched at low frequency, C(z = 1) = C(s = 0) = Kp:
  C(z) = k (z - alpha)/z, k = Kp/(1 - alpha), alpha = exp(-(Kp/Kd) T);
  b0 = k, b1 = -k alpha, a1 = 0.

Both Tustin variants put a pole of C(z) at z = -1 (see :mod:`robotfmu.design.discrete_loops` for
why that matters); backward difference and matched pole-zero put it at z = 0.
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from robotfmu.control import METHODS
from robotfmu.validators import finite, positive

if TYPE_CHECKING:  # python-control is imported where C(z) becomes a transfer function
    import control

__all__ = [
    "METHODS",
    "PD_FORMULAS",
    "PD_CONDITIONS",
    "pd_formulas_c",
    "DiscretePD",
    "pd_coefficients",
    "discretize_pd",
    "pd_difference_equation",
]


#: The one definition of C(z) per method (the docstring above derives them): named intermediate
#: quantities, then (b0, b1, a1), as arithmetic in kp, kd, ts and w (the prewarping frequency)
#: with exp and tan. :func:`pd_coefficients` evaluates these expressions; the FMU builder writes
#: the same expressions into the controller's C code (:func:`pd_formulas_c`, generated
#: ``pd_formulas.h``), so the toolkit and the FMU compute C(z) with identical arithmetic.
PD_FORMULAS: dict[str, tuple[tuple[tuple[str, str], ...], tuple[str, str, str]]] = {
    "tustin": ((("c", "2.0 / ts"),), ("kp + c * kd", "kp - c * kd", "1.0")),
    "prewarp": ((("c", "w / tan(w * ts / 2.0)"),), ("kp + c * kd", "kp - c * kd", "1.0")),
    "backward": ((), ("kp + kd / ts", "-kd / ts", "0.0")),
    "matched": (
        (("alpha", "exp(-(kp / kd) * ts)"), ("k", "kp / (1.0 - alpha)")),
        ("k", "-k * alpha", "0.0"),
    ),
}
assert tuple(PD_FORMULAS) == METHODS, "one formula per robotfmu.control.METHODS entry"

#: What each method needs of its inputs beyond finite kp, kd and ts > 0: expressions in kp, kd,
#: ts, w that must be > 0 (the same grammar as :data:`PD_FORMULAS`), each with the message the
#: toolkit raises when it is not (formatted with kp, kd, ts, w, w_ts = w*ts, nyquist = pi/ts).
#: The controller FMU checks the same expressions (the generated ``pd_formula`` dispatch).
PD_CONDITIONS: dict[str, tuple[tuple[str, str], ...]] = {
    "prewarp": (
        ("w", "prewarp_omega = {w} rad/s: must be > 0"),
        (
            "3.141592653589793 - w * ts",
            "prewarp_omega = {w} rad/s with T_s = {ts} s: omega*T_s = {w_ts:.4g} must be below pi "
            "(prewarp below the Nyquist frequency {nyquist:.4g} rad/s)",
        ),
    ),
    "matched": (
        ("kd", "Kd = {kd}: the matched pole-zero map needs Kd > 0"),
        ("kp", "Kp = {kp}: the matched pole-zero map needs Kp > 0"),
    ),
}
assert set(PD_CONDITIONS) <= set(METHODS), "conditions only for robotfmu.control.METHODS entries"

_ARGS = ("kp", "kd", "ts", "w")
_FUNCS = {"exp": math.exp, "tan": math.tan}
_NODES = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Add, ast.Sub, ast.Mult, ast.Div, ast.USub,
          ast.Name, ast.Load, ast.Constant, ast.Call)  # fmt: skip


def _checked(expr: str, known: set[str]) -> ast.Expression:
    """Parse a formula and allow only what reads the same in Python and C99: + - * /, unary
    minus, float literals, the names defined so far, exp() and tan()."""
    tree = ast.parse(expr, mode="eval")
    for node in ast.walk(tree):
        ok = isinstance(node, _NODES)
        if isinstance(node, ast.Constant):
            ok = isinstance(node.value, float)
        elif isinstance(node, ast.Call):
            ok = isinstance(node.func, ast.Name) and node.func.id in _FUNCS and len(node.args) == 1
        elif isinstance(node, ast.Name):
            ok = node.id in known or node.id in _FUNCS
        if not ok:
            allowed = "only + - * /, float literals, exp, tan and known names"
            raise ValueError(f"PD formula {expr!r}: {ast.dump(node)} is not allowed ({allowed})")
    return tree


def _compile_formulas() -> dict[str, tuple[list[tuple[str, object]], list[object]]]:
    out = {}
    for method, (steps, result) in PD_FORMULAS.items():
        known = set(_ARGS)
        code = []
        for name, expr in steps:
            code.append((name, compile(_checked(expr, known), f"<{method}:{name}>", "eval")))
            known.add(name)
        out[method] = (code, [compile(_checked(e, known), f"<{method}>", "eval") for e in result])
    return out


def _names(expr: str) -> set[str]:
    return {n.id for n in ast.walk(ast.parse(expr, mode="eval")) if isinstance(n, ast.Name)}


#: per method: the checked conditions (code, message) and whether its formula uses w
_CONDITIONS = {
    m: [(compile(_checked(e, set(_ARGS)), f"<{m}:condition>", "eval"), msg) for e, msg in c]
    for m, c in PD_CONDITIONS.items()
}
_USES_W = {
    m: any("w" in _names(e) for e in [e for _, e in steps] + list(result))
    for m, (steps, result) in PD_FORMULAS.items()
}


_COMPILED = _compile_formulas()


def pd_coefficients(
    kp: float, kd: float, ts: float, method: str, prewarp_omega: float | None = None
) -> tuple[float, float, float]:
    """Coefficients (b0, b1, a1) of C(z) = (b0 z + b1)/(z + a1) for C(s) = Kd s + Kp (eq. 25-26).

    kp [1/s^2], kd [1/s], ts = sampling period T_s [s], method one of :data:`METHODS`,
    prewarp_omega [rad/s] (required for ``"prewarp"``, ignored by the others). The controller
    evaluates u_k = b0 e_k + b1 e_{k-1} - a1 u_{k-1}. The formulas are :data:`PD_FORMULAS`.
    """
    kp = positive("Kp (proportional gain)", kp, "1/s^2")
    kd = positive("Kd (derivative gain)", kd, "1/s")
    ts = positive("T_s (sampling period)", ts, "s")
    if method not in METHODS:
        raise ValueError(f"discretization method {method!r} unknown: choose one of {METHODS}")
    w = 0.0
    if _USES_W[method]:
        if prewarp_omega is None:
            raise ValueError(f"method {method!r} needs prewarp_omega [rad/s] (the paper uses 20)")
        w = positive("prewarp_omega (prewarping frequency)", prewarp_omega, "rad/s")
    env: dict[str, object] = {"__builtins__": {}, **_FUNCS, "kp": kp, "kd": kd, "ts": ts, "w": w}
    for code, message in _CONDITIONS.get(method, ()):
        if not eval(code, env) > 0.0:  # noqa: S307 -- our own checked constant formulas
            values = {"kp": kp, "kd": kd, "ts": ts, "w": w, "w_ts": w * ts}
            raise ValueError(message.format(**values, nyquist=math.pi / ts))
    steps, result = _COMPILED[method]
    for name, code in steps:
        env[name] = eval(code, env)  # noqa: S307 -- our own checked constant formulas
    b0, b1, a1 = (float(eval(code, env)) for code in result)  # noqa: S307
    return b0, b1, a1


def pd_formulas_c() -> str:
    """C99 source of ``pd_formulas.h`` for the controller FMU: the method enum in the order of
    :data:`METHODS`, one ``pd_formula_<method>(kp, kd, ts, w, &b0, &b1, &a1)`` per method,
    written from :data:`PD_FORMULAS` (the C compiler sees the same arithmetic as Python), and
    the dispatch ``pd_formula(method, ...)`` with the checks of :data:`PD_CONDITIONS`."""
    lines = [
        "/* pd_formulas.h -- GENERATED by the robotfmu builder from",
        " * robotfmu.design.discretize.PD_FORMULAS (the one definition of C(z)); do not edit. */",
        "#ifndef ROBOTFMU_PD_FORMULAS_H",
        "#define ROBOTFMU_PD_FORMULAS_H",
        "",
        "#include <math.h>",
        "",
        "typedef enum {",
        *(f"    PD_{m.upper()} = {i}," for i, m in enumerate(METHODS)),
        "} PdMethod;",
        "",
        f"#define PD_N_METHODS {len(METHODS)}",
        "",
    ]
    for method, (steps, (b0, b1, a1)) in PD_FORMULAS.items():
        used = set()
        for expr in [e for _, e in steps] + [b0, b1, a1]:
            used |= {
                n.id for n in ast.walk(ast.parse(expr, mode="eval")) if isinstance(n, ast.Name)
            }
        lines.append(f"static inline void pd_formula_{method}(double kp, double kd, double ts,")
        lines.append("    double w, double *b0, double *b1, double *a1)")
        lines.append("{")
        lines += [f"    (void){a};" for a in _ARGS if a not in used]
        lines += [f"    const double {name} = {expr};" for name, expr in steps]
        lines += [f"    *b0 = {b0};", f"    *b1 = {b1};", f"    *a1 = {a1};", "}", ""]
    lines += [
        "/* C(z) of `method`; 0, or 1 if the method is unknown or a condition of",
        " * PD_CONDITIONS does not hold (each expression must be > 0). */",
        "static inline int pd_formula(int method, double kp, double kd, double ts, double w,",
        "    double *b0, double *b1, double *a1)",
        "{",
        "    switch (method) {",
    ]
    for method in METHODS:
        lines.append(f"    case PD_{method.upper()}:")
        for expr, _ in PD_CONDITIONS.get(method, ()):
            lines.append(f"        if (!({expr} > 0.0)) return 1;")
        lines += [f"        pd_formula_{method}(kp, kd, ts, w, b0, b1, a1);", "        return 0;"]
    lines += ["    default:", "        return 1;", "    }", "}", "", "#endif"]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class DiscretePD:
    """C(z) = (b0 z + b1)/(z + a1) with its python-control transfer function (dt = ts)."""

    method: str
    ts: float  # sampling period [s]
    b0: float
    b1: float
    a1: float
    prewarp_omega: float | None
    tf: control.TransferFunction

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """(b0, b1, a1) of u_k = b0 e_k + b1 e_{k-1} - a1 u_{k-1}."""
        return self.b0, self.b1, self.a1

    @property
    def pole(self) -> float:
        """The pole of C(z): -a1 (z = -1 for both Tustin variants, 0 otherwise)."""
        return -self.a1

    def describe(self) -> str:
        """C(z) printed like eq. (26)."""
        sign = "-" if self.b1 < 0 else "+"
        den = "z" if self.a1 == 0 else f"(z {'+' if self.a1 > 0 else '-'} {abs(self.a1):.6g})"
        return f"({self.b0:.2f} z {sign} {abs(self.b1):.2f}) / {den}"


def discretize_pd(
    kp: float, kd: float, ts: float, method: str = "tustin", prewarp_omega: float | None = None
) -> DiscretePD:
    """C(z) of C(s) = Kd s + Kp (eq. 25-26) by ``method`` (see :func:`pd_coefficients`)."""
    if method == "prewarp" and prewarp_omega is None:
        prewarp_omega = 20.0  # paper, Fig. 11
    w = prewarp_omega if method == "prewarp" else None
    import control  # here, not at the top: the FMU builder imports this module for PD_FORMULAS

    b0, b1, a1 = pd_coefficients(kp, kd, ts, method, w)
    tf = control.tf([b0, b1], [1.0, a1], ts)
    return DiscretePD(method=method, ts=float(ts), b0=b0, b1=b1, a1=a1, prewarp_omega=w, tf=tf)


def pd_difference_equation(
    coefficients: tuple[float, float, float],
    e: np.ndarray,
    e_prev: float = 0.0,
    u_prev: float = 0.0,
) -> np.ndarray:
    """Run u_k = b0 e_k + b1 e_{k-1} - a1 u_{k-1} over the error samples e (the controller FMU's
    recursion), starting from e_{-1} = e_prev, u_{-1} = u_prev."""
    b0, b1, a1 = (finite(n, c) for n, c in zip(("b0", "b1", "a1"), coefficients, strict=True))
    e = np.asarray(e, dtype=float).ravel()
    u = np.empty_like(e)
    for k, ek in enumerate(e):
        u_prev = b0 * ek + b1 * e_prev - a1 * u_prev
        e_prev = ek
        u[k] = u_prev
    return u
