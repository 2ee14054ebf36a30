"""`mbd init DIR`: a small working project (mbd.core.project), written whole or not at all.

It holds a ``pyproject.toml`` with its ``[tool.mbd]`` table, the vehicle file (a copy of the toolchain's),
one scenario and one campaign (templates/project/), and the example law: a Python file of the toolchain's
models and its gains file, copied as they are (package data), so that the new project registers the law
from its own file. ``EXAMPLE`` names that law; the project also flies the paper's laws (``mbd.models.paper``)
and compares against the PID baseline.
"""
from __future__ import annotations

import importlib
import os
import shutil
from importlib import metadata
from pathlib import Path

import jinja2

from mbd.core import paths
from mbd.core.errors import ModelError
from mbd.core.fsutil import atomic_write_text
from mbd.models.parameters import VEHICLE_FILE

MODELS = paths.package_dir("mbd.models")
# the example law: (its file in the toolchain's models, its gains file in models/params, its name)
EXAMPLE = ("indi.py", "gains_indi.toml", "indi")
SCENARIO = "hover_step"
CAMPAIGN = "example"


def _files(folder: Path) -> dict[str, str | Path]:
    """Every file of the new project: relative path -> text, or the package file to copy."""
    law_file, gains, law = EXAMPLE
    src = paths.templates() / "project"
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(src)), undefined=jinja2.StrictUndefined,
                             keep_trailing_newline=True)
    try:
        version = f"mbd-multirotor {metadata.version('mbd-multirotor')}"
    except metadata.PackageNotFoundError:
        version = "mbd-multirotor"
    module = importlib.import_module(f"mbd.models.{Path(law_file).stem}")
    label = next(x.label for x in module.LAWS if x.name == law)
    ctx = dict(name=folder.name, version=version, example=law_file, gains=gains, law=law, label=label,
               scenario=SCENARIO, campaign=CAMPAIGN)
    return {"pyproject.toml": env.get_template("pyproject.toml.j2").render(**ctx),
            "README.md": env.get_template("README.md.j2").render(**ctx),
            ".gitignore": (src / "gitignore").read_text(),
            f"models/{law_file}": MODELS / law_file,
            f"models/params/{gains}": MODELS / "params" / gains,
            "models/params/vehicle.toml": VEHICLE_FILE,
            f"models/scenarios/{SCENARIO}.toml": src / f"{SCENARIO}.toml",
            f"models/campaigns/{CAMPAIGN}.toml": src / f"{CAMPAIGN}_campaign.toml"}


def run_init(folder: Path, echo=print) -> Path:
    """Write the project into ``folder`` (new, or an empty folder); refuse anything else before writing."""
    folder = Path(os.path.abspath(folder))
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise ModelError(f"mbd init {folder}: exists and is not an empty folder (allowed: a new or empty folder)")
    files = _files(folder)
    tmp = folder.parent / f".{folder.name}.init-{os.getpid()}"
    folder.parent.mkdir(parents=True, exist_ok=True)
    try:
        for rel, what in files.items():
            dst = tmp / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(what, Path):
                shutil.copyfile(what, dst)
            else:
                atomic_write_text(dst, what)
        if folder.exists():
            folder.rmdir()                 # empty (checked above)
        tmp.rename(folder)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    echo(f"wrote the project {folder}: " + ", ".join(sorted(files)))
    return folder
