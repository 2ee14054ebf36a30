"""The PIL report (build/pil/REPORT.md) and the list of checks that did not pass."""
from __future__ import annotations

from mbd.codegen.firmware.toolchain import QEMU

SHARE_LIMIT = 0.02   # share of a loop's budget a step may take


def _pct(x):
    return f"{100 * x:.2f} %"


def render(rep: dict) -> str:
    L = _intro(rep)
    for c in rep["controllers"].values():
        L += _counts(c)
        L += _categories(rep, c)
        L += _comparisons(rep["tolerances"], c)
    return "\n".join(L) + "\n"


def _intro(rep: dict) -> list[str]:
    """The target, the tools, the budgets, what the categories are, the host build of the target's libm."""
    L = ["# Processor-in-the-loop on an emulated STM32F405 (`make pil`)", "",
         f"Target: QEMU `netduinoplus2` (STM32F405, Cortex-M4F), {rep['qemu']}  ",
         f"Run: `{QEMU} {' '.join(rep['qemu_args'])} -kernel pil.elf`  ",
         f"Compiler: {rep['compiler']}; controller library as built by `make cross`  ",
         ("Instructions per tick: TIM2 under `-icount shift=0` (1 count = 1 instruction, checked with 100 NOPs "
         "every run). Budgets at 168 MHz: attitude loop (400 Hz) "
         f"{rep['budget_cycles']['attitude']} cycles, position loop (250 Hz) {rep['budget_cycles']['position']} "
         f"cycles, one 0.5 ms tick {rep['tick_budget_cycles']} cycles. QEMU counts instructions, not cycles "
         "(on the Cortex-M4F most take one cycle; loads, branches, VDIV/VSQRT more)."), "",
         ("Categories: a profiling build of the same program wraps every float math function and every loop's "
          "compute function (`ld --wrap`) and counts the instructions inside each call per tick; its outputs "
          "are checked to equal the normal build's. Float math calls are counted inside the library function, "
          "loop arithmetic is the compute function without its math calls, and the tick wrapper is the rest of "
          "the normal build's tick: the due table, input checks, the outputs' check and commit, the state "
          "buffer switch and the copy to the caller."), ""]
    nh = rep["newlib_host"]
    if nh:
        same = [f for f in nh["fused_ops"] if f["host"] == f["arm"]]
        other = [f"{f['object']} {f['host']}/{f['arm']}" for f in nh["fused_ops"] if f["host"] != f["arm"]]
        L += [f"Host build with the target's libm: newlib {nh['version']} float math compiled from its source "
              f"with `{' '.join(nh['flags'])}`; fused multiply-adds (host/ARM) agree in {len(same)} of "
              f"{len(nh['fused_ops'])} objects" + (f", not in {', '.join(other)}" if other else "")
              + (" (ef_sqrt: the ARM libm takes the VSQRT instruction from newlib's machine/arm, the host "
                 "the portable bit-by-bit square root; both are correctly rounded)"
                 if any(o.startswith("ef_sqrt") for o in other) else "") + ".", ""]
    else:
        L += [f"Host build with the target's libm: not run ({rep['newlib_host_missing']})", ""]
    return L


