"""The FMU builder: variable tables -> modelDescription.xml (FMI 2.0 and 3.0) + generated C
header -> gcc -> .fmu files in ``dist/``. Entry points: :func:`build_fmus`, ``robotfmu build``,
``build_fmu.py``."""

from robotfmu._lazy import lazy_exports

#: public name -> the module that defines it (imported on first use)
_EXPORTS = {
    **dict.fromkeys(
        ("BuildError", "build_fmu", "build_fmus", "fmu_filename", "known_specs"), ".compile"
    ),
    **dict.fromkeys(("KINDS", "FmuKind"), ".kinds"),
    **dict.fromkeys(("Variable", "joint_family"), ".variables"),
}
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
