"""The parameter reference: every parameter of the vehicle (``truth.*``), the nominal model
(``nominal.*``) and each block of every registered law (``<block>.<p>``), with its kind, unit, allowed
range, default (the project's files, the refined variant), the literal variant's value, the tuning interval
of a gain and its description, from the declarations (mbd.core.params) through the registry."""
from __future__ import annotations

from mbd.app.docs.md import GENERATED, code, num, table
from mbd.core import paths
from mbd.core.params import Param
from mbd.core.paramset import NOMINAL, TRUTH
from mbd.models.controllers import CONTROLLERS, run_order
from mbd.models.parameters import default_values, gains_file, load_nominal, load_vehicle, vehicle_file
from mbd.models.variants import VARIANT_DOCS, VARIANTS
from mbd.models.vehicle import nominal_params, vehicle_params


def _range(p: Param) -> str:
    if p.kind == "switch":
        return " | ".join(f"`{c}` ({i})" for i, c in enumerate(p.choices))
    return f"{num(p.lo)} .. {num(p.hi)}"


def _value(p: Param, v) -> str:
    if v is None:
        return ""
    return code(p.choice(v)) if p.kind == "switch" else num(float(v))


def _tuning(p: Param) -> str:
    if p.tune is None:
        return ""
    lo, hi, scale = p.tune
    return f"{num(lo)} .. {num(hi)} ({scale})"


def _plant_rows(params, prefix: str, values: dict) -> list[list]:
    return [[code(f"{prefix}.{p.name}"), p.kind, code(p.unit), _range(p), _value(p, values.get(p.name)), p.doc]
            for p in params]


def _block_rows(block, laws: list[str], defaults: dict, literal: dict) -> list[list]:
    rows = []
    for p in block.params:
        key = f"{block.name}.{p.name}"
        if p.kind == "model":
            rows.append([code(key), "model", code(p.unit), _range(p), f"reads `{NOMINAL}.{p.model}`", "", "",
                         p.doc])
            continue
        lit = _value(p, literal[key]) if key in literal else ""
        rows.append([code(key), p.kind, code(p.unit), _range(p), _value(p, defaults.get(key)), lit, _tuning(p), p.doc])
    return rows


def page() -> str:
    """The whole parameter reference (Markdown)."""
    out = [GENERATED, "", "# Parameter reference", "",
           "Every parameter by its qualified key, as parameter files, `--set`, the tuner, the logs and the FMU "
           "variables name it. Kinds (`mbd/core/params.py`): a *gain* is tuned within its tuning interval, a "
           "*limit* bounds the envelope and is never tuned, a *switch* takes one of its named values (or its "
           "integer) and is fixed when a model is compiled, a *model* value is the controller's nominal model "
           "(set it as `nominal.<p>`), a *physical* value belongs to the truth plant. Defaults are this "
           "project's files with the refined laws; the literal column is what `--variant literal` sets.", ""]
    vehicle = load_vehicle()
    out += ["## Vehicle: `truth.*`", "", f"The simulated vehicle; defaults from `{paths.shown(vehicle_file())}`, changed "
            "by a scenario's `plant_overrides` and `--set truth.<p>`.", "",
            table(["key", "kind", "unit", "range", "default", "description"], _plant_rows(vehicle_params(), TRUTH, vehicle)),
            "", "## Nominal model: `nominal.*`", "",
            "What the controllers believe: by default the vehicle file's values, or `--nominal FILE`, and "
            "`--set nominal.<p>`. A block's *model* parameters read these.", "",
            table(["key", "kind", "unit", "range", "default", "description"],
                  _plant_rows(nominal_params(), NOMINAL, load_nominal(vehicle=vehicle)))]
    seen: dict[str, list[str]] = {}
    blocks = {}
    for law in run_order():
        for b in CONTROLLERS[law].blocks():
            seen.setdefault(b.name, []).append(law)
            blocks.setdefault(b.name, (b, law))
    for name, (block, law) in blocks.items():
        defaults = default_values(law)
        literal = {k: v for k, v in default_values(law, "literal").items() if k.startswith(name + ".")
                   and k in VARIANTS["literal"]}
        laws = ", ".join(f"`{n}`" for n in seen[name])
        doc = " ".join(block.doc.split())
        out += ["", f"## Block `{name}`", "",
                f"Of the law{'s' if len(seen[name]) > 1 else ''} {laws}; period {num(block.period_s)} s; "
                f"gains and limits from `{paths.shown(gains_file(law))}`." + (f" {doc}" if doc else ""), "",
                table(["key", "kind", "unit", "range", "default", "literal", "tuning interval", "description"],
                      _block_rows(block, seen[name], defaults, literal))]
    out += ["", "## Variants", "", table(["variant", "what", "sets"],
            [[code(v), VARIANT_DOCS.get(v, ""), ", ".join(f"`{k}`" for k in VARIANTS[v]) or "nothing"]
             for v in VARIANTS]), ""]
    return "\n".join(out)

