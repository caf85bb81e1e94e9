"""Printing SSA programs (rolling_drake.geometry.codegen.ssa_program) as C.

`c_value` prints a node's value and `c_partial` its partial derivative with respect to one
argument (forward-mode differentiation at the source level), in double arithmetic with
<math.h>. Used by the compiled kinematics and dynamics (rolling_drake.compiled).
"""

from __future__ import annotations

import math

from rolling_drake.geometry.codegen import SsaNode


def c_number(a: float) -> str:
    """A float as a C double literal (NAN and INFINITY for the non-finite)."""
    if math.isnan(a):
        return "NAN"
    if math.isinf(a):
        return "INFINITY" if a > 0 else "(-INFINITY)"
    text = repr(float(a))
    return f"({text})" if a < 0 else text


def c_reference(a) -> str:
    """An SSA argument or output in C: a constant's literal or the node or variable name."""
    return c_number(a) if type(a) is float else a


def _c_power(base: str, p: float) -> str:
    if p == 0.5:
        return f"sqrt({base})"
    if p.is_integer() and 1 <= abs(p) <= 4:
        product = " * ".join([base] * int(abs(p)))
        return f"({product})" if p > 0 else f"(1.0 / ({product}))"
    return f"pow({base}, {c_number(p)})"


_C_UNARY = {"abs": "fabs"}


def c_value(node: SsaNode) -> str:
    """The C expression (double arithmetic, <math.h>) computing `node` from its arguments."""
    op, args = node.op, [c_reference(a) for a in node.args]
    if op == "add":
        return " + ".join(args)
    if op == "mul":
        return " * ".join(args)
    if op == "div":
        return f"{args[0]} / {args[1]}"
    if op == "pow":
        if type(node.args[1]) is float:
            return _c_power(args[0], node.args[1])
        return f"pow({args[0]}, {args[1]})"
    return f"{_C_UNARY.get(op, op)}({', '.join(args)})"


def c_partial(node: SsaNode, i: int) -> str:
    """The C expression of d node / d args[i] (may use the node's own value, `node.name`)."""
    op, t = node.op, node.name
    args = [c_reference(a) for a in node.args]
    a = args[0]
    if op == "add":
        return "1.0"
    if op == "mul":
        return " * ".join(args[:i] + args[i + 1 :]) or "1.0"
    if op == "div":
        return f"1.0 / {args[1]}" if i == 0 else f"-{t} / {args[1]}"
    if op == "pow":
        exponent = node.args[1]
        if i == 1:
            return f"{t} * log({a})"
        if type(exponent) is not float:
            return f"{args[1]} * pow({a}, {args[1]} - 1.0)"
        if exponent == 0.5:
            return f"0.5 / {t}"
        return f"{c_number(exponent)} * {_c_power(a, exponent - 1.0)}" if exponent != 1 else "1.0"
    if op == "atan2":  # atan2(y, x)
        y, x = args
        return f"{x} / ({x} * {x} + {y} * {y})" if i == 0 else f"-{y} / ({x} * {x} + {y} * {y})"
    unary = {
        "sqrt": f"0.5 / {t}",
        "sin": f"cos({a})",
        "cos": f"-sin({a})",
        "tan": f"1.0 + {t} * {t}",
        "asin": f"1.0 / sqrt(1.0 - {a} * {a})",
        "acos": f"-1.0 / sqrt(1.0 - {a} * {a})",
        "atan": f"1.0 / (1.0 + {a} * {a})",
        "sinh": f"cosh({a})",
        "cosh": f"sinh({a})",
        "tanh": f"1.0 - {t} * {t}",
        "exp": t,
        "log": f"1.0 / {a}",
        "abs": f"(({a} > 0.0) ? 1.0 : (({a} < 0.0) ? -1.0 : 0.0))",
    }
    return unary[op]
