"""`make fmu`: FMI 2.0 and 3.0 Co-Simulation FMUs of the controllers and the plant.

Each FMU = the static FMI shell (the shared co-simulation core templates/fmu/fmu_core.c
and the thin FMI 2.0 / 3.0 adapter fmi{2,3}_shell.c) + a model part
rendered from the description of a generated tree (variable table, model.c,
config.h, modelDescription.xml, buildDescription.xml) + the generated C of the
model (generated/ or a variant's tree). Value references, names, units,
causality, variability and start values all come from the description's
signal and parameter tables; nothing is re-derived from the models.
"""
from __future__ import annotations

import io
import math
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import fmpy
import jinja2

from mbd.codegen.description import ControllerDesc, PlantDesc
from mbd.codegen.generate import Tree, committed
from mbd.core import cbuild
from mbd.core.fsutil import atomic_write_bytes, output_dir
from mbd.core import paths
from mbd.models.controllers import CONTROLLERS

FMI_HEADERS = Path(fmpy.__file__).parent / "c-code"
FMU_PLANTS = ("truth",)          # the plants made into FMUs (beside every registered law)
HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
           3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
BINARY_DIR = {2: fmpy.platform, 3: fmpy.platform_tuple}
# the static shell of each FMI version: C sources (compiled, listed in SourceFiles / buildDescription.xml)
# and headers, copied from templates/fmu into every FMU's sources/
SHELL_SOURCES = {2: ("fmi2_shell.c", "fmu_core.c"), 3: ("fmi3_shell.c", "fmu_core.c")}
SHELL_HEADERS = ("fmu_core.h", "fmu_model.h")
# what doStep accepts (config.h): a step of at most an hour (7.2e6 ticks of 0.5 ms, about a second of CPU;
# 1e12 s would run for days), times within 10 h of 0, communication points within TIME_TOL (1 + |t|) s
MAX_STEP_S = 3600.0
MAX_TIME_S = 36000.0
TIME_TOL = 1e-9


def fmu_templates() -> Path:
    return paths.templates() / "fmu"


def out_dir() -> Path:
    """Where `make fmu` writes: the project's ``build/fmu``."""
    return paths.build_dir("fmu")


def fmu_models(controllers=None) -> tuple[str, ...]:
    """Prefixes of the committed tree made into FMUs: every registered law (or ``controllers``), the truth plant."""
    return tuple(CONTROLLERS if controllers is None else controllers) + FMU_PLANTS


@dataclass(frozen=True)
class FmuSpec:
    prefix: str       # model prefix in the tree: a law (its name), a plant (truth), a variant (tde_literal) ...
    fmi_version: int  # 2 | 3

    @property
    def identifier(self) -> str:
        return f"mbd_{self.prefix}"

    @property
    def filename(self) -> str:
        return f"{self.identifier}_fmi{self.fmi_version}.fmu"


def _c_num(v: float) -> str:
    if v == math.inf:
        return "HUGE_VAL"
    if v == -math.inf:
        return "-HUGE_VAL"
    return repr(float(v))


def _var(name, causality, variability, unit, description, start=None, lo=-math.inf, hi=math.inf,
         set_expr=None, get_expr="0.0", init_expr=None, depends_on=()) -> dict:
    return dict(name=name, causality=causality, variability=variability, unit=unit, description=description,
                start=None if start is None else repr(float(start)), start_c=None if start is None else repr(float(start)),
                min=None if not math.isfinite(lo) else repr(float(lo)), max=None if not math.isfinite(hi) else repr(float(hi)),
                c_lo=_c_num(lo), c_hi=_c_num(hi), set_expr=set_expr, get_expr=get_expr, init_expr=init_expr,
                c_causality={"parameter": "CAUSALITY_PARAMETER", "input": "CAUSALITY_INPUT",
                             "output": "CAUSALITY_OUTPUT", "independent": "CAUSALITY_INDEPENDENT"}[causality],
                c_variability={"fixed": "VARIABILITY_FIXED", "tunable": "VARIABILITY_TUNABLE",
                               "discrete": "VARIABILITY_DISCRETE", "continuous": "VARIABILITY_CONTINUOUS"}[variability],
                initial2="exact" if causality == "parameter" else None,
                initial3="exact" if causality == "parameter" else None, depends_on=tuple(depends_on))


