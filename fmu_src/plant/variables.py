"""The plant FMU's variable table: the PUMA 560 (any serial revolute chain) with its DC motors,
eq. (1), (2), (13)-(15) of the seed paper."""

from __future__ import annotations

from dataclasses import replace

from robotfmu.builder.robot_params import robot_parameters
from robotfmu.builder.variables import Variable, check_table, joint_family, time_variable
from robotfmu.description import RobotDescription

__all__ = ["plant_table", "MAX_STEPS_DEFAULT"]

#: default cap on the integrator steps of one doStep (parameter ``max_steps``): about 0.1 s of
#: work for the PUMA 560 at the most (bench/hardening_limits.py), a doStep of up to 100 s at the
#: default h_max = 0.01 s; a 0.01 s step takes 1-20 steps
MAX_STEPS_DEFAULT = 10_000


def plant_table(robot: RobotDescription) -> list[Variable]:
    """Inputs ``V{j}``, outputs ``q qd i tau q_enc``, parameters ``q_start qd_start enc_counts
    rtol atol h_max max_steps`` and every robot-description parameter."""
    n = robot.n
    q0 = robot.q_start  # the description's start pose (zero for the PUMA 560)
    inputs = tuple(f"V{j + 1}" for j in range(n))
    params = robot_parameters(robot)
    # what each output reads (plant_model.c, compute_outputs): q, qd from the state; i{j} =
    # (clip(V{j}, V_max{j}) - Kb{j} G{j} qd{j}) / R{j}; tau{j} from q'' = D^-1 (u - h), i.e. every
    # V and every robot parameter (atol sets the Coulomb stick band); q_enc{j} from q{j}, G{j},
    # enc_counts. At initialization the state is (q_start, qd_start).
    everything = (
        *inputs,
        *(f"{fam}{j + 1}" for fam in ("q_start", "qd_start") for j in range(n)),
        *(v.name for v in params),
        "atol",
    )
    t: list[Variable] = [time_variable()]
    t += joint_family(
        "V",
        [0.0] * n,
        causality="input",
        variability="continuous",
        unit="V",
        description="motor voltage command of joint {j} (held over a step; limited to V_max)",
    )

    def outputs(fam: str, unit: str, desc: str, deps, initial) -> list[Variable]:
        out = joint_family(fam, n, causality="output", unit=unit, description=desc)
        return [
            replace(v, depends_on=tuple(deps(v.joint)), initial_depends_on=tuple(initial(v.joint)))
            for v in out
        ]

    t += outputs("q", "rad", "joint {j} position", lambda j: (), lambda j: (f"q_start{j + 1}",))
    t += outputs("qd", "rad/s", "joint {j} velocity", lambda j: (), lambda j: (f"qd_start{j + 1}",))
    t += outputs(
        "i",
        "A",
        "motor current of joint {j}, eq. (1)",
        lambda j: (f"V{j + 1}",),
        lambda j: (
            f"V{j + 1}",
            f"qd_start{j + 1}",
            *(f"{p}{j + 1}" for p in ("G", "Kb", "R", "V_max")),
        ),
    )
    t += outputs(
        "tau",
        "N.m",
        "load torque at joint {j} (link side), eq. (2)",
        lambda j: inputs,
        lambda j: everything,
    )
    t += outputs(
        "q_enc",
        "rad",
        "joint {j} position quantized by the motor encoder",
        lambda j: (),
        lambda j: (f"q_start{j + 1}", f"G{j + 1}", "enc_counts"),
    )
    t += joint_family(
        "q_start",
        [float(v) for v in q0],
        causality="parameter",
        variability="fixed",
        unit="rad",
        description="initial position of joint {j} (default: the description's start pose)",
    )
    t += joint_family(
        "qd_start",
        [0.0] * n,
        causality="parameter",
        variability="fixed",
        unit="rad/s",
        description="initial velocity of joint {j}",
    )
    t += [
        Variable(
            "enc_counts",
            type="Int32",
            causality="parameter",
            variability="fixed",
            start=0,
            min=0,
            description="encoder counts per motor revolution (0 = ideal, q_enc = q)",
        ),
        Variable(
            "rtol",
            causality="parameter",
            variability="tunable",
            start=1e-8,
            min=1e-14,
            max=0.1,
            description="relative tolerance of the Dormand-Prince 5(4) integrator",
        ),
        Variable(
            "atol",
            causality="parameter",
            variability="tunable",
            start=1e-10,
            min=1e-20,
            max=1.0,
            description="absolute tolerance of the integrator [rad, rad/s]",
        ),
        Variable(
            "h_max",
            causality="parameter",
            variability="tunable",
            start=0.01,
            min=1e-6,
            max=10.0,
            unit="s",
            description="maximum internal step of the integrator",
        ),
        Variable(
            "max_steps",
            type="Int32",
            causality="parameter",
            variability="tunable",
            start=MAX_STEPS_DEFAULT,
            min=1,
            max=100_000_000,
            description="most integrator steps (accepted and rejected) in one doStep: a step "
            "that needs more (at least h / h_max) is an error",
        ),
    ]
    t += params
    return check_table(t)
