"""A copy of this repository that runs as the package: for tests that let a command write into its project
(`mbd tune` rewrites the gains files), that change the project's files (short experiments for `mbd cosim`),
and for the mutation check (tests/mutate.py), without touching the repository itself.

``copy_project(dst)`` copies the files git knows (tracked, and untracked ones not ignored: the working tree
as it is) into ``dst`` and writes ``dst/.mbd-site/sitecustomize.py``: a module finder that maps the package
names of pyproject.toml's ``package-dir`` (``mbd``, ``mbd.models`` -> ``models/``, ...) onto the copy, put
first so that the editable install of the repository is never reached. Every Python started with the
returned environment (``PYTHONPATH`` holding that folder) imports the copy, child processes included.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SITE = ".mbd-site"

_FINDER = '''"""Written by tests/project.py: import the package from this copy of the project ({root})."""
import importlib.util
import os
import sys

MAPPING = {mapping!r}


class _CopyFinder:
    @classmethod
    def find_spec(cls, fullname, path=None, target=None):
        folder = MAPPING.get(fullname)
        if folder is None:
            return None
        return importlib.util.spec_from_file_location(fullname, os.path.join(folder, "__init__.py"),
                                                      submodule_search_locations=[folder])


sys.meta_path.insert(0, _CopyFinder)
'''


def tracked_files(root: Path = ROOT) -> list[str]:
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=root,
                         capture_output=True, check=True).stdout.decode()
    return sorted({f for f in out.split("\0") if f and (root / f).is_file()})


def package_dirs(root: Path) -> dict[str, str]:
    """pyproject.toml's ``[tool.setuptools] package-dir``: package name -> folder of the repository."""
    data = tomllib.loads((root / "pyproject.toml").read_text())
    return dict(data["tool"]["setuptools"].get("package-dir", {"mbd": "mbd"}))


def copy_project(dst: Path, cache: Path | None = None, root: Path = ROOT) -> dict[str, str]:
    """Copy the project into ``dst``; the environment under which ``python -m mbd`` (and pytest) run the copy.
    ``cache``: the compile cache to use (MBD_CACHE_DIR; default the copy's own build/cache)."""
    dst = Path(dst)
    for f in tracked_files(root):
        (dst / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(root / f, dst / f)
    site = dst / SITE
    site.mkdir()
    mapping = {name: str((dst / folder).resolve()) for name, folder in package_dirs(dst).items()}
    (site / "sitecustomize.py").write_text(_FINDER.format(root=dst, mapping=mapping))
    env = {"PYTHONPATH": str(site), "MBD_CACHE_DIR": str(cache or dst / "build" / "cache"),
           "PYTHONDONTWRITEBYTECODE": "1", "MBD_PROJECT": str(dst)}   # the copy is the project its commands run in
    check = subprocess.run([sys.executable, "-c", "import mbd.models, mbd.codegen; print(mbd.models.__file__)"],
                           cwd=dst, env={**os.environ, **env}, capture_output=True, text=True)
    if check.returncode != 0 or not Path(check.stdout.strip()).resolve().is_relative_to(dst.resolve()):
        raise RuntimeError(f"the copy in {dst} does not import as the package: {check.stdout}{check.stderr}")
    return env
