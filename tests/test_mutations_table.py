"""The mutation check's table (tests/mutations.toml, run by `make mutation`) is consistent with the code: every
break's text occurs exactly once in its file and every test it names exists, so that a stale entry fails
here, in `make test`, and loudly in `make mutation`, instead of silently testing nothing."""
from __future__ import annotations

import subprocess
import sys

import mutate
import pytest

EXPECTED = ("emitted literals", "FMU stores an input through float", "input check lets NaN through",
            "offset dropped", "variance", "forbidden import through importlib", "campaign resume")


def test_every_entry_finds_its_text_once_and_names_real_tests():
    entries = mutate.load()
    named = sorted({t for e in entries for t in e["tests"]})
    res = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", *named],
                         cwd=mutate.ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    collected = {line.strip() for line in res.stdout.splitlines() if "::" in line}
    assert set(named) <= collected, sorted(set(named) - collected)
    for want in EXPECTED:        # the breaks the issue asks for (issue 18)
        assert any(want in e["name"] for e in entries), want


def test_a_stale_entry_fails_loudly(tmp_path):
    table = tmp_path / "m.toml"
    table.write_text('[[mutation]]\nname = "x"\nwhy = "y"\nfile = "mbd/core/errors.py"\n'
                     "find = '''no such text'''\nreplace = '''z'''\ntests = [\"tests/test_layers.py::t\"]\n")
    with pytest.raises(mutate.TableError, match="text not found in file mbd/core/errors.py"):
        mutate.load(table)
