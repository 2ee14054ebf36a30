"""Small modules with one job each: no Python module over 500 lines and no function over 80 lines outside
tests/ (the package, the laws, the generator). Counted from the sources: a function's lines from its first
decorator to its last line, nested functions and methods each on their own."""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = ("mbd", "models", "codegen")
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80


def _sources() -> list[Path]:
    return sorted(p for d in FOLDERS for p in (ROOT / d).rglob("*.py"))


def function_lengths(path: Path) -> list[tuple[int, int, str]]:
    """(lines, first line, name) of every function and method in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            start = min([node.lineno] + [d.lineno for d in node.decorator_list])
            out.append((node.end_lineno - start + 1, node.lineno, node.name))
    return out


def test_the_count_sees_the_sources():
    srcs = _sources()
    assert len(srcs) > 80 and ROOT / "mbd" / "sim" / "simulator.py" in srcs
    assert len(function_lengths(ROOT / "mbd" / "sim" / "simulator.py")) >= 5


def test_the_count_can_fail(tmp_path):
    src = tmp_path / "long.py"
    src.write_text("@staticmethod\ndef f():\n" + "    x = 1\n" * 90 + "    return x\n\n\nclass A:\n    def g(self):\n"
                   "        pass\n")
    assert sorted(n for n, _, _ in function_lengths(src)) == [2, 93]


def test_no_module_over_500_lines():
    big = [f"{p.relative_to(ROOT)}: {n} lines" for p in _sources()
           if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES]
    assert not big, big


def test_no_function_over_80_lines():
    long = [f"{p.relative_to(ROOT)}:{line} {name}: {n} lines" for p in _sources()
            for n, line, name in function_lengths(p) if n > MAX_FUNCTION_LINES]
    assert not long, long