def _counts(c: dict) -> list[str]:
    """A controller's program and its instructions per tick, record by record."""
    s = c["symbols"]
    L = [f"## {c['prefix']} ({c['attitude_loop']} = attitude, {c['position_loop']} = position)", "",
         (f"Program `{c['elf']}`: text {s['size']['text']} B, data {s['size']['data']} B, "
          f"bss {s['size']['bss']} B; "
          f"{s['symbols']} symbols, double-precision helpers (`__aeabi_d*`): "
          f"{', '.join(s['double_helpers']) or 'none'}; allocator: {', '.join(s['allocator']) or 'none'}."), "",
         ("| record | ticks | QEMU s | attitude tick (max) | position tick (max) | both (max) | worst tick "
          "| attitude / 400 Hz | position / 250 Hz | worst / 400 Hz | CPU load | repeat identical | stack B |"),
         "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|"]
    for rn, r in c["records"].items():
        k = r["counts"]
        rep_id = r.get("repeat_identical")
        L.append(f"| {rn} | {r['ticks']} | {r['qemu_wall_s']:.2f} | {k['attitude_step']['tick_max']} | "
                 f"{k['position_step']['tick_max']} | {k['per_kind']['both']['max']} | "
                 f"{k['worst_tick']['instructions']} (tick {k['worst_tick']['tick']}) | "
                 f"{_pct(k['attitude_step']['share_of_400Hz_budget'])} | "
                 f"{_pct(k['position_step']['share_of_250Hz_budget'])} | "
                 f"{_pct(k['worst_tick']['share_of_400Hz_budget'])} | {_pct(k['load']['share_of_cpu'])} | "
                 f"{'yes' if rep_id and all(rep_id.values()) else 'NO' if rep_id else '-'} | {r['stack_bytes']} |")
    return L


def _categories(rep: dict, c: dict) -> list[str]:
    """Where the worst tick of each kind spends its instructions (the first record that is not corrupted),
    the stack, and the ticks of each kind."""
    L = []
    k = next(iter(c["records"].values()))["counts"]["per_kind"]
    for rn, r in c["records"].items():
        if r.get("corrupted"):
            continue
        L += ["", f"Where the instructions of the worst tick of each kind go ({rn}; from the profiling build, "
              "see below):", "", "| tick kind | tick | instructions | float math calls | loop arithmetic | "
              "tick wrapper | share of its loop's budget |", "|---|---:|---:|---|---:|---:|---:|"]
        for kind, v in r["categories"].items():
            math = ", ".join(f"{f} {m['calls']}x = {m['instructions']}" for f, m in sorted(v["math"].items()))
            budget = {"attitude": rep["budget_cycles"]["attitude"], "position": rep["budget_cycles"]["position"],
                      "both": rep["budget_cycles"]["attitude"], "idle": rep["tick_budget_cycles"]}[kind]
            L.append(f"| {kind} | {v['tick']} | {v['total']} | {math or '-'} (total {v['math_total']}) | "
                     f"{v['step']} | {v['wrapper']} | {_pct(v['total'] / budget)} |")
        break
    L += ["", ("Stack B: high-water mark of the whole program on the target (startup, replay loop, controller, "
          "libm, semihosting), from the paint pattern of startup.c."), "",
          f"Per tick kind ({next(iter(c['records']))}): " + "; ".join(
        f"{kind} {v['ticks']} ticks, {v['min']}..{v['max']} instructions (median {v['median']:g})"
        for kind, v in k.items()), ""]
    if c.get("tick_budget"):
        worst = {kind: max(r["counts"]["per_kind"][kind]["max"] for r in c["records"].values() if not r.get("corrupted"))
                 for kind in c["tick_budget"]}
        L += [f"Tick budget of this law on {c['airframe']} (its registration; the flown records): " + "; ".join(
            f"{kind} at most {most}, worst {worst[kind]} ({'met' if worst[kind] <= most else 'EXCEEDED'})"
            for kind, most in c["tick_budget"].items()), ""]
    return L


