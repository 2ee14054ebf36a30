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


def emit(fn: ca.Function, real: str, args: list[list[str]], results: list[list[str]], indent: str = "    ",
         prefix: str = "t") -> Body:
    """Statements computing ``fn``: input ``i`` element ``j`` is the C expression ``args[i][j]``,
    output ``i`` element ``j`` is assigned to ``results[i][j]``."""
    if not fn.is_a("SXFunction"):
        raise ModelError(f"{fn.name()}: only SX functions are emitted")
    for i in range(fn.n_in()):
        if len(args[i]) != fn.nnz_in(i):
            raise ModelError(f"{fn.name()}: input {i} has {fn.nnz_in(i)} elements, {len(args[i])} names")
    f32 = real == "float"
    suffix = "f" if f32 else ""
    val: dict[int, str] = {}     # work index -> C expression holding its current value
    lines: list[str] = []
    calls: dict[str, int] = {}
    n = 0

    def call(name, *a):
        name += suffix
        calls[name] = calls.get(name, 0) + 1
        return f"{name}({', '.join(a)})"

    for k in range(fn.n_instructions()):
        op, o, a = fn.instruction_id(k), fn.instruction_output(k), fn.instruction_input(k)
        if op == ca.OP_INPUT:
            val[o[0]] = args[a[0]][a[1]]
            continue
        if op == ca.OP_OUTPUT:
            lines.append(f"{indent}{results[o[0]][o[1]]} = {val[a[0]]};")
            continue
        if op == ca.OP_CONST:
            val[o[0]] = literal(fn.instruction_constant(k), real)
            continue
        x = [val[w] for w in a]
        if op in _INFIX:
            e = f"({x[0]}{_INFIX[op]}{x[1]})"
        elif op == ca.OP_NEG:
            e = f"(-{x[0]})"
        elif op == ca.OP_NOT:
            e = f"(!{x[0]})"
        elif op == ca.OP_SQ:
            e = f"({x[0]}*{x[0]})"
        elif op == ca.OP_TWICE:
            e = f"({literal(2.0, real)}*{x[0]})"
        elif op == ca.OP_INV:
            e = f"({literal(1.0, real)}/{x[0]})"
        elif op == ca.OP_SIGN:
            z = literal(0.0, real)
            e = f"({x[0]}<{z} ? {literal(-1.0, real)} : {x[0]}>{z} ? {literal(1.0, real)} : {x[0]})"
        elif op == ca.OP_IF_ELSE_ZERO:
            e = f"({x[0]}?{x[1]}:{literal(0.0, real)})"
        elif op in (ca.OP_FMIN, ca.OP_FMAX):
            cmp = "<" if op == ca.OP_FMIN else ">"
            e = f"({x[0]}{cmp}{x[1]} ? {x[0]} : {x[1]})"
        elif op in _UNARY_FN:
            e = call(_UNARY_FN[op], x[0])
        elif op in _BINARY_FN:
            e = call(_BINARY_FN[op], x[0], x[1])
        else:
            raise ModelError(f"{fn.name()}: operation {op} has no C form here")
        name = f"{prefix}{n}"
        n += 1
        lines.append(f"{indent}const {real} {name} = {e};")
        val[o[0]] = name
    return Body(lines, n, calls)
