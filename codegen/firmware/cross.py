"""`make cross`: the float flight controllers cross-compiled for a Cortex-M4F flight controller.

Builds ``lib<prefix>.a`` of each float controller (generated/: ``<law>_f32`` of every registered law) with
``arm-none-eabi-gcc -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard`` through the generated
Makefile (its strict warning set), into ``build/cross/`` with the header beside it, ready to drop into
firmware. Reports, from the build itself:

- the size of each library (text, data, bss per object and in total, ``arm-none-eabi-size``);
- the stack use of every function (``-fstack-usage``) and the deepest call path inside the library
  (``-fcallgraph-info=su``; the C library's math functions are outside it: ``make pil`` measures the
  whole program's stack on the emulated target);
- what the library needs from outside (undefined symbols), which must hold no double-precision
  helper (``__aeabi_d*``, soft-float double) and no allocator.

Writes ``build/cross/REPORT.md`` and ``build/cross/report.json`` and prints the report.
"""
from __future__ import annotations

import json
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

from mbd.codegen.firmware.toolchain import TARGET_FLAGS, ToolMissing, compiler_version, require_cross, run  # noqa: F401
from mbd.codegen.generate import Tree, committed
from mbd.core.fsutil import output_dir
from mbd.core import paths

# -O2 as the generated Makefile; sections per function so that firmware links only what it calls
CFLAGS = ("-O2", "-fno-math-errno", "-ffunction-sections", "-fdata-sections", "-fstack-usage", "-fcallgraph-info=su")
FORBIDDEN = re.compile(r"^(__aeabi_d\w*|__aeabi_[fi]2d|__aeabi_l2d|__aeabi_ul2d|__(add|sub|mul|div|neg|extendsf|"
                       r"truncdf|fixdf|fixunsdf|floatsidf|floatunsidf|eqdf|nedf|ltdf|ledf|gtdf|gedf|unorddf)\w*df\w*|"
                       r"malloc|free|calloc|realloc|_malloc_r|_free_r|_calloc_r|_realloc_r|_sbrk|_sbrk_r)$")


def float_controllers(tree: Tree) -> list[str]:
    """Prefixes of the tree's float controllers: what firmware links."""
    return sorted(p for p, c in tree.desc.controllers.items() if c.precision == "f32")


@dataclass
class CrossLib:
    prefix: str
    lib: Path          # build/cross/lib<prefix>.a
    header: Path       # build/cross/<prefix>.h
    obj_dir: Path      # objects, .su and .ci files


def build_lib(prefix: str, out: Path | None = None, tree: Tree | None = None) -> CrossLib:
    """Cross-compile one float controller with the generated Makefile (fresh objects every time)."""
    require_cross()
    out = out if out is not None else paths.build_dir("cross")
    tree = tree or committed()
    folder = tree.desc.controllers[prefix].key
    out = Path(out).resolve()
    obj = out / "obj"
    shutil.rmtree(obj / prefix, ignore_errors=True)
    (obj / f"lib{prefix}.a").unlink(missing_ok=True)
    obj.mkdir(parents=True, exist_ok=True)
    run(["make", "-s", "-C", tree.root, "CC=arm-none-eabi-gcc", "AR=arm-none-eabi-ar", f"BUILD={obj}",
         "CFLAGS=" + " ".join(CFLAGS), "CFLAGS_TARGET=" + " ".join(TARGET_FLAGS), obj / f"lib{prefix}.a"])
    lib = out / f"lib{prefix}.a"
    header = out / f"{prefix}.h"
    shutil.copy2(obj / f"lib{prefix}.a", lib)
    shutil.copy2(tree.root / folder / f"{prefix}.h", header)
    return CrossLib(prefix, lib, header, obj / prefix)


