"""`mbd bench --baseline REV`: the same flights timed on an older revision, interleaved in the same run.

The machine is shared and noisy: a ratio between two builds means something only when both are timed
under the same load. The older revision is checked out once (``git worktree``, detached) into
``build/bench/<commit>`` and run by a worker process with this interpreter and that checkout's code;
bench alternates one timed repeat here and one there, so a burst of load hits both alike.

The worker speaks one JSON line per request on stdin/stdout and uses only the API every revision since
the layered packages has: ``mbd.sim.flights.simulator`` and the flight's values (``mbd.sim.values``:
controller_values, flight_values; before them ``mbd.sim.flights``: controller_values, scenario_values),
``signals`` from ``mbd.sim.signals`` or, before the signals were streamed, ``mbd.sim.scenario``.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from mbd.core.errors import ModelError
from mbd.core import paths
from mbd.core.paths import SOURCE_ROOT as ROOT      # the toolchain's own checkout (git)

# Runs under the baseline's code: imports resolve to the checkout given as argv[1], never to this tree.
WORKER = r'''
import importlib.util, json, sys, time
root = sys.argv[1]
sys.path.insert(0, root)
import mbd
assert mbd.__file__.startswith(root), mbd.__file__
for sub in ("models", "codegen"):        # the package-dir mapping of pyproject.toml, by hand
    spec = importlib.util.spec_from_file_location(f"mbd.{sub}", f"{root}/{sub}/__init__.py",
                                                  submodule_search_locations=[f"{root}/{sub}"])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[f"mbd.{sub}"] = mod
    setattr(mbd, sub, mod)
    spec.loader.exec_module(mod)
from mbd.sim.flights import simulator
from mbd.sim.scenario import load_scenario
try:
    from mbd.sim.values import controller_values, flight_values
    from mbd.sim.rollout import CASADI as backend
except ImportError:                       # before the one assembly of a flight's values
    from mbd.sim.flights import controller_values, scenario_values
    backend = "casadi"
    def flight_values(vals, sc):
        return scenario_values(sc, vals, ctrl)
try:
    from mbd.sim.signals import signals
except ImportError:
    from mbd.sim.scenario import signals
prepared = {}
print(json.dumps({"ready": True}), flush=True)
for line in sys.stdin:
    req = json.loads(line)
    key = (req["scenario"], req["controller"], tuple(req["faults"]))
    if key not in prepared:
        sc0, ctrl = load_scenario(req["scenario"]), req["controller"]
        vals0 = controller_values((ctrl,))[ctrl]
        flights = [sc0.with_fault_duration(v) for v in req["faults"]] if req["faults"] else [sc0]
        runs = []
        for f in flights:
            vals = flight_values(vals0, f)
            sim = simulator("truth", ctrl, backend, vals)
            runs.append((sim, signals(f, sim.loop.exo.names, sim.loop.dt), sim.param_vector(vals),
                         sim.initial_state(vals, f.start_position, f.start_yaw)))
        for sim, exo, p, x0 in runs:      # compile and warm up outside the timed region
            sim.run(exo, p, x0)
        prepared[key] = runs
    t0 = time.perf_counter()
    for sim, exo, p, x0 in prepared[key]:
        sim.run(exo, p, x0)
    print(json.dumps({"wall_s": time.perf_counter() - t0}), flush=True)
'''


def checkout(rev: str) -> tuple[str, Path]:
    """(commit, folder) of ``rev`` checked out under build/bench/ (once)."""
    try:
        sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"],
                             capture_output=True, text=True, check=True).stdout.strip()
    except (subprocess.CalledProcessError, OSError):
        raise ModelError(f"--baseline {rev}: not a commit of this repository (allowed: a git revision, "
                         f"e.g. a commit hash, a tag or HEAD~3)") from None
    path = paths.build_dir("bench", sha[:12])
    if not (path / "mbd" / "sim" / "flights.py").exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        res = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--force", str(path), sha],
                             capture_output=True, text=True)
        if res.returncode != 0:
            raise ModelError(f"--baseline {rev}: cannot check out {sha[:12]} into {path}: "
                             f"{res.stderr.strip().splitlines()[-1] if res.stderr.strip() else res.returncode}")
        if not (path / "mbd" / "sim" / "flights.py").exists():
            raise ModelError(f"--baseline {rev}: {sha[:12]} predates the layered packages (mbd/sim/flights.py); "
                             f"allowed: a revision from 892af85 on")
    return sha, path


class Baseline:
    """A worker process flying on the baseline revision's code."""

    def __init__(self, rev: str):
        self.sha, self.path = checkout(rev)
        env = {k: v for k, v in os.environ.items() if k != paths.ENV}    # the checkout is its own project
        self.proc = subprocess.Popen([sys.executable, "-c", WORKER, str(self.path)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, cwd=self.path, env=env)
        if json.loads(self._line()).get("ready") is not True:
            raise RuntimeError("baseline worker did not start")

    def _line(self) -> str:
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"baseline worker ({self.sha[:12]}) stopped (exit {self.proc.wait()})")
        return line

    def time(self, scenario: str, controller: str, faults) -> float:
        """Wall time of one repeat of the experiment on the baseline (compile and warm-up excluded)."""
        self.proc.stdin.write(json.dumps({"scenario": scenario, "controller": controller,
                                          "faults": list(faults or [])}) + "\n")
        self.proc.stdin.flush()
        return float(json.loads(self._line())["wall_s"])

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()
            self.proc.wait(timeout=30)
