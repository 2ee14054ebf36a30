"""Issue 21, item 8: FMUs finish in every importer.

- OMSimulator sums its 0.5 ms steps (60000 of them end at 29.999999999975 s) and clips the last step to
  2.46e-11 s. Every FMU (FMI 2.0 and 3.0, controllers and plant) takes that sequence: ticks are counted
  from the start to the absolute end of each step, with the tolerance of the communication point, so
  the clipped step is zero ticks, and the flight is the one of exact steps, bit for bit.
- A step beyond the stated maximum (doStep(0, 1e12), 1e300) is an error status at once, not days of
  ticks or an undefined double-to-long conversion.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from mbd.codegen.fmu.build import MAX_STEP_S, MAX_TIME_S, build_fmus, fmu_models

TICK = 0.0005
ALL = [(k, v) for k in fmu_models() for v in (2, 3)]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_fmus(tmp_path_factory.mktemp("fmu21"), echo=lambda *a: None)


class Fmu:
    """One instance in step mode at ``start`` (fmpy), its start values as inputs. What it logs: ``messages``
    (FMI 3.0) or printed by fmpy's FMI 2.0 logger (read with capsys)."""

    def __init__(self, path, version, where, start=0.0):
        self.md = read_model_description(str(path))
        self.messages = []
        cls = FMU2Slave if version == 2 else FMU3Slave
        self.fmu = cls(guid=self.md.guid, unzipDirectory=extract(str(path), str(where)),
                       modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="f21")
        if version == 3:
            self.fmu.instantiate(loggingOn=True, logMessage=lambda *a: self.messages.append(str(a)))
        else:
            self.fmu.instantiate(loggingOn=True)
        self.start(start)
        self.outputs = [v.valueReference for v in self.md.modelVariables if v.causality == "output"]
        self.time_vr = next(v.valueReference for v in self.md.modelVariables if v.causality == "independent")

    def start(self, start=0.0):
        """Initialization at ``start``, into step mode."""
        if isinstance(self.fmu, FMU2Slave):
            self.fmu.setupExperiment(startTime=start)
            self.fmu.enterInitializationMode()
        else:
            self.fmu.enterInitializationMode(startTime=start)
        self.fmu.exitInitializationMode()

    def logged(self, capsys) -> str:
        return " ".join(self.messages) + capsys.readouterr().out

    def get(self, vrs):
        f = self.fmu.getReal if isinstance(self.fmu, FMU2Slave) else self.fmu.getFloat64
        return np.array(f(vrs))

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def _omsimulator_steps(stop=30.0, h=TICK):
    """OMSimulator's communication points: it adds up its steps and, while below the stop time, steps on,
    clipping the step to the stop time (60000 steps of 0.5 ms end 2.46e-11 s short of 30 s)."""
    t, steps = 0.0, []
    for _ in range(round(stop / h)):
        steps.append((t, h))
        t += h
    steps.append((t, stop - t))
    return steps


def test_the_step_sequence_is_omsimulators():
    steps = _omsimulator_steps()
    assert len(steps) == 60001
    assert repr(steps[-1][0]) == "29.999999999975433" and steps[-1][1] == pytest.approx(2.46e-11, rel=1e-2)


@pytest.mark.parametrize("key, version", ALL)
def test_omsimulators_step_sequence_is_accepted_by_every_fmu(fmus, tmp_path, key, version):
    drift = Fmu(fmus[(key, version)], version, tmp_path / "d")
    exact = Fmu(fmus[(key, version)], version, tmp_path / "e")
    for t, h in _omsimulator_steps():
        drift.fmu.doStep(t, h)                       # the clipped last step raised FMICallException before
    for k in range(60000):
        exact.fmu.doStep(k * TICK, TICK)
    assert drift.get([drift.time_vr])[0] == 30.0 == exact.get([exact.time_vr])[0]
    a, b = drift.get(drift.outputs), exact.get(exact.outputs)
    assert a.view(np.uint64).tolist() == b.view(np.uint64).tolist()   # the same 60000 ticks, bit for bit
    drift.fmu.doStep(30.0, TICK)                                      # and on from the end
    exact.fmu.doStep(30.0, TICK)
    assert drift.get(drift.outputs).view(np.uint64).tolist() == exact.get(exact.outputs).view(np.uint64).tolist()
    drift.close()
    exact.close()


