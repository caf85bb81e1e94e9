"""Compile pydrake.symbolic expressions into straight-line programs (Python or C).

A surface's chart f(u, v) is differentiated symbolically once, when the surface is built; the
derivatives are then compiled (with common subexpressions shared) into one Python function whose
math namespace is chosen per call: `math` for a single float state (fast), `numpy` for arrays of
states (vectorized) and `pydrake.math` for AutoDiffXd or symbolic scalars. The same generated code
therefore serves every scalar type without re-deriving anything.

`ssa_program` is the shared tree walker: it flattens expressions into one list of SsaNode
(name, op, args) with common subexpressions shared. The Python printer below and the C printer
(rolling_drake.compiled.c_code) both print that list.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence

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


@dataclasses.dataclass(frozen=True)
class SsaNode:
    """One operation of a straight-line program: `name = op(*args)`.

    op is "add", "mul" (n-ary), "div", "pow" (base, exponent), "atan2" (y, x) or a unary function
    name ("sin", "sqrt", ...). args are node or variable names (str) or constants (float).
    """

    name: str
    op: str
    args: tuple


@dataclasses.dataclass(frozen=True)
class SsaProgram:
    """A straight-line program with common subexpressions shared (one node per distinct
    subexpression, in dependency order); outputs are names or constants."""

    nodes: tuple[SsaNode, ...]
    outputs: tuple


class _SsaBuilder:
    """Walks expression trees into SSA nodes, sharing structurally equal subexpressions.

    A subexpression is looked up by (kind, its value at one fixed random point of the
    variables), a cheap fingerprint; equal fingerprints are told apart by Expression.EqualTo
    (exact structural equality), so sharing never depends on the fingerprint being unique.
    """

    def __init__(self, variables: Mapping[int, str], prefix: str, environment: dict):
        self.nodes: list[SsaNode] = []
        # fingerprint -> [(expression, node name)]
        self.names: dict[tuple, list[tuple[Expression, str]]] = {}
        self.variables = variables
        self.prefix = prefix
        self.environment = environment

    def _fingerprint(self, e: Expression, kind) -> tuple:
        try:
            value = e.Evaluate(self.environment)
        except RuntimeError:  # e.g. a domain error at the sample point
            return (kind, e.to_string())
        return (kind, value if value == value else "nan")

    def walk(self, e: Expression):
        kind = e.get_kind()
        if kind == ExpressionKind.Constant:
            return float(e.Evaluate())
        if kind == ExpressionKind.Var:
            var = next(iter(e.GetVariables()))
            if var.get_id() not in self.variables:
                raise ValueError(f"expression uses an unknown variable {var}")
            return self.variables[var.get_id()]
        key = self._fingerprint(e, kind)
        bucket = self.names.setdefault(key, [])
        for other, name in bucket:
            if e.EqualTo(other):
                return name
        _, raw = e.Unapply()
        if kind == ExpressionKind.Add:
            op, args = "add", [a for a in map(self._arg, raw) if not (type(a) is float and a == 0)]
        elif kind == ExpressionKind.Mul:
            op, args = "mul", [a for a in map(self._arg, raw) if not (type(a) is float and a == 1)]
        elif kind == ExpressionKind.Div:
            op, args = "div", [self._arg(a) for a in raw]
        elif kind == ExpressionKind.Pow:
            op, args = "pow", [self._arg(a) for a in raw]
        elif kind == ExpressionKind.Atan2:
            op, args = "atan2", [self._arg(a) for a in raw]
        elif kind in _UNARY:
            op, args = _UNARY[kind], [self._arg(raw[0])]
        else:
            raise ValueError(f"unsupported operation {kind} in a compiled expression: {e}")
        if op in ("add", "mul") and len(args) == 1:
            result = args[0]  # x + 0, 1 * x
        else:
            result = f"{self.prefix}{len(self.nodes)}"
            self.nodes.append(SsaNode(result, op, tuple(args)))
        bucket.append((e, result))
        return result

    def _arg(self, a):
        return self.walk(as_expression(a))


def ssa_program(
    expressions: Sequence, variables: Sequence[tuple[Variable, str]], prefix: str = "t"
) -> SsaProgram:
    """Flattens expression trees into one SsaProgram (shared by the Python and C printers).

    Args:
        expressions: Expressions, Variables or numbers.
        variables: (Variable, name) pairs; every variable the expressions use must be listed.
        prefix: node names are prefix + index.
    """
    # The fingerprints' sample point: fixed (reproducible programs), generic (not 0, 1, ...).
    environment = {
        v: 0.3 + 0.4 * ((0.618033988749895 * (k + 1)) % 1.0) for k, (v, _) in enumerate(variables)
    }
    builder = _SsaBuilder({v.get_id(): name for v, name in variables}, prefix, environment)
    outputs = tuple(builder.walk(as_expression(e)) for e in expressions)
    return SsaProgram(tuple(builder.nodes), outputs)


def _python_code(node: SsaNode) -> str:
    def arg(a):
        return repr(a) if type(a) is float else a

    op, args = node.op, node.args
    if op == "add":
        return " + ".join(map(arg, args))
    if op == "mul":
        return " * ".join(map(arg, args))
    if op == "div":
        return f"{arg(args[0])} / {arg(args[1])}"
    if op == "pow":
        base, exponent = arg(args[0]), args[1]
        if type(exponent) is float:
            if exponent == 0.5:
                return f"m.sqrt({base})"
            if exponent.is_integer() and abs(exponent) <= 4:
                p = int(exponent)
                return f"{base} ** {p}" if p > 0 else f"1.0 / {base} ** {-p}"
            return f"m.pow({base}, {exponent!r})"
        return f"m.pow({base}, {exponent})"
    return f"m.{op}({', '.join(map(arg, args))})"


def as_expression(a) -> Expression:
    """a as an Expression (Expression, Variable or number)."""
    return a if isinstance(a, Expression) else Expression(a)


def compile_expressions(
    expressions: Sequence[Expression], variables: Sequence[Variable], name: str
) -> Callable:
    """Returns fn(u, v, m) -> tuple of values of `expressions`, with `m` the math namespace."""
    program = ssa_program(expressions, list(zip(variables, ("u", "v"), strict=False)))
    outputs = [repr(a) if type(a) is float else a for a in program.outputs]
    source = "\n".join(
        [
            f"def {name}(u, v, m):",
            *(f"    {node.name} = {_python_code(node)}" for node in program.nodes),
            f"    return ({', '.join(outputs)},)",
        ]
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
