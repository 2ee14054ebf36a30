"""The serial link to the firmware: QEMU's USART1 on a loopback TCP socket, MAVLink 2 by pymavlink.

The host listens on 127.0.0.1 (a free port), QEMU connects as the client of its chardev (``-chardev
socket``), so no byte can be sent before both ends are up. QEMU runs as the PIL runs it (`-icount
shift=0`, semihosting for the exit code and the console), USART1 on that socket instead of no serial.
"""
from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import time
from pathlib import Path

from mbd.codegen.firmware.toolchain import QEMU, QEMU_ARGS

ANSWER_TIMEOUT_S = 60.0    # no answer for this long: the firmware hangs (a lockstep step takes milliseconds)


def link_cpu() -> int:
    """The one CPU that QEMU's threads and the host's lockstep thread share (the last this process may use).

    QEMU's STM32 USART holds one received byte, so every byte is handed from QEMU's I/O thread to its vCPU
    thread and back. On one core each hand-over is a direct switch; across cores it is a wake-up through the
    scheduler: pinned, a lockstep step took 3.5-4x less wall time on this 2-core VM (docs/guides/hil.md)."""
    return max(os.sched_getaffinity(0))


@contextlib.contextmanager
def pinned(cpu: int):
    """Run the calling thread on ``cpu`` only (Linux: affinity is per thread), as before afterwards."""
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {cpu})
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


class FirmwareError(RuntimeError):
    """The firmware hung, crashed or answered something else than the lockstep protocol expects."""


def qemu_args(port: int) -> list[str]:
    args = list(QEMU_ARGS)
    i = args.index("-serial")
    args[i + 1] = "chardev:hil"
    return args + ["-chardev", f"socket,id=hil,host=127.0.0.1,port={port},nodelay=on"]


class Link:
    def __init__(self, elf: Path, workdir: Path, mavlink_module):
        workdir.mkdir(parents=True, exist_ok=True)
        self.workdir = workdir
        self.bytes_out = self.bytes_in = 0
        ls = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        ls.bind(("127.0.0.1", 0))
        ls.listen(1)
        ls.settimeout(ANSWER_TIMEOUT_S)
        self._console = open(workdir / "qemu_console.txt", "wb")
        self.cmd = [QEMU, *qemu_args(ls.getsockname()[1]), "-kernel", str(elf.resolve())]
        cpu = link_cpu()
        self.proc = subprocess.Popen(self.cmd, cwd=workdir, stdout=self._console, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, preexec_fn=lambda: os.sched_setaffinity(0, {cpu}))
        try:
            self.sock, _ = ls.accept()
        except OSError as e:
            self.proc.kill()
            raise FirmwareError(f"QEMU did not connect to the HIL socket ({e}): {self.console()}") from None
        finally:
            ls.close()
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.sock.settimeout(ANSWER_TIMEOUT_S)
        self.mav = mavlink_module.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.pending: list = []
        self.receive(lambda m: m.get_type() == "HEARTBEAT")   # the firmware's USART is up

    def console(self) -> str:
        self._console.flush()
        return (self.workdir / "qemu_console.txt").read_text(errors="replace")[-2000:]

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)
        self.bytes_out += len(data)

    def receive(self, until) -> list:
        """Messages until one satisfies ``until`` (included); the rest stay pending."""
        out = []
        while True:
            while self.pending:
                m = self.pending.pop(0)
                out.append(m)
                if until(m):
                    return out
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                raise FirmwareError(f"no answer from the firmware for {ANSWER_TIMEOUT_S:g} s (hung): "
                                    f"{self.console()}") from None
            if not data:
                raise FirmwareError(f"the firmware closed the link (QEMU exit {self.proc.poll()}): {self.console()}")
            self.bytes_in += len(data)
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() == "BAD_DATA":
                    raise FirmwareError(f"the firmware sent a frame that does not parse: {m}")
                self.pending.append(m)

    def close(self, timeout: float = 30.0) -> int:
        """Wait for QEMU to end (the firmware exits after MBD_REPORT); its exit code."""
        try:
            rc = self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise FirmwareError(f"QEMU did not end after the report: {self.console()}") from None
        finally:
            self.sock.close()
            self._console.close()
        return rc

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.sock.close()
        self._console.close()


def wall() -> float:
    return time.perf_counter()