@pytest.mark.parametrize("key, version", ALL)
def test_a_step_shorter_than_the_tolerance_is_zero_ticks(fmus, tmp_path, capsys, key, version):
    f = Fmu(fmus[(key, version)], version, tmp_path / "z", start=2.0)   # ticks from the start time
    f.fmu.doStep(2.0, TICK)
    before = f.get(f.outputs + [f.time_vr])
    f.fmu.doStep(2.0 + TICK, 1e-12)
    after = f.get(f.outputs + [f.time_vr])
    assert after.view(np.uint64).tolist() == before.view(np.uint64).tolist() and after[-1] == 2.0 + TICK
    with pytest.raises(FMICallException):        # not a whole number of ticks: refused, as before
        f.fmu.doStep(2.0 + TICK + 1e-12, 0.0003)
    assert "whole number of 0.5 ms ticks" in f.logged(capsys)
    f.fmu.freeInstance()


# doStep(0, 1e12) ran for days (3,600 s of ticks take about a second): in a child, so that a regression fails
CHILD = """
import sys
from fmpy.fmi1 import FMICallException
sys.path.insert(0, {tests!r})
from test_hardening_fmu import Fmu
f = Fmu({path!r}, {version}, {where!r})
for h in (1e12, 1e300, float("inf"), {max_step!r} * (1 + 1e-15)):
    try:
        f.fmu.doStep(0.0, h)
    except FMICallException:
        f.fmu.reset()      # out of the error state
        f.start()
        continue
    sys.exit(f"doStep(0, {{h}}) was accepted")
"""


@pytest.mark.parametrize("key, version", ALL)
def test_a_step_beyond_the_maximum_is_an_error_at_once(fmus, tmp_path, key, version):
    code = textwrap.dedent(CHILD.format(tests=str(__import__("pathlib").Path(__file__).parent),
                                        path=str(fmus[(key, version)]), version=version, where=str(tmp_path / "m"),
                                        max_step=MAX_STEP_S))
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]


@pytest.mark.parametrize("version", [2, 3])
def test_the_limits_are_stated_in_the_messages(fmus, tmp_path, capsys, version):
    f = Fmu(fmus[("tde", version)], version, tmp_path / "a")
    with pytest.raises(FMICallException):
        f.fmu.doStep(0.0, 2 * MAX_STEP_S)     # (1e12 and more: in a child above)
    assert f"exceeds the maximum of {MAX_STEP_S:g} s" in f.logged(capsys)
    f.fmu.freeInstance()
    f = Fmu(fmus[("tde", version)], version, tmp_path / "b", start=MAX_TIME_S - TICK)
    f.fmu.doStep(MAX_TIME_S - TICK, TICK)                       # up to the latest time
    with pytest.raises(FMICallException):
        f.fmu.doStep(MAX_TIME_S, TICK)
    assert "after the latest time this FMU simulates" in f.logged(capsys)
    f.fmu.freeInstance()
    with pytest.raises(FMICallException):                      # a start beyond it (1e300: t + h == t)
        Fmu(fmus[("tde", version)], version, tmp_path / "c", start=1e300)


def test_a_step_of_the_maximum_is_accepted(fmus, tmp_path):
    f = Fmu(fmus[("tde", 2)], 2, tmp_path / "h")
    f.fmu.doStep(0.0, MAX_STEP_S)
    assert f.get([f.time_vr])[0] == MAX_STEP_S
    f.close()
