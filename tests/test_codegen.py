"""`make codegen`: committed output up to date, strict C, float purity, robustness,
and the generated code computing the same flights as the simulation."""
from __future__ import annotations

import dataclasses
import math
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from helpers import assert_same_bits, c_equals_casadi, float_within_tolerance, until_ground_contact

from mbd import backends
from mbd.codegen import describe as describe_mod
from mbd.codegen import generate as gen
from mbd.codegen.cmath import MATH_FUNCTIONS
from mbd.codegen.description import validate
from mbd.core.errors import ModelError
from mbd.core.fsutil import MARKER
from mbd.core.paths import generated as generated_dir
from mbd.models.controllers import CONTROLLERS
from mbd.models.vehicle import PLANTS
from mbd.sim.flights import fly
from mbd.sim.rollout import CASADI
from mbd.sim.scenario import PAPER_EXPERIMENTS, load_scenario
from mbd.sim.values import controller_values

ROOT = Path(__file__).resolve().parent.parent
GENERATED = generated_dir()
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Werror"]
LAWS = tuple(CONTROLLERS)          # every registered law gets every check
# each generated controller (both precisions) -> (its folder, the block that holds the motor limit)
CONTROLLER_MODELS = {f"{k}{suffix}": (k, CONTROLLERS[k].motor) for k in LAWS for suffix in ("", "_f32")}

# Float controller (backend c-float) against the double one (backend c): the tolerances of helpers.FLOAT_TOL.


@pytest.fixture(scope="module")
def generated():
    sysdesc, models, files = gen.generate()
    return models, files


def test_committed_generated_is_up_to_date(generated):
    _, files = generated
    committed = {str(p.relative_to(GENERATED)): p.read_text() for p in GENERATED.rglob("*")
                 if p.is_file() and p.name != MARKER}   # the output marker (mbd.core.fsutil) is no generated file
    assert sorted(committed) == sorted(files), "run `make codegen`: generated/ lists other files"
    stale = [k for k in files if committed[k] != files[k]]
    assert not stale, f"run `make codegen`: generated/ differs from the generator in {stale}"


def test_generation_is_byte_identical_twice(generated):
    _, _, again = gen.generate()
    assert again == generated[1]


def test_headers_carry_hash_version_and_units(generated):
    _, files = generated
    h = files["tde/tde.h"]
    assert re.search(r'#define TDE_MODEL_HASH "[0-9a-f]{64}"', h)
    assert '#define TDE_GENERATOR "mbd-codegen' in h
    assert "double KP_xy; /* [1/s] surface gain on position error, x and y; 0.0 .. 100.0 (gain) */" in h.replace(
        "tde_real", "double")
    assert "tde_real meas_gyro_x; /* [rad/s] gyro, body rates (x); valid -60.0 .. 60.0 */" in h
    assert "tde_real cmd_F_1; /* [N] thrust command, motor 1 */" in h
    # two models never share a hash: every law and every plant, double and float
    hashes = re.findall(r'MODEL_HASH "([0-9a-f]{64})"', "".join(v for k, v in files.items() if k.endswith(".h")))
    assert len(hashes) == len(set(hashes)) == len(CONTROLLER_MODELS) + 2 * len(PLANTS)


def test_float_variants_use_float_only(generated):
    _, files = generated
    f32 = {k: v for k, v in files.items() if "_f32" in k and not k.startswith("host/")}   # host: double I/O
    assert len(f32) == 3 * (len(CONTROLLERS) + len(PLANTS))     # .h, .c, _math.c of every law and plant
    double_math = re.compile(r"(?<![\w.])(" + "|".join(MATH_FUNCTIONS) + r")\(")
    double_literal = re.compile(r"(?<![\w.])\d+\.\d*(?:e[+-]?\d+)?(?![\w.f])")
    for name, text in f32.items():
        code = re.sub(r"\"[^\"\n]*\"", "\"\"", re.sub(r"/\*.*?\*/", "", text, flags=re.S))  # no comments, strings
        assert "double" not in code, name
        assert not double_math.findall(code), (name, double_math.findall(code)[:5])
        assert not double_literal.findall(code), (name, double_literal.findall(code)[:5])


