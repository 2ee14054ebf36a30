"""Law variants: the design-page refinements (section 4a) as switches.

``refined`` is the default (every switch at its block default). ``literal``
runs the laws as the paper prints them (with the sign and gravity fixes of
sections 3-4 that are corrections, not refinements). Keys are qualified
``block.param``; switches by name. A variant's switches are fixed when the
model is compiled or generated; its gain values are ordinary parameters.
"""
from __future__ import annotations

VARIANTS: dict[str, dict[str, float | str]] = {
    "refined": {},
    # the refined laws with the Euler body-rate attitude loop they had before the quaternion form
    "euler_attitude": {"fntsm_tde.att_form": "body_rates"},
    "literal": {
        "fpid_tde.mem_mode": "requested",      # memory: the requested force, not thrust along the measured axis
        "fpid_tde.lag_model": "off",           # no motor-lag model in the memory
        "fpid_tde.acc_source": "differenced",  # acceleration from differenced velocity, not the accelerometer
        "fpid_tde.tau_tde_p": 0.0,             # estimate not low-passed
        "fpid_tde.Ie_max": 1000.0,             # surface integral not clamped
        "fpid_tde.ks_xy": 0.0, "fpid_tde.ks_z": 0.0,  # reaching law of Eqs. 11, 15, 16 (no linear term)
        "fpid_tde.attitude_map": "literal",    # small-angle set-point mapping, Eq. 19 corrected
        "fpid_tde.sp_rate": "zero",            # no set-point rates
        "fpid_tde.m_bar_mode": "fixed",        # the TDE gain as a constant
        "fntsm_tde.att_form": "euler_axis",    # per-axis Euler TDE (Eq. 27 with W = I)
        "fntsm_tde.lag_model": "off",
        "fntsm_tde.tau_tde_a": 0.0,
        "fntsm_tde.mixer": "clip",             # plain clipping
    },
}

VARIANT_DOCS = {
    "refined": "section 4a refinements on, quaternion attitude loop (default)",
    "euler_attitude": "refined, with the Euler body-rate attitude loop (section 4a) instead of the quaternion one",
    "literal": "paper-literal laws: every section 4a refinement off",
}
