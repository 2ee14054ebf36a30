"""Issue 21, item 10: the Python API (mbd.api) speaks in one-line errors, as the command line does.

Bad arguments raise mbd.ModelError (a ValueError) with the command line's message instead of a bare
KeyError, numpy's errors or an AttributeError; seeds the command line refuses are refused; mbd.load of
something that is not a flight NPZ names the file and never points at allow_pickle; Flight.save writes
atomically and never through a symbolic link."""
from __future__ import annotations

import numpy as np
import pytest
from helpers import mbd as mbd_cli

import mbd
from mbd.app.writers import npz as record


@pytest.fixture(scope="module")
def flight():
    sc = mbd.api.load_scenario("hover_gusts")
    from mbd.sim.scenario import Scenario
    short = Scenario(sc.name, sc.title, sc.data, sc.path, 0.5, sc.seed)
    return mbd.fly(short, "pid")


def _one_line(exc_info, *words):
    msg = str(exc_info.value)
    assert "\n" not in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


@pytest.mark.parametrize("call, words", [
    (lambda: mbd.fly("hover_gusts", "foo"), ("--controller", "'foo'", "pid", "tde")),
    (lambda: mbd.fly("hover_gusts", 3), ("--controller", "'3'")),          # None is the default law
    (lambda: mbd.compare("hover_gusts", controllers="tde"), ("controllers", "'tde'", "a list")),
    (lambda: mbd.fly("hover_gusts", overrides=["fpid_tde.m_bar=0.5"]), ("overrides", "list", "mapping")),
    (lambda: mbd.fly("hover_gusts", overrides={1: 0.5}), ("overrides", "key 1")),
])
def test_bad_arguments_are_model_errors(call, words):
    with pytest.raises(mbd.ModelError) as e:
        call()
    _one_line(e, *words)


@pytest.mark.parametrize("seed, words", [
    (-1, "-1 is outside the allowed 0 .. 4294967295"), (2**40, "1099511627776 is outside the allowed 0 .. 4294967295"),
    (1.5, "1.5 is not an integer (allowed: 0 .. 4294967295)"), ("3", "'3' is not an integer"),
    (True, "True is not an integer")])
def test_seeds_the_command_line_refuses_are_refused(seed, words):
    with pytest.raises(mbd.ModelError) as e:
        mbd.fly("hover_gusts", "pid", seed=seed)
    _one_line(e, "seed", words)


def test_the_seed_message_is_the_command_lines():
    with pytest.raises(mbd.ModelError) as e:
        mbd.fly("hover_gusts", "pid", seed=-1)
    res = mbd_cli("sil", "--seed", "-1")
    assert res.returncode == 2 and "-1 is outside the allowed 0 .. 4294967295" in res.stderr
    assert "-1 is outside the allowed 0 .. 4294967295" in str(e.value)


def test_a_numpy_integer_seed_is_a_seed(flight):
    f = mbd.fly(flight.scenario, "pid", seed=np.uint32(flight.meta["seed"]))
    assert np.array_equal(f.result.log, flight.result.log)


# --- mbd.load of what is not a flight ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def files(flight, tmp_path_factory):
    d = tmp_path_factory.mktemp("load")
    good = flight.save(d / "good.npz")
    data = good.read_bytes()
    (d / "truncated.npz").write_bytes(data[:len(data) // 2])
    (d / "tail_cut.npz").write_bytes(data[:-7])
    (d / "text.npz").write_text("time,p_z\n0,1\n")
    (d / "empty.npz").write_bytes(b"")
    flight.to_ulog(d / "flight.ulg")
    np.save(d / "array.npy", np.zeros(3))
    np.savez(d / "other.npz", a=np.zeros(2))
    np.savez(d / "pickled.npz", t=np.zeros(1), log=np.zeros((1, 1)), names=np.array(["x"]), units=np.array(["m"]),
             meta=np.array([{"scenario": "hover_gusts"}], dtype=object))
    return d


@pytest.mark.parametrize("name, words", [
    ("truncated.npz", "damaged or truncated"), ("tail_cut.npz", "damaged or truncated"),
    ("text.npz", "not an NPZ"), ("empty.npz", "not an NPZ"), ("flight.ulg", "a ULog file"),
    ("array.npy", "a single .npy array"), ("other.npz", "no t, log, names, units, meta"),
    ("pickled.npz", "pickled data is never loaded")])
def test_load_of_what_is_not_a_flight_is_one_line(files, name, words):
    with pytest.raises(mbd.ModelError) as e:
        mbd.load(files / name)
    msg = _one_line(e, str(files / name), words)
    assert "allow_pickle" not in msg


def test_load_refuses_devices_and_folders(files):
    for path, words in (("/dev/zero", "character device"), (files, "is a folder")):
        with pytest.raises(mbd.ModelError) as e:
            mbd.load(path)
        _one_line(e, str(path), words)


def test_a_saved_flight_still_loads(files, flight):
    g = mbd.load(files / "good.npz", flight.scenario)
    assert np.array_equal(g.result.log, flight.result.log) and g.names == flight.names


# --- Flight.save -------------------------------------------------------------------------------------------
def test_save_replaces_a_link_and_never_writes_through_it(flight, tmp_path):
    target = tmp_path / "precious.txt"
    target.write_text("the user's file")
    link = tmp_path / "flight.npz"
    link.symlink_to(target)
    flight.save(link)
    assert target.read_text() == "the user's file"
    assert not link.is_symlink() and link.is_file()
    assert np.array_equal(mbd.load(link, flight.scenario).result.log, flight.result.log)


def test_an_interrupted_save_leaves_the_old_file(flight, tmp_path, monkeypatch):
    path = flight.save(tmp_path / "f.npz")
    before = path.read_bytes()

    def broken(fh_or_path, res):          # the write stops half-way (full disk, Ctrl-C)
        with record.NpzWriter(fh_or_path) as w:
            w.array("t", res.t)
            raise OSError(28, "No space left on device")
    monkeypatch.setattr(record, "write_npz", broken)
    with pytest.raises(OSError):
        flight.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.npz"]     # no temporary file left
