"""Typed parameters, qualified keys, and the controllers' nominal model kept apart from the truth plant."""
from __future__ import annotations

import json

import numpy as np
import pytest

from mbd.app.sil import run_sil
from mbd.core.errors import ModelError
from mbd.core.params import gain, limit, switch
from mbd.core.paramset import parse_assignments
from mbd.models.parameters import space
from mbd.sim.flights import fly, simulator
from mbd.sim.rollout import CASADI
from mbd.sim.scenario import parse_scenario
from mbd.sim.values import controller_values, flight_values


def test_a_switch_takes_its_names_or_integers_and_nothing_else():
    p = switch("att_form", ("euler_axis", "euler_vector", "body_rates"), "body_rates", "")
    assert p.default == 2 and p.parse("euler_vector", "t") == 1 and p.parse(0, "t") == 0 and p.parse("2", "t") == 2
    for bad in (1.5, "1.5", 3, -1, "quaternion", True, None):
        with pytest.raises(ModelError, match=r"is not one of euler_axis \(0\) \| euler_vector \(1\) \| body_rates \(2\)"):
            p.parse(bad, "t")


def test_kinds_are_checked_where_they_are_declared():
    with pytest.raises(ModelError, match="declares its tuning interval"):
        gain("k", "1", 0, 1, "", None)
    with pytest.raises(ModelError, match="is not inside"):
        gain("k", "1", 0, 1, "", (0.5, 2.0, "lin"))
    with pytest.raises(ModelError, match="log needs a positive low end"):
        gain("k", "1", 0, 1, "", (0.0, 1.0, "log"))
    assert limit("t", "rad", 0.1, 1.0, "").kind == "limit"


def test_every_block_parameter_is_typed_and_model_values_come_from_the_nominal_model():
    sp = space("tde")
    kinds = {k: p.kind for k, p in sp.table.items()}
    assert kinds["fpid_tde.m_bar"] == "gain" and kinds["fpid_tde.tilt_max"] == "limit"
    assert kinds["fntsm_tde.att_form"] == "switch" and kinds["truth.m"] == "physical"
    assert kinds["nominal.F_max"] == "physical"
    assert set(sp.model_refs) == {"fpid_tde.g", "fpid_tde.m", "fpid_tde.F_max", "fpid_tde.tau_motor",
                                  "fntsm_tde.l", "fntsm_tde.F_max", "fntsm_tde.tau_motor"} | {
        f"fntsm_tde.rotor_{i}_{c}" for i in range(1, 5)
        for c in ("px", "py", "pz", "km", "f_max_scale", "tau_scale")}   # the nominal rotors
    assert sp.nominal_key("fntsm_tde.rotor_1_km") == "nominal.rotor_1_km"
    with pytest.raises(ModelError, match="set nominal.F_max instead"):
        sp.param("fntsm_tde.F_max", "--set")


def test_assignments_need_a_key_and_a_value():
    assert parse_assignments(["fpid_tde.m_bar = 0.5", "fntsm_tde.att_form=euler_vector"]) == {
        "fpid_tde.m_bar": "0.5", "fntsm_tde.att_form": "euler_vector"}
    for bad in ("m_bar", "=3", "fpid_tde.m_bar="):
        with pytest.raises(ModelError, match="expected key=value"):
            parse_assignments([bad])


MISMATCHED = {"name": "mismatched_hover", "duration_s": 2.0, "start": {"position_m": [0.0, 0.0, 2.0]},
              "reference": {"kind": "hold", "position_m": [0.0, 0.0, 2.0]},
              "plant_overrides": {"m": 1.1, "F_max": 5.0, "tau_motor": 0.05}}


def _vector(controller, values):
    sim = simulator("truth", controller, CASADI, values)
    return dict(zip(sim.loop.params.names, sim.param_vector(values)))


@pytest.mark.parametrize("controller", ["tde", "pid"])
def test_plant_overrides_change_the_truth_plant_only(controller):
    base = controller_values((controller,))[controller]
    sc = parse_scenario(MISMATCHED, "test")
    vals = flight_values(base, sc)
    vec = _vector(controller, vals)
    assert (vec["truth.m"], vec["truth.F_max"], vec["truth.tau_motor"]) == (1.1, 5.0, 0.05)
    model_keys = [k for k in vec if not k.startswith("truth.") and k.split(".")[1] in ("m", "F_max", "tau_motor")]
    assert model_keys   # the controller has such model values, and they are the nominal ones
    for k in model_keys:
        assert vec[k] == base[f"nominal.{k.split('.')[1]}"], k
    res = fly(sc, controller, base)
    rec = res.meta["model"]
    assert rec["truth"]["m"] == 1.1 and rec["nominal"]["m"] == base["nominal.m"] == 0.752
    assert rec["mismatch"]["F_max"] == pytest.approx(5.0 / base["nominal.F_max"])