# --- reports ---------------------------------------------------------------------
def size_table(lib: Path) -> dict:
    """text/data/bss per object and in total (Berkeley format of arm-none-eabi-size)."""
    res = run(["arm-none-eabi-size", "-B", "-t", lib])
    rows, total = [], None
    for line in res.stdout.splitlines()[1:]:
        parts = line.split()
        if len(parts) < 6:
            continue
        text, data, bss = (int(v) for v in parts[:3])
        name = parts[5]
        if "TOTALS" in line:
            total = {"text": text, "data": data, "bss": bss}
        else:
            rows.append({"object": re.sub(r"\s*\(ex .*\)$", "", name), "text": text, "data": data, "bss": bss})
    if total is None:
        total = {k: sum(r[k] for r in rows) for k in ("text", "data", "bss")}
    return {"objects": rows, "total": total}


def stack_table(obj_dir: Path) -> list[dict]:
    """Every function of the library with its frame size from the .su files."""
    out = []
    for su in sorted(obj_dir.glob("*.su")):
        for line in su.read_text().splitlines():
            loc, size, kind = line.rsplit("\t", 2)
            file_, line_no, _col, func = loc.rsplit(":", 3)
            out.append({"function": func, "file": Path(file_).name, "line": int(line_no),
                        "bytes": int(size), "kind": kind})
    return sorted(out, key=lambda r: (-r["bytes"], r["function"]))


def call_graph(obj_dir: Path) -> tuple[dict, dict]:
    """(frame bytes per function, callees per function) from the -fcallgraph-info=su files."""
    frames: dict[str, int | None] = {}
    edges: dict[str, set[str]] = {}
    node = re.compile(r'node: \{ title: "([^"]+)" label: "[^"]*?(?:\\n(\d+) bytes \((\w+)\))?"')
    edge = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
    for ci in sorted(obj_dir.glob("*.ci")):
        text = ci.read_text()
        for m in node.finditer(text):
            name, size = m.group(1), m.group(2)
            if size is not None or name not in frames:
                frames[name] = int(size) if size is not None else frames.get(name)
        for m in edge.finditer(text):
            edges.setdefault(m.group(1), set()).add(m.group(2))
    return frames, edges


def deepest_path(entry: str, frames: dict, edges: dict) -> tuple[int, list[str], list[str]]:
    """Largest sum of frames along any call path from ``entry`` inside the library, the path, and
    the external functions (no frame known, e.g. libm) reachable from it."""
    memo: dict[str, tuple[int, list[str]]] = {}

    def walk(f, seen):
        if f in memo:
            return memo[f]
        size = frames.get(f)
        if size is None:
            return 0, []
        best = (0, [])
        for g in sorted(edges.get(f, ())):
            if g in seen:
                continue
            sub = walk(g, seen | {g})
            if sub[0] > best[0]:
                best = sub
        memo[f] = (size + best[0], [f] + best[1])
        return memo[f]

    total, path = walk(entry, {entry})
    seen, todo = {entry}, [entry]  # every function reachable, for the list of external ones
    while todo:
        for g in edges.get(todo.pop(), ()):
            if g not in seen:
                seen.add(g)
                todo.append(g)
    external = {f for f in seen if frames.get(f) is None}
    return total, path, sorted(external)


def undefined_symbols(lib: Path) -> list[str]:
    res = run(["arm-none-eabi-nm", "-u", lib])
    syms = {line.split()[-1] for line in res.stdout.splitlines() if line.strip() and not line.endswith(":")}
    defined = run(["arm-none-eabi-nm", "--defined-only", lib]).stdout
    own = {line.split()[-1] for line in defined.splitlines() if len(line.split()) == 3}
    return sorted(syms - own)


def forbidden(symbols) -> list[str]:
    return sorted(s for s in symbols if FORBIDDEN.match(s))


def build_attributes(lib: Path) -> dict:
    """The ARM build attributes every object of the library carries (CPU, FPU, float ABI)."""
    text = run(["arm-none-eabi-readelf", "-A", lib]).stdout
    keys = ("Tag_CPU_arch", "Tag_FP_arch", "Tag_ABI_HardFP_use", "Tag_ABI_VFP_args", "Tag_ABI_FP_number_model")
    found: dict[str, set[str]] = {k: set() for k in keys}
    for m in re.finditer(r"^\s*(Tag_\w+): (.*)$", text, re.MULTILINE):
        if m.group(1) in found:
            found[m.group(1)].add(m.group(2).strip())
    return {k[4:]: " / ".join(sorted(v)) for k, v in found.items()}


