"""The file-format references: every key of a scenario file and of a campaign file, read from the tables
their validators check against (mbd.sim.scenario.SCHEMA and its entry tables; mbd.sim.campaign.spec's
TOP_KEYS and GROUPS, mbd.sim.campaign.dists' DISTS), and the GPS preset's values."""
from __future__ import annotations

from mbd.app.docs.md import GENERATED, code, num, table
from mbd.core import paths
from mbd.sim import scenario as sc
from mbd.sim.campaign import dists, spec


def _spec(s) -> str:
    """What a validator spec allows, in words."""
    if s is str:
        return "string"
    if s is bool:
        return "`true` or `false`"
    if s is dict:
        return "table of `truth.*` plant keys without the prefix (`m = 0.9`): numbers, checked against the parameter table"
    if s == "name":
        return f"string: {sc.NAME_ALLOWED}"
    if s == sc.POSITION:
        return (f"[x, y, z] in m: |x|, |y| <= {num(sc.POS_XY_M)}, 0 <= z <= {num(sc.POS_Z_M)} "
                "(z up, the ground at 0)")
    if s == "motors":
        return "non-empty list of motor numbers (1 .. 4)"
    if s == "names":
        return "non-empty list of logged signal names"
    if s == "numlist":
        return "non-empty list of numbers in 0 .. 100"
    if isinstance(s, tuple):
        kind = s[0]
        if kind == "list":
            n, lo, hi, unit = s[1:]
            return f"list of {n} numbers, each {num(lo)} .. {num(hi)} {unit}".rstrip()
        if kind in ("num", "int"):
            if kind == "int":
                return f"integer {s[1]} .. {s[2]}"
            return f"number {num(s[1])} .. {num(s[2])}"
        if kind == "enum":
            return "one of " + ", ".join(f"`{v}`" for v in s[1])
    raise AssertionError(s)   # a spec the validator has and this page cannot say: extend _spec


ENTRY_TABLES = {"faults": sc.FAULT_KEYS, "payloads": sc.PAYLOAD_KEYS, "steps": sc.STEP_KEYS}


def _scenario_rows(schema: dict, prefix: str = "", required=()) -> list[list]:
    rows = []
    for k in sorted(schema):
        s, key = schema[k], f"{prefix}{k}"
        if isinstance(s, dict):
            rows.append([code(key), "table", ""])
            rows += _scenario_rows(s, key + ".")
        elif isinstance(s, str) and s in ENTRY_TABLES:
            rows.append([code(f"[[{key}]]"), "array of tables", "required in each: " +
                         ", ".join(f"`{r}`" for r in sc.REQUIRED[s])])
            rows += _scenario_rows(ENTRY_TABLES[s], f"{key}[].")
        elif isinstance(s, tuple) and s[0] == "noise":
            rows.append([code(key), f"table (sensor-error group, unit {sc.NOISE_UNITS[s[1]]})", ""])
            rows += _scenario_rows(sc.noise_keys(s[1]), key + ".")
        else:
            rows.append([code(key), _spec(s), "required" if key in required else ""])
    return rows


def scenario_page() -> str:
    out = [GENERATED, "", "# Scenario file format", "",
           "A scenario is a TOML file (the built-in ones in `models/scenarios/`, a project's in its "
           "`[tool.mbd] scenarios` folder, which win by name). Every key below is checked by "
           "`mbd/sim/scenario.py` before the first flight; an unknown key or a bad value is one line naming the "
           "file, the key and what is allowed (exit code 2). Beyond the keys, a scenario must be physical: "
           "events inside the flight, a metrics window of at least "
           f"{num(sc.MIN_WINDOW_S)} s inside it, a reference inside the controllers' input ranges, a total mass "
           "within the plant's range at every instant.", "",
           table(["key", "allowed", "note"], _scenario_rows(sc.SCHEMA, required=("name", "duration_s"))), "",
           "## The `gps` sensor preset", "",
           "`[sensors] preset = \"gps\"`: the sensor errors below (std and offset per axis, the sample-and-hold "
           "interval, the Gauss-Markov correlation time; 0: white); a group given beside the preset replaces its "
           "values.", "",
           table(["group", "unit", "std", "offset", "hold_s", "tau_s"],
                 [[g, code(sc.NOISE_UNITS[g]), ", ".join(num(x) for x in v["std"]),
                   ", ".join(num(x) for x in v["offset"]), num(v["hold_s"]), num(v["tau_s"])]
                  for g, v in sc.GPS_PRESET.items()]), "",
           "## Scenarios of this project", "",
           table(["name", "file"], [[code(n), code(paths.shown(p))] for n, p in sorted(sc.scenario_files().items())])]
    return "\n".join(out) + "\n"


def _header(path) -> str:
    """The leading comment block of a TOML file (the built-in default campaign documents the format there)."""
    lines = []
    for line in path.read_text().splitlines():
        if not line.startswith("#"):
            break
        lines.append(line[2:] if line.startswith("# ") else line[1:])
    return "\n".join(lines)


def campaign_page() -> str:
    default = spec.CAMPAIGN_DIR / "default.toml"
    groups = [[code(f"vary.{g}.{q}"), "" if lo is None else num(lo),
               "" if hi is None and lo is None else ("the flight's duration" if hi is None else num(hi)),
               code(unit) if unit else "", what] for g, qs in spec.GROUPS.items() for q, (lo, hi, unit, what) in qs.items()]
    out = [GENERATED, "", "# Campaign file format", "",
           "A campaign is a TOML file (the built-in ones in `models/campaigns/`, a project's in its "
           "`[tool.mbd] campaigns` folder, which win by name), checked by `mbd/sim/campaign/spec.py` before "
           "anything is flown: every problem is one line `file: key: what is allowed`, exit code 2.", "",
           "## Top-level keys", "", ", ".join(f"`{k}`" for k in sorted(spec.TOP_KEYS)) + ".", "",
           f"`sampling`: one of {', '.join(f'`{s}`' for s in spec.SAMPLINGS)}; at most {spec.MAX_DRAWS:,} draws; "
           f"row format {spec.FORMAT}.", "",
           "## What is drawn", "",
           "`[vary.truth.<p>]` and `[vary.nominal.<p>]` take any key of the [parameter reference](parameters.md) "
           "(bounds checked against its range). The scenario groups and their quantities:", "",
           table(["key", "low", "high", "unit", "what"], groups), "",
           "Each group also takes " + ", ".join(f"`{k}`" for k in sorted(spec.GROUP_EXTRA)) +
           " (which scenarios it applies to; for `motor_fault`, which motors stop). Sensor presets: " +
           ", ".join(f"`{p}`" for p in spec.PRESETS) + ".", "",
           "## Distributions", "",
           table(["dist", "required keys", "optional keys"],
                 [[code(d), ", ".join(f"`{k}`" for k in sorted(req)), ", ".join(f"`{k}`" for k in sorted(opt))]
                  for d, (req, opt) in dists.DISTS.items()]), "",
           "Keys of a quantity's table: " + ", ".join(f"`{k}`" for k in sorted(dists.SPEC_KEYS)) +
           " (or a plain number: fixed).", "",
           "## The format as the default campaign's header states it", "",
           f"From `{paths.shown(default)}`:", "", "```text", _header(default), "```"]
    return "\n".join(out) + "\n"
