"""What a HIL flight is checked against, and its instruction counts against the loop budgets.

- ``vs_reference``: the HIL log against the simulator's closed loop (the same generated rollout) with
  the target's float libm (newlib compiled for the host): bit for bit. The wire rounds nothing: every
  controller input is sent as the float32 the controller takes, in a frame change made of swaps and
  sign changes, and the motor commands come back as the float32 thrust.
- ``replay``: the inputs the firmware ran each tick on (the host's copy of its link logic) replayed on
  the host build of the controller with newlib's libm (make pil's `host-newlib`): every answered tick's
  commands and status the same bits. Under faults this is what shows that no damaged frame was used.
- ``inputs_intact``: each of those inputs is either what the host sent for that tick (bit for bit) or
  NaN (its message did not arrive): no corrupted, late or foreign value was ever taken.
"""
from __future__ import annotations

import numpy as np

from mbd.app.pil.compare import budgets, kinds_of

KINDS = ("attitude", "position", "both")


def vs_reference(log: np.ndarray, ref: np.ndarray, names) -> dict:
    same = log.view(np.uint64) == ref.view(np.uint64)
    both_nan = np.isnan(log) & np.isnan(ref)
    ok = same | both_nan
    bad = np.argwhere(~ok)
    return {"samples": int(log.shape[0]), "bit_identical": bool(ok.all()), "elements_differing": int((~ok).sum()),
            "max_abs": float(np.nanmax(np.abs(log - ref))) if log.size else 0.0,
            "first_difference": None if not len(bad) else {"sample": int(bad[0][0]), "signal": names[bad[0][1]]}}


def inputs_intact(flight) -> dict:
    n_nan = n_same = n_bad = 0
    for k, used in flight.inputs.items():
        sent = flight.sent.get(k)
        if sent is None:        # a tick the host never sent (cannot happen: the clock is only sent with data)
            n_bad += int((~np.isnan(used)).sum())
            continue
        nan = np.isnan(used)
        same = used.view(np.uint32) == sent.view(np.uint32)
        n_nan += int(nan.sum())
        n_same += int((same & ~nan).sum())
        n_bad += int((~same & ~nan).sum())
    return {"values_used": n_same, "values_missing": n_nan, "values_not_sent": n_bad, "intact": n_bad == 0}


def replay_inputs(flight, n_in: int) -> np.ndarray:
    """One row per controller tick the firmware ran (up to the last answered one): the inputs of the
    answered ticks, NaN for the ticks it ran without messages."""
    last = int(flight.ticks.max()) if len(flight.ticks) else -1
    rows = np.full((last + 1, n_in), np.nan, dtype=np.float32)
    for k, v in flight.inputs.items():
        rows[k] = v
    return rows


def vs_replay(flight, out, motors_idx) -> dict:
    """The firmware's answers against the host replay (``out``: replay.Output)."""
    fs = (flight.link & 2) != 0    # failsafe: the firmware sends its declared thrust instead
    y = out.y[flight.ticks]
    cmds_ok = np.all(flight.controls[~fs].view(np.uint32) == y[~fs][:, motors_idx].view(np.uint32), axis=1)
    status_ok = flight.status == out.status[flight.ticks]
    outs = [k for k in flight.outputs]
    return {"ticks": int(len(flight.ticks)), "commands_identical": bool(cmds_ok.all()),
            "status_identical": bool(status_ok.all()), "failsafe_ticks": int(fs.sum()),
            "outputs_checked": len(outs)}


def instruction_stats(flight, ctrl) -> dict:
    """Per answered tick: receiving and decoding its messages, the controller tick, encoding and sending
    the answer; by the loops due on it; the worst against the 400 Hz (attitude) and 250 Hz budgets."""
    b = budgets(ctrl.schedule)
    kinds = kinds_of(flight.ticks, ctrl.schedule)
    total = flight.instr[:, :3].sum(axis=1)
    out = {"budget_cycles": b, "per_kind": {}}
    for kind, m in kinds.items():
        if not m.any():
            continue
        rows = flight.instr[m]
        out["per_kind"][kind] = {"ticks": int(m.sum()), "median_total": float(np.median(total[m])),
                                 "max_total": int(total[m].max()),
                                 "max_rx": int(rows[:, 0].max()), "max_tick": int(rows[:, 1].max()),
                                 "max_tx": int(rows[:, 2].max())}
    if not total.size:         # every clock was lost: the firmware answered no tick
        out["worst_tick"], out["between_ticks_max"] = None, 0
        return out
    i = int(np.argmax(total))
    worst = int(total[i])
    out["worst_tick"] = {"instructions": worst, "tick": int(flight.ticks[i]),
                         "rx": int(flight.instr[i, 0]), "controller": int(flight.instr[i, 1]),
                         "tx": int(flight.instr[i, 2]),
                         "share_of_400Hz_budget": worst / b["attitude"], "share_of_250Hz_budget": worst / b["position"],
                         "share_of_tick": worst / b["tick"]}
    out["between_ticks_max"] = int(flight.instr[:, 3].max())
    return out


def safety(flight, f_max: float) -> dict:
    c = flight.controls
    return {"commands_finite": bool(np.isfinite(c).all()),
            "commands_in_range": bool(((c >= 0) & (c <= np.float32(f_max))).all()),
            "log_finite": bool(np.isfinite(flight.log).all()),
            "stale_max": int(flight.stale.max()) if len(flight.stale) else 0}
