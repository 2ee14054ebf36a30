"""What `make tune` flies: the same procedure, flights and budget for both controllers.

What is searched is declared with the laws: every parameter of kind ``gain``
is tuned over the interval and scale declared beside it (models/fpid_tde.py,
fntsm_tde.py, pid.py); limits (tilt, thrust share, velocity and acceleration
clamps) are not. The PID's body-rate limits are gains, as in PX4, where they
are tuned with the rate gains. The tuning flights are not the reported experiments.
"""
from __future__ import annotations

# nominal vehicle: steps, circles up to 64 deg of tilt, a shutdown, and the regime of the spiral's end on
# another path (over 70 deg of tilt), where the yaw weight is chosen
TUNING_FLIGHTS = ("tune_steps", "tune_circle", "tune_fast_circle", "tune_drop", "tune_steep_circle")
# off nominal: vehicles drawn from the ranges of the service campaign (models/campaigns/service.toml: mass,
# inertia, motor lag and thrust, a weak motor, drag, yaw-torque ratio, ground effect), each flying one of
# these maneuvers with the controllers at their nominal model. The draws come from SERVICE_SEED, which no
# reported campaign uses (default 20261216, service 20261222), and the flights' noise from the tuning
# scenarios' own seeds; a vehicle that cannot fly its maneuver (mbd/sim/feasibility.py) is passed over.
SERVICE_CAMPAIGN = "service"
SERVICE_SEED = 20261231
SERVICE_FLIGHTS = (("tune_steps", 2), ("tune_fast_circle", 2), ("tune_steep_circle", 1), ("tune_drop", 1),
                   ("tune_long_drop", 1), ("tune_payload", 1))
BUDGET_EVALS = 1920         # evaluations per controller (population 24 x 80 generations)
POPULATION = 24
