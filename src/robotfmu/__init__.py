"""robotfmu: digital feedback-linearization control of an electrically driven robot arm,
delivered as FMI 2.0 / 3.0 Co-Simulation FMUs (plant and clocked controller)."""

from robotfmu.description import RobotDescription, RobotDescriptionError, list_robots, load_robot

__version__ = "0.1.0"
__all__ = ["RobotDescription", "RobotDescriptionError", "list_robots", "load_robot", "__version__"]
