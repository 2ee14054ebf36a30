"""What `make tune` flies: the same procedure, flights and budget for both controllers.

What is searched is declared with the laws: every parameter of kind ``gain``
is tuned over the interval and scale declared beside it (models/fpid_tde.py,
fntsm_tde.py, pid.py); limits (tilt, thrust share, velocity and acceleration
clamps) are not. The PID's body-rate limits are gains, as in PX4, where they
are tuned with the rate gains. The tuning flights are not the reported experiments.
"""
from __future__ import annotations

# nominal vehicle: steps, circles up to 64 deg of tilt, a shutdown; off nominal (the truth plant only:
# the controllers keep their nominal model): light with slow motors, heavy, a payload step; and the
# regime of the spiral's end on another path (over 70 deg of tilt), where the yaw weight is chosen
TUNING_FLIGHTS = ("tune_steps", "tune_circle", "tune_fast_circle", "tune_drop",
                  "tune_light_slow", "tune_heavy", "tune_payload", "tune_steep_circle")
BUDGET_EVALS = 1920         # evaluations per controller (population 24 x 80 generations)
POPULATION = 24
# the mass range the tuning flights span: the TDE gains keep the theory's bound over it
MASS_RANGE = (0.7, 1.3)
