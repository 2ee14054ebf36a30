"""Write the generated reference pages into docs/reference/ (``make docs-ref``), or check that the
committed ones are what the code gives (``--check``: exit 1 naming the stale pages)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mbd.core import paths


def pages(root: Path) -> dict[str, str]:
    """File name under docs/reference/ -> its content, from the code of the project at ``root``."""
    from mbd.app.docs import cli, formats, params, schema, tests
    return {"parameters.md": params.page(), "cli.md": cli.page(), "scenario-format.md": formats.scenario_page(),
            "campaign-format.md": formats.campaign_page(), "description-schema.md": schema.page(),
            "description.schema.json": schema.schema_json(), "tests.md": tests.page(root / "tests")}


def stale(folder: Path, wanted: dict[str, str]) -> list[str]:
    """The pages of ``wanted`` that ``folder`` lacks or holds with other content."""
    return sorted(n for n, text in wanted.items()
                  if not (folder / n).is_file() or (folder / n).read_text(encoding="utf-8") != text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mbd.app.docs", description=__doc__)
    ap.add_argument("--check", action="store_true", help="only compare: exit 1 when a committed page differs")
    args = ap.parse_args(argv)
    root = paths.root()
    folder = root / "docs" / "reference"
    wanted = pages(root)
    diff = stale(folder, wanted)
    if args.check:
        if diff:
            print(f"docs/reference is stale ({', '.join(diff)}): run `make docs-ref`", file=sys.stderr)
            return 1
        return 0
    folder.mkdir(parents=True, exist_ok=True)
    for name in diff:
        (folder / name).write_text(wanted[name], encoding="utf-8")
    print(f"docs/reference: {len(diff)} of {len(wanted)} pages rewritten" + (f" ({', '.join(diff)})" if diff else ""))
    return 0
