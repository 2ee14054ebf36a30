"""Issue 21, item 9: input files that are not files. A scenario, campaign or --nominal path that is a FIFO
(it hung forever), /dev/zero or /dev/urandom (read until memory ran out) or a link to one of them, a file
over the size limit, or TOML nested 500 levels deep (a 3,000-line RecursionError) is one line naming the
path, exit 2, and no output. Every such file is read by mbd.core.inputfile."""
from __future__ import annotations

import os
import resource
import subprocess
import sys

import pytest
from helpers import one_line_exit_2

from mbd.core import inputfile
from mbd.core.errors import ModelError

MEMORY_LIMIT = 4 << 30     # a regression that reads /dev/zero dies of MemoryError here instead of taking the machine


def _limited():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def mbd_limited(*args):
    return subprocess.run([sys.executable, "-m", "mbd", *args], capture_output=True, text=True, timeout=120,
                          preexec_fn=_limited)


@pytest.fixture
def odd(tmp_path):
    """Paths that are not regular files (and a deep TOML), by kind."""
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for name, target in (("zero.toml", "/dev/zero"), ("urandom.toml", "/dev/urandom")):
        (tmp_path / name).symlink_to(target)
    (tmp_path / "deep.toml").write_text("x = " + "[" * 500 + "]" * 500 + "\n")
    (tmp_path / "deep_tables.toml").write_text("x = " + "{a = " * 500 + "1" + "}" * 500 + "\n")
    with open(tmp_path / "big.toml", "wb") as fh:
        fh.truncate(inputfile.MAX_TOML_BYTES + 1)
    return {"fifo": (fifo, "FIFO"), "zero": (tmp_path / "zero.toml", "character device"),
            "urandom": (tmp_path / "urandom.toml", "character device"),
            "deep": (tmp_path / "deep.toml", "nested too deeply"),
            "deep_tables": (tmp_path / "deep_tables.toml", "nested too deeply"),
            "big": (tmp_path / "big.toml", f"at most {inputfile.MAX_TOML_BYTES} bytes"),
            "dev_zero": ("/dev/zero", "character device"), "dev_urandom": ("/dev/urandom", "character device")}


KINDS = ["fifo", "zero", "urandom", "deep", "deep_tables", "big"]


@pytest.mark.parametrize("kind", KINDS)
def test_scenario_path(odd, tmp_path, kind):
    path, why = odd[kind]
    out = tmp_path / "out"
    one_line_exit_2(mbd_limited("sil", "--scenario", str(path), "--out", str(out)), str(path), why)
    assert not out.exists()


@pytest.mark.parametrize("kind", KINDS)
def test_campaign_path(odd, tmp_path, kind):
    path, why = odd[kind]
    out = tmp_path / "out"
    one_line_exit_2(mbd_limited("campaign", str(path), "--out", str(out)), str(path), why)
    assert not out.exists()


@pytest.mark.parametrize("kind", KINDS + ["dev_zero", "dev_urandom"])
def test_nominal_path(odd, tmp_path, kind):
    path, why = odd[kind]
    out = tmp_path / "out"
    one_line_exit_2(mbd_limited("sil", "--scenario", "hover_gusts", "--nominal", str(path), "--out", str(out)),
                    str(path), why)
    assert not out.exists()


# --- the reader itself -------------------------------------------------------------------------------
def test_a_link_says_where_it_points(odd):
    with pytest.raises(ModelError, match="a link to /dev/zero"):
        inputfile.read_toml(odd["zero"][0])


def test_a_folder_and_a_missing_file(tmp_path):
    with pytest.raises(ModelError, match="is a folder, not a file"):
        inputfile.read_toml(tmp_path)
    with pytest.raises(ModelError, match="file not found"):
        inputfile.read_toml(tmp_path / "nope.toml")


def test_a_regular_file_up_to_the_limit_is_read(tmp_path):
    p = tmp_path / "ok.toml"
    text = 'name = "x"\n'
    p.write_text(text + "#" * (inputfile.MAX_TOML_BYTES - len(text) - 1) + "\n")
    assert inputfile.read_toml(p) == {"name": "x"}
    link = tmp_path / "link.toml"
    link.symlink_to(p)                        # a link to a regular file is fine
    assert inputfile.read_toml(link) == {"name": "x"}
