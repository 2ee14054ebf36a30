"""The mutation check (`make mutation`, run by .ci/run): each small break of tests/mutations.toml, made one at a
time in a copy of the project, must make every test named for it fail.

    make mutation                     # every break
    make mutation ARGS="-k nan"       # the breaks whose name contains "nan"
    make mutation ARGS="--list"       # the table, without running anything

For each entry the exact ``find`` text must occur exactly once in its ``file`` of the repository (a stale entry,
after code moved or changed, fails loudly here instead of passing). Then, in a fresh copy (tests/project.py,
a shared compile cache): the named tests must pass unbroken (checked once for all entries), the text is
replaced, the entry's ``then`` commands run (``python -m ...``, e.g. regenerating generated/ so that only the
named tests can see the break), and the named tests run with CI=true; every one of them must fail. The
results go to build/mutation.json and a line per break to stdout; the exit code is 1 when a break survived
or an entry is wrong.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

from project import ROOT, copy_project

TABLE = Path(__file__).resolve().parent / "mutations.toml"
REPORT = ROOT / "build" / "mutation.json"
KEYS = {"name", "why", "file", "find", "replace", "tests"}


class TableError(Exception):
    """An entry of the table is wrong (missing keys, text not found, not unique)."""


def load(path: Path = TABLE, root: Path = ROOT) -> list[dict]:
    """The table's entries, each checked against the repository: its ``find`` text occurs exactly once."""
    entries = tomllib.loads(path.read_text())["mutation"]
    names = set()
    for e in entries:
        where = f"{path.name}: mutation '{e.get('name', '?')}'"
        missing = KEYS - set(e)
        unknown = set(e) - KEYS - {"then"}
        if missing or unknown:
            raise TableError(f"{where}: missing keys {sorted(missing)}, unknown keys {sorted(unknown)}")
        if e["name"] in names:
            raise TableError(f"{where}: a second entry of that name")
        names.add(e["name"])
        target = root / e["file"]
        if not target.is_file():
            raise TableError(f"{where}: file {e['file']} not found")
        n = target.read_text().count(e["find"])
        if n != 1:
            raise TableError(f"{where}: text {'not found' if n == 0 else f'found {n} times'} in file {e['file']}: "
                             f"{e['find']!r}")
        if e["find"] == e["replace"] or not e["tests"]:
            raise TableError(f"{where}: the replacement must differ and at least one test must be named")
        for t in e["tests"]:
            if not (root / t.split("::")[0]).is_file() or "::" not in t:
                raise TableError(f"{where}: {t!r} is not a test node id of a file of tests/")
    return entries


def _outcomes(junit: Path, tests: list[str]) -> dict[str, str]:
    """passed | failed | skipped | not run, per node id, from pytest's JUnit XML."""
    got = {}
    if junit.exists():
        for case in ET.parse(junit).getroot().iter("testcase"):
            node = case.get("classname", "").replace(".", "/") + ".py::" + case.get("name", "")
            kids = {c.tag for c in case}
            got[node] = ("failed" if kids & {"failure", "error"} else "skipped" if "skipped" in kids else "passed")
    return {t: got.get(t, "not run") for t in tests}


def run_tests(copy: Path, env: dict, tests: list[str], tag: str, log: Path) -> dict[str, str]:
    junit = copy / "build" / f"junit-{tag}.xml"
    res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-o", "addopts=",
                          f"--junitxml={junit}", *tests], cwd=copy, env={**os.environ, **env, "CI": "true"},
                         capture_output=True, text=True)
    log.write_text(res.stdout + res.stderr)
    return _outcomes(junit, tests)


def mutate(copy: Path, env: dict, e: dict) -> None:
    path = copy / e["file"]
    text = path.read_text()
    path.write_text(text.replace(e["find"], e["replace"], 1))
    for cmd in e.get("then", []):
        res = subprocess.run([sys.executable, "-m", *cmd], cwd=copy, env={**os.environ, **env},
                             capture_output=True, text=True)
        if res.returncode != 0:
            raise TableError(f"mutation '{e['name']}': `python -m {' '.join(cmd)}` failed: {res.stderr[-2000:]}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-k", default="", help="only the breaks whose name contains this text")
    ap.add_argument("--list", action="store_true", help="print the table and stop")
    args = ap.parse_args(argv)
    try:
        entries = [e for e in load() if args.k in e["name"]]
    except TableError as exc:
        print(f"mutation: {exc}", file=sys.stderr)
        return 1
    if args.list or not entries:
        for e in entries:
            print(f"{e['name']}: {e['file']} -> {', '.join(e['tests'])}")
        return 0 if entries else 1
    t0 = time.perf_counter()
    results, ok = [], True
    with tempfile.TemporaryDirectory(prefix="mbd-mutation-") as tmp:
        tmp = Path(tmp)
        cache, logs = tmp / "cache", ROOT / "build" / "mutation-logs"
        logs.mkdir(parents=True, exist_ok=True)
        base = tmp / "unbroken"
        env = copy_project(base, cache)
        named = sorted({t for e in entries for t in e["tests"]})
        print(f"mutation: {len(entries)} breaks, {len(named)} named tests; running them unbroken first", flush=True)
        before = run_tests(base, env, named, "unbroken", logs / "unbroken.log")
        bad = {t: o for t, o in before.items() if o != "passed"}
        if bad:
            print(f"mutation: the named tests must pass without a break: {bad} (see {logs / 'unbroken.log'})",
                  file=sys.stderr)
            return 1
        for i, e in enumerate(entries):
            t1 = time.perf_counter()
            copy = tmp / f"m{i}"
            env = copy_project(copy, cache)
            try:
                mutate(copy, env, e)
            except TableError as exc:
                print(f"mutation: {exc}", file=sys.stderr)
                return 1
            got = run_tests(copy, env, e["tests"], f"m{i}", logs / f"m{i}.log")
            caught = all(o == "failed" for o in got.values())
            ok &= caught
            results.append({"name": e["name"], "file": e["file"], "caught": caught, "tests": got,
                            "seconds": time.perf_counter() - t1})
            print(f"  {'caught  ' if caught else 'SURVIVED'} {e['name']} ({time.perf_counter() - t1:.0f} s)"
                  + ("" if caught else f": {got} (log: {logs / f'm{i}.log'})"), flush=True)
    doc = {"total": len(results), "caught": sum(r["caught"] for r in results), "seconds": time.perf_counter() - t0,
           "breaks": results}
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    REPORT.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"mutation: {doc['caught']} of {doc['total']} breaks caught by their named tests in {doc['seconds']:.0f} s "
          f"({REPORT})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
