"""robotfmu: digital feedback-linearization control of an electrically driven robot arm,
delivered as FMI 2.0 / 3.0 Co-Simulation FMUs (plant and clocked controller)."""

from robotfmu._lazy import lazy_exports

__version__ = "0.1.0"
#: public name -> the module that defines it (imported on first use: ``import robotfmu.cli``
#: and ``robotfmu --help`` need no numpy)
_EXPORTS = dict.fromkeys(
    ("RobotDescription", "RobotDescriptionError", "list_robots", "load_robot"), ".description"
)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = [*sorted(_EXPORTS), "__version__"]
