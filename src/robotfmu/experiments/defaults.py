"""The defaults of ``robotfmu run`` that its parser and its runner share (no imports: the
parser stays light)."""

#: seconds of each co-simulated run `robotfmu run` checks against sampled.py's DOP853 (its
#: cost grows with the horizon: 1 s of the five runs is as much work as the sweeps)
CHECK_HORIZON_S = 0.25
