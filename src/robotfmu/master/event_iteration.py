"""The bound of the event iteration both stepping engines apply: in Event Mode the master calls
fmi3UpdateDiscreteStates until the FMU no longer asks for an update (FMI 3.0, section 3.2.5:
``discreteStatesNeedUpdate``), at most :data:`MAX_UPDATE_CALLS` times per Event Mode. An FMU
that still asks after that never settles (a model error, e.g. an event condition that flips at
every update): the run stops with :func:`unsettled_error` instead of hanging (a native run would
not even see Ctrl-C).
"""

from __future__ import annotations

from .fmi_calls import Caller, Instance
from .graph import CoSimulationError

__all__ = ["MAX_UPDATE_CALLS", "unsettled_error"]

#: fmi3UpdateDiscreteStates calls per Event Mode at most (the project's FMUs need one)
MAX_UPDATE_CALLS = 1000


def unsettled_error(caller: Caller, inst: Instance) -> CoSimulationError:
    """The error for ``inst`` still asking for a discrete-state update after the bound."""
    return caller.fail(
        inst,
        "fmi3UpdateDiscreteStates",
        RuntimeError(
            f"the FMU still sets discreteStatesNeedUpdate after {MAX_UPDATE_CALLS} calls in "
            "this Event Mode: its discrete states never settle (a model error; the run is "
            "stopped rather than left to loop forever)"
        ),
    )
