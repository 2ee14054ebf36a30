"""Law variants: the design-page refinements (section 4a) as switches.

``refined`` is the default (every switch at its block default). ``literal``
runs the laws as the paper prints them (with the sign and gravity fixes of
sections 3-4 that are corrections, not refinements). Values override block
parameters by name and apply to the blocks named.
"""
from __future__ import annotations

VARIANTS: dict[str, dict[str, dict[str, float]]] = {
    "refined": {},
    "literal": {
        "fpid_tde": {
            "mem_mode": 0,        # memory: the requested force, not thrust along the measured axis
            "lag_model": 0,       # no motor-lag model in the memory
            "acc_source": 0,      # acceleration from differenced velocity, not the accelerometer
            "tau_tde_p": 0.0,     # estimate not low-passed
            "Ie_max": 1000.0,     # surface integral not clamped
            "ks_xy": 0.0, "ks_z": 0.0,  # reaching law of Eqs. 11, 15, 16 (no linear term)
            "attitude_map": 1,    # small-angle set-point mapping, Eq. 19 corrected
            "sp_rate": 0,         # no set-point rates
        },
        "fntsm_tde": {
            "att_form": 0,        # per-axis Euler TDE (Eq. 27 with W = I)
            "lag_model": 0,
            "tau_tde_a": 0.0,
            "mixer": 0,           # plain clipping
        },
    },
}

VARIANT_DOCS = {
    "refined": "section 4a refinements on (default)",
    "literal": "paper-literal laws: every section 4a refinement off",
}
