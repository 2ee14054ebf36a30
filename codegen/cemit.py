"""C from a CasADi SX function's algorithm, with named inputs and outputs.

CasADi's own code generator reads every input through ``arg[i] ? arg[i][j] : 0``,
writes through ``res`` pointers and needs work arrays; the generated
controllers instead read the fields of their input, state and parameter
structs and write those of their outputs directly, one local per operation.
Each operation is printed as CasADi prints it (``x*x`` for a square, ``2.*x``,
``fmin``, ``(c?x:0)``, ...), in the same order, so the double code computes
bit for bit what the simulator's CasADi code computes. ``fmin``/``fmax`` are
comparisons, as CasADi's C89 form that the simulator compiles (library calls
cost about 40 instructions each on a Cortex-M4F, a comparison a few; the same
for ordered operands, and inputs are validated upstream). The float variant
gets float functions (``sinf``) and float literals here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca

from mbd.core.errors import ModelError

MATH_FUNCTIONS = ("sin cos tan asin acos atan atan2 sinh cosh tanh exp log log10 pow sqrt fabs fmax fmin floor "
                  "ceil fmod erf copysign").split()

_UNARY_FN = {ca.OP_EXP: "exp", ca.OP_LOG: "log", ca.OP_SQRT: "sqrt", ca.OP_SIN: "sin", ca.OP_COS: "cos",
             ca.OP_TAN: "tan", ca.OP_ASIN: "asin", ca.OP_ACOS: "acos", ca.OP_ATAN: "atan", ca.OP_FLOOR: "floor",
             ca.OP_CEIL: "ceil", ca.OP_FABS: "fabs", ca.OP_SINH: "sinh", ca.OP_COSH: "cosh", ca.OP_TANH: "tanh",
             ca.OP_ERF: "erf"}
_BINARY_FN = {ca.OP_POW: "pow", ca.OP_CONSTPOW: "pow", ca.OP_FMOD: "fmod", ca.OP_ATAN2: "atan2",
              ca.OP_COPYSIGN: "copysign"}
_INFIX = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/", ca.OP_LT: "<", ca.OP_LE: "<=",
          ca.OP_EQ: "==", ca.OP_NE: "!=", ca.OP_AND: "&&", ca.OP_OR: "||"}


def literal(v: float, real: str) -> str:
    if not math.isfinite(v):
        raise ModelError(f"non-finite constant {v} in a generated function")
    s = repr(float(v))
    if "e" not in s and "." not in s:
        s += ".0"
    s += "f" if real == "float" else ""
    return f"({s})" if s.startswith("-") else s


@dataclass
class Body:
    lines: list[str]     # statements, indented
    n_locals: int        # scalar temporaries (one per operation)
    math_calls: dict     # C math function -> number of calls


@dataclass
class _Op:
    """One statement: a local ``name = expr`` (or, with ``out``, the assignment ``out = expr``)."""
    name: str
    expr: str
    deps: tuple[int, ...]            # the statements whose locals it reads
    out: str | None = None
    guarded: dict | None = None      # statement -> the condition (C text, statement) under which it is read
    lit: tuple | None = None         # IF_ELSE_ZERO: its condition, a ``!`` folded into the text
    kept: tuple | None = None        # IF_ELSE_ZERO: the value it keeps (C text, statement or None)
    signed_zero: bool = True         # whether its value may be -0 (False: provably not)


def emit(fn: ca.Function, real: str, args: list[list[str]], results: list[list[str]], indent: str = "    ",
         prefix: str = "t") -> Body:
    """Statements computing ``fn``: input ``i`` element ``j`` is the C expression ``args[i][j]``,
    output ``i`` element ``j`` is assigned to ``results[i][j]``. A value that only a ``(c?x:0)`` reads is
    computed only where ``c`` holds (:func:`_schedule`): the same results, fewer operations per call."""
    if not fn.is_a("SXFunction"):
        raise ModelError(f"{fn.name()}: only SX functions are emitted")
    for i in range(fn.n_in()):
        if len(args[i]) != fn.nnz_in(i):
            raise ModelError(f"{fn.name()}: input {i} has {fn.nnz_in(i)} elements, {len(args[i])} names")
    ops, calls = _translate(fn, real, args, results, prefix)
    ops = _live(ops)
    lines = _render(ops, _schedule(ops, _guards(ops)), real, indent)
    return Body(lines, sum(op.out is None for op in ops), calls)


def _translate(fn, real, args, results, prefix):
    """The function's algorithm as statements, one per operation, in CasADi's order. CasADi's
    ``if_else(c, a, b)`` is ``(c?a:0) + (!c?b:0)``; that sum is written ``(c ? a+0 : b+0)``, the same
    bits (the ``+0`` turns a -0 into +0, as the sum does) with one selection instead of two."""
    suffix = "f" if real == "float" else ""
    zero = literal(0.0, real)
    val: dict[int, tuple[str, int | None]] = {}     # work index -> (C text, statement or None for a leaf)
    ops: list[_Op] = []
    calls: dict[str, int] = {}
    negates: dict[int, tuple[str, int | None]] = {}  # a ``!`` statement -> what it negates
    n = 0

    def call(name, *a):
        name += suffix
        calls[name] = calls.get(name, 0) + 1
        return f"{name}({', '.join(a)})"

    for k in range(fn.n_instructions()):
        op, o, a = fn.instruction_id(k), fn.instruction_output(k), fn.instruction_input(k)
        if op == ca.OP_INPUT:
            val[o[0]] = (args[a[0]][a[1]], None)
            continue
        if op == ca.OP_CONST:
            val[o[0]] = (literal(fn.instruction_constant(k), real), None)
            continue
        src = [val[w] for w in a]
        deps = tuple(dict.fromkeys(s for _, s in src if s is not None))
        if op == ca.OP_OUTPUT:
            ops.append(_Op("", src[0][0], deps, out=results[o[0]][o[1]]))
            continue
        x = [t for t, _ in src]
        guarded = lit = None
        select = _select(ops, src) if op == ca.OP_ADD else None
        if op == ca.OP_IF_ELSE_ZERO:
            c = src[0]
            lit = (f"(!{negates[c[1]][0]})", negates[c[1]][1]) if c[1] in negates else c
            guarded = {src[1][1]: lit} if src[1][1] is not None and src[1][1] != c[1] else {}
            e = f"({x[0]}?{x[1]}:{zero})"
        elif select is not None:
            (t, s), (ta, sa), (tb, sb) = select
            deps = tuple(dict.fromkeys(j for j in (s, sa, sb) if j is not None))
            guarded = {j: g for j, g in ((sa, (t, s)), (sb, (f"(!{t})", s))) if j is not None and j != s}
            if sa is not None and sa == sb:
                guarded = {}
            e = f"({t} ? {_plus_zero(ops, ta, sa, zero)} : {_plus_zero(ops, tb, sb, zero)})"
        else:
            e = _expression(fn, op, x, real, call)
        ops.append(_Op(f"{prefix}{n}", e, deps, guarded=guarded, lit=lit,
                       kept=src[1] if op == ca.OP_IF_ELSE_ZERO else None,
                       signed_zero=select is None and _signed_zero(op, [_sz(ops, v) for v in src])))
        if op == ca.OP_NOT:
            negates[len(ops) - 1] = src[0]
        n += 1
        val[o[0]] = (ops[-1].name, len(ops) - 1)
    return ops, calls


_NO_SIGNED_ZERO = {ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE, ca.OP_AND, ca.OP_OR, ca.OP_NOT, ca.OP_FABS,
                   ca.OP_SQ, ca.OP_EXP, ca.OP_COS, ca.OP_COSH}


def _sz(ops, v) -> bool:
    """Whether the value ``v`` (C text, statement) may be -0: a constant only if it is, an input always."""
    text, s = v
    if s is not None:
        return ops[s].signed_zero
    try:
        return math.copysign(1.0, float(text.strip("()").rstrip("f"))) < 0
    except ValueError:
        return True


def _signed_zero(op: int, args: list[bool]) -> bool:
    """Whether an operation may give -0 from operands that may (``args``): comparisons, |x|, x^2, exp and
    cos never do; a minimum or maximum gives one of its operands, ``(c?x:0)`` x or +0; a sum is -0 only
    if both terms are, a difference only if its first term is."""
    if op in _NO_SIGNED_ZERO:
        return False
    if op in (ca.OP_FMIN, ca.OP_FMAX, ca.OP_ADD):
        return args[0] and args[1] if op == ca.OP_ADD else args[0] or args[1]
    if op == ca.OP_IF_ELSE_ZERO:
        return args[1]
    if op == ca.OP_SUB:
        return args[0]
    return True


def _plus_zero(ops, text: str, s, zero: str) -> str:
    """A selected value as the sum would give it: ``x+0`` (a -0 becomes +0), or x where it cannot be -0."""
    return f"{text}+{zero}" if _sz(ops, (text, s)) else text


def _select(ops, src):
    """``(c?a:0) + (!c?b:0)`` (either order): (c, a, b) as (C text, statement); else None."""
    parts = []
    for _, s in src:
        if s is None or ops[s].lit is None:
            return None
        parts.append(ops[s])
    (p, q) = parts
    for first, second in ((p, q), (q, p)):
        t, s = first.lit
        if second.lit == (f"(!{t})", s):
            return (t, s), first.kept, second.kept
    return None


def _live(ops: list[_Op]) -> list[_Op]:
    """The statements an output needs (a fused selection leaves its two halves unread), renumbered."""
    live = [False] * len(ops)
    for i in reversed(range(len(ops))):
        live[i] = live[i] or ops[i].out is not None
        if live[i]:
            for j in ops[i].deps:
                live[j] = True
    new = {i: k for k, i in enumerate(i for i in range(len(ops)) if live[i])}
    out = []
    for i, op in enumerate(ops):
        if live[i]:
            op.deps = tuple(new[j] for j in op.deps)
            op.guarded = {new[j]: (t, None if s is None else new[s]) for j, (t, s) in (op.guarded or {}).items()}
            op.lit = None if op.lit is None else (op.lit[0], None if op.lit[1] is None else new[op.lit[1]])
            out.append(op)
    return out


def _expression(fn, op, x, real, call) -> str:
    if op in _INFIX:
        return f"({x[0]}{_INFIX[op]}{x[1]})"
    if op == ca.OP_NEG:
        return f"(-{x[0]})"
    if op == ca.OP_NOT:
        return f"(!{x[0]})"
    if op == ca.OP_SQ:
        return f"({x[0]}*{x[0]})"
    if op == ca.OP_TWICE:
        return f"({literal(2.0, real)}*{x[0]})"
    if op == ca.OP_INV:
        return f"({literal(1.0, real)}/{x[0]})"
    if op == ca.OP_SIGN:
        z = literal(0.0, real)
        return f"({x[0]}<{z} ? {literal(-1.0, real)} : {x[0]}>{z} ? {literal(1.0, real)} : {x[0]})"
    if op in (ca.OP_FMIN, ca.OP_FMAX):
        cmp = "<" if op == ca.OP_FMIN else ">"
        return f"({x[0]}{cmp}{x[1]} ? {x[0]} : {x[1]})"
    if op in _UNARY_FN:
        return call(_UNARY_FN[op], x[0])
    if op in _BINARY_FN:
        return call(_BINARY_FN[op], x[0], x[1])
    raise ModelError(f"{fn.name()}: operation {op} has no C form here")


def _guards(ops: list[_Op]) -> list[frozenset]:
    """For each statement, the conditions under which its value is read: those common to every reader,
    a ``(c?x:0)`` adding ``c`` for its ``x``. An output is always read."""
    need: list[frozenset | None] = [None] * len(ops)
    for i in reversed(range(len(ops))):
        op = ops[i]
        if op.out is not None or need[i] is None:
            need[i] = frozenset()
        for j in op.deps:
            c = need[i] | {op.guarded[j]} if j in op.guarded else need[i]
            need[j] = c if need[j] is None else need[j] & c
    return need


def _schedule(ops: list[_Op], need: list[frozenset]) -> list[tuple[frozenset, list[int]]]:
    """The statements in an order that computes each before it is read: runs of statements with their
    guard (empty: always), in CasADi's order where nothing is guarded. The first read of a guarded value
    places every statement of its guard at once, what they read from outside first, so that each guard
    becomes one ``if`` with the stronger guards nested inside (codegen/cemit.py :func:`_nest`)."""
    items: list[tuple[frozenset, list[int]]] = []
    group: dict[frozenset, list[int]] = {}
    for i, g in enumerate(need):
        if g:
            group.setdefault(g, []).append(i)
    done: set[int] = set()

    def ready(j: int) -> None:
        if j not in done:
            if need[j] in group:
                run(need[j])
            else:
                place(j)

    def place(i: int) -> None:
        for j in ops[i].deps:
            ready(j)
        if i in done:
            return
        if not items or items[-1][0] != need[i]:
            items.append((need[i], []))
        items[-1][1].append(i)
        done.add(i)

    def run(g: frozenset) -> None:
        take = group.pop(g)
        for _, s in sorted(g, key=_lit_key):
            if s is not None:
                ready(s)
        inner = take + [i for h, run_ in group.items() if h > g for i in run_]
        for i in inner:
            for j in ops[i].deps:
                if not need[j] >= g:
                    ready(j)           # read from outside: before the block opens
        for i in take:
            place(i)

    for i, g in enumerate(need):
        if not g:
            place(i)
    if group:
        raise ModelError(f"statements {sorted(i for r in group.values() for i in r)} were never read")
    return items


def _lit_key(lit):
    text, s = lit
    return (-1 if s is None else s, text)


@dataclass
class _Scope:
    """A block of the emitted function: its guard and, in order, statements (int) and nested blocks."""
    guard: frozenset
    parent: "_Scope | None" = None
    body: list = None

    def path(self) -> list["_Scope"]:
        s, out = self, []
        while s is not None:
            out.append(s)
            s = s.parent
        return out[::-1]


def _nest(items) -> tuple[_Scope, dict[int, _Scope]]:
    """The runs as nested blocks: a run whose guard holds more conditions than the open block's goes inside
    it, so that its values live there and cost nothing where the outer guard fails."""
    root = _Scope(frozenset(), None, [])
    top, home = root, {}
    for g, run in items:
        while not top.guard <= g:
            top = top.parent
        if top.guard != g:
            child = _Scope(g, top, [])
            top.body.append(child)
            top = child
        top.body.extend(run)
    home = {}

    def walk(sc: _Scope) -> None:
        for item in sc.body:
            if isinstance(item, _Scope):
                walk(item)
            else:
                home[item] = sc
    walk(root)
    return root, home


def _render(ops: list[_Op], items, real: str, indent: str) -> list[str]:
    root, home = _nest(items)
    declare: dict[int, list[int]] = {}     # id of the nested block a shared value is declared before -> values
    shared = set()
    for i, op in enumerate(ops):
        for j in op.deps:
            inner = home[j].path()
            outer = home[i].path()
            if home[j] is home[i] or home[j] in outer:
                continue                                   # read in its block or inside it
            k = 0
            while k < min(len(inner), len(outer)) and inner[k] is outer[k]:
                k += 1
            if j not in shared:
                shared.add(j)
                declare.setdefault(id(inner[k]), []).append(j)
    lines: list[str] = []

    def block(sc: _Scope, pad: str) -> None:
        for item in sc.body:
            if isinstance(item, _Scope):
                for j in declare.get(id(item), ()):
                    lines.append(f"{pad}{real} {ops[j].name} = {literal(0.0, real)};")
                conds = sorted(item.guard - sc.guard, key=_lit_key)
                lines.append(f"{pad}if ({' && '.join(t for t, _ in conds)}) {{")
                block(item, pad + indent)
                lines.append(f"{pad}}}")
                continue
            op = ops[item]
            if op.out is not None:
                lines.append(f"{pad}{op.out} = {op.expr};")
            elif item in shared:
                lines.append(f"{pad}{op.name} = {op.expr};")
            else:
                lines.append(f"{pad}const {real} {op.name} = {op.expr};")

    block(root, indent)
    return lines
