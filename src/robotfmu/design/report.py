"""The design report: every step of the paper's sections IV-VI in one object, and as text.

:func:`design_report` runs the chain LQR (eq. 20-22) -> bandwidth (Fig. 6) -> sampling rule
(eq. 11-12, 23-24) -> C(z) by every method (eq. 25-26) -> idealized sampled loop with Jury test
(eq. 28-32) -> sampled-data check of the loop as implemented, per joint;
:func:`format_report` prints it as tables (``robotfmu design``).
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass, field

import numpy as np

from robotfmu.description import RobotDescription, load_robot
from robotfmu.design.bandwidth import closed_loop_bandwidth
from robotfmu.design.discrete_loops import (
    IdealizedLoop,
    SampledDataCheck,
    idealized_loop,
    implemented_loop_poles,
    joint_inertia_samples,
    sampled_data_check,
)
from robotfmu.design.discretize import METHODS, DiscretePD, discretize_pd
from robotfmu.design.jury import verdict_from_poles
from robotfmu.design.lqr import (
    LqrDesign,
    PaperWeightsCheck,
    lqr_double_integrator,
    paper_weights_check,
)
from robotfmu.design.sampling_rule import sampling_period_range, sampling_ratio
from robotfmu.validators import positive

__all__ = ["DesignReport", "design_report", "format_report"]


@dataclass(frozen=True)
class DesignReport:
    """Everything :func:`design_report` computed (units: s, rad/s, kg.m2, N.m.s/rad)."""

    robot: RobotDescription
    kp: float
    kd: float
    lqr: LqrDesign | None  # None when Kp, Kd were given directly
    paper_weights: PaperWeightsCheck
    bandwidth: float  # -3 dB definition (control.bandwidth) [rad/s]
    bandwidth_half_power: float  # |T| = 1/sqrt(2) [rad/s]
    ts_range: tuple[float, float]  # eq. (24) [s]
    ts: float  # chosen sampling period [s]
    sampling_ratio: float  # omega_s / omega_b at ts
    method: str  # the selected discretization method
    prewarp_omega: float  # [rad/s]
    controllers: dict[str, DiscretePD]
    idealized: dict[str, IdealizedLoop]
    undamped_max_abs_z: dict[str, float]  # implemented loop with b = 0 (any D_jj)
    sampled: SampledDataCheck  # backward-difference velocity estimate (as implemented)
    sampled_measured: SampledDataCheck  # same, with the sampled true velocity q'_k (at ts only)
    recommended: str | None  # the method stable on every joint with the smallest max |z|
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def design_report(
    robot: RobotDescription | str = "puma560",
    kp: float | None = None,
    kd: float | None = None,
    q_pos: float = 1e4,
    q_vel: float = 0.0,
    r: float = 0.01,
    ts: float = 0.01,
    method: str = "tustin",
    prewarp_omega: float = 20.0,
    n_poses: int = 200,
    seed: int = 0,
) -> DesignReport:
    """Run the whole design. Gains: Kp [1/s^2], Kd [1/s] if both are given, else the LQR of
    eq. (20)-(22) with Q = diag(q_pos, q_vel), R = r. ts: sampling period [s]; method: the
    discretization shown first (all are analysed); prewarp_omega [rad/s] for ``"prewarp"``;
    n_poses random poses (seeded) for the D_jj(q) range. Raises ValueError on bad input."""
    if isinstance(robot, str):
        robot = load_robot(robot)
    if (kp is None) != (kd is None):
        raise ValueError("give both Kp and Kd, or neither (then the LQR weights are used)")
    if method not in METHODS:
        raise ValueError(f"discretization method {method!r} unknown: choose one of {METHODS}")
    ts = positive("T_s (sampling period)", ts, "s")
    prewarp_omega = positive("prewarp_omega (prewarping frequency)", prewarp_omega, "rad/s")
    lqr = None
    if kp is None:
        lqr = lqr_double_integrator(q_pos=q_pos, q_vel=q_vel, r=r)
        kp, kd = lqr.kp, lqr.kd
    kp = positive("Kp (proportional gain)", kp, "1/s^2")
    kd = positive("Kd (derivative gain)", kd, "1/s")
    wb = closed_loop_bandwidth(kp, kd, "-3dB")
    wb_hp = closed_loop_bandwidth(kp, kd, "half-power")
    ts_range = sampling_period_range(wb)
    ratio = sampling_ratio(wb, ts)
    controllers = {m: discretize_pd(kp, kd, ts, m, prewarp_omega) for m in METHODS}
    idealized = {m: idealized_loop(kp, kd, ts, m, prewarp_omega) for m in METHODS}
    notes: list[str] = []
    warn: list[str] = list(idealized[method].warnings)
    if not ts_range[0] < ts < ts_range[1]:
        notes.append(
            f"T_s = {ts:g} s gives omega_s/omega_b = {ratio:.3g}, outside the rule 10 < "
            "omega_s/omega_b < 20 of eq. (11) (the paper also takes T_s = 0.01 s, 'the worse')."
        )
    try:
        inertia = joint_inertia_samples(robot, n_poses=n_poses, seed=seed)
    except RuntimeError as exc:
        inertia = np.asarray(robot.reflected_motor_inertia)[None, :]
        notes.append(f"{exc}: D_jj taken as the motor inertia G^2 Jm only (a lower bound).")
    if inertia.shape[0] > 1:
        source = (
            f"robotfmu.dynamics.mass_matrix at {inertia.shape[0]} poses within the joint limits "
            f"(named poses + {n_poses} uniform random, seed {seed})"
        )
    else:
        source = "G^2 Jm (motor inertia only)"
    check = sampled_data_check(
        robot,
        kp,
        kd,
        ts,
        METHODS,
        prewarp_omega,
        "difference",
        inertia=inertia,
        inertia_source=source,
    )
    measured = sampled_data_check(
        robot,
        kp,
        kd,
        ts,
        METHODS,
        prewarp_omega,
        "measured",
        inertia=inertia,
        ts_grid=[ts],
        inertia_source=source,
    )
    stable = [m for m in METHODS if all(jc.verdict[m] == "stable" for jc in check.joints)]
    recommended = (
        min(stable, key=lambda m: max(jc.max_abs_z[m] for jc in check.joints)) if stable else None
    )
    if recommended is not None:
        notes.append(
            f"recommended C(z) for this plant at T_s = {ts:g} s: {recommended} (stable on every "
            "joint of the implemented loop, smallest max |z|)."
        )
    else:
        warn.append(f"no discretization method gives a stable implemented loop at T_s = {ts:g} s")
    undamped = {}
    for m in METHODS:
        poles = implemented_loop_poles(1.0, 0.0, ts, controllers[m].coefficients)
        undamped[m] = float(np.max(np.abs(poles)))
    for m in METHODS:
        bad = [jc.joint for jc in check.joints if jc.verdict[m] != "stable"]
        if bad:
            worst = max(check.joints, key=lambda jc: jc.max_abs_z[m])
            warn.append(
                f"{m}: the implemented loop (electrical damping compensated from the "
                f"backward-difference velocity) is {worst.verdict[m]} on joints {bad} at "
                f"T_s = {ts:g} s (max |z| = {worst.max_abs_z[m]:.4f}, joint {worst.joint})."
            )
    if robot.assumed.get("electrical", False):
        notes.append(
            "Km, Kb, R, V_max of this robot are ASSUMED values (no source prints them); "
            "b = G^2 (Bm + Km Kb / R) depends on them."
        )
    return DesignReport(
        robot=robot,
        kp=kp,
        kd=kd,
        lqr=lqr,
        paper_weights=paper_weights_check(robot.n),
        bandwidth=wb,
        bandwidth_half_power=wb_hp,
        ts_range=ts_range,
        ts=ts,
        sampling_ratio=ratio,
        method=method,
        prewarp_omega=prewarp_omega,
        controllers=controllers,
        idealized=idealized,
        undamped_max_abs_z=undamped,
        sampled=check,
        sampled_measured=measured,
        recommended=recommended,
        warnings=warn,
        notes=notes,
    )


def _wrap(text: str, first: str, rest: str) -> str:
    return textwrap.fill(text, width=98, initial_indent=first, subsequent_indent=rest)


def _poly(p: np.ndarray) -> str:
    n = p.size - 1
    terms = []
    for k, c in enumerate(p / p[0]):
        power = n - k
        mono = "" if power == 0 else ("z" if power == 1 else f"z^{power}")
        if k == 0:
            terms.append(mono or f"{c:.4f}")
            continue
        coef = f"{abs(c):.4f}"
        terms.append(f"{'-' if c < 0 else '+'} {coef}{(' ' + mono) if mono else ''}")
    return " ".join(terms)


def _poles(p: np.ndarray) -> str:
    out = []
    for z in sorted(np.asarray(p, dtype=complex), key=lambda z: (-abs(z), z.imag)):
        if abs(z.imag) < 1e-12:
            out.append(f"{z.real:.4f}")
        elif z.imag > 0:
            out.append(f"{z.real:.4f} ± {z.imag:.4f}i")
    return ", ".join(out)


def _stable_span(check: SampledDataCheck, method: str) -> str:
    grid = check.ts_grid
    verdicts = [check.verdict(method, float(t)) for t in grid]
    lo, hi = grid.min() * 1e3, grid.max() * 1e3
    if all(v == "stable" for v in verdicts):
        return f"stable at all {grid.size} swept T_s ({lo:g} to {hi:g} ms)"
    if all(v == "unstable" for v in verdicts):
        return f"unstable at all {grid.size} swept T_s ({lo:g} to {hi:g} ms)"
    return "; ".join(
        f"{v} at T_s [ms] = "
        + ", ".join(f"{t * 1e3:g}" for t, w in zip(grid, verdicts, strict=True) if w == v)
        for v in ("stable", "marginal", "unstable")
        if v in verdicts
    )


def format_report(rep: DesignReport) -> str:
    """The report as readable text tables (what ``robotfmu design`` prints)."""
    lines: list[str] = []
    add = lines.append
    r = rep.robot
    add(_wrap(f"robotfmu design — {r.title} ({r.name}, {r.origin})", "", "  "))
    add("=" * 78)
    add("1. Gains: LQR of the decoupled double integrator, eq. (20)-(22)")
    if rep.lqr is not None:
        add(f"   Q = diag({rep.lqr.q_pos:g}, {rep.lqr.q_vel:g}), R = {rep.lqr.r:g}")
        add(f"   K = [Kp, Kd] = [{rep.kp:.4f}, {rep.kd:.4f}]   (paper eq. 22: [1000, 44.7])")
        poles = ", ".join(f"{p.real:.4f}{p.imag:+.4f}j" for p in rep.lqr.poles)
        add(f"   continuous closed-loop poles: {poles} rad/s")
    else:
        add(f"   given: Kp = {rep.kp:.6g} 1/s^2, Kd = {rep.kd:.6g} 1/s (no LQR)")
    add(_wrap("paper's eq. (21) weights: " + rep.paper_weights.explanation, "   ", "   "))
    add("")
    add("2. Closed-loop bandwidth of T(s) = (Kd s + Kp)/(s^2 + Kd s + Kp), Fig. 6")
    add(
        f"   omega_b = {rep.bandwidth:.1f} rad/s   (paper: 64.9; {rep.bandwidth:.4f} rad/s where "
        "|T| is 3 dB below DC,"
    )
    add(
        f"   control.bandwidth; {rep.bandwidth_half_power:.4f} rad/s at |T| = 1/sqrt(2), "
        "-3.0103 dB)"
    )
    add("")
    add("3. Sampling rule 10 < omega_s/omega_b < 20, T_s = 2 pi/omega_s, eq. (11)-(12), (23)-(24)")
    add(f"   T_s in [{rep.ts_range[0]:.5f}, {rep.ts_range[1]:.5f}] s   (paper: 0.0048 to 0.0097)")
    add(f"   chosen T_s = {rep.ts:g} s: omega_s/omega_b = {rep.sampling_ratio:.3f}")
    add("")
    add(
        "4. C(z) = (b0 z + b1)/(z + a1), u_k = b0 e_k + b1 e_(k-1) - a1 u_(k-1), "
        f"T_s = {rep.ts:g} s"
    )
    add(f"   {'method':<10}{'b0':>14}{'b1':>14}{'a1':>6}   C(z)")
    for m, c in rep.controllers.items():
        extra = f" (w = {c.prewarp_omega:g} rad/s)" if m == "prewarp" else ""
        add(f"   {m:<10}{c.b0:>14.4f}{c.b1:>14.4f}{c.a1:>6g}   {c.describe()}{extra}")
    add(
        _wrap(
            "(paper eq. 26, Tustin: (9944 z - 7944)/(z + 1); matched: zero at exp(-Kp/Kd T), "
            "pole at infinity -> z = 0, DC gain Kp)",
            "   ",
            "    ",
        )
    )
    add("")
    add(
        "5. Idealized sampled loop: ZOH 1/s^2 = T^2/2 (z + 1)/(z - 1)^2, 1 + C(z)G(z) = 0, "
        "eq. (28)-(32)"
    )
    add(
        f"   {'method':<10}{'characteristic polynomial (cancelled factors removed)':<58}{'Jury':>9}"
    )
    for m, loop in rep.idealized.items():
        add(f"   {m:<10}{_poly(loop.reduced_polynomial):<58}{loop.jury.verdict:>9}")
        cancelled = ", ".join(f"z = {z.real:g}" for z in loop.cancelled) or "none"
        add(f"   {'':<10}poles {_poles(loop.poles)}; cancelled: {cancelled};")
        add(
            f"   {'':<10}full loop max |z| = {loop.max_abs_pole:.6f} "
            f"(Jury {loop.jury_full.verdict})"
        )
    add(
        _wrap(
            "(paper eq. 31-32: z^2 - 1.5028 z + 0.6028, z = 0.7514 ± 0.1956i; the roots of its "
            "printed polynomial are 0.7514 ± 0.1954i)",
            "   ",
            "    ",
        )
    )
    add("")
    chk = rep.sampled
    add("6. Sampled-data check (the paper skips it), per joint: ZOH plant D_jj q'' + b q' = u,")
    add(
        "   u = D_jj v + b qd_hat, qd_hat = (q_k - q_(k-1))/T_s, v = C(z) e; exact discrete closed "
        "loop,"
    )
    add("   poles over the range of D_jj(q)")
    src = f"D_jj from {chk.inertia_source}; b = G^2 (Bm + Km Kb/R)"
    if r.assumed.get("electrical", False):
        src += " (with the ASSUMED electrical constants Km, Kb, R)"
    add(_wrap(src, "   ", "   "))
    head = f"   {'joint':>5} {'D_jj min':>8} {'D_jj max':>8}{'b':>8}"
    for m in chk.methods:
        head += f"  {m + ' |z|':<15}"
    add(head.rstrip())
    for jc in chk.joints:
        row = f"   {jc.joint:>5}{jc.d_min:>9.4f}{jc.d_max:>9.4f}{jc.b:>8.2f}"
        for m in chk.methods:
            row += f"  {jc.max_abs_z[m]:.4f} {jc.verdict[m]:<8}"
        add(row.rstrip())
    undamped = ", ".join(
        f"{m} {v:.6f} ({verdict_from_poles([v])})" for m, v in rep.undamped_max_abs_z.items()
    )
    add(_wrap(f"b = 0 (idealized plant, any D_jj): max |z| = {undamped}", "   ", "     "))
    measured = ", ".join(
        f"{m} {max(jc.max_abs_z[m] for jc in rep.sampled_measured.joints):.4f}"
        for m in rep.sampled_measured.methods
    )
    add(
        _wrap(
            f"with the sampled true velocity q'_k instead of the estimate: max |z| = {measured}",
            "   ",
            "     ",
        )
    )
    add(
        "   verdict per T_s (max |z| over every joint and D_jj sample; the same in `robotfmu run`):"
    )
    for m in chk.methods:
        add(f"     {m:<9} {_stable_span(chk, m)}")
    add("")
    if rep.warnings:
        add("WARNINGS")
        for w in rep.warnings:
            add(_wrap(w, " - ", "   "))
    if rep.notes:
        add("NOTES")
        for n in rep.notes:
            add(_wrap(n, " - ", "   "))
    return "\n".join(lines)