def variable_table(desc: ControllerDesc | PlantDesc) -> list[dict]:
    """The FMU's variables in value-reference order, from the description's tables.

    Each output's ``dependencies`` are the value references of the inputs it depends on directly
    (ModelStructure): none for the controller (sampled, outputs held); for the plant's sensor
    outputs the description's feedthrough (the sparsity of its output function), none for its
    state outputs."""
    vars_: list[dict] = []
    if isinstance(desc, ControllerDesc):
        for s in desc.inputs:
            vars_.append(_var(s.name, "input", "continuous", s.unit, s.doc, s.start, set_expr=f"m->in.{s.name}",
                              get_expr=f"m->in.{s.name}", init_expr=f"m->in.{s.name}"))
        for s in desc.outputs:
            vars_.append(_var(s.name, "output", "discrete", s.unit, s.doc, get_expr=f"m->out.{s.name}"))
        vars_.append(_var("status", "output", "discrete", "1",
                          "status bits of the last tick: 1 input refused, 2 output refused", get_expr="m->status"))
        for st in desc.steps:
            for q in st.params:
                vars_.append(_var(f"{st.block}.{q.name}", "parameter", "tunable" if q.tunable else "fixed", q.unit,
                                  f"{q.doc} [{q.kind}]", q.default, q.lo, q.hi, set_expr=f"m->prm.{st.block}.{q.name}",
                                  get_expr=f"m->prm.{st.block}.{q.name}"))
    else:
        for s in desc.inputs:
            vars_.append(_var(s.name, "input", "continuous", s.unit, s.doc, s.start, set_expr=f"m->in.{s.name}",
                              get_expr=f"m->in.{s.name}", init_expr=f"m->in.{s.name}"))
        feedthrough = dict(desc.feedthrough)
        for s in desc.outputs:
            vars_.append(_var(s.name, "output", "continuous", s.unit, s.doc, get_expr=f"m->out.{s.name}",
                              depends_on=feedthrough[s.name]))
        for s in desc.states:
            vars_.append(_var(s.name, "output", "continuous", s.unit, s.doc, get_expr=f"m->core.x.s.{s.name}"))
        for q in desc.params:
            vars_.append(_var(q.name, "parameter", "fixed", q.unit, q.doc, q.default, q.lo, q.hi,
                              set_expr=f"m->prm.{q.name}", get_expr=f"m->prm.{q.name}"))
        for s in desc.states:
            vars_.append(_var(f"init_{s.name}", "parameter", "fixed", s.unit, f"initial value of {s.name}", s.start,
                              set_expr=f"m->x_init.{s.name}", get_expr=f"m->x_init.{s.name}",
                              init_expr=f"m->x_init.{s.name}"))
    vars_.append(_var("time", "independent", "continuous", "s", "simulation time", get_expr="m->time"))
    for i, v in enumerate(vars_):
        v["vr"] = i
    names = [v["name"] for v in vars_]
    if len(set(names)) != len(names):
        raise ValueError(f"{desc.prefix}: duplicate FMU variable names")
    inputs = {v["name"]: v["vr"] for v in vars_ if v["causality"] == "input"}
    for v in vars_:
        v["dependencies"] = sorted(inputs[n] for n in v.pop("depends_on"))
    return vars_


def _guid(model_hash: str) -> str:
    """GUID (FMI 2.0) / instantiation token (FMI 3.0) from the model hash: changes with the model."""
    h = model_hash
    return "{" + f"{h[:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}" + "}"


