"""Comparisons of PIL outputs: ulp distances and tolerances, instruction counts per tick kind, safety."""
from __future__ import annotations

import numpy as np

from mbd.app.pil.records import Controller, Record
from mbd.codegen.firmware.replay import Output
from mbd.core.schedule import Schedule

CPU_HZ = 168_000_000
TOL_ULP = 4


def budgets(sch: Schedule) -> dict:
    """Cycles per period of each loop (attitude: the fastest, position: the slowest) and per tick at 168 MHz."""
    return {"attitude": int(CPU_HZ * sch.every_of(sch.fastest) * sch.tick_s + 0.5),
            "position": int(CPU_HZ * sch.every_of(sch.slowest) * sch.tick_s + 0.5),
            "tick": int(CPU_HZ * sch.tick_s + 0.5)}


def ulp_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in float32 units in the last place (0 where both are NaN)."""
    ia = np.ascontiguousarray(a, dtype="<f4").view("<i4").astype(np.int64)
    ib = np.ascontiguousarray(b, dtype="<f4").view("<i4").astype(np.int64)
    ia = np.where(ia < 0, -(ia & 0x7FFFFFFF), ia)
    ib = np.where(ib < 0, -(ib & 0x7FFFFFFF), ib)
    d = np.abs(ia - ib)
    both_nan = np.isnan(a) & np.isnan(b)
    return np.where(both_nan, 0, d)


def compare(y: np.ndarray, ref: np.ndarray, names: list[str], rel=None, fs=None, motor_fs=None) -> dict:
    """Elementwise: within TOL_ULP ulp, or |d| <= rel |ref| (rel), or |d| <= fs * full scale of the
    output over the record (fs; motor commands: motor_fs, absolute). Per output: max ulp, max |d|,
    max |d| / full scale, elements outside."""
    y = np.asarray(y, np.float32)
    ref = np.asarray(ref, np.float32)
    u = ulp_distance(y, ref)
    d = np.abs(y.astype(np.float64) - ref.astype(np.float64))
    d = np.where(np.isnan(y) & np.isnan(ref), 0.0, d)
    scale = np.max(np.abs(ref.astype(np.float64)), axis=0)
    ok = u <= TOL_ULP
    if rel is not None:
        ok |= d <= rel * np.abs(ref.astype(np.float64))
    if fs is not None:
        lim = np.full(len(names), fs) * scale
        if motor_fs is not None:
            lim = np.where([n.startswith("cmd_F") for n in names], motor_fs, lim)
        ok |= d <= lim[None, :]
    per = {}
    for j, n in enumerate(names):
        per[n] = {"max_ulp": int(u[:, j].max()), "max_abs": float(d[:, j].max()), "full_scale": float(scale[j]),
                  "max_of_full_scale": float(d[:, j].max() / scale[j]) if scale[j] > 0 else 0.0,
                  "outside": int((~ok[:, j]).sum())}
    bad = np.argwhere(~ok)
    return {"elements": int(ok.size), "outside": int((~ok).sum()), "bit_identical": bool((u == 0).all()),
            "max_ulp": int(u.max()), "max_of_full_scale": max(v["max_of_full_scale"] for v in per.values()),
            "first_outside": None if not len(bad) else {"tick": int(bad[0][0]), "output": names[bad[0][1]]},
            "per_output": per}


def kinds_of(ticks: np.ndarray, sch: Schedule) -> dict:
    """Masks of ``ticks`` (counted from the start) by the loops due on them: the fastest loop ("attitude"),
    the slowest ("position"), both, none (a law of one rate has attitude ticks only)."""
    att = ticks % sch.every_of(sch.fastest) == 0
    pos = (ticks % sch.every_of(sch.slowest) == 0) if sch.slowest != sch.fastest else np.zeros(ticks.shape, bool)
    return {"idle": ~att & ~pos, "attitude": att & ~pos, "position": pos & ~att, "both": att & pos}


def tick_kinds(n: int, ctrl: Controller) -> dict:
    return kinds_of(np.arange(n), ctrl.desc.schedule)


def count_stats(count: np.ndarray, ctrl: Controller) -> dict:
    tick_s = ctrl.desc.tick_s
    budget = budgets(ctrl.desc.schedule)
    kinds = tick_kinds(len(count), ctrl)
    st = {}
    for kind, m in kinds.items():
        c = count[m]
        st[kind] = ({"ticks": int(m.sum()), "min": int(c.min()), "median": float(np.median(c)), "max": int(c.max()),
                     "max_at_tick": int(np.flatnonzero(m)[np.argmax(c)])} if m.any() else
                    {"ticks": 0, "min": 0, "median": 0.0, "max": 0, "max_at_tick": -1})
    idle = st["idle"]["median"]
    worst = int(count.max())
    return {
        "per_kind": st,
        "attitude_step": {"tick_max": st["attitude"]["max"], "step_only_max": st["attitude"]["max"] - idle,
                          "share_of_400Hz_budget": st["attitude"]["max"] / budget["attitude"]},
        "position_step": {"tick_max": st["position"]["max"], "step_only_max": st["position"]["max"] - idle,
                          "share_of_250Hz_budget": st["position"]["max"] / budget["position"]},
        "worst_tick": {"instructions": worst, "tick": int(np.argmax(count)),
                       "kind": next(k for k, m in kinds.items() if m[int(np.argmax(count))]),
                       "share_of_400Hz_budget": worst / budget["attitude"],
                       "share_of_250Hz_budget": worst / budget["position"],
                       "share_of_tick": worst / budget["tick"]},
        "load": {"instructions_per_s": float(count.sum() / (len(count) * tick_s)),
                 "share_of_cpu": float(count.sum() / (len(count) * tick_s) / CPU_HZ)},
    }


def must_refuse(u: np.ndarray, ctrl: Controller) -> np.ndarray:
    """Ticks the controller must refuse: a loop due on the tick reads an input that is non-finite or
    outside its valid range (a tick reads only the inputs of the loops it runs; from the description)."""
    lo_hi = ctrl.ranges
    ok = np.column_stack([(u[:, j] >= lo) & (u[:, j] <= hi) for j, (lo, hi) in enumerate(lo_hi)])
    k = np.arange(len(u)) % ctrl.frame
    bad = np.zeros(len(u), dtype=bool)
    for st in ctrl.desc.steps:
        cols = [ctrl.inputs.index(n) for n, src in st.inputs if src == "in"]
        bad |= (k % st.every_ticks == 0) & ~ok[:, cols].all(axis=1)
    return bad


def safety(o: Output, rec: Record, ctrl: Controller) -> dict:
    """Refused exactly where a loop that runs reads an invalid input, outputs held there; everything
    finite, motors in range."""
    bad = must_refuse(rec.inputs, ctrl)
    refused = (o.status & ctrl.input_invalid) != 0
    held = np.all(o.y[1:][bad[1:]].view("<u4") == o.y[:-1][bad[1:]].view("<u4"))
    motors = o.y[:, [ctrl.outputs.index(m) for m in ctrl.desc.motor_outputs]]
    return {"invalid_ticks": int(bad.sum()), "refused_exactly_there": bool(np.array_equal(refused, bad)),
            "outputs_held": bool(held), "all_finite": bool(np.isfinite(o.y).all()),
            "motors_in_range": bool(((motors >= 0) & (motors <= ctrl.f_max)).all()),
            "status_counts": {str(k): int(v) for k, v in zip(*np.unique(o.status, return_counts=True))}}


def categories(normal: Output, profiled: Output, ctrl: Controller) -> dict:
    """Where the instructions of the worst tick of each kind go: float math calls by function, the
    loops' own arithmetic, and the tick wrapper (validation, commit, copies).

    The totals are the normal build's; the split comes from the profiling build of the same code
    (ld --wrap around every math function and every loop's compute function), whose inner counts
    exclude the wrappers: a math call costs what is counted inside it minus the counter read, a
    compute function what is counted inside it minus its math calls and what their wrappers add."""
    pr = profiled.profile
    ovh = normal.overhead
    kinds = tick_kinds(len(normal.count), ctrl)
    out = {}
    for kind, m in kinds.items():
        if not m.any():
            continue
        t = int(np.flatnonzero(m)[np.argmax(normal.count[m])])
        math, compute, n_math = {}, 0, 0
        for j, name in enumerate(pr.names):
            calls = int(pr.calls[t, j])
            if not calls:
                continue
            inside = int(pr.inside[t, j]) - calls * ovh
            if name.endswith("_compute"):
                compute += inside
            else:
                math[name] = {"calls": calls, "instructions": inside}
                n_math += calls
        math_total = sum(v["instructions"] for v in math.values())
        step = compute - math_total - n_math * pr.wrapper_extra
        total = int(normal.count[t])
        out[kind] = {"tick": t, "total": total, "math": math, "math_total": math_total, "step": step,
                     "wrapper": total - math_total - step}
    return out
