"""The controller FMU's variable table: the seed paper's digital feedback-linearization controller
(sections III-V, Fig. 2) with the sampled PD compensator C(z) (eq. 25-26), as a clocked FMI 3.0
and an FMI 2.0 Co-Simulation FMU (C sources in ``fmu_src/controller/``).

Per tick t_k = k T_s (clock ``sample``; FMI 2 and FMI 3 without event mode sample themselves at
every multiple of T_s inside doStep): e = q_ref - q, w = C(z) e, v = qdd_ref + w,
u = D^(q) v + h^(q, qd^) (eq. 14-19 with the controller's own nominal robot parameters),
V = diag(R / (G Km)) u saturated at +-V_max (eq. 15); optional one-sample computation delay
(paper Step 3) and an independent-joint PID baseline (``law = 1``).

Parameters and defaults
-----------------------
- ``Ts`` = 0.01 s (>= 1e-6 s): sample period, the clock's ``intervalDecimal``
  (``intervalVariability = "fixed"``). It can be changed before the end of Initialization Mode
  either by setting ``Ts`` or by ``fmi3SetIntervalDecimal(sample)``; both write the same value
  (the parameter ``Ts`` is the clock's interval), so the last call wins, and ``Ts`` /
  ``fmi3GetIntervalDecimal`` report it.
- ``Kp`` = 1000 1/s^2, ``Kd`` = sqrt(2000) = 44.721359549995796 1/s: C(s) = Kd s + Kp, the exact
  LQR gain of the double integrator with Q = diag(1e4, 0), R = 0.01 (eq. 22 prints 44.7). The
  exact value (not 44.72) is what gives the paper's Tustin C(z) = (9944.27 z - 7944.27)/(z + 1)
  at T_s = 0.01 (eq. 26); 44.72 would give 9944.00.
- ``method`` = 2 (backward difference); 0 Tustin (the paper's), 1 Tustin with prewarping at
  ``prewarp_omega`` = 20 rad/s (Fig. 11), 3 matched pole-zero. The names of the values of
  ``method``, ``law``, ``velocity_source`` and ``reference_source`` are :data:`ITEMS`. The
  formulas are those of :func:`robotfmu.design.pd_coefficients` (checked against it to 1e-12
  by the tests).
- ``delay`` = 0 (0 or 1 sample), ``law`` = 0 (0 feedback linearization, 1 PID baseline),
  ``velocity_source`` = 0 (0 backward difference of the sampled q, 1 the measured ``qd`` input),
  ``reference_source`` = 0 (0 internal quintic, 1 the inputs ``q_ref_in qd_ref_in qdd_ref_in``).
- ``pid_Kp`` = 1000 N.m/rad, ``pid_Ki`` = 2000 N.m/(rad.s), ``pid_Kd`` = 30 N.m.s/rad: the
  baseline's link-side gains, the same for every joint (about the highest that keep the light
  wrist joints stable at T_s = 0.01), turned into volts by the nominal diag(R / (G Km)); the arm
  model D^, h^ is not used. Torque gains, not voltage gains: G < 0 on PUMA joints 1 and 3, so
  one positive voltage gain for every joint would be positive feedback there. Same semantics
  and defaults as :class:`robotfmu.control.ControllerConfig`.
- ``ref_start{j}`` = the description's start pose (0 for the PUMA 560), ``ref_goal{j}`` = start
  + 1 rad, ``ref_t0{j}`` = 0 s, ``ref_duration{j}`` = 2 s: the internal rest-to-rest quintic per
  joint, held at the goal after the end.
- the nominal model: every robot-description parameter (the joint placements ``px{j}`` ...
  ``yaw{j}``, axes ``ax{j}`` ... ``az{j}``, ``m{j}`` ... ``V_max{j}``, gravity,
  ``coulomb_friction``) under the plant's names, start values from the
  description (so by default the nominal model is the plant).

Why backward difference is the default, not the paper's Tustin
--------------------------------------------------------------
Both Tustin variants put the pole of C(z) at z = -1, cancelling the ZOH plant's zero at z = -1;
the paper's idealized loop q'' = v (eq. 27-32) hides the resulting mode on the unit circle. On
the motor-driven arm the controller must also cancel the electrical damping
b = G^2 (Bm + Km Kb / R) (about 288 N.m.s/rad on joint 2) from a sampled velocity estimate, and
that imperfect cancellation pushes the z = -1 mode outside the unit circle. Evidence:

- the design toolkit's sampled-data check (``robotfmu.design.sampled_data_check(robot, 1000,
  sqrt(2000), 0.01)``, D_jj over the named and 200 random poses): max |z| per joint 1-6 is
  1.040 1.063 1.065 1.021 1.022 1.020 for Tustin (unstable; prewarp alike),
  0.821 0.862 0.866 0.771 0.773 0.768 for backward difference,
  0.848 0.880 0.884 0.812 0.813 0.810 for matched pole-zero (both stable; backward has the
  most margin);
- the closed loop of this FMU on the plant FMU (tests/test_controller_fmu.py, default
  trajectory, 3 s, T_s = 0.01): backward difference tracks within 1.23e-3 rad (joint 2) at
  26.0 V peak, never saturating; Tustin saturates joints 1-3 at 40 V and errs 0.091 rad
  (joint 3); the monolithic simulation ``robotfmu.sampled.simulate_sampled`` gives the same.
"""

