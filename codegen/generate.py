"""`make codegen`: the flight controllers and plants as C, from the description and templates.

One run: describe every model once (codegen/describe.py: blocks folded, math
emitted once), render every file from the description (codegen/render.py),
write the tree to a temporary folder and swap it in whole (an interrupted run
leaves the previous output untouched), then build the host shared library.

Other stages get a generated tree through :func:`tree`: the committed
``generated/`` for the refined laws, or a tree of another variant (the literal
laws, a study's switch set) generated into the build cache once.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from mbd.codegen.describe import Variant, describe
from mbd.codegen.description import SystemDesc
from mbd.codegen.render import ROOT, render_all
from mbd.core import cbuild
from mbd.core.fsutil import check_out, output_dir

GENERATED = ROOT / "generated"


def generate(variants: dict[str, Variant] | None = None) -> tuple[SystemDesc, list, dict[str, str]]:
    """The description, the models and every file of a generated tree (nothing written)."""
    sysdesc, models = describe(variants)
    return sysdesc, models, render_all(sysdesc, models)


def write_tree(files: dict[str, str], out: Path) -> None:
    """Write all files to a temporary sibling folder, then swap it in whole (mbd.core.fsutil)."""
    with output_dir(out, "codegen") as tmp:
        for rel, text in files.items():
            path = tmp / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)


def host_sources(root: Path = GENERATED) -> list[Path]:
    return sorted(p for p in Path(root).rglob("*.c"))


def build_host_library(root: Path = GENERATED) -> cbuild.BuildInfo:
    """Shared library of every generated controller, plant and rollout (host)."""
    dirs = sorted({p.parent for p in host_sources(root)})
    return cbuild.compile_files(host_sources(root), "mbd_host", include_dirs=dirs)


@dataclass(frozen=True)
class Tree:
    """A generated tree on disk and its description."""

    root: Path
    desc: SystemDesc


def committed() -> Tree:
    return Tree(GENERATED, SystemDesc.load(GENERATED / "description.json"))


def tree(controller: str, variant: Variant) -> Tree:
    """The generated tree that holds ``controller`` in ``variant``: ``generated/`` for the refined
    laws, else a tree of that controller generated once into the build cache (keyed by its content)."""
    if variant.name == "refined":
        return committed()
    sysdesc, models, files = generate({controller: variant})
    root = cbuild.cache_dir() / "generated" / f"{controller}_{variant.name}-{sysdesc.hash[:16]}"
    if not (root / "description.json").exists():
        write_tree(files, root)
    return Tree(root, sysdesc)


def run_codegen(out: Path = GENERATED, build: bool = True, echo=print) -> dict:
    check_out(out, "codegen")       # refuse a folder that is not ours before any work
    t0 = time.perf_counter()
    sysdesc, models, files = generate()
    write_tree(files, out)
    t_gen = time.perf_counter() - t0
    echo(f"generated {len(files)} files into {out} in {t_gen:.2f} s (description {sysdesc.hash[:16]})")
    info = None
    if build:
        info = build_host_library(out)
        echo(f"host library {info.path} ({'compiled in %.2f s' % info.seconds if info.compiled else 'cached'})")
    return {"files": sorted(files), "seconds": time.perf_counter() - t0, "library": info, "description": sysdesc}
