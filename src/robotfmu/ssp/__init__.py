"""SSP 1.0 export: the plant + controller system as a System Structure and Parameterization
archive (``.ssp``) that system-level tools load (fmpy.ssp, ecos, libcosim, ...).

Archive layout::

    SystemStructure.ssd             the system: components, connectors, connections,
                                    DefaultExperiment (start, stop, communication step)
    resources/<fmu files>           the FMUs, referenced by the components' ``source``
    resources/<component>.ssv       one SystemStructureParameterValues file per component,
                                    bound by the component's ParameterBinding

What the importers honour (read from their sources, then run):

- ``fmpy.ssp.simulate_ssp`` (fmpy 0.3.32): FMI 1.0/2.0 Co-Simulation only; ignores the
  DefaultExperiment and the ParameterBindings -- pass ``stop_time``, ``step_size`` and
  ``parameter_set`` yourself (:func:`read_experiment`, :func:`fmpy_parameter_set`);
  every *input* connector must be connected; its Boolean parameters are set with
  ``value != 0.0`` on the XML string, i.e. always True (:func:`fmpy_parameter_set` converts).
- ecos (``ecospy`` 0.7.2): FMI 1.0/2.0/3.0 Co-Simulation (FMI 3 instantiated without event
  mode); reads the XML with the literal prefixes ``ssd:``/``ssc:``/``ssv:``; component-level
  ParameterBindings only, grouped by the ParameterSet's ``name`` and applied when
  ``EcosSimulation.init(parameter_set=<name>)`` asks for it; the step size is an argument of
  ``EcosSimulation``, the DefaultExperiment is not used by its Python API.
- libcosim reads the step from the DefaultExperiment annotation ``com.opensimulationplatform``
  (``osp:FixedStepAlgorithm baseStepSize``), which is where this writer puts it.

Entry points: :func:`write_ssp` (generic), :func:`export_ssp` (plant + controller),
:func:`read_experiment`, :func:`fmpy_parameter_set`, :func:`validate_ssp`; CLI
``robotfmu export-ssp`` (:func:`add_parser`).
"""

from robotfmu._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use)
_EXPORTS = {
    "robot_connections": "robotfmu.closed_loop",
    **dict.fromkeys(
        ("NS", "PARAMETER_SET_NAME", "Component", "Experiment", "write_ssp"), ".archive"
    ),
    **dict.fromkeys(("add_parser", "run"), ".cli"),
    "export_ssp": ".export",
    **dict.fromkeys(("fmpy_parameter_set", "read_experiment", "validate_ssp"), ".read"),
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
