"""`make codegen`: the flight controllers and plants as C, from the description and templates.

CasADi emits the math of each step function (through mbd.cbuild, the same path
as the simulator); Jinja renders everything else from the description alone.
Each model comes in a `double` and a `float` variant; the float variant is made
single-precision in the generator (float math functions, float literals), never
by hand. Output is written to a temporary folder and swapped in whole, so an
interrupted run leaves the previous output untouched.
"""
from __future__ import annotations

import json
import math
import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import jinja2

from mbd import cbuild
from mbd.codegen.description import (ControllerDesc, PlantDesc, controller_description, plant_description,
                                     validate, with_hash)
from mbd.compose import compose
from mbd.fsutil import swap_in, temp_dir_beside
from mbd.integrators import rk4_tick
from mbd.models.controllers import CONTROLLERS
from mbd.models.vehicle import PLANTS
from mbd.simulate import PLANT_DT_S, load_gains, load_vehicle

ROOT = Path(__file__).resolve().parent.parent
TEMPLATES = ROOT / "templates"
GENERATED = ROOT / "generated"
PRECISIONS = {"f64": "double", "f32": "float"}   # variant suffix -> C type
LOG_EVERY = 5
MATH_FUNCTIONS = ("sin cos tan asin acos atan atan2 sinh cosh tanh exp log log10 pow sqrt fabs fmax fmin floor "
                  "ceil fmod erf").split()


# --- CasADi math --------------------------------------------------------------
def _renamed(fn: ca.Function, name: str) -> ca.Function:
    sx_in = fn.sx_in()
    return ca.Function(name, sx_in, fn.call(sx_in), fn.name_in(), fn.name_out())


def to_single_precision(src: str) -> str:
    """Float math functions and float literals: no silent promotion to double."""
    src = re.sub(r"(?<![\w.])(" + "|".join(MATH_FUNCTIONS) + r")\(", lambda m: m.group(1) + "f(", src)
    src = re.sub(r"(?<![\w.])(\d+\.\d*(?:e[+-]?\d+)?)(?![\w.])", r"\1f", src)
    return src


def emit_math(functions: list[ca.Function], name: str, real: str) -> str:
    """C of ``functions`` for ``real`` (double or float), clean under -Wall -Wextra -Wconversion."""
    src = cbuild.emit_c(functions, name, {"casadi_real": real, "casadi_int": "int", "with_header": False,
                                          "prefix": f"{name}_"})
    # CasADi's internal functions do not use all of their arguments
    src = re.sub(r"(static int casadi_f\d+\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
                 r"casadi_real\* w, int mem\) \{\n)", r"\1  (void)iw; (void)w; (void)mem;\n", src)
    src = re.sub(r"(_release\(int mem\) \{\n)", r"\1  (void)mem;\n", src)
    if real == "float":
        src = to_single_precision(src)
        # fminf/fmaxf are library calls on a Cortex-M4F (about 40 instructions in newlib); a
        # comparison is a few. Same result for ordered operands; inputs are validated upstream and
        # a non-finite output is refused by the controller's tick.
        src = src.replace("  return fmaxf(x, y);", "  return x > y ? x : y;")
        src = src.replace("  return fminf(x, y);", "  return x < y ? x : y;")
        leftover = re.findall(r"(?<![\w.])(?:" + "|".join(MATH_FUNCTIONS) + r")\(", src)
        if leftover:  # pragma: no cover - guards the substitution above
            raise RuntimeError(f"{name}: double math left in the float variant: {sorted(set(leftover))}")
    return src


# --- models -------------------------------------------------------------------
@dataclass
class Model:
    desc: ControllerDesc | PlantDesc
    functions: list[ca.Function]
    kind: str            # "controller" | "plant"
    key: str             # controller or plant name (tde, pid, truth, euler)
    variant: str         # f64 | f32
    real: str


def _prefix(key: str, variant: str) -> str:
    return key if variant == "f64" else f"{key}_{variant}"


def build_models(vehicle: dict[str, float] | None = None) -> list[Model]:
    vehicle = vehicle or load_vehicle()
    models = []
    for key, kind in CONTROLLERS.items():
        blocks = [kind.position(), kind.attitude()]
        gains = load_gains(key)
        values = {b.name: {p.name: gains.get(p.name, vehicle.get(p.name)) for p in b.params
                           if p.name in gains or p.name in vehicle} for b in blocks}
        att = blocks[-1]
        for variant, real in PRECISIONS.items():
            prefix = _prefix(key, variant)
            fns = {b.name: _renamed(b.step, f"{prefix}_{b.name}_step") for b in blocks}
            desc = controller_description(prefix, kind.label, blocks, PLANT_DT_S, values, fns,
                                          tuple(s.name for s in att.outputs if s.name.startswith("cmd_F_")),
                                          (att.name, "F_max"), frozenset(vehicle))
            models.append(Model(desc, list(fns.values()), "controller", key, variant, real))
    for key, make in PLANTS.items():
        plant = make()
        for variant, real in PRECISIONS.items():
            prefix = _prefix(key, variant)
            tick = _renamed(rk4_tick(plant, PLANT_DT_S), f"{prefix}_tick_rk4")
            out = _renamed(plant.out, f"{prefix}_sensors")
            desc = plant_description(prefix, plant, PLANT_DT_S, vehicle, tick, out)
            models.append(Model(desc, [tick, out], "plant", key, variant, real))
    return models


