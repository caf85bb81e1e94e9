"""Exact Jacobians of the first-order rolling map by vectorized forward-mode differentiation.

The kinematics (`RollingPair`) and the surfaces' compiled chart derivatives are written once,
scalar-generically, over a math namespace `m`. Evaluating that same code on `Dual` numbers --
a value array (N,) and a derivative array (N, k), with numpy doing the arithmetic for all N knots
at once -- gives q' = F(q) Omega and its exact Jacobian with respect to (q, Omega) at every
collocation knot in one pass (no finite differences, no per-knot Python, no symbolic blow-up:
the symbolic Jacobian of the ellipsoid pair's q' does not finish in minutes).
"""

from __future__ import annotations

import numpy as np

from rolling_drake.geometry.codegen import numpy_namespace
from rolling_drake.kinematics import RollingPair
from rolling_drake.kinematics.rolling_pair import ContactEvaluation

_NUMPY = numpy_namespace()


class Dual:
    """A batch of dual numbers: values `val` (N,) and derivatives `der` (N, k)."""

    __slots__ = ("val", "der")
    __array_priority__ = 100.0  # numpy scalars defer to our reflected operators

    def __init__(self, val, der):
        self.val = val
        self.der = der

    # numpy views a Dual as its values: the library's finiteness/range checks read them.
    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.val, dtype=dtype)

    def __add__(self, o):
        if isinstance(o, Dual):
            return Dual(self.val + o.val, self.der + o.der)
        return Dual(self.val + o, self.der)

    __radd__ = __add__

    def __sub__(self, o):
        if isinstance(o, Dual):
            return Dual(self.val - o.val, self.der - o.der)
        return Dual(self.val - o, self.der)

    def __rsub__(self, o):
        return Dual(o - self.val, -self.der)

    def __neg__(self):
        return Dual(-self.val, -self.der)

    def __mul__(self, o):
        if isinstance(o, Dual):
            return Dual(self.val * o.val, self.der * o.val[:, None] + o.der * self.val[:, None])
        return Dual(self.val * o, self.der * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, Dual):
            inv = 1.0 / o.val
            val = self.val * inv
            return Dual(val, (self.der - o.der * val[:, None]) * inv[:, None])
        return Dual(self.val / o, self.der / o)

    def __rtruediv__(self, o):
        inv = 1.0 / self.val
        val = o * inv
        return Dual(val, self.der * (-val * inv)[:, None])

    def __pow__(self, p):
        if isinstance(p, Dual):
            raise TypeError("Dual ** Dual is not needed by the kinematics")
        if p == 2:
            return Dual(self.val * self.val, self.der * (2.0 * self.val)[:, None])
        return Dual(self.val**p, self.der * (p * self.val ** (p - 1))[:, None])


def _unary(f, df):
    def g(x):
        if isinstance(x, Dual):
            return Dual(f(x.val), x.der * df(x.val)[:, None])
        return f(x)

    return g


class DualMath:
    """The math namespace (the names `math` uses) over Dual batches and floats."""

    sin = staticmethod(_unary(np.sin, np.cos))
    cos = staticmethod(_unary(np.cos, lambda x: -np.sin(x)))
    tan = staticmethod(_unary(np.tan, lambda x: 1.0 / np.cos(x) ** 2))
    exp = staticmethod(_unary(np.exp, np.exp))
    log = staticmethod(_unary(np.log, lambda x: 1.0 / x))
    sqrt = staticmethod(_unary(np.sqrt, lambda x: 0.5 / np.sqrt(x)))
    asin = staticmethod(_unary(np.arcsin, lambda x: 1.0 / np.sqrt(1.0 - x * x)))
    acos = staticmethod(_unary(np.arccos, lambda x: -1.0 / np.sqrt(1.0 - x * x)))
    atan = staticmethod(_unary(np.arctan, lambda x: 1.0 / (1.0 + x * x)))
    sinh = staticmethod(_unary(np.sinh, np.cosh))
    cosh = staticmethod(_unary(np.cosh, np.sinh))
    tanh = staticmethod(_unary(np.tanh, lambda x: 1.0 - np.tanh(x) ** 2))
    abs = staticmethod(_unary(np.abs, np.sign))

    @staticmethod
    def pow(x, p):
        return x**p

    @staticmethod
    def atan2(y, x):
        if not isinstance(y, Dual) and not isinstance(x, Dual):
            return np.arctan2(y, x)
        yv, xv = (a.val if isinstance(a, Dual) else a for a in (y, x))
        r2 = xv * xv + yv * yv
        der = 0.0
        if isinstance(y, Dual):
            der = y.der * (xv / r2)[:, None]
        if isinstance(x, Dual):
            der = der - x.der * (yv / r2)[:, None]
        return Dual(np.arctan2(yv, xv), der)


def first_order_values_batch(pair: RollingPair, Q: np.ndarray, W: np.ndarray) -> np.ndarray:
    """q' = F(q) Omega at N states (float arrays), without the chart-range check."""
    Q, W = np.asarray(Q, dtype=float), np.asarray(W, dtype=float)
    ev = ContactEvaluation(pair, [Q[:, i] for i in range(5)], _NUMPY, False, check_range=False)
    cols = ev.first_order([W[:, 0], W[:, 1], 0.0])
    return np.stack(np.broadcast_arrays(*cols), axis=-1)


def first_order_jacobian_batch(pair: RollingPair, Q: np.ndarray, W: np.ndarray):
    """q' = F(q) Omega and its exact Jacobian at N states at once (pure rolling).

    Args:
        pair: the rolling pair.
        Q: (N, 5) states q = (u_o, v_o, u_h, v_h, psi).
        W: (N, 2) controls Omega = (w_x, w_y) in {c_h}.

    Returns:
        (qdot (N, 5), J (N, 5, 7)) with J[k, i, j] = d qdot_i / d (q, Omega)_j at knot k.

    Raises:
        the kinematics' own errors (out of chart, singular point, degenerate contact).
    """
    Q = np.asarray(Q, dtype=float)
    W = np.asarray(W, dtype=float)
    n = Q.shape[0]
    eye = np.eye(7)
    x = [Dual(Q[:, i], np.broadcast_to(eye[i], (n, 7))) for i in range(5)]
    w = [Dual(W[:, i], np.broadcast_to(eye[5 + i], (n, 7))) for i in range(2)] + [0.0]
    # No range check: solver iterates (and Hermite-Simpson midpoints) may step a little past a
    # bounded coordinate's range, where the chart continues analytically; singular points raise.
    cols = ContactEvaluation(pair, x, DualMath, False, check_range=False).first_order(w)
    qdot = np.empty((n, 5))
    J = np.empty((n, 5, 7))
    for i, c in enumerate(cols):
        if isinstance(c, Dual):
            qdot[:, i] = c.val
            J[:, i, :] = c.der
        else:  # a constant row (cannot happen for a regular contact, kept for safety)
            qdot[:, i] = c
            J[:, i, :] = 0.0
    return qdot, J