def report_lib(cl: CrossLib) -> dict:
    frames, edges = call_graph(cl.obj_dir)
    entry = f"{cl.prefix}_tick"
    depth, path, external = deepest_path(entry, frames, edges)
    und = undefined_symbols(cl.lib)
    return {"prefix": cl.prefix, "library": paths.shown(cl.lib), "header": cl.header.name, "size": size_table(cl.lib),
            "stack": stack_table(cl.obj_dir),
            "tick_stack": {"entry": entry, "bytes": depth, "path": path, "outside": external},
            "attributes": build_attributes(cl.lib), "undefined": und, "forbidden": forbidden(und)}


def render(rep: dict) -> str:
    L = ["# Cross build for a Cortex-M4F flight controller (`make cross`)", "",
         f"Compiler: {rep['compiler']}  ", f"Flags: `{' '.join(rep['flags'])}`  ",
         "Warnings: the generated Makefile's strict set (`-std=c99 ... -Wdouble-promotion -Werror`).", ""]
    for lib in rep["libraries"]:
        t = lib["size"]["total"]
        L += [f"## {lib['prefix']}: `{lib['library']}` + `{lib['header']}`", "",
              (f"Size: **text {t['text']} B, data {t['data']} B, bss {t['bss']} B** "
              "(the controller keeps no global state: its memory is the caller's "
              f"`{lib['prefix']}_t`)"), "",
              "| object | text | data | bss |", "|---|---:|---:|---:|"]
        for r in lib["size"]["objects"]:
            L.append(f"| {r['object']} | {r['text']} | {r['data']} | {r['bss']} |")
        ts = lib["tick_stack"]
        L += ["", (f"Deepest stack inside the library from `{ts['entry']}`: **{ts['bytes']} B** "
              f"({' -> '.join(ts['path'])}); plus the C library functions it calls "
              f"({', '.join(ts['outside']) or 'none'}), whose use `make pil` measures on the target."), "",
              "| function | file:line | stack (B) | kind |", "|---|---|---:|---|"]
        for r in lib["stack"]:
            L.append(f"| {r['function']} | {r['file']}:{r['line']} | {r['bytes']} | {r['kind']} |")
        attrs = ", ".join(f"{k} {v}" for k, v in lib["attributes"].items())
        L += ["", f"Build attributes: {attrs}  ", f"Needs from outside: {', '.join(lib['undefined']) or 'nothing'}  ",
              "Double-precision helpers or allocator among them: "
              + (", ".join(lib["forbidden"]) if lib["forbidden"] else "none"), ""]
    return "\n".join(L) + "\n"


def run_cross(out: Path | str | None = None, controllers=None, quiet: bool = False) -> dict:
    """Build the float controller of every registered law (or of ``controllers``) for the target; write and
    print the size and stack report into ``out`` (default the project's ``build/cross``). The libraries,
    headers, objects and reports are built in a temporary folder and swapped in whole."""
    out = Path(out) if out is not None else paths.build_dir("cross")
    tree = committed()
    prefixes = (float_controllers(tree) if controllers is None
                else [tree.desc.controller(c, "refined", "f32").prefix for c in controllers])
    with output_dir(out, "cross") as tmp:
        libs = [report_lib(build_lib(p, tmp, tree)) for p in prefixes]
        final = out.resolve()
        for lib in libs:       # name the library where it will be, not where it was built
            name = Path(lib["library"]).name
            lib["library"] = paths.shown(final / name)
        rep = {"compiler": compiler_version(), "flags": list(TARGET_FLAGS) + list(CFLAGS), "libraries": libs}
        (tmp / "report.json").write_text(json.dumps(rep, indent=1) + "\n")
        text = render(rep)
        (tmp / "REPORT.md").write_text(text)
    if not quiet:
        print(text)
        print(f"wrote {out / 'REPORT.md'} and {out / 'report.json'}")
    bad = [f"{lib['prefix']}: {', '.join(lib['forbidden'])}" for lib in libs if lib["forbidden"]]
    if bad:
        raise RuntimeError("the cross-compiled library needs double-precision helpers or an allocator: "
                           + "; ".join(bad))
    return rep
