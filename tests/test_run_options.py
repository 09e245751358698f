"""RunOptions: a run's keyword arguments, checked once when built (robotfmu.master.options)."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from robotfmu.master import ConfigurationError
from robotfmu.master.options import ENGINES, RunOptions
from robotfmu.master.session import ENGINES as SESSION_ENGINES


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"record_every": 0}, "record_every must be >= 1, not 0"),
        ({"record_every": True}, "record_every = True: must be an integer >= 1"),
        ({"record_every": 2.0}, "record_every = 2.0: must be an integer >= 1"),
        ({"record": "plant.q1"}, "record = 'plant.q1' must be a list of 'instance.variable'"),
        ({"engine": "c"}, "engine = 'c': must be one of 'auto', 'native', 'python'"),
        ({"exchange": "gauss"}, "exchange = 'gauss': must be one of 'same-step', 'jacobi'"),
        ({"initial_exchange": 0}, "initial_exchange = 0: must be True or False"),
        ({"initial_exchange": False}, "initial_exchange=False applies to exchange='jacobi'"),
    ],
)
def test_bad_option_refused_when_built(kwargs, message):
    with pytest.raises(ConfigurationError, match=re.escape(message)):
        RunOptions(**kwargs)


def test_options_normalised_frozen_and_native_checks():
    opts = RunOptions(record_every=np.int64(3), exchange="jacobi", initial_exchange=False)
    assert type(opts.record_every) is int and opts.record_every == 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.engine = "python"  # type: ignore[misc]
    assert SESSION_ENGINES is ENGINES == ("auto", "native", "python")
    RunOptions(engine="python", step_callback=print).check_native(True)  # not native: no check
    with pytest.raises(ConfigurationError, match="step_callback needs engine='python'"):
        RunOptions(engine="native", step_callback=print).check_native(None)
    with pytest.raises(ConfigurationError, match="fmi_call_logger needs engine='python'"):
        RunOptions(engine="native").check_native(True)  # the session's logger counts too
