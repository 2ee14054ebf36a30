"""Replay records on the target (QEMU) and on the host: the file formats of codegen/firmware/pil_main.c.

Input file: magic, n_ticks, n_in, 0, then n_ticks rows of n_in float32 (the
fields of the controller's inputs struct, in the description's input order).
Output file: n_ticks rows of n_out float32, int32 status, uint32 instructions,
then a trailer of 8 uint32 (see pil_main.c).
"""
from __future__ import annotations

import struct
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mbd.codegen.firmware.toolchain import QEMU, QEMU_ARGS, run

IN_MAGIC, OUT_MAGIC = 0x31494C50, 0x314F4C50


def write_input(path: Path, inputs: np.ndarray) -> None:
    inputs = np.ascontiguousarray(inputs, dtype="<f4")
    with open(path, "wb") as f:
        f.write(struct.pack("<4I", IN_MAGIC, inputs.shape[0], inputs.shape[1], 0))
        f.write(inputs.tobytes())


@dataclass
class Profile:
    """Per tick, the instructions spent inside each profiled function and its calls (a profiling build)."""

    names: list[str]
    inside: np.ndarray    # (n, n_functions) uint32, counter reads included
    calls: np.ndarray     # (n, n_functions) uint32
    wrapper_extra: int    # instructions a profiling wrapper adds to one call (as its caller sees it)


@dataclass
class Output:
    y: np.ndarray         # (n, n_out) float32
    status: np.ndarray    # (n,) int32
    count: np.ndarray     # (n,) uint32: instructions per tick (0 on the host)
    init_status: int
    overhead: int
    nop100: int
    stack_bytes: int
    wall_s: float = 0.0
    profile: Profile | None = None


def read_output(path: Path, n_out: int, prof_names: list[str] | None = None) -> Output:
    raw = np.fromfile(path, dtype="<u4")
    if raw.size < 8 or raw[-8] != OUT_MAGIC:
        raise RuntimeError(f"{path}: no PIL trailer (the run did not finish)")
    tr = raw[-8:]
    n, no, n_prof = int(tr[1]), int(tr[2]), int(tr[7]) & 0xFFFF
    width = no + 2 + 2 * n_prof
    if no != n_out or raw.size != 8 + n * width or n_prof != len(prof_names or []):
        raise RuntimeError(f"{path}: {n} rows of {no} outputs and {n_prof} profiled functions do not match the "
                           f"file size or the program")
    rows = raw[:-8].reshape(n, width)
    prof = None
    if n_prof:
        prof = Profile(list(prof_names), rows[:, no + 2:no + 2 + n_prof].copy(), rows[:, no + 2 + n_prof:].copy(),
                       int(tr[7]) >> 16)
    return Output(rows[:, :no].copy().view("<f4"), rows[:, no].copy().view("<i4"), rows[:, no + 1].copy(),
                  int(tr[3]), int(tr[4]), int(tr[5]), int(tr[6]), profile=prof)


def run_target(elf: Path, inputs: np.ndarray, workdir: Path, n_out: int, timeout: float = 900,
               prof_names: list[str] | None = None) -> Output:
    workdir.mkdir(parents=True, exist_ok=True)
    write_input(workdir / "pil_in.bin", inputs)
    (workdir / "pil_out.bin").unlink(missing_ok=True)
    t0 = time.perf_counter()
    res = run([QEMU, *QEMU_ARGS, "-kernel", elf.resolve()], cwd=workdir, timeout=timeout, check=False)
    wall = time.perf_counter() - t0
    if res.returncode != 0 or "PIL: done" not in res.stdout + res.stderr:
        raise RuntimeError(f"QEMU run failed (exit {res.returncode}):\n{res.stdout[-2000:]}{res.stderr[-2000:]}")
    o = read_output(workdir / "pil_out.bin", n_out, prof_names)
    o.wall_s = wall
    return o


def run_host(exe: Path, inputs: np.ndarray, workdir: Path, n_out: int) -> Output:
    workdir.mkdir(parents=True, exist_ok=True)
    write_input(workdir / "host_in.bin", inputs)
    t0 = time.perf_counter()
    run([exe, workdir / "host_in.bin", workdir / "host_out.bin"])
    o = read_output(workdir / "host_out.bin", n_out)
    o.wall_s = time.perf_counter() - t0
    return o
