"""Design toolkit: the paper's controller design (sections IV-VI) on python-control and scipy.

- :mod:`~robotfmu.design.lqr`: LQR gains of the decoupled double integrator (eq. 20-22);
- :mod:`~robotfmu.design.bandwidth`: closed-loop bandwidth of the PD loop (Fig. 6);
- :mod:`~robotfmu.design.sampling_rule`: the sampling-rate rule (eq. 11-12, 23-24);
- :mod:`~robotfmu.design.discretize`: C(s) = Kd s + Kp -> C(z) (eq. 25-26), four methods;
- :mod:`~robotfmu.design.jury`: the Jury stability test (eq. 31-32);
- :mod:`~robotfmu.design.discrete_loops`: idealized (eq. 28-32) and implemented sampled-data loops;
- :mod:`~robotfmu.design.report`, :mod:`~robotfmu.design.plots`, :mod:`~robotfmu.design.cli`:
  the ``robotfmu design`` report and figures.

The names below are imported on first use: importing one submodule (the FMU builder uses
:mod:`~robotfmu.design.discretize`) does not import python-control for all of them.
"""

from robotfmu._lazy import lazy_exports

#: public name -> the submodule that defines it
_EXPORTS = {
    **dict.fromkeys(("closed_loop_bandwidth", "pd_closed_loop"), ".bandwidth"),
    **dict.fromkeys(
        (
            "CancellationWarning",
            "idealized_loop",
            "implemented_loop_matrix",
            "implemented_loop_poles",
            "implemented_loop_system",
            "joint_inertia_samples",
            "sampled_data_check",
            "zoh_damped_plant",
            "zoh_double_integrator",
        ),
        ".discrete_loops",
    ),
    **dict.fromkeys(
        ("METHODS", "DiscretePD", "discretize_pd", "pd_coefficients", "pd_difference_equation"),
        ".discretize",
    ),
    **dict.fromkeys(("JuryResult", "jury_test", "verdict_from_poles"), ".jury"),
    **dict.fromkeys(("lqr_double_integrator", "lqr_gain", "paper_weights_check"), ".lqr"),
    **dict.fromkeys(("DesignReport", "design_report", "format_report"), ".report"),
    **dict.fromkeys(("sampling_period_range", "sampling_ratio"), ".sampling_rule"),
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