# --- rendering ------------------------------------------------------------------
def _lit(real: str):
    def lit(v: float) -> str:
        if not math.isfinite(v):
            raise ValueError(f"non-finite literal {v}")
        s = repr(float(v))
        if "e" not in s and "." not in s:
            s += ".0"
        return s + ("f" if real == "float" else "")
    return lit


def _env() -> jinja2.Environment:
    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(TEMPLATES)), undefined=jinja2.StrictUndefined,
                              keep_trailing_newline=True, trim_blocks=False, lstrip_blocks=False)


def _ms(s: float) -> str:
    return f"{s * 1e3:g}"


def _view(desc) -> dict:
    """Description as template data, with a few derived fields."""
    d = json.loads(json.dumps(desc.to_dict()))

    def fin(sig):
        sig["lo_finite"] = isinstance(sig.get("lo"), float) and math.isfinite(sig["lo"])
        return sig
    for key in ("inputs", "outputs", "states"):
        if key in d:
            d[key] = [fin(s) for s in d[key]]
    for st in d.get("steps", []):
        st["period_ms"] = _ms(st["period_s"])
    return d


def render_model(env: jinja2.Environment, m: Model) -> dict[str, str]:
    d = _view(m.desc)
    p = m.desc.prefix
    funcs = [f for f in m.functions]
    ctx = dict(d=d, p=p, P=p.upper(), real=m.real, lit=_lit(m.real),
               sz_arg=max(f.sz_arg() for f in funcs), sz_res=max(f.sz_res() for f in funcs),
               sz_iw=max(1, max(f.sz_iw() for f in funcs)), sz_w=max(1, max(f.sz_w() for f in funcs)))
    files = {}
    if m.kind == "controller":
        ctx["tick_ms"] = _ms(m.desc.tick_s)
        files[f"{m.key}/{p}.h"] = env.get_template("controller.h.j2").render(**ctx)
        files[f"{m.key}/{p}.c"] = env.get_template("controller.c.j2").render(**ctx)
    else:
        ctx["dt_ms"] = _ms(m.desc.dt_s)
        files[f"plant/{p}.h"] = env.get_template("plant.h.j2").render(**ctx)
        files[f"plant/{p}.c"] = env.get_template("plant.c.j2").render(**ctx)
    folder = m.key if m.kind == "controller" else "plant"
    files[f"{folder}/{p}_math.c"] = emit_math(m.functions, f"{p}_math", m.real)
    return files


def _rollout_context(models: list[Model]) -> list[dict]:
    ctrls = {(m.key, m.variant): m for m in models if m.kind == "controller"}
    plants = {m.key: m for m in models if m.kind == "plant" and m.variant == "f64"}
    out = []
    for (ckey, variant), cm in sorted(ctrls.items()):
        kind = CONTROLLERS[ckey]
        blocks = [kind.position(), kind.attitude()]
        for pkey, pm in sorted(plants.items()):
            loop = compose(PLANTS[pkey](), blocks, PLANT_DT_S, LOG_EVERY)
            exo = {n: j for j, n in enumerate(loop.exo.names)}
            cd: ControllerDesc = cm.desc
            pd: PlantDesc = pm.desc
            ctrl_out = [o.name for o in cd.outputs]
            ctrl_params, i = [], len(pd.params)
            for st in cd.steps:
                for q in st.params:
                    ctrl_params.append((st.block, q.name, i)); i += 1
            ctrl_x0, i = [], len(pd.states)
            for st in cd.steps:
                for s in st.states:
                    ctrl_x0.append((st.block, "x", s.name, i)); i += 1
                for s in st.outputs:
                    ctrl_x0.append((st.block, "y", s.name, i)); i += 1
            sample = " || ".join(sorted({f"k % {st.every_ticks} == 0" for st in cd.steps} | {f"k % {LOG_EVERY} == 0"}))
            out.append(dict(
                name=f"{pkey}_{ckey}" + ("" if variant == "f64" else f"_{variant}"), plant=pd.prefix, ctrl=cd.prefix,
                real=cm.real, n_exo=len(exo), n_log=len(loop.log), n_plant_states=len(pd.states),
                plant_params=[q.name for q in pd.params], ctrl_params=ctrl_params, ctrl_x0=ctrl_x0,
                plant_states=[s.name for s in pd.states], plant_outputs=[s.name for s in pd.outputs],
                ctrl_outputs=ctrl_out,
                plant_exo=[(s.name, exo[s.name]) for s in pd.inputs if s.name in exo],
                plant_cmd=[s.name for s in pd.inputs if s.name not in exo],
                ctrl_in=[(s.name, "exo", exo[s.name]) if s.name in exo else (s.name, "plant", -1) for s in cd.inputs],
                sample_condition=sample,
                copy_fn="copy_double_to_double" if cm.real == "double" else "copy_float_to_double",
                log_names=list(loop.log.names)))
    return out


