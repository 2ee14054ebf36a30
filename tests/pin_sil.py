"""Pin the figures of `make sil`: every metric of every flight and the comparison table, exactly.

    make pin          # fly `make sil` (mbd sil --ulog) into a temporary folder and rewrite
                      # tests/pinned/sil_figures.json from its summary.json

tests/test_pinned.py checks that `make sil` still gives exactly these numbers: flights are deterministic
(same scenario, seed and parameters, same bits), so any change of a law, a gain, the plant, the signals or
the metrics shows there. When such a change is meant (a new law, re-tuned gains), run `make pin` and commit
the new file with the change, so that the diff of the figures is reviewed with it; never run it to make a
failing test pass without knowing why the figures moved. The figures are those of this machine's compiler
and libm (the CasADi rollout is C compiled here, glibc's exp/sin/...; the metrics' trigonometry is the C
library's too, mbd.core.libm, not numpy's, which differs between CPUs); another platform may differ in the
last bits.
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

PINNED = Path(__file__).resolve().parent / "pinned" / "sil_figures.json"
COMMAND = ["sil", "--ulog"]          # what the Makefile's `make sil` runs (besides --out)


def figures(summary: dict) -> dict:
    """What is pinned of a summary.json: the metrics of every flight and the table's rows."""
    return {"experiments": summary["experiments"], "table": summary["table"]}


def canonical(doc: dict) -> str:
    return json.dumps(doc, indent=1, sort_keys=True) + "\n"


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="mbd-pin-") as tmp:
        out = Path(tmp) / "sil"
        res = subprocess.run([sys.executable, "-m", "mbd", *COMMAND, "--out", str(out)])
        if res.returncode != 0:
            print("pin: mbd sil failed; nothing written", file=sys.stderr)
            return res.returncode
        summary = json.loads((out / "summary.json").read_text())
    old = PINNED.read_text() if PINNED.exists() else ""
    new = canonical(figures(summary))
    PINNED.parent.mkdir(parents=True, exist_ok=True)
    PINNED.write_text(new)
    print(f"pin: {PINNED} {'unchanged' if new == old else 'rewritten: review and commit its diff'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
