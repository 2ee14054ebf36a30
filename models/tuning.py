"""What `make tune` flies: the same procedure, flights and budget for both controllers.

What is searched is declared with the laws: every parameter of kind ``gain``
is tuned over the interval and scale declared beside it (models/fpid_tde.py,
fntsm_tde.py, pid.py); limits (tilt, thrust share, velocity and acceleration
clamps) are not. The PID's body-rate limits are gains, as in PX4, where they
are tuned with the rate gains. The tuning flights are not the reported experiments.
"""
from __future__ import annotations

TUNING_FLIGHTS = ("tune_steps", "tune_circle", "tune_fast_circle", "tune_drop")
BUDGET_EVALS = 960          # evaluations per controller (population 24 x 40 generations)
POPULATION = 24
