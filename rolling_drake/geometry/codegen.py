"""Compile pydrake.symbolic expressions into plain Python functions.

A surface's chart f(u, v) is differentiated symbolically once, when the surface is built; the
derivatives are then compiled (with common subexpressions shared) into one Python function whose
math namespace is chosen per call: `math` for a single float state (fast), `numpy` for arrays of
states (vectorized) and `pydrake.math` for AutoDiffXd or symbolic scalars. The same generated code
therefore serves every scalar type without re-deriving anything.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from pydrake.symbolic import Expression, ExpressionKind, Variable

_UNARY = {
    ExpressionKind.Sin: "sin",
    ExpressionKind.Cos: "cos",
    ExpressionKind.Tan: "tan",
    ExpressionKind.Asin: "asin",
    ExpressionKind.Acos: "acos",
    ExpressionKind.Atan: "atan",
    ExpressionKind.Sinh: "sinh",
    ExpressionKind.Cosh: "cosh",
    ExpressionKind.Tanh: "tanh",
    ExpressionKind.Exp: "exp",
    ExpressionKind.Log: "log",
    ExpressionKind.Sqrt: "sqrt",
    ExpressionKind.Abs: "abs",
}


class _Emitter:
    def __init__(self, variables: Sequence[Variable]):
        self.lines: list[str] = []
        self.names: dict[str, str] = {}  # structural key -> local name
        self.variables = {v.get_id(): name for v, name in zip(variables, ("u", "v"), strict=False)}

    def emit(self, e: Expression) -> str:
        kind = e.get_kind()
        if kind == ExpressionKind.Constant:
            return repr(float(e.Evaluate()))
        if kind == ExpressionKind.Var:
            var = next(iter(e.GetVariables()))
            if var.get_id() not in self.variables:
                raise ValueError(f"expression uses an unknown variable {var}")
            return self.variables[var.get_id()]
        key = e.to_string()
        if key in self.names:
            return self.names[key]
        _, args = e.Unapply()
        if kind == ExpressionKind.Add:
            code = " + ".join(self._arg(a) for a in args)
        elif kind == ExpressionKind.Mul:
            code = " * ".join(self._arg(a) for a in args)
        elif kind == ExpressionKind.Div:
            code = f"{self._arg(args[0])} / {self._arg(args[1])}"
        elif kind == ExpressionKind.Pow:
            base, exponent = self._arg(args[0]), as_expression(args[1])
            if exponent.get_kind() == ExpressionKind.Constant:
                p = float(exponent.Evaluate())
                if p == 0.5:
                    code = f"m.sqrt({base})"
                elif p.is_integer() and abs(p) <= 4:
                    code = f"{base} ** {int(p)}" if p > 0 else f"1.0 / {base} ** {int(-p)}"
                else:
                    code = f"m.pow({base}, {p!r})"
            else:
                code = f"m.pow({base}, {self._arg(args[1])})"
        elif kind in _UNARY:
            code = f"m.{_UNARY[kind]}({self._arg(args[0])})"
        elif kind == ExpressionKind.Atan2:
            code = f"m.atan2({self._arg(args[0])}, {self._arg(args[1])})"
        else:
            raise ValueError(f"unsupported operation {kind} in a surface function: {e}")
        name = f"t{len(self.names)}"
        self.lines.append(f"    {name} = {code}")
        self.names[key] = name
        return name

    def _arg(self, a) -> str:
        return self.emit(as_expression(a))


def as_expression(a) -> Expression:
    """a as an Expression (Expression, Variable or number)."""
    return a if isinstance(a, Expression) else Expression(a)


def compile_expressions(
    expressions: Sequence[Expression], variables: Sequence[Variable], name: str
) -> Callable:
    """Returns fn(u, v, m) -> tuple of values of `expressions`, with `m` the math namespace."""
    emitter = _Emitter(variables)
    outputs = [emitter.emit(as_expression(e)) for e in expressions]
    source = "\n".join(
        [f"def {name}(u, v, m):", *emitter.lines, f"    return ({', '.join(outputs)},)"]
    )
    namespace: dict = {}
    exec(compile(source, f"<rolling_drake generated {name}>", "exec"), namespace)  # noqa: S102
    fn = namespace[name]
    fn.source = source
    return fn


def numpy_namespace():
    """A math namespace over numpy arrays with the function names `math` uses."""
    import numpy as np

    class _Np:
        sin, cos, tan = np.sin, np.cos, np.tan
        asin, acos, atan, atan2 = np.arcsin, np.arccos, np.arctan, np.arctan2
        sinh, cosh, tanh = np.sinh, np.cosh, np.tanh
        exp, log, sqrt, abs, pow = np.exp, np.log, np.sqrt, np.abs, np.power

    return _Np


def drake_namespace():
    """A math namespace over float, AutoDiffXd and symbolic scalars (pydrake.math)."""
    import pydrake.math as pm

    class _Pm:
        sin, cos, tan = pm.sin, pm.cos, pm.tan
        asin, acos, atan, atan2 = pm.asin, pm.acos, pm.atan, pm.atan2
        sinh, cosh, tanh = pm.sinh, pm.cosh, pm.tanh
        exp, log, sqrt, abs, pow = pm.exp, pm.log, pm.sqrt, pm.abs, pm.pow

    return _Pm


FLOAT_NAMESPACE = math
