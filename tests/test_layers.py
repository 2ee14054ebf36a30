"""The package's layers point one way and no module imports itself back through others.

    mbd.core (blocks, composition, schedule, parameters, paths, C build path, files)
      <- mbd.models (the laws and the vehicle)
      <- mbd.sim (the simulator, its backend interface and CasADi rollout, scenarios, values, metrics,
                  campaigns)          } siblings: neither imports the other
      <- mbd.codegen (the description and everything emitted from it: C, FMU, SSP, firmware and its
                      cross build)    }
      <- mbd.backends (what runs generated code in the simulator: c, c-float, fmi2, fmi3, SSP)
      <- mbd.app (commands, writers, campaign engine, PIL, HIL)
      <- mbd, mbd.api (the package root and the Python API)

Read from the sources (every import statement, also inside functions, and every dynamic import:
``importlib.import_module("...")``, ``import_module("...")``, ``__import__("...")``), not from what happens
to be imported at run time. A dynamic import of a name the sources do not spell out cannot be checked and
is refused.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = {"mbd": ROOT / "mbd", "mbd.models": ROOT / "models", "mbd.codegen": ROOT / "codegen",
            "mbd.templates": ROOT / "templates"}
# each layer and the layers it may import (besides itself)
ALLOWED = {
    "mbd.core": set(),
    "mbd.models": {"mbd.core"},
    "mbd.sim": {"mbd.core", "mbd.models"},
    "mbd.codegen": {"mbd.core", "mbd.models"},
    "mbd.backends": {"mbd.core", "mbd.models", "mbd.sim", "mbd.codegen"},
    "mbd.app": {"mbd.core", "mbd.models", "mbd.sim", "mbd.codegen", "mbd.backends"},
    "mbd": {"mbd.core", "mbd.models", "mbd.sim", "mbd.codegen", "mbd.backends", "mbd.app"},
}
# the arrows that must never exist, each with why (checked apart, so that the failure says it)
NEVER = {
    ("mbd.sim", "mbd.codegen"): "the simulator runs no code generator (generated code runs in mbd.backends)",
    ("mbd.codegen", "mbd.sim"): "the generator does not fly (it reads the models and the core only)",
    ("mbd.sim", "mbd.backends"): "the simulator knows only the backend interface; the application chooses",
    ("mbd.core", "mbd.models"): "the framework knows no law",
    ("mbd.models", "mbd.sim"): "a law does not know the simulator",
    ("mbd.sim", "mbd.app"): "the simulator writes no output files of a command",
    ("mbd.codegen", "mbd.app"): "the generator is not a command",
}


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            name = ".".join([pkg, *parts])
            if pkg == "mbd" and parts[:1] in (["models"], ["codegen"], ["templates"]):
                continue
            mods[name] = path
    return mods


DYNAMIC = ("import_module", "__import__")      # importlib.import_module / import_module, __import__


def _dynamic(node: ast.Call, pkg: str) -> str | None:
    """The module a dynamic import names ('' when it is not a string the source spells out), or None when the
    call is not an import."""
    f = node.func
    fname = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
    if fname not in DYNAMIC:
        return None
    arg = node.args[0] if node.args else next((k.value for k in node.keywords if k.arg == "name"), None)
    if isinstance(arg, ast.JoinedStr) and arg.values and isinstance(arg.values[0], ast.Constant) \
            and "." in arg.values[0].value:   # f"mbd.models.{x}": a module of the package the text spells out
        return arg.values[0].value.rsplit(".", 1)[0]
    if not (isinstance(arg, ast.Constant) and isinstance(arg.value, str)):
        return ""
    target = arg.value
    if target.startswith("."):        # import_module(".x", package="a.b")
        package = next((k.value for k in node.keywords if k.arg == "package"), None)
        if len(node.args) > 1:
            package = node.args[1]
        if not (isinstance(package, ast.Constant) and isinstance(package.value, str)):
            return ""
        level = len(target) - len(target.lstrip("."))
        base = package.value.split(".")[:len(package.value.split(".")) - level + 1]
        target = ".".join(base + ([target.lstrip(".")] if target.lstrip(".") else []))
    return target


PLUGIN = "# layers: plugin"   # on a dynamic import of a module a project names (its laws): no layer of ours


def _imports(path: Path, name: str, known: set[str], unreadable: list | None = None) -> set[str]:
    text = path.read_text()
    lines = text.splitlines()
    tree = ast.parse(text)
    out = set()
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(pkg.split(".")[:len(pkg.split(".")) - node.level + 1] + ([base] if base else []))
            # `from a import b`: the module a.b when there is one (the package a is only its folder), else a
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
        elif isinstance(node, ast.Call):
            dyn = _dynamic(node, pkg)
            if dyn == "" and PLUGIN in lines[node.lineno - 1]:
                dyn = None
            if dyn == "" and unreadable is not None:
                unreadable.append(f"{path.name}:{node.lineno}")
            targets = [dyn] if dyn else []
        for t in targets:
            while t and t not in known:   # `from a.b import c`: c may be a module or a name in a.b
                t = t.rsplit(".", 1)[0] if "." in t else ""
            if t and t != name:
                out.add(t)
    return out


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: _imports(p, m, set(mods)) for m, p in mods.items()}


def _layer(module: str) -> str:
    """The layer a module belongs to: the longest layer name it starts with (the package root: ``mbd``)."""
    return max((lay for lay in ALLOWED if module == lay or module.startswith(lay + ".")), key=len)


def violations(graph: dict[str, set[str]]) -> list[str]:
    """Every import against the picture: an arrow to a layer not allowed, or one of the named "never"s."""
    bad = []
    for a, deps in graph.items():
        for b in deps:
            la, lb = _layer(a), _layer(b)
            if (la, lb) in NEVER:
                bad.append(f"{a} -> {b}: never {la} -> {lb} ({NEVER[(la, lb)]})")
            elif la != lb and lb not in ALLOWED[la]:
                bad.append(f"{a} -> {b}: {la} may import only {', '.join(sorted(ALLOWED[la])) or 'itself'}")
    return sorted(bad)


def test_every_dynamic_import_names_its_module():
    """A dynamic import whose module is not a string in the source cannot be placed in a layer."""
    mods = _modules()
    unreadable: list[str] = []
    for m, p in mods.items():
        _imports(p, m, set(mods), unreadable)
    assert not unreadable, f"dynamic imports the layer test cannot read: {unreadable}"


def test_dynamic_imports_are_read(tmp_path):
    """The reader sees importlib.import_module, import_module (relative too) and __import__ like import statements."""
    src = tmp_path / "m.py"
    src.write_text("import importlib\nfrom importlib import import_module\n"
                   "def f(name):\n"
                   "    importlib.import_module('mbd.app.cli')\n"
                   "    import_module('.simulator', package='mbd.sim')\n"
                   "    __import__('mbd.app.sil')\n"
                   "    importlib.import_module(f'mbd.core.{name}')\n"
                   "    importlib.import_module(name)  " + PLUGIN + "\n"
                   "    return importlib.import_module(name)\n")
    known = {"mbd.app.cli", "mbd.sim.simulator", "mbd.app.sil", "mbd.core.blocks", "mbd.core"}
    unreadable: list[str] = []
    assert _imports(src, "mbd.core.blocks", known, unreadable) == {"mbd.app.cli", "mbd.sim.simulator", "mbd.app.sil",
                                                                   "mbd.core"}
    assert unreadable == ["m.py:9"]


def test_the_graph_covers_the_package(graph):
    assert {"mbd.core.blocks", "mbd.core.paths", "mbd.models.fpid_tde", "mbd.codegen.description",
            "mbd.codegen.firmware.cross", "mbd.sim.simulator", "mbd.sim.backend", "mbd.backends.generated_c",
            "mbd.app.cli", "mbd.app.commands.sil", "mbd.app.writers.ulog", "mbd.api"} <= set(graph)
    assert "mbd.core.blocks" in graph["mbd.models.fpid_tde"]   # imports are found
    assert "mbd.codegen.generate" in graph["mbd.backends.generated_c"]
    assert {_layer(m) for m in graph} == set(ALLOWED)


def test_the_never_arrows_are_forbidden_by_the_picture_too():
    for a, b in NEVER:
        assert b not in ALLOWED[a]


def test_layers_point_the_intended_way(graph):
    bad = violations(graph)
    assert not bad, "imports against the layering:\n  " + "\n  ".join(bad)


def test_the_simulator_names_no_generator():
    """`grep -rn codegen mbd/sim`: nothing, not even a comment."""
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in sorted((ROOT / "mbd" / "sim").rglob("*.py"))
            for i, line in enumerate(p.read_text().splitlines(), 1) if "codegen" in line]
    assert not hits, hits


@pytest.mark.parametrize("source", [
    "from mbd.codegen.generate import tree\n",
    "def f():\n    import mbd.codegen.describe\n",
    "from mbd.codegen import fmu\n",
    "import importlib\n\ndef f():\n    return importlib.import_module('mbd.codegen.generate')\n",
    "from importlib import import_module\n\nM = import_module('mbd.codegen.describe')\n",
    "def f():\n    return __import__('mbd.codegen.generate')\n",
])
def test_a_sim_module_importing_codegen_fails_the_check(graph, tmp_path, source):
    """The check can fail: a temporary module placed in mbd.sim that imports codegen (statically or through
    importlib) is reported as a never-arrow."""
    probe = tmp_path / "probe.py"
    probe.write_text(source)
    known = set(graph) | {"mbd.sim.probe"}
    deps = _imports(probe, "mbd.sim.probe", known)
    assert any(d.startswith("mbd.codegen") for d in deps), deps
    bad = violations({**graph, "mbd.sim.probe": deps})
    assert [b for b in bad if b.startswith("mbd.sim.probe -> mbd.codegen")], bad
    assert all("never mbd.sim -> mbd.codegen" in b for b in bad if b.startswith("mbd.sim.probe")), bad


def test_an_allowed_import_passes_the_check(graph, tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("from mbd.sim.flights import FlightRun\nfrom mbd.codegen.generate import tree\n")
    deps = _imports(probe, "mbd.backends.probe", set(graph) | {"mbd.backends.probe"})
    assert not [b for b in violations({**graph, "mbd.backends.probe": deps}) if b.startswith("mbd.backends.probe")]


def test_no_import_cycle(graph):
    """Depth-first search for a back edge; a package __init__ that imports its own submodules is
    the package, not a cycle, so edges from a package to its children are left out."""
    edges = {a: {b for b in deps if not b.startswith(a + ".")} for a, deps in graph.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(edges.get(m, ())):
            if state.get(n) == 1:
                cycle = stack[stack.index(n):] + [n]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2
    for m in sorted(edges):
        if m not in state:
            visit(m)
