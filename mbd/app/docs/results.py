"""The results and speed sections of the docs, rendered at ``make docs`` time from the results a run wrote
(results/sil/summary.json, results/campaign/<name>/summary.json, results/bench/bench.json,
results/campaign/bench_<name>.json, results/cosim/ssp.json, build/pil and build/cross reports) and from the
committed generated/description.json. Never typed: a run that is missing is said so, with the command that
makes it. Each renderer takes the project's root and returns Markdown."""
from __future__ import annotations

import json
import re
from pathlib import Path

from mbd.app.docs.md import code, table


def _load(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _missing(what: str, command: str) -> str:
    return (f"!!! note \"No {what} here\"\n    This build found no {what}. Run `{command}`, then `make docs`: this "
            f"section is rendered from what it writes (nothing on this page is typed by hand).\n")


def _result(root: Path, rel: str, command: str, what: str = "") -> tuple[Path, dict | None, str]:
    """(path, the run's JSON or None, the page's note when it is missing)."""
    path = root / rel
    doc = _load(path)
    return path, doc, "" if doc else _missing(f"{what or f'`{command}` run'} ({rel})", command)


def _f(v, digits: int = 3) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return f"{v:.{digits}g}"
    return str(v)


def provenance(info: dict | None, path: Path, root: Path) -> str:
    """Where the figures below come from: the file, and the date, machine and commit of the run."""
    where = code(path.relative_to(root))
    if not info:
        return f"From {where} (this run recorded no date, machine or commit: it predates `run_info`).\n"
    commit = (info.get("commit") or "?")[:12]
    return (f"From {where}: run on {info.get('date', '?')}, {info.get('machine', '?')} "
            f"(load average {', '.join(f'{x:.1f}' for x in info.get('load_average') or []) or '?'}), "
            f"commit `{commit}`" + (" with uncommitted changes" if info.get("dirty") else "") + ".\n")


def sil(root: Path, folder: str = "results/sil", command: str = "make sil") -> str:
    path, doc, missing = _result(root, f"{folder}/summary.json", command)
    if missing:
        return missing
    meta, rows = doc["meta"], doc.get("table", [])
    laws = meta["controllers"]
    paper = sorted({k[len("paper_"):] for r in rows for k in r if k.startswith("paper_")})
    header = ["experiment", "metric", "unit"] + [f"{law} ours" for law in laws] + [f"{law} paper" for law in paper]
    body = [[r.get("experiment", r.get("scenario")), code(r["metric"]), r.get("unit", "")]
            + [_f(r.get(f"ours_{law}")) for law in laws] + [_f(r.get(f"paper_{law}")) for law in paper] for r in rows]
    out = [provenance(meta.get("run_info"), path, root),
           f"{meta['plant']} plant, {meta['variant']} laws, {meta['backend']} backend, baseline `{meta['baseline']}`; "
           f"complete: {_f(meta.get('complete'))}; wall time {_f(meta.get('wall_s'))} s.", "", table(header, body)]
    return "\n".join(out) + "\n"


def sil_airframes(root: Path) -> str:
    """One table per airframe preset flown by `make sil-airframes` (results/sil-<airframe>/)."""
    from mbd.models.airframe import presets
    out = []
    for name in presets():
        folder = f"results/sil-{name}"
        if not (root / folder / "summary.json").is_file():
            continue
        out += [f"### Airframe `{name}`", "", sil(root, folder, f"make sil-airframes"), ""]
    if not out:
        return _missing("per-airframe results (results/sil-<airframe>/summary.json)", "make sil-airframes")
    return "\n".join(out)


def campaigns(root: Path) -> str:
    found = sorted((root / "results" / "campaign").glob("*/summary.json"))
    if not found:
        return _missing("campaign results (results/campaign/<name>/summary.json)", "make campaign")
    out = []
    for path in found:
        doc = _load(path) or {}
        out += [f"### Campaign `{doc.get('campaign', path.parent.name)}`", "", doc.get("title", ""), "",
                provenance(doc.get("run_info"), path, root),
                f"{doc.get('draws')} draws, {doc.get('sampling')} sampling, seed {doc.get('seed')}.", ""]
        for name, sc in (doc.get("scenarios") or {}).items():
            heads = sc.get("headline", [])
            rows = []
            for ctrl, c in sc.get("controllers", {}).items():
                fail = c.get("failures", {})
                rows.append([code(ctrl), f"{fail.get('count')} ({100 * (fail.get('rate') or 0):.1f} %)"]
                            + [" / ".join(_f(c["metrics"].get(h, {}).get(q)) for q in ("median", "p90", "worst"))
                               for h in heads])
            out += [f"**{sc.get('title', name)}**", "",
                    table(["law", "failures"] + [f"`{h}` median / p90 / worst" for h in heads], rows), ""]
    return "\n".join(out) + "\n"


def bench(root: Path) -> str:
    path, doc, missing = _result(root, "results/bench/bench.json", "make bench")
    if missing:
        return missing
    rows = [[name, code(ctrl), _f(r["sim_s"]), f"{r['rtf']:.0f}x", f"{r['rtf_spread'][0]:.0f}-{r['rtf_spread'][1]:.0f}x"]
            for name, per in doc["experiments"].items() for ctrl, r in per.items()]
    out = [provenance(doc.get("run_info"), path, root), f"Medians of {doc['repeats']} repeats (spread: slowest and "
           "fastest repeat), compile excluded.", "", table(["experiment", "law", "simulated [s]", "real-time factor",
                                                            "spread"], rows)]
    if doc.get("steps"):
        out += ["", "Per step of the generated controller on the host, beside the CasADi function called from Python:",
                "", table(["law", "loop", "C double [ns]", "C float [ns]", "CasADi from Python [ns]"],
                          [[code(c), code(loop), _f(v["c_double_ns"]), _f(v["c_float_ns"]), _f(v["casadi_python_ns"])]
                           for c, loops in doc["steps"].items() for loop, v in loops.items()])]
    if doc.get("cosim"):
        out += ["", "Co-simulation (our master) against the SIL, real-time factors:", "",
                table(["law", "SIL", "FMI 2.0", "FMI 3.0"], [[code(c), f"{r['casadi']['rtf']:.0f}x",
                      f"{r['fmi2']['rtf']:.1f}x", f"{r['fmi3']['rtf']:.1f}x"] for c, r in doc["cosim"].items()])]
    if doc.get("hil"):
        out += ["", "HIL (firmware on QEMU, MAVLink lockstep), real-time factor:", "",
                table(["law", "median", "range"], [[code(c), f"{r['rtf_median']:.2f}x",
                      f"{r['rtf_min']:.2f}-{r['rtf_max']:.2f}x"] for c, r in doc["hil"].items()])]
    return "\n".join(out) + "\n"


def campaign_bench(root: Path) -> str:
    found = sorted((root / "results" / "campaign").glob("bench_*.json"))
    if not found:
        return _missing("`make campaign-bench` run (results/campaign/bench_<name>.json)", "make campaign-bench")
    out = []
    for path in found:
        doc = _load(path) or {}
        med = doc.get("median_flights_per_s", {})
        speed = {k: v for k, v in doc.items() if k.startswith("speedup_")}
        out += [f"### `{doc.get('campaign')}`: {doc.get('flights')} flights, {doc.get('repeats')} repeats", "",
                provenance(doc.get("run_info"), path, root),
                table(["workers", "median flights/s", "workers busy (median share)"],
                      [[n, _f(v), _f(sorted(doc["worker_cpu_share"][n])[len(doc["worker_cpu_share"][n]) // 2])]
                       for n, v in med.items()]), "",
                ", ".join(f"{k}: {v:.2f}x" for k, v in speed.items()), ""]
        if "per_core_share_of_rollout" in doc:
            out += [f"Per worker CPU second the campaign flies {_f(doc['median_flights_per_worker_cpu_s'])} flights: "
                    f"{100 * doc['per_core_share_of_rollout']:.0f} % of the rate of the same flights' rollouts alone "
                    f"(as `make bench`) and {100 * doc['per_core_share_of_end_to_end']:.0f} % of the same flights "
                    f"alone end to end (inputs, rollout, metrics).", ""]
    return "\n".join(out) + "\n"


def output_sizes(root: Path, sub: str, pattern: str, command: str = "make sil") -> str:
    """The files one kind of output of the last run holds, and their sizes (results/sil/<sub>/)."""
    files = sorted((root / "results" / "sil" / sub).glob(pattern))
    if not files:
        return _missing(f"`{command}` output in results/sil/{sub}/", command)
    sizes = [f.stat().st_size for f in files]
    big = max(zip(sizes, files))
    return (f"The last `{command}` here wrote {len(files)} files into `results/sil/{sub}/`, {sum(sizes) / 1e6:.1f} MB in "
            f"all (the largest, `{big[1].name}`, {big[0] / 1e6:.1f} MB).\n")


def hil(root: Path) -> str:
    """Every flight of the last `make hil`: speed, the worst tick with MAVLink, equality with the SIL."""
    path, doc, missing = _result(root, "results/hil/summary.json", "make hil")
    if missing:
        return missing
    rows = []
    for sc, per in doc["flights"].items():
        for ctrl, d in per.items():
            w, sp = d["instructions"]["worst_tick"], d["speed"]
            worst = "none answered" if w is None else (f"{w['instructions']:,} (rx {w['rx']:,}, controller "
                                                       f"{w['controller']:,}, tx {w['tx']:,}): "
                                                       f"{100 * w['share_of_400Hz_budget']:.2f} %")
            rows.append([sc, code(ctrl), _f(d["seconds"]), f"{sp['real_time_factor']:.2f}x", f"{sp['ms_per_step']:.2f}",
                         worst, _f(d["vs_reference"]["bit_identical"])])
    return (f"From `{path.relative_to(root)}`" + (f", run on {doc['meta']['run_info']['date']}"
                                                   if doc.get("meta", {}).get("run_info") else "") + ":\n\n"
            + table(["scenario", "law", "simulated [s]", "real time", "ms per lockstep step",
                     "worst tick, instructions incl. MAVLink (share of the 400 Hz budget)", "equal to the SIL (newlib)"],
                    rows) + "\n")


def mutation(root: Path) -> str:
    """The last mutation check (build/mutation.json) against the table it runs (tests/mutations.toml)."""
    import tomllib
    listed = len(tomllib.loads((root / "tests" / "mutations.toml").read_text()).get("mutation", []))
    doc = _load(root / "build" / "mutation.json")
    if not doc:
        return (f"The table lists {listed} breaks. " + _missing("`make mutation` run (build/mutation.json)",
                                                                    "make mutation"))
    part = "" if doc["total"] == listed else f" (a partial run: `-k` chose {doc['total']} of the {listed} listed)"
    return (f"The last `make mutation` here (`build/mutation.json`): {doc['caught']} of {doc['total']} breaks caught by "
            f"their named tests in {doc['seconds'] / 60:.1f} minutes{part}.\n")


def cosim_ssp(root: Path) -> str:
    path, doc, missing = _result(root, "results/cosim/ssp.json", "make cosim")
    if missing:
        return missing
    rows = [[code(c), " / ".join(_f(r["master"][k], 4) for k in ("rmse_x", "rmse_y", "rmse_z")),
             " / ".join(_f(r["ssp"][k], 4) for k in ("rmse_x", "rmse_y", "rmse_z")),
             f"{_f(r['master']['rmse_roll'], 4)} / {_f(r['ssp']['rmse_roll'], 4)}"] for c, r in doc.items()]
    return (f"From `{path.relative_to(root)}` (the last `make cosim`; the file's date: see the run's console):\n\n"
            + table(["law", "RMSE x / y / z, our master [m]", "RMSE x / y / z, fmpy.ssp [m]",
                     "roll RMSE master / SSP [deg]"], rows) + "\n")


def report_md(root: Path, rel: str, command: str) -> str:
    """A run's own Markdown report (build/pil/REPORT.md, build/cross/REPORT.md), its headings moved below this
    page's."""
    path = root / rel
    if not path.is_file():
        return _missing(f"`{command}` report ({rel})", command)
    text = re.sub(r"^(#+) ", lambda m: "#" * (len(m.group(1)) + 2) + " ", path.read_text(), flags=re.M)
    return f"From `{rel}`, as the last `{command}` wrote it:\n\n" + text


def operation_counts(root: Path) -> str:
    """Operations per step of every committed generated function (generated/description.json)."""
    _, doc, missing = _result(root, "generated/description.json", "make codegen", "generated tree")
    if missing:
        return missing
    rows = []
    for prefix, c in sorted(doc["controllers"].items()):
        for st in c["steps"]:
            rows.append([code(prefix), code(st["block"]), st["function"]["n_instructions"],
                         st["derive"]["n_instructions"], st["function"]["n_derived"]])
    return ("From the committed `generated/description.json` (CasADi's operation counts of the folded step and of "
            "its parameter-only part, derived once in `init` / `set_params`):\n\n"
            + table(["model", "block", "operations per step", "operations of derive", "values derived"], rows) + "\n")


def log_size(root: Path, seconds: float = 3600.0) -> str:
    """What an hour's NPZ log holds: its signals (the closed loop's log layout) and bytes at 400 Hz."""
    _, doc, missing = _result(root, "generated/description.json", "make codegen", "generated tree")
    if missing:
        return missing
    rows = []
    for name, lp in sorted(doc["loops"].items()):
        if lp["plant"] != "truth" or lp["controller"].endswith("_f32"):
            continue
        n = len(lp["layout"]["log"]["names"])
        samples = int(seconds * 400)
        rows.append([code(lp["controller"]), n, f"{samples:,}", f"{samples * (n + 1) * 8 / 1e6:.0f} MB"])
    return table(["law", "logged signals", "samples in an hour", "NPZ log (doubles, with t)"], rows) + "\n"


def campaign_files(root: Path) -> str:
    """The campaigns of the project, with their own titles and descriptions."""
    from mbd.sim.campaign.spec import campaign_files as files
    from mbd.core.inputfile import read_toml
    rows = []
    for name, path in sorted(files().items()):
        data = read_toml(path)
        rows.append([code(name), data.get("title", ""), " ".join(str(data.get("description", "")).split())])
    return table(["campaign", "title", "what it draws"], rows) + "\n"


# the page that documents each make target (a target of `make help` missing here fails the build)
TARGET_PAGES = {"help": "getting-started.md", "venv": "getting-started.md", "sil": "guides/sil.md",
                "sil-literal": "guides/sil.md", "sil-airframes": "airframes.md", "test": "testing.md", "mutation": "testing.md", "pin": "testing.md",
                "codegen": "guides/codegen.md", "fmu": "guides/fmu.md", "cosim": "guides/fmu.md",
                "cross": "guides/pil.md", "pil": "guides/pil.md", "hil": "guides/hil.md", "tune": "laws.md",
                "bench": "results.md", "campaign": "guides/campaigns.md", "campaign-bench": "guides/campaigns.md",
                "docs": "getting-started.md", "docs-ref": "getting-started.md", "docs-serve": "getting-started.md",
                "clean": "getting-started.md", "distclean": "getting-started.md"}
MAKE_HELP = re.compile(r"^([a-z-]+):.*## (.*)$")


def make_targets(root: Path) -> list[tuple[str, str]]:
    """(target, what) of every target `make help` lists, read from the Makefile as `make help` reads it."""
    return [(m.group(1), m.group(2).strip()) for line in (root / "Makefile").read_text().splitlines()
            if (m := MAKE_HELP.match(line))]


def make_help(root: Path, here: str = "") -> str:
    rows = []
    for target, what in make_targets(root):
        if target not in TARGET_PAGES:
            raise KeyError(f"make {target}: no page documents it (mbd.app.docs.results.TARGET_PAGES)")
        page = TARGET_PAGES[target]
        rows.append([f"[`make {target}`]({_relative(page, here)})", what])
    return table(["target", "what"], rows) + "\n"


def _relative(page: str, here: str) -> str:
    """``page`` (docs-relative) as a link from the page ``here``."""
    depth = here.count("/")
    return "../" * depth + page


def notebook(root: Path, rel: str = "docs/notebooks/flight.ipynb") -> str:
    """The example notebook's cells as Markdown and code blocks (its outputs come from running it)."""
    doc = _load(root / rel)
    if not doc:
        return _missing(f"notebook {rel}", "git checkout " + rel)
    out = []
    for cell in doc["cells"]:
        text = "".join(cell["source"])
        out += [text if cell["cell_type"] == "markdown" else f"```python\n{text}\n```", ""]
    return "\n".join(out)


RENDERERS = {"make-help": make_help, "notebook": notebook, "hil": hil, "mutation": mutation,
             "ulog-sizes": lambda root: output_sizes(root, "ulog", "*.ulg"),
             "rerun-sizes": lambda root: output_sizes(root, "rerun", "*.rrd"), "sil": sil, "sil-literal": lambda root: sil(root, "results/sil-literal", "make sil-literal"),
             "sil-airframes": sil_airframes, "campaigns": campaigns,
             "bench": bench, "campaign-bench": campaign_bench, "cosim-ssp": cosim_ssp,
             "pil-report": lambda root: report_md(root, "build/pil/REPORT.md", "make pil"),
             "cross-report": lambda root: report_md(root, "build/cross/REPORT.md", "make cross"),
             "operation-counts": operation_counts, "log-size": log_size, "campaign-files": campaign_files}