def test_set_nominal_changes_what_the_controller_believes_only():
    vals = controller_values(("tde",), overrides={"nominal.m": "0.9", "nominal.F_max": "7"})["tde"]
    vec = _vector("tde", vals)
    assert vec["fpid_tde.m"] == 0.9 and vec["fpid_tde.F_max"] == vec["fntsm_tde.F_max"] == 7.0
    assert vec["truth.m"] == 0.752 and vec["truth.F_max"] == 6.45


def test_summary_records_truth_nominal_and_mismatch(tmp_path):
    path = tmp_path / "mismatched_hover.toml"
    path.write_text('name = "mismatched_hover"\nduration_s = 2.0\n[start]\nposition_m = [0.0, 0.0, 2.0]\n'
                    '[reference]\nkind = "hold"\nposition_m = [0.0, 0.0, 2.0]\n'
                    '[plant_overrides]\nm = 1.1\nF_max = 5.0\ntau_motor = 0.05\n')
    out = tmp_path / "out"
    run_sil((str(path),), ("pid", "tde"), out=out, make_plots=False, echo=lambda *a: None,
            overrides={"nominal.Jzz": "0.012"})
    doc = json.loads((out / "summary.json").read_text())
    for ctrl in ("pid", "tde"):
        m = doc["models"]["mismatched_hover"][ctrl]
        assert m["truth"]["m"] == 1.1 and m["nominal"]["m"] == 0.752
        assert m["truth"]["Jzz"] == 0.0104 and m["nominal"]["Jzz"] == 0.012
        assert m["mismatch"]["tau_motor"] == pytest.approx(0.05 / 0.03)
        npz = np.load(out / f"mismatched_hover_{ctrl}.npz")
        meta = json.loads(str(npz["meta"]))
        assert meta["model"]["nominal"]["F_max"] == 6.45 and meta["model"]["truth"]["F_max"] == 5.0


def test_a_valid_nominal_file_is_what_the_controllers_believe(tmp_path):
    """`mbd sil --nominal FILE` (two nominal values in the file): the flight equals the one with the same values
    given by `--set nominal.*` bit for bit, records them as the nominal model beside the unchanged truth
    plant, and differs from the flight on the vehicle file's nominal model (the motor-lag model of the TDE
    memory uses the believed tau_motor)."""
    from helpers import assert_same_bits, mbd

    nominal = tmp_path / "nominal.toml"
    nominal.write_text('[m]\nvalue = 0.9\nunit = "kg"\nsource = "a heavier airframe, as believed"\n\n'
                       '[tau_motor]\nvalue = 0.04\nunit = "s"\nsource = "slower motors, as believed"\n')
    common = ("sil", "--scenario", "crash_recovery", "--controller", "tde", "--no-plots")
    runs = {"file": ("--nominal", str(nominal)), "set": ("--set", "nominal.m=0.9", "--set", "nominal.tau_motor=0.04"),
            "default": ()}
    logs, metas = {}, {}
    for key, extra in runs.items():
        res = mbd(*common, *extra, "--out", str(tmp_path / key))
        assert res.returncode == 0, res.stderr
        with np.load(tmp_path / key / "crash_recovery_tde.npz") as z:
            logs[key], metas[key] = z["log"], json.loads(str(z["meta"]))
    assert_same_bits(logs["file"], logs["set"], None, "--nominal FILE vs --set nominal.*")
    model = metas["file"]["model"]
    assert model["nominal"]["m"] == 0.9 and model["nominal"]["tau_motor"] == 0.04
    assert model["truth"]["m"] == 0.752 and model["truth"]["tau_motor"] == 0.03 and model["mismatch"]["m"] == 0.752 / 0.9
    assert model["nominal"]["F_max"] == metas["default"]["model"]["nominal"]["F_max"]   # the rest: the vehicle's
    assert not np.array_equal(logs["file"], logs["default"])
    summary = json.loads((tmp_path / "file" / "summary.json").read_text())
    assert summary["meta"]["nominal_file"] == str(nominal)
