"""Where the toolchain reads and writes: the project's root, its generated tree, the build cache, the outputs.

The one place that knows the layout on disk; every stage asks here. Today the project is this
repository (the checkout the package is installed from): ``generated/`` and ``templates/`` beside
``mbd/``, builds under ``build/``, results under ``results/`` of the current folder (each command's
``--out`` overrides). The project issue turns these into a user's project folder.
"""
from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]      # the project: this repository
TEMPLATES = ROOT / "templates"                  # Jinja templates of every generated file
GENERATED = ROOT / "generated"                  # the committed output of `make codegen`
BUILD = ROOT / "build"                          # the tool's own (ignored by git, removed by `make clean`)
RESULTS = Path("results")                       # default outputs, relative to the current folder


def build_dir(*parts: str) -> Path:
    """A folder of the build tree: ``build_dir("pil")`` is ``build/pil``."""
    return BUILD.joinpath(*parts)


def cache_dir() -> Path:
    """The build cache (compiled models, generated trees of other variants); ``MBD_CACHE_DIR`` moves it."""
    root = os.environ.get("MBD_CACHE_DIR")
    return Path(root) if root else BUILD / "cache"


def results_dir(*parts: str) -> Path:
    """A default output folder: ``results_dir("sil")`` is ``results/sil``."""
    return RESULTS.joinpath(*parts)
