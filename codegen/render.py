"""Render every generated file from the description (templates/, Jinja) and the emitted math."""
from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import jinja2

from mbd.codegen.description import ControllerDesc, LoopDesc, PlantDesc, SystemDesc
from mbd.core import paths
from mbd.models.controllers import CONTROLLERS


def lit(real: str):
    """A C literal of a finite value in ``real`` (float literals carry the f suffix)."""
    def fmt(v: float) -> str:
        if not math.isfinite(v):
            raise ValueError(f"non-finite literal {v}")
        s = repr(float(v))
        if "e" not in s and "." not in s:
            s += ".0"
        return s + ("f" if real == "float" else "")
    return fmt


def env(folder: Path | None = None) -> jinja2.Environment:
    folder = folder or paths.templates()
    return jinja2.Environment(loader=jinja2.FileSystemLoader(str(folder)), undefined=jinja2.StrictUndefined,
                              keep_trailing_newline=True, trim_blocks=False, lstrip_blocks=False)


def _bits(f32: bool):
    """The bit pattern of a finite value in the model's precision, as a C integer literal."""
    def fmt(v: float) -> str:
        if f32:
            return f"0x{struct.unpack('<I', struct.pack('<f', v))[0]:08X}u"
        return f"0x{struct.unpack('<Q', struct.pack('<d', v))[0]:016X}u"
    return fmt


def _ms(s: float) -> str:
    return f"{s * 1e3:g}"


def view(desc: ControllerDesc | PlantDesc) -> dict:
    """The description as template data, with a few derived fields."""
    d = json.loads(json.dumps(desc.to_dict()))

    def fin(sig):
        sig["lo_finite"] = isinstance(sig.get("lo"), float) and math.isfinite(sig["lo"])
        return sig
    for key in ("inputs", "outputs", "states"):
        if key in d:
            d[key] = [fin(s) for s in d[key]]
    if isinstance(desc, ControllerDesc):
        d["tick_s"], d["frame_ticks"] = desc.tick_s, desc.frame_ticks
        inputs = {s["name"]: s for s in d["inputs"]}
        for st in d["steps"]:
            st["external"] = [inputs[n] for n, src in st["inputs"] if src == "in"]
            st["has_motors"] = any(o["name"] in desc.motor_outputs for o in st["outputs"])
            held = sorted({src[5:] for _, src in st["inputs"] if src.startswith("held:")})
            if len(held) > 1:
                raise ValueError(f"{desc.prefix}: block {st['block']} reads the outputs of several blocks")
            st["held_from"] = held[0] if held else ""
            st["n_derived"] = st["function"]["n_derived"]
    for st in d.get("steps", []):
        st["period_ms"] = _ms(st["period_s"])
    return d


def render_model(e: jinja2.Environment, desc, math_src: str) -> dict[str, str]:
    d = view(desc)
    p = desc.prefix
    f32 = desc.real == "float"
    ctx = dict(d=d, p=p, P=p.upper(), real=desc.real, lit=lit(desc.real), uint="uint32_t" if f32 else "uint64_t",
               abs_mask="0x7FFFFFFFu" if f32 else "0x7FFFFFFFFFFFFFFFu", bits=_bits(f32))
    folder = desc.key if desc.kind == "controller" else "plant"
    files = {}
    if desc.kind == "controller":
        ctx["tick_ms"] = _ms(desc.tick_s)
        sch = desc.schedule
        ctx["due"] = [str(sum(1 << i for i, b in enumerate(sch.blocks) if b in sch.due(k)))
                      for k in range(sch.frame_ticks)]
        files[f"{folder}/{p}.h"] = e.get_template("controller.h.j2").render(**ctx)
        files[f"{folder}/{p}.c"] = e.get_template("controller.c.j2").render(**ctx)
    else:
        ctx["dt_ms"] = _ms(desc.dt_s)
        files[f"{folder}/{p}.h"] = e.get_template("plant.h.j2").render(**ctx)
        files[f"{folder}/{p}.c"] = e.get_template("plant.c.j2").render(**ctx)
    files[f"{folder}/{p}_math.c"] = math_src
    return files


