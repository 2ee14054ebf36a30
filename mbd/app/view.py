"""`mbd view PATH`: open flights' Rerun recordings (mbd.app.writers.rerun) in Rerun's viewer.

PATH is a recording (``.rrd``), a results folder (``results/sil``: every recording of its ``rerun/``) or a
campaign draw's re-fly folder (``results/campaign/<name>/refly/draw<K>_<scenario>``); a folder holding
neither (a campaign's results) opens every recording below it. The native viewer needs a display; with
``--web`` the viewer is served to a browser instead (Rerun's web viewer over HTTP on ``--port``, the
recordings from its gRPC server on ``--grpc-port``, both on this machine only) until interrupted.
Both are the ``rerun`` program that rerun-sdk installs, run directly (so that stopping ``mbd view`` stops it).
"""
from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

from mbd.core.errors import ModelError

WEB_PORT, GRPC_PORT = 9090, 9876
HOST = "127.0.0.1"


def recordings(path: Path) -> list[Path]:
    """The recordings PATH names, in name order; a one-line ModelError when there are none."""
    path = Path(path)
    if path.is_file():
        if path.suffix != ".rrd":
            raise ModelError(f"{path}: not a Rerun recording; allowed: a .rrd file or a folder holding them")
        return [path]
    if not path.is_dir():
        raise ModelError(f"{path}: no such file or folder; allowed: a .rrd recording, a results folder or a "
                         f"campaign draw's refly folder")
    found = sorted(path.glob("*.rrd")) + sorted((path / "rerun").glob("*.rrd"))
    if not found:
        found = sorted(path.rglob("*.rrd"))
    if not found:
        raise ModelError(f"{path}: no Rerun recording (.rrd) in it or below it; write them with "
                         f"mbd sil --rerun (or make sil)")
    return found


def rerun_program() -> list[str]:
    """The ``rerun`` executable that rerun-sdk installs (its package rerun_cli), else its Python launcher."""
    import rerun_cli
    here = Path(rerun_cli.__file__).parent
    for exe in (here / "Rerun.app" / "Contents" / "MacOS" / "Rerun", here / "rerun.exe", here / "rerun"):
        if exe.is_file():
            return [str(exe)]
    return [sys.executable, "-m", "rerun_cli"]


def web_url(web_port: int = WEB_PORT, grpc_port: int = GRPC_PORT) -> str:
    """The address of the served viewer, connected to the served recordings."""
    return f"http://{HOST}:{web_port}/?url=rerun%2Bhttp%3A%2F%2F{HOST}%3A{grpc_port}%2Fproxy"


def web_command(files: list[Path], web_port: int = WEB_PORT, grpc_port: int = GRPC_PORT) -> list[str]:
    """The command that serves ``files`` to a browser (Rerun's web viewer and gRPC server, this machine only)."""
    return [*rerun_program(), "--serve-web", "--bind", HOST, "--web-viewer-port", str(web_port),
            "--port", str(grpc_port), *[str(f) for f in files]]


def _free(port: int, flag: str) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((HOST, port))
        except OSError:
            raise ModelError(f"{flag} {port}: the port is in use on {HOST}; allowed: a free port") from None


def _run(cmd: list[str]) -> int:
    """Run the viewer until it ends; stopped with us (Ctrl-C, SIGTERM)."""
    proc = subprocess.Popen(cmd)
    try:
        return proc.wait()
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def has_display() -> bool:
    return not sys.platform.startswith("linux") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def view(path: Path, web: bool = False, web_port: int = WEB_PORT, grpc_port: int = GRPC_PORT, echo=print) -> int:
    files = recordings(path)
    if web:
        _free(web_port, "--port")
        _free(grpc_port, "--grpc-port")
        if web_port == grpc_port:
            raise ModelError(f"--port and --grpc-port are both {web_port}; allowed: two different ports")
    elif not has_display():
        raise ModelError("no display (DISPLAY and WAYLAND_DISPLAY are unset) for the native viewer; allowed: "
                         f"mbd view --web {path} (then open the address it prints in a browser)")
    echo(f"{len(files)} recording(s): " + ", ".join(str(f) for f in files), flush=True)
    if web:
        echo(f"serving the web viewer at {web_url(web_port, grpc_port)} (Ctrl-C to stop)", flush=True)
        return _run(web_command(files, web_port, grpc_port))
    return _run([*rerun_program(), *[str(f) for f in files]])
