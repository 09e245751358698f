"""The paper's experiments on the FMUs (co-simulation master) with sampled.py as cross-check.

- :mod:`~robotfmu.experiments.paper`: analog design (Figs. 3-5), digital runs at T_s = 0.01
  (Figs. 7-11) for Tustin, prewarp, the project default and Tustin with Kb = 0;
- :mod:`~robotfmu.experiments.sweeps`: back-EMF sweep, T_s sweep, PID baseline at rising speeds;
- :mod:`~robotfmu.experiments.design_figures`: Figs. 6 and 13 from the design toolkit;
- :mod:`~robotfmu.experiments.engine`: FMU co-simulation or sampled.py, same result type;
- :mod:`~robotfmu.experiments.results`: tables (Markdown + CSV) and figure helpers;
- :mod:`~robotfmu.experiments.runner`: ``robotfmu run``; :mod:`~robotfmu.experiments.cli`.
"""

from robotfmu._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use)
_EXPORTS = {
    **dict.fromkeys(
        ("ExperimentOutput", "ResultRow", "write_results_table"), "robotfmu.experiments.results"
    ),
    "run_all": "robotfmu.experiments.runner",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