def _comparisons(tol: dict, c: dict) -> list[str]:
    """The outputs against the host builds and the double controller; the corrupted record; the replay."""
    L = [("| record | vs host, same libm (4 ulp or 1e-6 rel) | vs host, glibc (4 ulp or "
          f"{tol['glibc_of_full_scale']:g} of full scale) | vs double controller (4 ulp or "
          f"{tol['double_of_full_scale']:g} FS; motors {tol['double_motor_of_F_max']:g} F_max) | status |"),
         "|---|---|---|---|---|"]
    for rn, r in c["records"].items():
        a = r.get("vs_host_same_libm")
        sa = ("not run" if a is None else
              ("bit-identical" if a["bit_identical"] else f"max {a['max_ulp']} ulp") + f", {a['outside']} outside")
        g, d = r["vs_host_glibc"], r["vs_double"]
        sg = f"max {g['max_ulp']} ulp, {g['max_of_full_scale']:.1e} FS, {g['outside']} outside"
        sd = (f"max {d['max_of_full_scale']:.1e} FS, set-point angles {d['max_setpoint_angle_deg']:.1e} deg, "
              f"{d['outside']} outside")
        st = "same" if (a is None or a["status_equal"]) and g["status_equal"] else "DIFFER"
        L.append(f"| {rn} | {sa} | {sg} | {sd} | {st} (host same libm, glibc) |")
    for rn, r in c["records"].items():
        if "safe" in r:
            sf = r["safe"]
            L += ["", (f"Corrupted record `{rn}`: {sf['invalid_ticks']} ticks with an invalid input "
                  f"({len(r['corrupted'])} corruptions: NaN, +-Inf, +-1e30, +-3.4e38, 1e6, and extreme valid "
                  f"values); refused exactly there: {sf['refused_exactly_there']}; outputs held: "
                  f"{sf['outputs_held']}; all finite: {sf['all_finite']}; motors in [0, F_max]: "
                  f"{sf['motors_in_range']}; status counts {sf['status_counts']}.")]
    L += ["", "The simulator's record replays on the host bit for bit: " + ", ".join(
        f"{rn} {r['host_replays_sim_record']}" for rn, r in c["records"].items() if "host_replays_sim_record" in r),
        ""]
    return L


def failures(rep: dict) -> list[str]:
    """Every check of the report that did not pass."""
    bad = []
    for name, c in rep["controllers"].items():
        if c["symbols"]["forbidden"]:
            bad.append(f"{name}: program links {', '.join(c['symbols']['forbidden'])}")
        for rn, r in c["records"].items():
            tag = f"{name} {rn}"
            if r["nop100"] != 100:
                bad.append(f"{tag}: the counter counted {r['nop100']} for 100 NOPs")
            if r.get("repeat_identical") and not all(r["repeat_identical"].values()):
                bad.append(f"{tag}: second run differs {r['repeat_identical']}")
            for key in ("vs_host_same_libm", "vs_host_glibc", "vs_double"):
                v = r.get(key)
                if v is not None and v["outside"]:
                    bad.append(f"{tag}: {v['outside']} outputs outside the tolerance {key} "
                               f"(first {v['first_outside']})")
                if v is not None and key != "vs_double" and not v["status_equal"]:
                    bad.append(f"{tag}: status differs {key}")
            if r["vs_double"]["max_setpoint_angle_deg"] > rep["tolerances"]["double_setpoint_angle_deg"]:
                bad.append(f"{tag}: set-point angles {r['vs_double']['max_setpoint_angle_deg']:.3g} deg "
                           "from the double controller")
            if r.get("profile_outputs_identical") is False:
                bad.append(f"{tag}: the profiling build computes other outputs than the normal one")
            if r.get("host_replays_sim_record") is False:
                bad.append(f"{tag}: the host replay does not reproduce the simulator's record")
            if "safe" in r and not all(v for k, v in r["safe"].items() if isinstance(v, bool)):
                bad.append(f"{tag}: unsafe handling of corrupted inputs {r['safe']}")
            k = r["counts"]
            for kind, most in ({} if r.get("corrupted") else c.get("tick_budget", {})).items():
                if k["per_kind"][kind]["max"] > most:
                    bad.append(f"{tag}: a {kind} tick takes {k['per_kind'][kind]['max']} instructions on "
                               f"{c['airframe']}, more than the law's tick_budget of {most}")
            if k["attitude_step"]["share_of_400Hz_budget"] >= SHARE_LIMIT:
                bad.append(f"{tag}: attitude step {_pct(k['attitude_step']['share_of_400Hz_budget'])} of its budget")
            if k["position_step"]["share_of_250Hz_budget"] >= SHARE_LIMIT:
                bad.append(f"{tag}: position step {_pct(k['position_step']['share_of_250Hz_budget'])} of its budget")
    return bad