def render_fmu(spec: FmuSpec, tree: Tree, root: Path) -> None:
    """Write the unzipped FMU into ``root`` (modelDescription, sources, binary)."""
    desc = tree.desc.model(spec.prefix)
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(fmu_templates())), undefined=jinja2.StrictUndefined,
                             keep_trailing_newline=True)
    kind = desc.kind
    folder = desc.key if kind == "controller" else "plant"
    api = desc.prefix
    vars_ = variable_table(desc)
    tick_s = desc.tick_s if kind == "controller" else desc.dt_s
    if not (TIME_TOL * (1 + MAX_TIME_S) < tick_s / 4 and 2 * MAX_TIME_S / tick_s < 2**31):
        raise ValueError(f"{spec.prefix}: a tick of {tick_s:g} s is too short for times up to {MAX_TIME_S:g} s "
                         f"(the tick of a step's end must be unambiguous and fit a 32-bit long)")
    guid = _guid(desc.model_hash)
    sources = [*SHELL_SOURCES[spec.fmi_version], "model.c", f"{api}.c", f"{api}_math.c"]
    ctx = dict(id=spec.identifier, guid=guid, label=f"{kind}: {desc.label}", generator=desc.generator,
               kind=kind, api=api, vars=vars_, tick_s=repr(tick_s), tick_ms=f"{tick_s * 1e3:g}",
               units=sorted({v["unit"] for v in vars_ if v["unit"]}), sources=sources, stop_time="10.0",
               fmi_version=spec.fmi_version, max_step_s=repr(MAX_STEP_S), max_time_s=repr(MAX_TIME_S),
               time_tol=repr(TIME_TOL))
    src = root / "sources"
    src.mkdir(parents=True)
    (src / "model.c").write_text(env.get_template("model.c.j2").render(**ctx))
    (src / "config.h").write_text(env.get_template("config.h.j2").render(**ctx))
    for f in (*SHELL_SOURCES[spec.fmi_version], *SHELL_HEADERS):
        shutil.copy(fmu_templates() / f, src)
    for h in HEADERS[spec.fmi_version]:
        shutil.copy(FMI_HEADERS / h, src)
    for f in (f"{api}.h", f"{api}.c", f"{api}_math.c"):
        shutil.copy(tree.root / folder / f, src)
    md = env.get_template(f"modelDescription{spec.fmi_version}.xml.j2").render(**ctx)
    (root / "modelDescription.xml").write_text(md)
    if spec.fmi_version == 3:
        (src / "buildDescription.xml").write_text(env.get_template("buildDescription.xml.j2").render(**ctx))
    info = cbuild.compile_files([src / s for s in sources], f"fmu_{spec.identifier}_fmi{spec.fmi_version}",
                                include_dirs=[src])
    bindir = root / "binaries" / BINARY_DIR[spec.fmi_version]
    bindir.mkdir(parents=True)
    shutil.copy(info.path, bindir / f"{spec.identifier}.so")


def zip_dir(root: Path, target: Path, include_binaries: bool = True) -> None:
    """Deterministic zip (sorted entries, fixed timestamps), written atomically (mode after the umask)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(root.rglob("*")):
            rel = p.relative_to(root).as_posix()
            if p.is_dir() or (not include_binaries and rel.startswith("binaries/")):
                continue
            zi = zipfile.ZipInfo(rel, date_time=(2024, 1, 1, 0, 0, 0))
            zi.compress_type = zipfile.ZIP_DEFLATED
            zi.external_attr = 0o644 << 16
            z.writestr(zi, p.read_bytes())
    atomic_write_bytes(target, buf.getvalue())


def write_fmus(folder: Path, versions=(2, 3), prefixes=None, tree: Tree | None = None,
               echo=print) -> dict[tuple[str, int], Path]:
    """FMUs of the models ``prefixes`` (default :func:`fmu_models`) of a generated tree written into the
    existing ``folder``."""
    tree = tree or committed()
    prefixes = fmu_models() if prefixes is None else prefixes
    paths = {}
    for prefix in prefixes:
        for v in versions:
            spec = FmuSpec(prefix, v)
            with tempfile.TemporaryDirectory() as tmp:
                render_fmu(spec, tree, Path(tmp))
                zip_dir(Path(tmp), Path(folder) / spec.filename)
            paths[(prefix, v)] = Path(folder) / spec.filename
            echo(f"  {spec.filename}")
    return paths


def build_fmus(out: Path | None = None, versions=(2, 3), prefixes=None, tree: Tree | None = None,
               echo=print) -> dict[tuple[str, int], Path]:
    """`make fmu`: the FMUs into ``out`` (default the project's ``build/fmu``), swapped in as a whole
    (mbd.core.fsutil)."""
    out = Path(out) if out is not None else out_dir()
    with output_dir(out, "fmu") as tmp:
        written = write_fmus(tmp, versions, prefixes, tree, echo)
    return {k: Path(out) / p.name for k, p in written.items()}
