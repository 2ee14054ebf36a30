"""`make bench`: wall time and real-time factor of each experiment (medians).

Compile time (CasADi C emission and the C compiler, measured on a fresh cache)
is reported apart from run time (the compiled rollout calls only). Signals
are generated once per experiment, outside the timed region.
"""
from __future__ import annotations

import os
import statistics
import tempfile
import time

from mbd import backends
from mbd.core.errors import ModelError
from mbd.models.controllers import CONTROLLERS
from mbd.sim.flights import FlightRun
from mbd.sim.scenario import load_scenario, load_scenarios
from mbd.sim.simulator import Simulator
from mbd.sim.values import controller_values


def _compile_times(plant: str, controller: str) -> tuple[float, float, Simulator]:
    with tempfile.TemporaryDirectory() as tmp:
        old = os.environ.get("MBD_CACHE_DIR")
        os.environ["MBD_CACHE_DIR"] = tmp
        try:
            sim = Simulator(plant, controller)
        finally:
            if old is None:
                os.environ.pop("MBD_CACHE_DIR")
            else:
                os.environ["MBD_CACHE_DIR"] = old
        # keep a loaded library alive after the temp folder is gone (dlopen keeps the mapping)
        return sim.backend.emit_s, sim.backend.compile_s, sim


def step_costs(repeats: int = 5, n_steps: int = 20000, echo=print, controllers=None) -> dict:
    """ns per position and attitude step: generated C (host) beside CasADi called from Python."""
    import ctypes

    import casadi as ca

    from mbd.codegen.generate import build_host_library, committed
    lib = ctypes.CDLL(str(build_host_library().path))
    desc = committed().desc
    out: dict = {}
    echo("")
    echo(f"  per-step cost, medians of {repeats}: generated C on the host ({n_steps} steps in a C loop) "
         f"and CasADi from Python (one call per step)")
    echo(f"  {'controller':12s} {'loop':12s} {'C double':>10s} {'C float':>10s} {'CasADi/Python':>14s} {'ratio':>7s}")
    for key in controllers or CONTROLLERS:
        sim_blocks = {b.name: b for b in Simulator("truth", key).blocks}
        n_loops = len(desc.controller(key).steps)
        res = {}
        for prefix in (key, f"{key}_f32"):
            fn = getattr(lib, f"mbd_bench_{prefix}")
            fn.argtypes = [ctypes.c_long, ctypes.POINTER(ctypes.c_double)]
            runs = []
            for _ in range(repeats):
                ns = (ctypes.c_double * n_loops)()
                fn(n_steps, ns)
                runs.append(list(ns))
            res[prefix] = [statistics.median(r[i] for r in runs) for i in range(n_loops)]
        for i, st in enumerate(desc.controller(key).steps):
            blk = sim_blocks[st.block]
            x = ca.DM(blk.x0())
            u = ca.DM.zeros(blk.nu)
            p = ca.DM([q.default for q in st.params])
            n_py = 2000
            walls = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                for _k in range(n_py):
                    blk.step(x, u, p)
                walls.append((time.perf_counter() - t0) / n_py * 1e9)
            py = statistics.median(walls)
            out.setdefault(key, {})[st.block] = {"c_double_ns": res[key][i], "c_float_ns": res[f"{key}_f32"][i],
                                                 "casadi_python_ns": py}
            echo(f"  {key:12s} {st.block:12s} {res[key][i]:9.0f}ns {res[f'{key}_f32'][i]:9.0f}ns "
                 f"{py:12.0f}ns {py / res[key][i]:6.0f}x")
    return out


def prepare_flights(flights, ctrl: str, values: dict, sim: Simulator) -> list[tuple]:
    """(exogenous inputs, parameter vector, initial state) of each flight on ``sim``, made before the timing."""
    runs = [FlightRun(f, ctrl, values, sim=sim) for f in flights]
    return [(run.exo(), run.params, run.x0) for run in runs]


