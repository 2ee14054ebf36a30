"""The documentation: the site builds with --strict (a broken link fails), the references in docs/reference/
are what the code gives (a parameter, option or file key added without `make docs-ref` fails here), the
description validates against its generated schema, the results pages are rendered from a run's JSON with its
date, machine and commit, every `make help` target has its page, and the README stays one page."""
from __future__ import annotations

import copy
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from mbd.app.docs import params, results, schema
from mbd.app.docs.write import pages, stale
from mbd.core.params import physical

ROOT = Path(__file__).resolve().parent.parent
REFERENCE = ROOT / "docs" / "reference"


def _build(config: Path, site: Path) -> subprocess.CompletedProcess:
    # never -q: mkdocs then drops the warnings that --strict counts, and a broken link passes
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config), "--site-dir",
                           str(site)], capture_output=True, text=True, cwd=config.parent,
                          env={"NO_MKDOCS_2_WARNING": "1", "PATH": "/usr/bin:/bin"})


def test_the_committed_references_are_what_the_code_gives():
    diff = stale(REFERENCE, pages(ROOT))
    assert not diff, f"docs/reference is stale in {diff}: run `make docs-ref` and commit"


def test_a_parameter_added_without_regenerating_makes_the_reference_stale(monkeypatch):
    """The staleness check can fail: one more vehicle parameter changes the page."""
    extra = physical("zz_new", "m", 0.0, 1.0, "a parameter added to the table")
    table = params.vehicle_params
    monkeypatch.setattr(params, "vehicle_params", lambda: (*table(), extra))
    text = params.page()
    assert "`truth.zz_new`" in text and text != (REFERENCE / "parameters.md").read_text()


def test_every_parameter_of_every_law_is_in_the_reference():
    from mbd.models.controllers import CONTROLLERS
    from mbd.models.vehicle import nominal_params, vehicle_params
    text = (REFERENCE / "parameters.md").read_text()
    keys = [f"truth.{p.name}" for p in vehicle_params()] + [f"nominal.{p.name}" for p in nominal_params()]
    keys += [f"{b.name}.{p.name}" for law in CONTROLLERS.values() for b in law.blocks() for p in b.params]
    missing = [k for k in keys if f"| `{k}` |" not in text]
    assert not missing and len(keys) > 100, missing


def test_the_description_validates_against_its_schema_and_a_broken_one_does_not():
    sch = schema.schema()
    jsonschema.Draft202012Validator.check_schema(sch)
    desc = json.loads((ROOT / "generated" / "description.json").read_text())
    jsonschema.validate(desc, sch)
    bad = copy.deepcopy(desc)
    ctrl = next(iter(bad["controllers"].values()))
    del ctrl["steps"][0]["period_s"]
    with pytest.raises(jsonschema.ValidationError, match="period_s"):
        jsonschema.validate(bad, sch)
    bad = copy.deepcopy(desc)
    next(iter(bad["plants"].values()))["inputs"][0]["lo"] = "low"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, sch)


def test_the_site_builds_strict_and_a_broken_link_fails_it(tmp_path):
    res = _build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert res.returncode == 0, res.stderr[-3000:]
    for page in ("index.html", "reference/parameters/index.html", "reference/cli/index.html", "results/index.html"):
        assert (tmp_path / "site" / page).is_file(), page
    html = (tmp_path / "site" / "guides" / "codegen" / "index.html").read_text()
    assert "<!-- mbd:" not in html and "operations per step" in html
    # the same site with one broken link: --strict refuses it
    copy_root = tmp_path / "copy"
    for name in ("docs", "mbd"):
        shutil.copytree(ROOT / name, copy_root / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("mkdocs.yml", "Makefile"):
        shutil.copy(ROOT / name, copy_root / name)
    shutil.copytree(ROOT / "generated", copy_root / "generated", ignore=shutil.ignore_patterns("host", "tde", "pid",
                                                                                                "plant"))
    (copy_root / "docs" / "metrics.md").write_text((ROOT / "docs" / "metrics.md").read_text()
                                                   + "\nSee [the missing page](no-such-page.md).\n")
    res = _build(copy_root / "mkdocs.yml", tmp_path / "broken")
    assert res.returncode != 0 and "no-such-page.md" in res.stderr + res.stdout


def test_every_make_help_target_has_a_page_on_the_site():
    targets = [t for t, _ in results.make_targets(ROOT)]
    assert "sil" in targets and "docs" in targets and len(targets) > 15
    missing = [t for t in targets if t not in results.TARGET_PAGES]
    assert not missing, f"make targets without a page: {missing} (mbd.app.docs.results.TARGET_PAGES)"
    assert all((ROOT / "docs" / results.TARGET_PAGES[t]).is_file() for t in targets)
    table = results.make_help(ROOT)
    assert all(f"`make {t}`" in table for t in targets)


def test_the_results_page_is_rendered_from_a_run_with_its_date_machine_and_commit(sil_paper, tmp_path):
    out, _ = sil_paper
    (tmp_path / "results" / "sil").mkdir(parents=True)
    shutil.copy(out / "summary.json", tmp_path / "results" / "sil" / "summary.json")
    doc = json.loads((out / "summary.json").read_text())
    text = results.sil(tmp_path)
    run = doc["meta"]["run_info"]
    assert run["date"] in text and run["commit"][:12] in text and run["machine"] in text
    assert len(doc["table"]) > 20
    for row in doc["table"]:
        for law in doc["meta"]["controllers"]:
            v = row.get(f"ours_{law}")
            assert results._f(v) in text, (row["metric"], law)
    assert "This build found no" in results.sil(tmp_path / "nothing")      # a missing run is said so


def test_the_readme_is_one_page_without_history_and_its_links_exist():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    assert not re.search(r"issue [0-9]+", text, re.I)
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text)
    local = [ln for ln in links if not ln.startswith("http")]
    assert local and all((ROOT / ln).exists() for ln in local), [ln for ln in local if not (ROOT / ln).exists()]


def test_the_readme_names_every_make_help_target():
    text = (ROOT / "README.md").read_text()
    missing = [t for t, _ in results.make_targets(ROOT) if f"make {t}" not in text]
    assert not missing, f"README's targets table lacks {missing}"
