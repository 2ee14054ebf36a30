"""The paper's reported figures (design page section 7), to print beside ours.

Each row: (our scenario, the paper's experiment, metric key, unit, PID, proposed).
A figure is a number, a short text where the paper gives only words, or None.
"""
from __future__ import annotations

# the laws the two figures of a row are of (in that order), and what the table calls them
PAPER_LAWS = {"pid": "PID", "tde": "proposed"}

RMSE_POS = (("rmse_x", "m"), ("rmse_y", "m"), ("rmse_z", "m"))
RMSE_ATT = (("rmse_roll", "deg"), ("rmse_pitch", "deg"), ("rmse_yaw", "deg"))

ROWS = [
    ("hover_gusts", "HIL hover with gusts (4.1.1)", "rmse_x", "m", 0.1431, 0.0463),
    ("hover_gusts", "HIL hover with gusts (4.1.1)", "rmse_y", "m", 0.1128, 0.0493),
    ("hover_gusts", "HIL hover with gusts (4.1.1)", "rmse_z", "m", 6.5109, 6.5107),
    ("hover_gusts", "flight hover (4.2.1)", "rmse_x", "m", 0.1462, 0.0534),
    ("hover_gusts", "flight hover (4.2.1)", "rmse_y", "m", 0.0965, 0.0561),
    ("hover_gusts", "flight hover (4.2.1)", "rmse_z", "m", 0.2228, 0.0772),
    ("crash_recovery", "HIL crash recovery (4.1.2)", "peak_down_speed", "m/s", 5.33, 5.33),
    ("crash_recovery", "HIL crash recovery (4.1.2)", "descent", "m", 2.14, 2.09),
    ("crash_recovery", "HIL crash recovery (4.1.2)", "excursion_x", "m", 0.183, 0.155),
    ("crash_recovery", "HIL crash recovery (4.1.2)", "excursion_y", "m", 0.225, 0.113),
    ("crash_recovery", "HIL crash recovery (4.1.2)", "recovery_s", "s", 4.0, 1.6),
    ("motor_off_sweep", "flight crash, 0.5 s off from 5 m (4.2.2)", "overshoot@0.5", "m", 2.0, "barely"),
    ("motor_off_sweep", "flight crash, off-time sweep (4.2.2)", "longest_recovered_off_s", "s",
     "0.5 (fails at 0.75)", "0.75 (fails at 1.0)"),
] + [("spiral", "HIL spiral maneuver (4.1.3)", k, u, p, q) for (k, u), p, q in zip(
    RMSE_ATT + RMSE_POS, (13.3329, 14.2063, 22.9684, 0.6517, 0.8959, 0.2458),
    (4.2964, 3.7032, 13.9116, 0.3278, 0.2932, 0.1375))] + [
    ("spiral", "HIL spiral maneuver (4.1.3)", "peak_speed", "m/s", None, 25.87),
    # ours only: the tilt of the thrust axis against the set-point's (yaw does not enter)
    ("spiral", "HIL spiral maneuver (4.1.3)", "rmse_thrust_axis", "deg", None, None),
    ("hover_gusts", "HIL hover with gusts (4.1.1)", "rmse_thrust_axis", "deg", None, None),
] + [("spiral", "flight spiral (4.2.3)", k, u, p, q) for (k, u), p, q in zip(
    RMSE_ATT + RMSE_POS, (10.4032, 9.8000, 19.9750, 1.0539, 0.7705, 0.2263),
    (4.9413, 6.8863, 13.2600, 0.8319, 0.4035, 0.1375))] + [
    ("spiral", "flight spiral (4.2.3)", "peak_speed_x", "m/s", 13.04, 25.45),
    ("spiral", "flight spiral (4.2.3)", "peak_speed_y", "m/s", 13.2, 25.53),
    ("spiral", "flight spiral (4.2.3)", "peak_acc_x", "m/s^2", 9.7, 15.89),
    ("spiral", "flight spiral (4.2.3)", "peak_acc_y", "m/s^2", 9.29, 14.95),
    ("spiral", "flight spiral (4.2.3)", "peak_roll", "deg", "about 40", 71.0),
    ("spiral", "flight spiral (4.2.3)", "track_loss_s", "s", "about 40", "none"),
]

# For these a larger value is better; for all others smaller is better.
HIGHER_IS_BETTER = {"longest_recovered_off_s", "peak_speed", "peak_speed_x", "peak_speed_y", "peak_acc_x",
                    "peak_acc_y", "peak_roll", "track_loss_s"}
# Figures that describe the flight rather than rank the controllers.
NOT_RANKED = {"peak_down_speed", "peak_speed", "peak_speed_x", "peak_speed_y", "peak_acc_x", "peak_acc_y",
              "peak_roll"}
