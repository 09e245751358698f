"""Variable table of the swapped-controller test model (tests/fmu_models/pd_joint/pd_model.c):
an independent-joint PD regulator with the controller FMU's variable names (inputs ``q{j}``
``qd{j}``, outputs ``V{j}`` ``e{j}``, input clock ``sample`` of period ``Ts``), so
the co-simulation master wires it to the plant by name exactly like the project's controller.

Law at each tick, per joint: e = q_goal - q, V = clip(k_v (Kp e - Kd qd), -V_max, V_max) with
k_v = R / (G Km) [V/(N.m)] from the robot description (link-side torque to motor voltage).
No model of the arm, no reference trajectory, no state: genuinely another controller.
"""

from __future__ import annotations

from pathlib import Path

from robotfmu.builder.kinds import FmuKind
from robotfmu.builder.variables import Variable, check_table, joint_family, time_variable

HERE = Path(__file__).resolve().parent


def pd_table(robot) -> list[Variable]:
    n = robot.n
    j = range(1, n + 1)

    def clocked_in(fam: str, unit: str) -> list[Variable]:
        return joint_family(
            fam,
            [0.0] * n,
            causality="input",
            variability="discrete",
            clocked=True,
            unit=unit,
            description=f"sampled {fam} of joint {{j}}",
        )

    def clocked_out(fam: str, unit: str, deps) -> list[Variable]:
        return [
            Variable(
                f"{fam}{k}",
                causality="output",
                variability="discrete",
                clocked=True,
                unit=unit,
                family=fam,
                joint=k - 1,
                depends_on=tuple(deps(k)),
                description=f"{fam} of joint {k}",
            )
            for k in j
        ]

    table = [
        time_variable(),
        Variable(
            "sample",
            type="Clock",
            causality="input",
            variability="discrete",
            interval_parameter="Ts",
            description="input clock: one PD evaluation per tick",
        ),
        *clocked_in("q", "rad"),
        *clocked_in("qd", "rad/s"),
        *clocked_out("V", "V", lambda k: (f"q{k}", f"qd{k}")),
        *clocked_out("e", "rad", lambda k: (f"q{k}",)),
        Variable(
            "ticks",
            causality="output",
            variability="discrete",
            depends_on=(),
            description="number of committed ticks",
        ),
        Variable(
            "Ts",
            causality="parameter",
            variability="fixed",
            start=0.01,
            min=1e-6,
            unit="s",
            description="sample period of clock 'sample'",
        ),
        Variable(
            "Kp",
            causality="parameter",
            variability="fixed",
            start=300.0,
            min=0.0,
            description="proportional gain [N.m/rad] (link side)",
        ),
        Variable(
            "Kd",
            causality="parameter",
            variability="fixed",
            start=10.0,
            min=0.0,
            unit="N.m.s/rad",
            description="derivative gain on the measured velocity (link side)",
        ),
        *joint_family(
            "q_goal",
            [0.0] * n,
            causality="parameter",
            variability="fixed",
            unit="rad",
            description="set point of joint {j}",
        ),
        *joint_family(
            "volt_per_torque",
            [float(x) for x in 1.0 / robot.input_gain],
            causality="parameter",
            variability="fixed",
            description="R / (G Km) of joint {j} [V/(N.m)]",
        ),
        *joint_family(
            "V_max",
            [float(x) for x in robot.voltage_limit],
            causality="parameter",
            variability="fixed",
            min=0.0,
            unit="V",
            description="voltage limit of joint {j}",
        ),
    ]
    return check_table(table)


SPEC = FmuKind(
    kind="pd_joint",
    model_dir=HERE,
    table=pd_table,
    shared_dirs=("fmi",),
    description="independent-joint PD regulator (swapped-controller test model)",
    step_size=0.01,
    stop_time=1.0,
)
