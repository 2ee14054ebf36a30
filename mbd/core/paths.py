"""Where the toolchain reads and writes: the project's root, its generated tree, build cache and outputs,
and the files the toolchain itself carries (templates, firmware sources: package data).

The one place that knows the layout on disk; every stage asks here. The project is, in this order:
the folder of ``--project DIR`` (which sets ``MBD_PROJECT`` for the processes a run starts), the
folder ``MBD_PROJECT`` names, the nearest folder from the current one up whose ``pyproject.toml`` has
a ``[tool.mbd]`` table, else the current folder with the toolchain's defaults (mbd.core.project).
Everything a run writes lands in the project (``generated/``, ``build/``, ``results/``; each
command's ``--out`` overrides), never inside the installed package.
"""
from __future__ import annotations

import os
from functools import lru_cache, wraps
from importlib import resources
from pathlib import Path

from mbd.core import project as project_file
from mbd.core.project import Project

ENV = "MBD_PROJECT"
# the toolchain's own checkout when it runs from one (its git commit names the software in logs)
SOURCE_ROOT = Path(__file__).resolve().parents[2]


@lru_cache(maxsize=None)
def _project(env: str | None, cwd: str) -> Project:
    return project_file.load(Path(env)) if env else project_file.find(Path(cwd))


def project() -> Project:
    """The current project (see the module's docstring)."""
    return _project(os.environ.get(ENV) or None, os.getcwd())


def set_project(folder) -> Project:
    """Make ``folder`` the project of this process and of the processes it starts (``--project``)."""
    proj = project_file.load(Path(folder))
    os.environ[ENV] = str(proj.root)
    return proj


def forget() -> None:
    """Read the project files again (after one was edited in this process)."""
    _project.cache_clear()
    for fn in _PER_PROJECT:
        fn.cache_clear()


_PER_PROJECT: list = []


def per_project(fn):
    """``fn`` cached per project, airframe choice (``MBD_AIRFRAME``, mbd.models.airframe) and arguments:
    what depends on the project's files (its laws, vehicle, parameter spaces) is built once per project
    and process."""
    cached = lru_cache(maxsize=None)(lambda proj, airframe, *a: fn(*a))
    _PER_PROJECT.append(cached)

    @wraps(fn)
    def wrapper(*a):
        return cached(project(), os.environ.get("MBD_AIRFRAME") or None, *a)
    wrapper.cache_clear = cached.cache_clear
    return wrapper


def root() -> Path:
    return project().root


def generated() -> Path:
    """The project's generated tree (the output of `make codegen`)."""
    return project().generated


def build_dir(*parts: str) -> Path:
    """A folder of the project's build tree: ``build_dir("pil")`` is ``<project>/build/pil``."""
    return project().build.joinpath(*parts)


def cache_dir() -> Path:
    """The build cache (compiled models, generated trees of other variants); ``MBD_CACHE_DIR`` moves it."""
    env = os.environ.get("MBD_CACHE_DIR")
    return Path(env) if env else project().build / "cache"


def results_dir(*parts: str) -> Path:
    """A default output folder: ``results_dir("sil")`` is ``<project>/results/sil``."""
    return project().results.joinpath(*parts)


def package_dir(package: str) -> Path:
    """The folder of a package of the toolchain (its data files: templates, firmware sources)."""
    return Path(str(resources.files(package)))


def templates() -> Path:
    """The Jinja templates of every generated file (package data of the toolchain)."""
    return package_dir("mbd.templates")


def shown(path: Path) -> str:
    """``path`` as reports name it: relative to the project's root when inside it."""
    path, top = Path(path), root()
    return str(path.relative_to(top)) if path.is_relative_to(top) else str(path)
