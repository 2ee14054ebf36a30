"""`mbd view`: open flights' Rerun recordings (mbd sil --rerun) in Rerun's viewer."""
from __future__ import annotations

from pathlib import Path

from mbd.app.commands.common import port


def add(sub):
    p = sub.add_parser("view", help="open flights' Rerun recordings (mbd sil --rerun) in Rerun's viewer",
                       description="Open a recording (.rrd), a results folder (all its flights) or a campaign "
                                   "draw's refly folder in Rerun's native viewer, or serve the web viewer.")
    p.add_argument("path", help="a .rrd file, a results folder (results/sil) or a refly folder")
    p.add_argument("--web", action="store_true", help="serve Rerun's web viewer on this machine instead of the "
                                                      "native viewer (open the printed address in a browser)")
    p.add_argument("--port", type=port, default=9090, help="--web: the viewer's HTTP port (9090)")
    p.add_argument("--grpc-port", type=port, default=9876,
                   help="--web: the port that serves the recordings to the viewer (9876)")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from mbd.app.view import view
    return view(Path(args.path), args.web, args.port, args.grpc_port)