from __future__ import annotations

from dataclasses import replace

from robotfmu.builder.robot_params import robot_parameters
from robotfmu.builder.variables import Variable, check_table, joint_family, time_variable
from robotfmu.control import DEFAULTS as CONTROL_DEFAULTS
from robotfmu.control import LAWS, REFERENCES, VELOCITIES
from robotfmu.control import METHODS as CONTROL_METHODS
from robotfmu.description import RobotDescription

__all__ = [
    "controller_table",
    "METHODS",
    "ITEMS",
    "DEFAULTS",
    "TS_MIN",
]


def generated_sources() -> dict[str, str]:
    """``pd_formulas.h``: the C(z) formulas of the design toolkit (one definition, written as C)."""
    from robotfmu.design.discretize import pd_formulas_c

    return {"pd_formulas.h": pd_formulas_c()}


#: the smallest sample period [s]: the generic FMI layer's FMU_SAMPLE_PERIOD_MIN (fmu.h), which
#: bounds the ticks (and so the work) of every doStep; declared as the min of ``Ts``
TS_MIN = 1e-6

#: discretization methods in the order of the ``method`` parameter (robotfmu.control's)
METHODS = CONTROL_METHODS

#: default parameter values (also the start values in the table): robotfmu.control.DEFAULTS
DEFAULTS = {
    "Ts": CONTROL_DEFAULTS["ts"],
    "Kp": CONTROL_DEFAULTS["kp"],
    "Kd": CONTROL_DEFAULTS["kd"],
    "method": METHODS.index(CONTROL_DEFAULTS["method"]),
    "prewarp_omega": CONTROL_DEFAULTS["prewarp_omega"],
    "delay": CONTROL_DEFAULTS["delay"],
    "law": LAWS.index(CONTROL_DEFAULTS["law"]),
    "pid_Kp": CONTROL_DEFAULTS["pid_kp"],
    "pid_Ki": CONTROL_DEFAULTS["pid_ki"],
    "pid_Kd": CONTROL_DEFAULTS["pid_kd"],
    "velocity_source": VELOCITIES.index(CONTROL_DEFAULTS["velocity"]),
    "reference_source": REFERENCES.index(CONTROL_DEFAULTS["reference"]),
}


def _param(name: str, description: str, **kw) -> Variable:
    kw.setdefault("variability", "fixed")
    return Variable(
        name, causality="parameter", start=DEFAULTS[name], description=description, **kw
    )


#: the named values of the Int32 switches (value = position): written into the FMUs as an
#: annotation of each variable; robotfmu's APIs (the master's start values, export-ssp --set)
#: accept the names, other importers need the numbers. The names are ControllerConfig's.
ITEMS: dict[str, tuple[str, ...]] = {
    "method": METHODS,
    "law": LAWS,
    "velocity_source": VELOCITIES,
    "reference_source": REFERENCES,
}


def _switch(name: str, top: int, description: str) -> Variable:
    items = ITEMS.get(name)
    if items is not None:
        assert len(items) == top + 1, name
        description += " (" + ", ".join(f"{i} {x}" for i, x in enumerate(items)) + ")"
    return _param(name, description, type="Int32", min=0, max=top, items=items)