def rollout_context(lp: LoopDesc, cd: ControllerDesc, pd: PlantDesc) -> dict:
    """The host closed loop of ``lp``: everything the template needs, from the loop's layout."""
    lay = lp.layout
    exo = {n: j for j, n in enumerate(lay.exo.names)}
    n_pp = len(pd.params)
    ctrl_params = [(name.split(".", 1)[0], name.split(".", 1)[1], i)
                   for i, name in enumerate(lay.params.names) if i >= n_pp]
    ctrl_x0 = []
    for i, name in enumerate(lay.state.names):
        if i < len(pd.states):
            continue
        blk, rest = name.split(".", 1)
        ctrl_x0.append((f"fc.out.{rest[4:]}" if rest.startswith("out.") else f"{cd.prefix.upper()}_STATE_{blk.upper()}(&fc)->{rest}", i))
    log_names = ([s.name for s in pd.states] + [s.name for s in pd.outputs] + [s.name for s in cd.outputs])
    if tuple(log_names) != lay.log.names or [q.name for q in pd.params] != [n.split(".", 1)[1] for n in
                                                                            lay.params.names[:n_pp]]:
        raise ValueError(f"loop {lp.name}: the layout does not match the plant and controller descriptions")
    every = sorted(set(cd.schedule.every) | {lay.log_every})
    return dict(name=lp.name, plant=pd.prefix, ctrl=cd.prefix, real=cd.real, n_exo=len(exo), n_log=len(lay.log),
                n_plant_states=len(pd.states), plant_params=[q.name for q in pd.params], ctrl_params=ctrl_params,
                ctrl_x0=ctrl_x0, plant_states=[s.name for s in pd.states], plant_outputs=[s.name for s in pd.outputs],
                ctrl_outputs=[o.name for o in cd.outputs],
                plant_exo=[(n, exo[n]) for n, src in lay.plant_inputs if src == "exo"],
                plant_cmd=[n for n, src in lay.plant_inputs if src == "controller"],
                ctrl_in=[(n, "exo", exo[n]) if src == "exo" else (n, "plant", -1) for n, src in lay.ctrl_inputs],
                sample_condition=" || ".join(f"k % {n} == 0" for n in every), log_every=lay.log_every,
                copy_fn="copy_double_to_double" if cd.real == "double" else "copy_float_to_double")


def report_context(sysdesc: SystemDesc, models, files: dict[str, str]) -> dict:
    rows = []
    for m in models:
        real_bytes = 8 if m.desc.real == "double" else 4
        for f in m.functions:
            body = m.stats[f.name()]
            rows.append(dict(model=m.desc.prefix, function=f.name(), ops=f.n_instructions(),
                             locals_bytes=body.n_locals * real_bytes,
                             calls=", ".join(f"{k} {v}" for k, v in sorted(body.math_calls.items())) or "-"))
    sizes = {path: (len(text.encode()), text.count("\n")) for path, text in sorted(files.items())}
    ctrl = [c for c in sysdesc.controllers.values() if c.precision == "f64"]
    plants = [p for p in sysdesc.plants.values() if p.precision == "f64"]
    return dict(rows=rows, sizes=sizes, controllers=[view(c) for c in ctrl], plants=[view(p) for p in plants],
                generator=sysdesc.generator, unfolded=unfolded_counts(sysdesc), design_map=design_map(sysdesc))


def design_map(sysdesc: SystemDesc) -> list[tuple[str, str, str]]:
    """Where the design page lives in the code: the rows each law of the tree states, in registry order."""
    keys = {c.key for c in sysdesc.controllers.values()}
    rows: list[tuple[str, str, str]] = []
    for key in (k for k in CONTROLLERS if k in keys):
        rows += [r for r in CONTROLLERS[key].design_map if r not in rows]
    return rows


def unfolded_counts(sysdesc: SystemDesc) -> dict[str, int]:
    """Operations per step of each block before its switches were folded (every branch computed)."""
    out = {}
    for key in sorted({c.key for c in sysdesc.controllers.values()}):
        for b in CONTROLLERS[key].blocks():
            out[b.name] = b.step.n_instructions()
    return out


def render_all(sysdesc: SystemDesc, models) -> dict[str, str]:
    """Every generated file: relative path -> text (deterministic)."""
    e = env()
    files: dict[str, str] = {}
    for m in models:
        files.update(render_model(e, m.desc, m.math))
    rollouts = [rollout_context(lp, sysdesc.controllers[lp.controller], sysdesc.plants[lp.plant])
                for _, lp in sorted(sysdesc.loops.items())]
    # a hover input for the step timings: only the fields a controller has (a folded law reads fewer)
    hover = {"ref_pos_z": 5, "meas_pos_z": 5, "meas_acc_z": 9.8, "meas_q_w": 1}
    benches = [dict(ctrl=c.prefix, real=c.real, steps=[st.block for st in c.steps],
                    hover=[(s.name, v) for s in c.inputs for n, v in hover.items() if s.name == n])
               for _, c in sorted(sysdesc.controllers.items())]
    for r in rollouts:
        files[f"host/rollout_{r['name']}.c"] = e.get_template("rollout.c.j2").render(
            rollouts=[r], benches=[], generator=sysdesc.generator, file=f"rollout_{r['name']}.c")
    files["host/mbd_bench.c"] = e.get_template("rollout.c.j2").render(
        rollouts=[], benches=benches, generator=sysdesc.generator, file="mbd_bench.c")
    files["description.json"] = sysdesc.to_json()
    lib_files = sorted(k for k in files if k.endswith(".c") and not k.startswith("host/"))
    host_files = sorted(k[len("host/"):-len(".c")] for k in files if k.endswith(".c") and k.startswith("host/"))
    entries = [(m.desc.prefix, m.folder) for m in models]
    files["Makefile"] = e.get_template("Makefile.j2").render(models=entries, lib_files=lib_files,
                                                             host_files=host_files,
                                                             folders=sorted({m.folder for m in models}),
                                                             generator=sysdesc.generator)
    files["REPORT.md"] = e.get_template("REPORT.md.j2").render(**report_context(sysdesc, models, files))
    labels = {m.desc.prefix: f"{m.desc.kind}: {m.desc.label} ({m.desc.real})" for m in models}
    files["README.md"] = e.get_template("README.md.j2").render(models=entries, labels=labels,
                                                               generator=sysdesc.generator)
    return files