def _spread(rtfs) -> str:
    return f"{min(rtfs):.0f}-{max(rtfs):.0f}"


def run_bench(scenarios, repeats: int = 5, plant: str = "truth", echo=print, baseline: str | None = None,
              extras: bool = True, controllers=None) -> dict:
    """Real-time factor of each experiment, median of ``repeats`` (spread: slowest and fastest repeat).

    ``baseline``: a git revision timed in the same run, one repeat here and one there in turn
    (mbd.app.bench_baseline), so that the ratio of the medians is measured under the same load."""
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ModelError(f"--repeats {repeats!r}: allowed an integer >= 1")
    flights_of = {sc.name: sc for sc in load_scenarios(scenarios)}     # every input checked before any work
    controllers = tuple(controllers or CONTROLLERS)
    values = controller_values(controllers)
    out: dict = {"repeats": repeats, "experiments": {}, "compile": {}}
    base = None
    if baseline is not None:
        from mbd.app.bench_baseline import Baseline
        base = Baseline(baseline)
        out["baseline"] = base.sha
    echo(f"benchmark: {plant} plant, 2 kHz RK4, medians over {repeats} runs (one core, compiled rollout)"
         + (f"; baseline {base.sha[:12]} timed in turn" if base else ""))
    try:
        sims = {}
        for ctrl in controllers:
            emit_s, cc_s, sim = _compile_times(plant, ctrl)
            sims[ctrl] = sim
            out["compile"][ctrl] = {"emit_s": emit_s, "compile_s": cc_s}
            echo(f"  compile {ctrl}: CasADi emit {emit_s:.2f} s + C compiler {cc_s:.2f} s (once; cached afterwards)")
        echo("")
        echo(f"  {'experiment':18s} {'controller':10s} {'simulated':>10s} {'wall (median)':>14s} "
             f"{'real-time factor (spread)':>26s}" + (f" {'baseline':>18s} {'ratio':>6s}" if base else ""))
        for name, sc in flights_of.items():
            flights = [sc.with_fault_duration(v) for v in sc.sweep_values] if sc.sweep_values else [sc]
            sim_s = sum(f.duration_s for f in flights)
            for ctrl, sim in sims.items():
                prepared = prepare_flights(flights, ctrl, values[ctrl], sim)
                for exo, p, x0 in prepared:     # warm-up: page faults and caches outside the timed region
                    sim.run(exo, p, x0)
                walls, base_walls = [], []
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    for exo, p, x0 in prepared:
                        sim.run(exo, p, x0)
                    walls.append(time.perf_counter() - t0)
                    if base:
                        base_walls.append(base.time(name, ctrl, sc.sweep_values))
                med = statistics.median(walls)
                rtfs = [sim_s / w for w in walls]
                row = {"sim_s": sim_s, "wall_median_s": med, "rtf": sim_s / med, "walls_s": walls,
                       "rtf_spread": [min(rtfs), max(rtfs)]}
                line = (f"  {name:18s} {ctrl:10s} {sim_s:9.1f}s {med * 1e3:12.1f}ms "
                        f"{sim_s / med:14.0f}x ({_spread(rtfs):>9s})")
                if base:
                    bmed = statistics.median(base_walls)
                    brtfs = [sim_s / w for w in base_walls]
                    row["baseline"] = {"wall_median_s": bmed, "rtf": sim_s / bmed, "walls_s": base_walls,
                                       "rtf_spread": [min(brtfs), max(brtfs)], "ratio": bmed / med}
                    line += f" {sim_s / bmed:6.0f}x ({_spread(brtfs):>9s}) {bmed / med:5.2f}x"
                out["experiments"].setdefault(name, {})[ctrl] = row
                echo(line)
    finally:
        if base:
            base.close()
    if extras:
        out["cosim"] = cosim_speed(echo=echo, controllers=controllers)
        out["steps"] = step_costs(repeats, echo=echo, controllers=controllers)
        out["hil"] = hil_speed(echo=echo, controllers=controllers)
    return out


