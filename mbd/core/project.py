"""A project: a folder whose ``pyproject.toml`` has a ``[tool.mbd]`` table.

The table names what the project carries (paths relative to the folder of ``pyproject.toml``)::

    [tool.mbd]
    models = ["mbd.models.paper", "models/my_law.py"]   # modules that register laws (LAWS)
    vehicle = "models/params/vehicle.toml"              # the vehicle file
    scenarios = "models/scenarios"                      # the project's scenario files
    campaigns = "models/campaigns"                      # the project's campaign files
    experiments = ["hover_step"]                        # what `mbd sil` flies by default
    baseline = "pid"                                    # the law the comparison table compares against

A ``models`` entry ending in ``.py`` is a Python file of the project, any other entry an importable
module (of the toolchain or of an installed package). Every key is optional: the built-in vehicle,
scenarios and campaigns are always there (a project's file of the same name wins), ``experiments``
defaults to the paper's, ``baseline`` to the first law registered. Outputs go into the project's
``results/``, builds and caches into its ``build/``, the generated tree into its ``generated/``.

A folder without such a table (nor a parent with one) is a project with the defaults of the
toolchain's own table (``mbd/models/default_project.toml``: the paper's laws, PID the baseline).
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from mbd.core.errors import ModelError, shown, unknown_key

PROJECT_FILE = "pyproject.toml"
KEYS = {"models": "a list of module names or .py files", "vehicle": "a .toml file",
        "scenarios": "a folder", "campaigns": "a folder", "experiments": "a list of scenario names",
        "baseline": "the name of a registered law"}


@dataclass(frozen=True)
class Project:
    """Where a project is and what its ``[tool.mbd]`` table says (paths resolved against ``root``)."""

    root: Path                        # the folder of pyproject.toml (or the current folder, without one)
    file: Path | None                 # its pyproject.toml, None for the defaults
    models: tuple[str, ...]           # module names, or absolute paths of .py files
    vehicle: Path | None
    scenarios: Path | None
    campaigns: Path | None
    experiments: tuple[str, ...] | None
    baseline: str | None

    @property
    def where(self) -> str:
        """How messages name the project's table."""
        return f"{self.file} [tool.mbd]" if self.file else "the default project (no [tool.mbd] table)"

    @property
    def generated(self) -> Path:
        return self.root / "generated"

    @property
    def build(self) -> Path:
        return self.root / "build"

    @property
    def results(self) -> Path:
        return self.root / "results"


def _read(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise ModelError(f"{path}: cannot read it ({exc.strerror})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ModelError(f"{path}: not valid TOML: {exc}") from None


def _table(path: Path) -> dict | None:
    """The ``[tool.mbd]`` table of ``path`` (a pyproject.toml), None when it has none."""
    tool = _read(path).get("tool", {})
    return tool.get("mbd") if isinstance(tool, dict) else None


def parse(table: dict, root: Path, file: Path | None) -> Project:
    """A project from its ``[tool.mbd]`` table: every key checked, paths resolved against ``root``."""
    where = f"{file} [tool.mbd]" if file else "[tool.mbd]"
    if not isinstance(table, dict):
        raise ModelError(f"{where}: must be a table (keys: {', '.join(KEYS)})")
    for key in table:
        if key not in KEYS:
            raise unknown_key(where, key, KEYS)

    def strings(key) -> tuple[str, ...] | None:
        v = table.get(key)
        if v is None:
            return None
        if not isinstance(v, list) or not all(isinstance(s, str) and s for s in v) or len(set(v)) != len(v):
            raise ModelError(f"{where}: {key} = {shown(repr(v))}; allowed: {KEYS[key]} (distinct, not empty)")
        return tuple(v)

    def path(key, folder: bool) -> Path | None:
        v = table.get(key)
        if v is None:
            return None
        p = (root / v).resolve() if isinstance(v, str) and v else None
        if p is None or not (p.is_dir() if folder else p.is_file()):
            raise ModelError(f"{where}: {key} = {shown(repr(v))}: not found (allowed: {KEYS[key]}, relative to "
                             f"{root})")
        return p

    models = []
    for m in strings("models") or ():
        if m.endswith(".py"):
            p = (root / m).resolve()
            if not p.is_file():
                raise ModelError(f"{where}: models: {shown(m)}: no such file (a .py file relative to {root}, "
                                 f"or a module name)")
            models.append(str(p))
        else:
            models.append(m)
    baseline = table.get("baseline")
    if baseline is not None and (not isinstance(baseline, str) or not baseline):
        raise ModelError(f"{where}: baseline = {shown(repr(baseline))}; allowed: {KEYS['baseline']}")
    return Project(root, file, tuple(models), path("vehicle", False), path("scenarios", True),
                   path("campaigns", True), strings("experiments"), baseline)


def default_project(root: Path) -> Project:
    """The project of a folder without a table: the toolchain's own defaults, outputs in ``root``."""
    text = resources.files("mbd.models").joinpath("default_project.toml").read_text()
    return parse(tomllib.loads(text)["tool"]["mbd"], root, None)


def load(folder: Path) -> Project:
    """The project of ``folder`` (``--project DIR``): its pyproject.toml must have a ``[tool.mbd]`` table."""
    folder = Path(folder).resolve()
    file = folder / PROJECT_FILE
    table = _table(file) if file.is_file() else None
    if table is None:
        raise ModelError(f"--project {folder}: no {PROJECT_FILE} with a [tool.mbd] table there "
                         f"(`mbd init {folder}` makes a project)")
    return parse(table, folder, file)


def find(start: Path) -> Project:
    """The project of ``start``: the nearest folder from ``start`` up with a pyproject.toml that has a
    ``[tool.mbd]`` table, else ``start`` itself with the defaults."""
    start = Path(start).resolve()
    for folder in (start, *start.parents):
        file = folder / PROJECT_FILE
        if file.is_file():
            table = _table(file)
            if table is not None:
                return parse(table, folder, file)
    return default_project(start)
