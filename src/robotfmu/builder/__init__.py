"""The FMU builder: variable tables -> modelDescription.xml (FMI 2.0 and 3.0) + generated C
header -> gcc -> .fmu files in ``dist/``. Entry points: :func:`build_fmus`, ``robotfmu build``,
``build_fmu.py``."""

from .compile import BuildError, build_fmu, build_fmus, fmu_filename, known_specs
from .kinds import KINDS, FmuKind
from .variables import Variable, joint_family

__all__ = [
    "BuildError",
    "FmuKind",
    "KINDS",
    "Variable",
    "build_fmu",
    "build_fmus",
    "fmu_filename",
    "joint_family",
    "known_specs",
]
