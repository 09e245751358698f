"""Robustness studies on the FMUs, at scale: the same closed loop (plant FMU + controller FMU
through :mod:`robotfmu.master`) over a grid or a Monte-Carlo sample of what is uncertain, run
on Dask distributed. ``robotfmu study NAME | PATH.toml``.

- :mod:`~robotfmu.study.spec`: the spec (TOML or a dict), validated before any run;
- :mod:`~robotfmu.study.factors`: what can vary, and lists / ranges / distributions;
- :mod:`~robotfmu.study.runs`: run index -> factor values (reproducible draws);
- :mod:`~robotfmu.study.scenario`: factor values -> plant, nominal model, FMU start values;
- :mod:`~robotfmu.study.metrics`: a run's row from its recorded ticks;
- :mod:`~robotfmu.study.worker`: the FMUs on the workers, the batch task;
- :mod:`~robotfmu.study.runner`: the client: cluster, batches, progress, resume;
- :mod:`~robotfmu.study.tasks`: task sizes, the task loop (lost tasks resubmitted, a task that
  kills workers split into single runs) the grid and the margin search share, quiet cancel/close;
- :mod:`~robotfmu.study.table`: ``runs.csv`` and the output folder;
- :mod:`~robotfmu.study.figures`, :mod:`~robotfmu.study.summary`: figures and summary.md;
- :mod:`~robotfmu.study.margin` (``[margin]`` and its statistics),
  :mod:`~robotfmu.study.margin_run` (the search on Dask, ``margin.csv``),
  :mod:`~robotfmu.study.margin_report` (its summary section and figure): the margin search;
- :mod:`~robotfmu.study.cli`: ``robotfmu study``.
"""

from robotfmu._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use: the runner needs Dask)
_EXPORTS = {
    **dict.fromkeys(
        ("StudyError", "StudySpec", "list_studies", "load_study", "study_from_dict"), ".spec"
    ),
    "run_study": ".runner",
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
