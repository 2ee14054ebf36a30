"""The math of a model as C: CasADi emits it (through mbd.core.cbuild, the simulator's own path).

The float variant is made single-precision here, in the generator (float math
functions and float literals), never by hand, so it compiles clean under
``-Wdouble-promotion``.
"""
from __future__ import annotations

import re

import casadi as ca

from mbd.core import cbuild

MATH_FUNCTIONS = ("sin cos tan asin acos atan atan2 sinh cosh tanh exp log log10 pow sqrt fabs fmax fmin floor "
                  "ceil fmod erf").split()


def renamed(fn: ca.Function, name: str) -> ca.Function:
    sx_in = fn.sx_in()
    return ca.Function(name, sx_in, fn.call(sx_in), fn.name_in(), fn.name_out())


def to_single_precision(src: str) -> str:
    """Float math functions and float literals: no silent promotion to double."""
    src = re.sub(r"(?<![\w.])(" + "|".join(MATH_FUNCTIONS) + r")\(", lambda m: m.group(1) + "f(", src)
    src = re.sub(r"(?<![\w.])(\d+\.\d*(?:e[+-]?\d+)?)(?![\w.])", r"\1f", src)
    return src


def emit_math(functions: list[ca.Function], name: str, real: str) -> str:
    """C of ``functions`` for ``real`` (double or float), clean under -Wall -Wextra -Wconversion."""
    src = cbuild.emit_c(functions, name, {"casadi_real": real, "casadi_int": "int", "with_header": False,
                                          "prefix": f"{name}_"})
    # CasADi's internal functions do not use all of their arguments
    src = re.sub(r"(static int casadi_f\d+\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
                 r"casadi_real\* w, int mem\) \{\n)", r"\1  (void)iw; (void)w; (void)mem;\n", src)
    src = re.sub(r"(_release\(int mem\) \{\n)", r"\1  (void)mem;\n", src)
    if real == "float":
        src = to_single_precision(src)
        # fminf/fmaxf are library calls on a Cortex-M4F (about 40 instructions in newlib); a
        # comparison is a few. Same result for ordered operands; inputs are validated upstream and
        # a non-finite output is refused by the controller's tick.
        src = src.replace("  return fmaxf(x, y);", "  return x > y ? x : y;")
        src = src.replace("  return fminf(x, y);", "  return x < y ? x : y;")
        leftover = re.findall(r"(?<![\w.])(?:" + "|".join(MATH_FUNCTIONS) + r")\(", src)
        if leftover:  # pragma: no cover - guards the substitution above
            raise RuntimeError(f"{name}: double math left in the float variant: {sorted(set(leftover))}")
    return src


def locals_per_function(src: str) -> list[int]:
    """Scalar temporaries declared by each CasADi function body, in order."""
    counts = []
    for body in re.findall(r"static int casadi_f\d+\(.*?\n\}\n", src, re.S):
        counts.append(sum(len(d.split(",")) for d in re.findall(r"casadi_real (a\d+(?:, a\d+)*);", body)))
    return counts