def _locals_per_function(src: str) -> list[int]:
    """Scalar temporaries declared by each CasADi function body, in order."""
    counts = []
    for body in re.findall(r"static int casadi_f\d+\(.*?\n\}\n", src, re.S):
        counts.append(sum(len(d.split(",")) for d in re.findall(r"casadi_real (a\d+(?:, a\d+)*);", body)))
    return counts


def _report_context(models: list[Model], files: dict[str, str]) -> dict:
    rows = []
    for m in models:
        folder = m.key if m.kind == "controller" else "plant"
        locals_ = _locals_per_function(files[f"{folder}/{m.desc.prefix}_math.c"])
        real_bytes = 8 if m.real == "double" else 4
        for f, n_loc in zip(m.functions, locals_):
            rows.append(dict(model=m.desc.prefix, function=f.name(), ops=f.n_instructions(), sz_arg=f.sz_arg(),
                             sz_res=f.sz_res(), sz_iw=f.sz_iw(), sz_w=f.sz_w(),
                             locals_bytes=n_loc * real_bytes))
    sizes = {path: (len(text.encode()), text.count("\n")) for path, text in sorted(files.items())}
    ctrl = [m for m in models if m.kind == "controller" and m.variant == "f64"]
    plants = [m for m in models if m.kind == "plant" and m.variant == "f64"]
    return dict(rows=rows, sizes=sizes, controllers=[_view(m.desc) for m in ctrl],
                plants=[_view(m.desc) for m in plants], generator=models[0].desc.generator)


def render_all(models: list[Model]) -> dict[str, str]:
    """Every generated file: relative path -> text (deterministic)."""
    env = _env()
    files: dict[str, str] = {}
    for m in models:
        files.update(render_model(env, m))
    rollouts = _rollout_context(models)
    benches = [dict(ctrl=m.desc.prefix, real=m.real, steps=[st.block for st in m.desc.steps])
               for m in models if m.kind == "controller"]
    files["host/mbd_rollout.c"] = env.get_template("rollout.c.j2").render(
        rollouts=rollouts, benches=benches, generator=models[0].desc.generator, log_every=LOG_EVERY)
    files["description.json"] = json.dumps({m.desc.prefix: m.desc.to_dict() for m in models}, indent=1,
                                           sort_keys=True) + "\n"
    lib_files = sorted(k for k in files if k.endswith(".c") and not k.startswith("host/"))
    files["Makefile"] = env.get_template("Makefile.j2").render(
        controllers=[m.desc.prefix for m in models if m.kind == "controller"],
        plants=[m.desc.prefix for m in models if m.kind == "plant"],
        models=[(m.desc.prefix, m.key if m.kind == "controller" else "plant") for m in models],
        lib_files=lib_files, generator=models[0].desc.generator)
    files["REPORT.md"] = env.get_template("REPORT.md.j2").render(**_report_context(models, files))
    labels = {m.desc.prefix: f"{m.kind}: {m.desc.label} ({m.real})" for m in models}
    files["README.md"] = env.get_template("README.md.j2").render(
        models=[(m.desc.prefix, m.key if m.kind == "controller" else "plant") for m in models], labels=labels,
        generator=models[0].desc.generator)
    return files


def generate_models(vehicle=None) -> tuple[list[Model], dict[str, str]]:
    models = build_models(vehicle)
    hashed = []
    for m in models:
        validate(m.desc)
        src = [emit_math(m.functions, f"{m.desc.prefix}_math", m.real)]
        m.desc = with_hash(m.desc, src)
        hashed.append(m)
    return hashed, render_all(hashed)


def write_tree(files: dict[str, str], out: Path) -> None:
    """Write all files to a temporary sibling folder, then swap it in whole."""
    tmp = temp_dir_beside(out)
    try:
        for rel, text in files.items():
            path = tmp / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
        swap_in(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def host_sources(root: Path = GENERATED) -> list[Path]:
    return sorted(p for p in Path(root).rglob("*.c"))


def build_host_library(root: Path = GENERATED) -> cbuild.BuildInfo:
    """Shared library of every generated controller, plant and rollout (host)."""
    dirs = sorted({p.parent for p in host_sources(root)})
    return cbuild.compile_files(host_sources(root), "mbd_host", include_dirs=dirs)


def run_codegen(out: Path = GENERATED, build: bool = True, echo=print) -> dict:
    t0 = time.perf_counter()
    models, files = generate_models()
    write_tree(files, out)
    t_gen = time.perf_counter() - t0
    echo(f"generated {len(files)} files into {out} in {t_gen:.2f} s")
    info = None
    if build:
        info = build_host_library(out)
        echo(f"host library {info.path} ({'compiled in %.2f s' % info.seconds if info.compiled else 'cached'})")
    return {"files": sorted(files), "seconds": time.perf_counter() - t0, "library": info}
