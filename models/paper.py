"""The paper's laws (Ma et al., Drones 2024, 8(2), 58), as this repository's project registers them.

``tde``: the FPID-TDE position loop (250 Hz) and the FNTSM-TDE attitude loop (400 Hz), the proposed law;
``pid``: the PX4-style cascaded PID, its baseline. A project flies them by naming this module in its
``[tool.mbd] models`` (mbd.models.controllers).
"""
from __future__ import annotations

from pathlib import Path

from mbd.models.controllers import Law
from mbd.models.fntsm_tde import fntsm_tde_attitude
from mbd.models.fpid_tde import fpid_tde_position
from mbd.models.pid import pid_attitude, pid_position

PARAMS = Path(__file__).resolve().parent / "params"

TDE = Law(
    "tde", "FPID-TDE + FNTSM-TDE", (fpid_tde_position, fntsm_tde_attitude), PARAMS / "gains_tde.toml",
    short="TDE", color="tab:blue", setpoint_color="navy",
    sections=(("fpid_tde", "section 3 (FPID-TDE: surface Eq. 7, reaching law Eq. 8, TDE Eqs. 11/15/16), 4a (memory, "
                           "lag model, accelerometer, filter, integral clamp), set-point mapping (section 3)"),
              ("fntsm_tde", "section 4 (FNTSM surface Eq. 21, reaching law Eq. 23, TDE Eq. 27), 4a (body-rate form, "
                            "lag model, filter, mixer priorities), mixer (section 2 mixing)")),
    design_map=(
        ("3 FPID-TDE: surface (Eq. 7), reaching law (Eq. 8), TDE (Eqs. 11, 15, 16)", "`models/fpid_tde.py`",
         "`tde/tde*_math.c`: `*_fpid_tde_step`"),
        ("3 thrust/attitude set-point (exact; Eq. 19 literal), tilt limit", "`models/setpoint.py`",
         "inside `*_fpid_tde_step`, `*_pid_pos_step`"),
        ("4 FNTSM-TDE: surface (Eq. 21), reaching law (Eq. 23), TDE (Eq. 27)", "`models/fntsm_tde.py`",
         "`tde/tde*_math.c`: `*_fntsm_tde_step`"),
        ("4a refinements (switches: memory, lag model, accelerometer, filters, clamps, body-rate form)",
         "`models/fpid_tde.py`, `models/fntsm_tde.py`, `models/variants.py`",
         "switches folded at generation (listed per model below and in each header)"),
        ("4a mixer priorities", "`models/allocation.py`", "inside `*_fntsm_tde_step`, `*_pid_att_step`"),
        ("5 rates: 400 Hz / 250 Hz on a 0.5 ms tick", "`models/controllers.py` (tick), `mbd/core/schedule.py`",
         "`*_tick()` in `tde/tde*.c`, `pid/pid*.c`")),
    # the paper's quad costs no more on the target than before the allocation became general (issue 12's counts)
    tick_budget=(("quad_x", "attitude", 2400), ("quad_x", "both", 3927)))

PID = Law(
    "pid", "cascaded PID", (pid_position, pid_attitude), PARAMS / "gains_pid.toml",
    short="PID", color="tab:orange", setpoint_color="saddlebrown",
    sections=(("pid_pos", "section 6 (PX4-style position P, velocity PID), set-point mapping (section 3)"),
              ("pid_att", "section 6 (attitude P on the quaternion error, body-rate PID), mixer (section 2 mixing, "
                          "4a priorities)")),
    design_map=(("6 cascaded PID baseline", "`models/pid.py`", "`pid/pid*_math.c`"),))

# registration order: the proposed law, then its baseline (the order of generated/ and of the PIL report)
LAWS = (TDE, PID)