def hil_speed(scenario: str = "hover_gusts", seconds: float = 2.0, repeats: int = 3, echo=print,
              controllers=None) -> dict | None:
    """Real-time factor of the HIL closed loop (firmware on QEMU, lockstep over MAVLink 2), medians of
    ``repeats`` flights of the first ``seconds`` of ``scenario``; None without the PIL toolchain."""
    from mbd.app.hil.lockstep import fly
    from mbd.app.hil.run import HilRun, shortened
    from mbd.core.paths import build_dir
    from mbd.codegen.firmware.hil.build import build
    from mbd.codegen.firmware.toolchain import ToolMissing
    from mbd.codegen.generate import committed

    sc = shortened(load_scenario(scenario), seconds)
    controllers = tuple(controllers or CONTROLLERS)
    values = controller_values(controllers)
    tree = committed()
    hil_build = build_dir("hil")
    echo("")
    try:
        progs = {c: build(tree, tree.desc.controller(c, "refined", "f32").prefix, hil_build) for c in controllers}
    except ToolMissing as e:
        echo(f"  HIL: skipped ({e})")
        return None
    echo(f"  HIL closed loop (firmware on QEMU netduinoplus2, MAVLink 2 lockstep) of {scenario}, first {seconds:g} s, "
         f"medians of {repeats} (spread):")
    out = {}
    for ctrl in controllers:
        rtfs, steps = [], []
        for _ in range(repeats):
            run = HilRun(sc, ctrl, values[ctrl], None, progs[ctrl], hil_build / "bench", None, None)
            f = fly(progs[ctrl], run, hil_build / "bench" / ctrl)
            rtfs.append(seconds / f.wall_s)
            steps.append(1e3 * f.wall_s / f.steps)
        med = statistics.median(rtfs)
        out[ctrl] = {"rtf_median": med, "rtf_min": min(rtfs), "rtf_max": max(rtfs),
                     "ms_per_step_median": statistics.median(steps), "steps": f.steps,
                     "bytes_per_step": (f.bytes_out + f.bytes_in) / f.steps}
        echo(f"  {ctrl:4s} HIL {med:5.2f}x real time ({min(rtfs):.2f}-{max(rtfs):.2f}), "
             f"{out[ctrl]['ms_per_step_median']:.2f} ms per lockstep step ({f.steps} steps, "
             f"{out[ctrl]['bytes_per_step']:.0f} bytes each over the emulated UART)")
    return out


def cosim_speed(scenario: str = "hover_gusts", repeats: int = 3, echo=print, controllers=None) -> dict:
    """Wall time and real-time factor of the co-simulated experiment (FMUs, our master) beside the SIL."""
    sc = load_scenario(scenario)
    controllers = tuple(controllers or CONTROLLERS)
    values = controller_values(controllers)
    out = {}
    echo("")
    echo(f"  co-simulation of {scenario} ({sc.duration_s:g} s), medians of {repeats}:")
    for ctrl in controllers:
        row = {}
        for backend in ("casadi", "fmi2", "fmi3"):
            sim = Simulator(plant="truth", controller=ctrl, backend=backends.get(backend))
            [(exo, p, x0)] = prepare_flights([sc], ctrl, values[ctrl], sim)
            walls = [sim.run(exo, p, x0).run_s for _ in range(repeats)]
            med = statistics.median(walls)
            row[backend] = {"wall_median_s": med, "rtf": sc.duration_s / med}
        out[ctrl] = row
        echo(f"  {ctrl:4s} SIL {row['casadi']['rtf']:7.0f}x   FMI 2.0 cosim {row['fmi2']['rtf']:5.1f}x "
             f"({row['fmi2']['wall_median_s']:.2f} s)   FMI 3.0 cosim {row['fmi3']['rtf']:5.1f}x "
             f"({row['fmi3']['wall_median_s']:.2f} s)   ratio {row['casadi']['rtf'] / row['fmi2']['rtf']:.0f}x")
    return out
