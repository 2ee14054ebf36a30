"""Split a function into its parameter-only work, done once, and the rest, done every step.

A law's step (or a plant's RK4 tick) mixes expressions of the parameters alone
(``exp(-L / tau)``, ``tan(tilt_max)``, ``1 / (beta gamma)``, the reciprocal of an
inertia) with expressions of the state and inputs. :func:`split` walks the
function's algorithm once and returns

- ``derive(static inputs) -> d``: every parameter-only value the rest needs, and
- ``step(inputs..., d)``: the function with those values read from ``d``,

so the generated C computes ``d`` in ``init`` / ``set_params`` and the SIL once
per chunk, never per step. A division by a parameter-only value becomes a
product with its reciprocal, kept in ``d`` (a product takes one cycle, a
division many): this changes the last bit of those results, in the SIL and
the generated code alike, which both fly the split functions. (Within the
step CasADi turns ``x * (1 / y)`` back into ``x / y``, so a reciprocal can be
shared only through ``d``.)
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from mbd.core.errors import ModelError


@dataclass(frozen=True)
class Split:
    derive: ca.Function        # (static inputs...) -> (d)
    step: ca.Function          # (inputs..., d) -> outputs
    n_derived: int


_SKIP = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST}


def _apply(op: int, args):
    return ca.SX.binary(op, *args) if len(args) == 2 else ca.SX.unary(op, args[0])


def split(fn: ca.Function, static: tuple[int, ...], name: str | None = None, derive_name: str | None = None) -> Split:
    """Split the SX function ``fn`` whose inputs ``static`` (indices) are parameters into
    ``derive_name`` (default ``<name>_derive``) and ``name`` (default ``fn``'s name)."""
    if not fn.is_a("SXFunction"):
        raise ModelError(f"{fn.name()}: only SX functions can be split")
    name = name or fn.name()
    n_in = fn.n_in()
    ins = [ca.SX.sym(fn.name_in(i), fn.nnz_in(i)) for i in range(n_in)]          # the step's inputs
    sins = {i: ca.SX.sym(fn.name_in(i), fn.nnz_in(i)) for i in static}            # the derive's inputs
    static_w: dict[int, bool] = {}
    const_w: dict[int, float] = {}
    input_w: dict[int, tuple[int, int]] = {}    # work -> (input, nz) for a plain parameter
    s_expr: dict[int, ca.SX] = {}               # static value over the derive's inputs
    d_expr: dict[int, ca.SX] = {}               # value in the step
    slots: list[ca.SX] = []                     # static expressions kept in d
    slot_syms: list[ca.SX] = []
    slot_of: dict[str, int] = {}
    outs = [[None] * fn.nnz_out(i) for i in range(fn.n_out())]

    def slot(expr: ca.SX) -> ca.SX:
        key = str(expr)   # equal expressions (CSE'd text) share a slot
        if key not in slot_of:
            slot_of[key] = len(slots)
            slots.append(expr)
            slot_syms.append(ca.SX.sym(f"d{len(slot_syms)}"))
        return slot_syms[slot_of[key]]

    def in_step(w: int) -> ca.SX:
        """The value of work ``w`` as the step sees it."""
        if not static_w[w]:
            return d_expr[w]
        if w in const_w:
            return ca.SX(const_w[w])
        if w in input_w:
            i, nz = input_w[w]
            return ins[i][nz]
        return slot(s_expr[w])

    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        o = fn.instruction_output(k)
        a = fn.instruction_input(k)
        if op == ca.OP_INPUT:
            i, nz = a
            w = o[0]
            const_w.pop(w, None)
            input_w.pop(w, None)
            if i in static:
                static_w[w], s_expr[w] = True, sins[i][nz]
                input_w[w] = (i, nz)
            else:
                static_w[w], d_expr[w] = False, ins[i][nz]
        elif op == ca.OP_CONST:
            w = o[0]
            input_w.pop(w, None)
            static_w[w], const_w[w] = True, float(fn.instruction_constant(k))
            s_expr[w] = ca.SX(const_w[w])
        elif op == ca.OP_OUTPUT:
            i, nz = o
            outs[i][nz] = in_step(a[0])
        else:
            w = o[0]
            args = list(a)
            if all(static_w[x] for x in args):
                value = _apply(op, [s_expr[x] for x in args])
                const_w.pop(w, None)
                input_w.pop(w, None)
                static_w[w], s_expr[w] = True, value
            else:
                if op == ca.OP_DIV and static_w[args[1]]:
                    den = args[1]
                    if den in const_w:
                        recip = ca.SX(1.0 / const_w[den]) if const_w[den] != 0 else None
                    else:
                        recip = slot(ca.SX.unary(ca.OP_INV, s_expr[den]))
                    value = (_apply(ca.OP_MUL, [in_step(args[0]), recip]) if recip is not None
                             else _apply(op, [in_step(x) for x in args]))
                else:
                    value = _apply(op, [in_step(x) for x in args])
                const_w.pop(w, None)
                input_w.pop(w, None)
                static_w[w], d_expr[w] = False, value
        if op not in _SKIP and len(o) != 1:   # pragma: no cover - every other SX operation has one result
            raise ModelError(f"{fn.name()}: operation {op} with {len(o)} results")

    d_in = ca.vertcat(*slot_syms) if slot_syms else ca.SX(0, 1)
    derive = ca.Function(derive_name or f"{name}_derive", [sins[i] for i in static],
                         [ca.vertcat(*slots) if slots else ca.SX(0, 1)],
                         [fn.name_in(i) for i in static], ["d"], {"cse": True})
    step = ca.Function(name, ins + [d_in], [ca.vertcat(*o) for o in outs],
                       [fn.name_in(i) for i in range(n_in)] + ["d"],
                       [fn.name_out(i) for i in range(fn.n_out())], {"cse": True})
    return Split(derive, step, len(slots))