def controller_table(robot: RobotDescription) -> list[Variable]:
    """The controller's variables for ``robot`` (its nominal model): clocked inputs ``q qd``
    and ``q_ref_in qd_ref_in qdd_ref_in``, clocked outputs ``V e q_ref qd_ref qdd_ref v``, the
    input clock ``sample`` and the parameters listed in the module docstring."""
    n = robot.n
    j_names = lambda fam: [f"{fam}{j + 1}" for j in range(n)]  # noqa: E731
    # V = sat(diag(R/(G Km)) (D^(q) v + h^(q, qd^))), v = qdd_ref + C(z) e, e = q_ref - q
    # (controller_model.c): every q and qd (velocity_source = 1), every q_ref_in and qdd_ref_in
    # (reference_source = 1), but not qd_ref_in (only reported as qd_ref)
    v_inputs = (*j_names("q"), *j_names("qd"), *j_names("q_ref_in"), *j_names("qdd_ref_in"))

    def clocked_in(fam: str, unit: str, desc: str) -> list[Variable]:
        return joint_family(
            fam,
            [0.0] * n,
            causality="input",
            variability="discrete",
            clocked=True,
            unit=unit,
            description=desc,
        )

    def clocked_out(fam: str, unit: str, desc: str, deps) -> list[Variable]:
        out = joint_family(
            fam,
            n,
            causality="output",
            variability="discrete",
            clocked=True,
            unit=unit,
            description=desc,
        )
        # in Initialization Mode the outputs hold 0 (model_initialize computes none; the first
        # tick is evaluated after it): they depend on no known
        return [replace(v, depends_on=tuple(deps(v.joint)), initial_depends_on=()) for v in out]

    t: list[Variable] = [time_variable()]
    t.append(
        Variable(
            "sample",
            type="Clock",
            causality="input",
            variability="discrete",
            interval_parameter="Ts",
            description="input clock: one controller tick per activation, period Ts",
        )
    )
    t += clocked_in("q", "rad", "sampled position of joint {j}")
    t += clocked_in("qd", "rad/s", "measured velocity of joint {j} (used when velocity_source = 1)")
    t += clocked_in("q_ref_in", "rad", "external reference position of joint {j}")
    t += clocked_in("qd_ref_in", "rad/s", "external reference velocity of joint {j}")
    t += clocked_in("qdd_ref_in", "rad/s2", "external reference acceleration of joint {j}")
    t += clocked_out(
        "V",
        "V",
        "motor voltage command of joint {j} (saturated at V_max; delayed if delay = 1)",
        lambda j: v_inputs,
    )
    t += clocked_out(
        "e",
        "rad",
        "tracking error q_ref - q of joint {j}",
        lambda j: (f"q{j + 1}", f"q_ref_in{j + 1}"),
    )
    t += clocked_out(
        "q_ref", "rad", "reference position of joint {j}", lambda j: (f"q_ref_in{j + 1}",)
    )
    t += clocked_out(
        "qd_ref", "rad/s", "reference velocity of joint {j}", lambda j: (f"qd_ref_in{j + 1}",)
    )
    t += clocked_out(
        "qdd_ref",
        "rad/s2",
        "reference acceleration of joint {j}",
        lambda j: (f"qdd_ref_in{j + 1}",),
    )
    t += clocked_out(
        "v",
        "rad/s2",
        "commanded acceleration v = qdd_ref + C(z) e of joint {j}, eq. (18), (27) (0 for PID)",
        lambda j: (f"q{j + 1}", f"q_ref_in{j + 1}", f"qdd_ref_in{j + 1}"),
    )
    t += [
        _param(
            "Ts",
            "sample period T_s of clock 'sample' (>= 1e-6 s, the FMI layer's lower bound)",
            min=TS_MIN,
            unit="s",
        ),
        _param(
            "Kp",
            "proportional gain of C(s) = Kd s + Kp, eq. (22)",
            min=0.0,
            variability="tunable",
            unit="1/s2",
        ),
        _param(
            "Kd",
            "derivative gain of C(s) (exact LQR value sqrt(2000))",
            min=0.0,
            variability="tunable",
            unit="1/s",
        ),
        _switch("method", len(METHODS) - 1, "discretization of C(s)"),
        _param(
            "prewarp_omega",
            "prewarping frequency of method 1 (0 < omega Ts < pi)",
            min=0.0,
            variability="tunable",
            unit="rad/s",
        ),
        _switch("delay", 1, "computation delay in samples (0 or 1, paper Step 3)"),
        _switch("law", 1, "control law: feedback linearization or independent-joint PID baseline"),
        _param(
            "pid_Kp",
            "PID baseline proportional gain [N.m/rad] (link side)",
            min=0.0,
            variability="tunable",
        ),
        _param(
            "pid_Ki",
            "PID baseline integral gain [N.m/(rad.s)] (link side)",
            min=0.0,
            variability="tunable",
        ),
        _param(
            "pid_Kd",
            "PID baseline derivative gain [N.m.s/rad] (link side)",
            min=0.0,
            variability="tunable",
            unit="N.m.s/rad",
        ),
        _switch(
            "velocity_source", 1, "velocity: backward difference of sampled q, or the qd input"
        ),
        _switch(
            "reference_source",
            1,
            "reference: internal quintic, or the inputs q_ref_in/qd_ref_in/qdd_ref_in",
        ),
    ]
    quintic = dict(causality="parameter", variability="tunable")
    q0 = [float(v) for v in robot.q_start]  # the description's start pose (0 for the PUMA 560)
    t += joint_family(
        "ref_start",
        q0,
        unit="rad",
        description="internal reference: start position of joint {j}",
        **quintic,
    )
    t += joint_family(
        "ref_goal",
        [v + 1.0 for v in q0],
        unit="rad",
        description="internal reference: goal position of joint {j}",
        **quintic,
    )
    t += joint_family(
        "ref_t0",
        [0.0] * n,
        unit="s",
        description="internal reference: start time of joint {j}'s move",
        **quintic,
    )
    t += joint_family(
        "ref_duration",
        [2.0] * n,
        min=0.0,
        unit="s",
        description="internal reference: duration of joint {j}'s move (> 0)",
        **quintic,
    )
    t += robot_parameters(robot)
    return check_table(t)