def test_both_variants_compile_with_the_strict_warning_set(tmp_path):
    res = subprocess.run(["make", "-s", "-C", str(GENERATED), f"BUILD={tmp_path}", "-j2"], capture_output=True,
                         text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    libs = sorted(p.name for p in tmp_path.glob("*.a"))
    assert libs == sorted(f"lib{m}.a" for m in (*CONTROLLER_MODELS, "truth", "truth_f32", "euler", "euler_f32"))
    for lib in tmp_path.glob("*.a"):
        syms = subprocess.run(["nm", str(lib)], capture_output=True, text=True, check=True).stdout
        # no mutable globals (data or bss), no heap
        assert not re.search(r"^\S*\s+[DdBb] ", syms, re.M), (lib.name, "mutable global data")
        assert not re.search(r"\bU (malloc|calloc|realloc|free)\b", syms), (lib.name, "heap use")


def test_every_law_and_both_precisions_link_into_one_library():
    info = gen.build_host_library()
    syms = subprocess.run(["nm", "-D", "--defined-only", str(info.path)], capture_output=True, text=True,
                          check=True).stdout
    for prefix in CONTROLLER_MODELS:
        assert re.search(rf"\bT {prefix}_tick$", syms, re.M)


@pytest.mark.parametrize("model", sorted(CONTROLLER_MODELS))
def test_robust_to_bad_sensor_data_under_sanitizers(tmp_path, model):
    """NaN, Inf and huge inputs, random sequences, NULL and bad parameters, under ASan and UBSan."""
    key, motor_block = CONTROLLER_MODELS[model]
    folder = GENERATED / key
    exe = tmp_path / f"rob_{model}"
    cmd = ["cc", *STRICT[:4], "-g", "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
           f"-DFC={model}", f"-DFC_UPPER={model.upper()}", f"-DFMAX_BLOCK={motor_block}",
           f"-I{folder}", str(ROOT / "tests" / "c" / "fc_robustness.c"), str(folder / f"{model}.c"),
           str(folder / f"{model}_math.c"), "-lm", "-o", str(exe)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    res = subprocess.run([str(exe)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr[-3000:]
    n_pass, n_fail = map(int, re.search(r"(\d+) passed, (\d+) failed", res.stdout).groups())
    assert n_fail == 0 and n_pass > 200_000


def _flights():
    out = []
    for name in PAPER_EXPERIMENTS:
        sc = load_scenario(name)
        out += [sc.with_fault_duration(v) for v in sc.sweep_values] if sc.sweep_values else [sc]
    return out


@pytest.mark.parametrize("controller", LAWS)
def test_double_c_backend_equals_the_simulation_bit_for_bit(controller):
    """Every flight of `make sil`, every registered law: the generated double C computes the CasADi rollout's
    every logged signal with the same bits (up to ground contact, for the shutdowns that end on the ground: at
    impact the accelerometer leaves its valid range and the generated controller refuses it by design)."""
    values = controller_values((controller,))[controller]
    for sc in _flights():
        c_equals_casadi(sc, controller, values)


def test_double_c_backend_equals_the_simulation_on_the_euler_plant_and_literal_laws():
    """The literal laws fly generated C of their own (their switches folded, generated into the cache)."""
    sc = load_scenario("crash_recovery")
    for plant, variant in (("euler", "refined"), ("truth", "literal")):
        values = controller_values(("tde",), variant)["tde"]
        ra = fly(sc, "tde", values, plant, CASADI)
        rc = fly(sc, "tde", values, plant, backends.get("c"))
        a, b = until_ground_contact(ra, ra.log, rc.log)
        assert len(a) > 1000
        assert_same_bits(a, b, ra.names, f"{plant}/{variant}")
        assert rc.meta["switches"]["fntsm_tde.att_form"] == ("euler_axis" if variant == "literal" else "quaternion")


@pytest.mark.parametrize("controller", LAWS)
def test_float_backend_metrics_stay_within_tolerances(controller):
    values = controller_values((controller,))[controller]
    for sc in _flights():
        float_within_tolerance(sc, controller, values)


# --- bad model input and interrupted runs --------------------------------------
@pytest.mark.parametrize("edit, message", [
    (lambda d: dataclasses.replace(d, inputs=(dataclasses.replace(d.inputs[0], name="1ref"),) + d.inputs[1:]),
     "input name '1ref' is not a valid C identifier"),
    (lambda d: dataclasses.replace(d, inputs=d.inputs + (d.inputs[0],)), "duplicate input name 'ref_pos_x'"),
    (lambda d: dataclasses.replace(d, steps=(dataclasses.replace(
        d.steps[0], params=(dataclasses.replace(d.steps[0].params[0], default=math.nan),) + d.steps[0].params[1:]),)
        + d.steps[1:]), "parameter 'KP_xy' has a non-finite default"),
    (lambda d: dataclasses.replace(d, steps=(dataclasses.replace(
        d.steps[0], params=(dataclasses.replace(d.steps[0].params[0], default=1e6),) + d.steps[0].params[1:]),)
        + d.steps[1:]), "parameter 'KP_xy' default 1000000.0 is outside its range"),
    (lambda d: dataclasses.replace(d, prefix="int"), "prefix name 'int' is not a valid C identifier"),
])
def test_bad_model_input_is_refused_before_anything_is_written(tmp_path, monkeypatch, edit, message):
    def edited(desc):   # the double TDE controller's description, made bad
        return validate(edit(desc) if desc.prefix == "tde" else desc)
    tde = describe_mod.controller_model("tde", describe_mod.Variant.named("tde", "refined"), "f64").desc
    with pytest.raises(ModelError, match=re.escape(message)):
        validate(edit(tde))
    monkeypatch.setattr(describe_mod, "validate", edited)
    out = tmp_path / "generated"
    with pytest.raises(ModelError, match=re.escape(message)):
        gen.run_codegen(out, build=False, echo=lambda *a: None)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_interrupted_run_leaves_the_previous_output_untouched(tmp_path, monkeypatch, generated):
    out = tmp_path / "generated"
    shutil.copytree(GENERATED, out)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    real_write = Path.write_text
    calls = {"n": 0}

    def flaky(self, *a, **k):
        calls["n"] += 1
        if calls["n"] == 5:
            raise KeyboardInterrupt("interrupted")
        return real_write(self, *a, **k)
    monkeypatch.setattr(Path, "write_text", flaky)
    with pytest.raises(KeyboardInterrupt):
        gen.write_tree(generated[1], out)
    monkeypatch.undo()
    after = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["generated"], "temporary folder left behind"


def test_generated_c_api_scheduling_matches_design_rates(generated):
    _, files = generated
    h = files["tde/tde.h"]
    assert "#define TDE_FRAME_TICKS 40" in h
    assert "#define TDE_FPID_TDE_EVERY 8" in h and "#define TDE_FNTSM_TDE_EVERY 5" in h
    assert "#define TDE_TICK_S 0.0005" in h
