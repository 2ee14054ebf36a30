"""The package's layers point one way and no module imports itself back through others.

    mbd.core (blocks, composition, schedule, parameters, C build path, files)
      <- mbd.models (the laws and the vehicle)
      <- mbd.codegen (the description and everything emitted from it: C, FMU, SSP, cross, target)
      <- mbd.sim (the simulator, its backends, scenarios, metrics)
      <- mbd.app (command line, sil, tune, bench, cosim, pil, report, plots)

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
PACKAGES = {"mbd": ROOT / "mbd", "mbd.models": ROOT / "models", "mbd.codegen": ROOT / "codegen"}
LAYERS = ("mbd.core", "mbd.models", "mbd.codegen", "mbd.sim", "mbd.app")


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            name = ".".join([pkg, *parts])
            if pkg == "mbd" and parts[:1] in (["models"], ["codegen"]):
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


def _imports(path: Path, name: str, known: set[str], unreadable: list | None = None) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(pkg.split(".")[:len(pkg.split(".")) - node.level + 1] + ([base] if base else []))
            targets = [f"{base}.{a.name}" for a in node.names] + [base]
        elif isinstance(node, ast.Call):
            dyn = _dynamic(node, pkg)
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
                   "    return importlib.import_module(name)\n")
    known = {"mbd.app.cli", "mbd.sim.simulator", "mbd.app.sil", "mbd.core.blocks"}
    unreadable: list[str] = []
    assert _imports(src, "mbd.core.blocks", known, unreadable) == {"mbd.app.cli", "mbd.sim.simulator", "mbd.app.sil"}
    assert unreadable == ["m.py:7"]


def _layer(module: str) -> int:
    for i, prefix in enumerate(LAYERS):
        if module == prefix or module.startswith(prefix + "."):
            return i
    return len(LAYERS)   # the package root (mbd, mbd.__main__) sits on top


def test_the_graph_covers_the_package(graph):
    assert {"mbd.core.blocks", "mbd.models.fpid_tde", "mbd.codegen.description", "mbd.sim.simulator",
            "mbd.app.cli"} <= set(graph)
    assert "mbd.core.blocks" in graph["mbd.models.fpid_tde"]   # imports are found


def test_layers_point_one_way(graph):
    bad = sorted(f"{a} -> {b}" for a, deps in graph.items() for b in deps if _layer(b) > _layer(a))
    assert not bad, "imports against the layering:\n  " + "\n  ".join(bad)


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
