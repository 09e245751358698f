"""Design toolkit: the paper's controller design (sections IV-VI) on python-control and scipy.

- :mod:`~robotfmu.design.lqr`: LQR gains of the decoupled double integrator (eq. 20-22);
- :mod:`~robotfmu.design.bandwidth`: closed-loop bandwidth of the PD loop (Fig. 6);
- :mod:`~robotfmu.design.sampling_rule`: the sampling-rate rule (eq. 11-12, 23-24);
- :mod:`~robotfmu.design.discretize`: C(s) = Kd s + Kp -> C(z) (eq. 25-26), four methods;
- :mod:`~robotfmu.design.jury`: the Jury stability test (eq. 31-32);
- :mod:`~robotfmu.design.discrete_loops`: idealized (eq. 28-32) and implemented sampled-data loops;
- :mod:`~robotfmu.design.report`, :mod:`~robotfmu.design.plots`, :mod:`~robotfmu.design.cli`:
  the ``robotfmu design`` report and figures.
"""

from robotfmu.design.bandwidth import closed_loop_bandwidth, pd_closed_loop
from robotfmu.design.discrete_loops import (
    CancellationWarning,
    idealized_loop,
    implemented_loop_matrix,
    implemented_loop_poles,
    implemented_loop_system,
    joint_inertia_samples,
    sampled_data_check,
    zoh_damped_plant,
    zoh_double_integrator,
)
from robotfmu.design.discretize import (
    METHODS,
    DiscretePD,
    discretize_pd,
    pd_coefficients,
    pd_difference_equation,
)
from robotfmu.design.jury import JuryResult, jury_test, verdict_from_poles
from robotfmu.design.lqr import lqr_double_integrator, lqr_gain, paper_weights_check
from robotfmu.design.report import DesignReport, design_report, format_report
from robotfmu.design.sampling_rule import sampling_period_range, sampling_ratio

__all__ = [
    "METHODS",
    "CancellationWarning",
    "DesignReport",
    "DiscretePD",
    "JuryResult",
    "closed_loop_bandwidth",
    "design_report",
    "discretize_pd",
    "format_report",
    "idealized_loop",
    "implemented_loop_matrix",
    "implemented_loop_poles",
    "implemented_loop_system",
    "joint_inertia_samples",
    "jury_test",
    "lqr_double_integrator",
    "lqr_gain",
    "paper_weights_check",
    "pd_closed_loop",
    "pd_coefficients",
    "pd_difference_equation",
    "sampled_data_check",
    "sampling_period_range",
    "sampling_ratio",
    "verdict_from_poles",
    "zoh_damped_plant",
    "zoh_double_integrator",
]
