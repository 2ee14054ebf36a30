"""What `make tune` searches: the same procedure and budget for both controllers.

Each controller's tuned gains with their search interval and scale. Limits
that define the vehicle's envelope (tilt, thrust share, rate and velocity
limits) are not tuned: both controllers keep the values in their gains files.
The tuning flights are not the reported experiments.
"""
from __future__ import annotations

TUNING_FLIGHTS = ("tune_steps", "tune_circle", "tune_fast_circle", "tune_drop")
BUDGET_EVALS = 960          # evaluations per controller (population 24 x 40 generations)
POPULATION = 24

# name: (low, high, "log" | "lin")
SPACE = {
    "tde": {
        "KP_xy": (0.5, 20.0, "log"), "KP_z": (0.5, 20.0, "log"),
        "KI_xy": (0.2, 80.0, "log"), "KI_z": (0.2, 80.0, "log"),
        "ks_xy": (0.05, 20.0, "log"), "ks_z": (0.05, 20.0, "log"),
        "beta_p_xy": (0.01, 10.0, "log"), "beta_p_z": (0.01, 10.0, "log"),
        "rho_p": (0.3, 0.95, "lin"),
        "m_bar": (0.3, 1.1, "lin"),
        "tau_tde_p": (0.002, 0.2, "log"),
        "Ie_max": (0.1, 5.0, "log"),
        "tau_sp": (0.005, 0.5, "log"),
        "beta_a_rp": (0.01, 1.0, "log"), "beta_a_y": (0.01, 1.0, "log"),
        "gamma_a": (1.1, 1.9, "lin"),
        "k1_rp": (5.0, 2000.0, "log"), "k1_y": (1.0, 500.0, "log"),
        "k2_rp": (1.0, 1000.0, "log"), "k2_y": (0.5, 300.0, "log"),
        "rho_a": (0.3, 0.95, "lin"),
        "J_bar_rp": (0.002, 0.008, "lin"), "J_bar_y": (0.004, 0.015, "lin"),
        "tau_tde_a": (0.0005, 0.3, "log"),
        "That_max": (0.02, 1.0, "log"),
    },
    "pid": {
        "Kp_pos_xy": (0.2, 5.0, "log"), "Kp_pos_z": (0.2, 5.0, "log"),
        "Kp_vel_xy": (0.5, 15.0, "log"), "Ki_vel_xy": (0.05, 20.0, "log"), "Kd_vel_xy": (0.01, 1.5, "log"),
        "Kp_vel_z": (0.5, 20.0, "log"), "Ki_vel_z": (0.05, 20.0, "log"), "Kd_vel_z": (0.005, 1.5, "log"),
        "int_max": (0.5, 10.0, "log"),
        "tau_d": (0.002, 0.2, "log"),
        "tau_sp": (0.005, 0.5, "log"),
        "K_att_rp": (1.0, 20.0, "log"), "K_att_y": (0.5, 10.0, "log"),
        "Kp_rate_rp": (5.0, 150.0, "log"), "Ki_rate_rp": (1.0, 300.0, "log"), "Kd_rate_rp": (0.05, 3.0, "log"),
        "Kp_rate_y": (1.0, 60.0, "log"), "Ki_rate_y": (0.2, 60.0, "log"), "Kd_rate_y": (0.005, 1.0, "log"),
        "rate_int_max": (5.0, 300.0, "log"),
        "tau_rate_d": (0.0005, 0.05, "log"),
        "rate_max_rp": (1.0, 15.0, "log"), "rate_max_y": (0.5, 8.0, "log"),
    },
}
