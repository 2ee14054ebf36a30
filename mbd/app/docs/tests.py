"""The test reference: per test module of this repository (tests/test_*.py) its docstring, what the module
proves, and a table of its tests with the first sentence of each one's docstring, read from the sources
(nothing is imported or run)."""
from __future__ import annotations

import ast
from pathlib import Path

from mbd.app.docs.md import GENERATED, code, table


def _first_sentence(doc: str) -> str:
    text = " ".join(doc.split())
    end = text.find(". ")
    return text if end < 0 else text[:end + 1]


def _tests(tree: ast.Module) -> list[tuple[str, str]]:
    """(name, what) of every test function and test method, in source order."""
    out = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("test"):
            out.append((node.name, ast.get_docstring(node) or ""))
        elif isinstance(node, ast.ClassDef) and node.name.startswith("Test"):
            out += [(f"{node.name}.{m.name}", ast.get_docstring(m) or "") for m in node.body
                    if isinstance(m, (ast.FunctionDef, ast.AsyncFunctionDef)) and m.name.startswith("test")]
    return out


def page(tests_dir: Path) -> str:
    modules = sorted(tests_dir.glob("test_*.py"))
    out = [GENERATED, "", "# What each test module proves", "",
           "From the test modules' own docstrings (`tests/test_*.py`): per module what it proves, then each test "
           "with the first sentence of its docstring (a test without one is named only). `make test` runs them "
           "all; see [Testing](../testing.md) for how they are run, what \"bit for bit\" means and the mutation "
           "check.", "",
           table(["module", "tests", "what it proves"],
                 [[f"[`{m.name}`](#{m.stem})", len(_tests(ast.parse(m.read_text()))),
                   _first_sentence(ast.get_docstring(ast.parse(m.read_text())) or "")] for m in modules])]
    for m in modules:
        tree = ast.parse(m.read_text())
        out += ["", f"## {m.stem}", "", " ".join((ast.get_docstring(tree) or "").split()), "",
                table(["test", "what"], [[code(n), _first_sentence(doc)] for n, doc in _tests(tree)])]
    return "\n".join(out) + "\n"
