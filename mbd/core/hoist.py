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


class _Walk:
    """One pass over an SX function's algorithm: each work value is static (parameter-only: its
    expression over the derive's inputs) or not (its expression in the step)."""

    def __init__(self, fn: ca.Function, static: tuple[int, ...]):
        self.fn, self.static = fn, static
        self.ins = [ca.SX.sym(fn.name_in(i), fn.nnz_in(i)) for i in range(fn.n_in())]   # the step's inputs
        self.sins = {i: ca.SX.sym(fn.name_in(i), fn.nnz_in(i)) for i in static}         # the derive's inputs
        self.static_w: dict[int, bool] = {}
        self.const_w: dict[int, float] = {}
        self.input_w: dict[int, tuple[int, int]] = {}    # work -> (input, nz) for a plain parameter
        self.s_expr: dict[int, ca.SX] = {}               # static value over the derive's inputs
        self.d_expr: dict[int, ca.SX] = {}               # value in the step
        self.slots: list[ca.SX] = []                     # static expressions kept in d
        self.slot_syms: list[ca.SX] = []
        self.slot_of: dict[str, int] = {}
        self.outs = [[None] * fn.nnz_out(i) for i in range(fn.n_out())]

    def slot(self, expr: ca.SX) -> ca.SX:
        key = str(expr)   # equal expressions (CSE'd text) share a slot
        if key not in self.slot_of:
            self.slot_of[key] = len(self.slots)
            self.slots.append(expr)
            self.slot_syms.append(ca.SX.sym(f"d{len(self.slot_syms)}"))
        return self.slot_syms[self.slot_of[key]]

    def in_step(self, w: int) -> ca.SX:
        """The value of work ``w`` as the step sees it."""
        if not self.static_w[w]:
            return self.d_expr[w]
        if w in self.const_w:
            return ca.SX(self.const_w[w])
        if w in self.input_w:
            i, nz = self.input_w[w]
            return self.ins[i][nz]
        return self.slot(self.s_expr[w])

    def instruction(self, k: int) -> None:
        fn = self.fn
        op, o, a = fn.instruction_id(k), fn.instruction_output(k), fn.instruction_input(k)
        if op == ca.OP_INPUT:
            i, nz = a
            w = o[0]
            self.const_w.pop(w, None)
            self.input_w.pop(w, None)
            if i in self.static:
                self.static_w[w], self.s_expr[w] = True, self.sins[i][nz]
                self.input_w[w] = (i, nz)
            else:
                self.static_w[w], self.d_expr[w] = False, self.ins[i][nz]
        elif op == ca.OP_CONST:
            w = o[0]
            self.input_w.pop(w, None)
            self.static_w[w], self.const_w[w] = True, float(fn.instruction_constant(k))
            self.s_expr[w] = ca.SX(self.const_w[w])
        elif op == ca.OP_OUTPUT:
            i, nz = o
            self.outs[i][nz] = self.in_step(a[0])
        else:
            self.operation(op, o[0], list(a))
        if op not in _SKIP and len(o) != 1:   # pragma: no cover - every other SX operation has one result
            raise ModelError(f"{fn.name()}: operation {op} with {len(o)} results")

    def operation(self, op: int, w: int, args: list[int]) -> None:
        if all(self.static_w[x] for x in args):
            value = _apply(op, [self.s_expr[x] for x in args])
            self.const_w.pop(w, None)
            self.input_w.pop(w, None)
            self.static_w[w], self.s_expr[w] = True, value
            return
        if op == ca.OP_DIV and self.static_w[args[1]]:
            den = args[1]
            if den in self.const_w:
                recip = ca.SX(1.0 / self.const_w[den]) if self.const_w[den] != 0 else None
            else:
                recip = self.slot(ca.SX.unary(ca.OP_INV, self.s_expr[den]))
            value = (_apply(ca.OP_MUL, [self.in_step(args[0]), recip]) if recip is not None
                     else _apply(op, [self.in_step(x) for x in args]))
        else:
            value = _apply(op, [self.in_step(x) for x in args])
        self.const_w.pop(w, None)
        self.input_w.pop(w, None)
        self.static_w[w], self.d_expr[w] = False, value


def split(fn: ca.Function, static: tuple[int, ...], name: str | None = None, derive_name: str | None = None) -> Split:
    """Split the SX function ``fn`` whose inputs ``static`` (indices) are parameters into
    ``derive_name`` (default ``<name>_derive``) and ``name`` (default ``fn``'s name)."""
    if not fn.is_a("SXFunction"):
        raise ModelError(f"{fn.name()}: only SX functions can be split")
    name = name or fn.name()
    walk = _Walk(fn, static)
    for k in range(fn.n_instructions()):
        walk.instruction(k)
    slots, slot_syms = walk.slots, walk.slot_syms
    d_in = ca.vertcat(*slot_syms) if slot_syms else ca.SX(0, 1)
    derive = ca.Function(derive_name or f"{name}_derive", [walk.sins[i] for i in static],
                         [ca.vertcat(*slots) if slots else ca.SX(0, 1)],
                         [fn.name_in(i) for i in static], ["d"], {"cse": True})
    step = ca.Function(name, walk.ins + [d_in], [ca.vertcat(*o) for o in walk.outs],
                       [fn.name_in(i) for i in range(fn.n_in())] + ["d"],
                       [fn.name_out(i) for i in range(fn.n_out())], {"cse": True})
    return Split(derive, step, len(slots))
