"""A controllability term for the kinematic planner's objective (beyond the thesis, Ch. 3.7.3).

Section 3.7.3 observes that a plan whose linearization is (nearly) uncontrollable cannot be
stabilized well by TVLQR and suggests optimizing a Gramian metric. The term added here is

    J_c = c * tr((W + eps I)^-1),

where W is the Gramian of the planner's own knots: with A_k = I + h dq'/dq and B_k = F(q_k)
at knot k (q' = F(q) Omega, h the step), the Riemann-sum recursion

    X_0 = 0,   X_{k+1} = A_k X_k A_k^T + h B_k B_k^T,   W = X_N

approximates W_c(T, 0) of Eq 3.12 (first order in h; the tests compare it with the integrated
Gramian). tr(W^-1) is smooth, and large when any direction is weakly controllable (it is at least
1 / lambda_min); eps = GRAMIAN_REGULARIZATION keeps it finite on an exactly degenerate guess.

Its exact gradient needs the second derivatives of the kinematics (A_k depends on dq'/dq):
`HyperDual` extends the planner's batched forward mode (forward_mode.Dual) to second order
(over q only: q' is linear in Omega), and
the adjoint of the recursion, Lambda_N = dJ/dW, Lambda_k = A_k^T Lambda_{k+1} A_k, gives
dJ/dA_k = 2 Lambda_{k+1} A_k X_k and dJ/dB_k = 2 h Lambda_{k+1} B_k. No finite differences.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import ExtractValue

from rolling_drake.compiled.kinematics import compiled_first_order
from rolling_drake.kinematics import RollingPair
from rolling_drake.kinematics.rolling_pair import ContactEvaluation
from rolling_drake.planning.forward_mode import first_order_jacobian_batch
from rolling_drake.planning.trapezoid import autodiff_result

# eps of the module docstring: W's entries are O(T / rho^2) ~ 0.01-1 for the thesis's tasks.
GRAMIAN_REGULARIZATION = 1e-6


class HyperDual:
    """A batch of second-order dual numbers: values (N,), gradients (N, k), Hessians (N, k, k)."""

    __slots__ = ("val", "der", "hes")
    __array_priority__ = 100.0

    def __init__(self, val, der, hes):
        self.val = val
        self.der = der
        self.hes = hes

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.val, dtype=dtype)

    def __add__(self, o):
        if isinstance(o, HyperDual):
            return HyperDual(self.val + o.val, self.der + o.der, self.hes + o.hes)
        return HyperDual(self.val + o, self.der, self.hes)

    __radd__ = __add__

    def __neg__(self):
        return HyperDual(-self.val, -self.der, -self.hes)

    def __sub__(self, o):
        return self + (-o)

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if isinstance(o, HyperDual):
            a, b = self, o
            outer = a.der[:, :, None] * b.der[:, None, :]
            return HyperDual(
                a.val * b.val,
                a.der * b.val[:, None] + b.der * a.val[:, None],
                a.hes * b.val[:, None, None] + b.hes * a.val[:, None, None] + outer
                + outer.transpose(0, 2, 1),
            )  # fmt: skip
        return HyperDual(self.val * o, self.der * o, self.hes * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, HyperDual):
            return self * _reciprocal(o)
        return self * (1.0 / o)

    def __rtruediv__(self, o):
        return _reciprocal(self) * o

    def __pow__(self, p):
        if isinstance(p, HyperDual):
            raise TypeError("HyperDual ** HyperDual is not needed by the kinematics")
        v = self.val
        return _compose(self, v**p, p * v ** (p - 1), p * (p - 1) * v ** (p - 2))


def _compose(x: HyperDual, f, df, d2f) -> HyperDual:
    """f(x) from f, f', f'' at x.val (the chain rule to second order)."""
    outer = x.der[:, :, None] * x.der[:, None, :]
    return HyperDual(f, x.der * df[:, None], x.hes * df[:, None, None] + outer * d2f[:, None, None])


def _reciprocal(x: HyperDual) -> HyperDual:
    inv = 1.0 / x.val
    return _compose(x, inv, -inv * inv, 2.0 * inv * inv * inv)


def _unary(f, df, d2f):
    def g(x):
        if isinstance(x, HyperDual):
            v = x.val
            return _compose(x, f(v), df(v), d2f(v))
        return f(x)

    return g


def _atan2(y, x):
    if not isinstance(y, HyperDual) and not isinstance(x, HyperDual):
        return np.arctan2(y, x)
    n = (y if isinstance(y, HyperDual) else x).der.shape

    def lift(a):
        if isinstance(a, HyperDual):
            return a
        a = np.broadcast_to(np.asarray(a, dtype=float), (n[0],))
        return HyperDual(a, np.zeros(n), np.zeros((n[0], n[1], n[1])))

    y, x = lift(y), lift(x)
    r2 = x.val * x.val + y.val * y.val
    fy, fx = x.val / r2, -y.val / r2
    fyy = -2.0 * x.val * y.val / (r2 * r2)
    fxy = (y.val * y.val - x.val * x.val) / (r2 * r2)

    def outer(a, b):
        return a[:, :, None] * b[:, None, :]

    hes = (
        y.hes * fy[:, None, None] + x.hes * fx[:, None, None]
        + (outer(y.der, y.der) - outer(x.der, x.der)) * fyy[:, None, None]
        + (outer(y.der, x.der) + outer(x.der, y.der)) * fxy[:, None, None]
    )  # fmt: skip
    return HyperDual(np.arctan2(y.val, x.val), y.der * fy[:, None] + x.der * fx[:, None], hes)


class HyperDualMath:
    """The math namespace (the names `math` uses) over HyperDual batches and floats."""

    sin = staticmethod(_unary(np.sin, np.cos, lambda x: -np.sin(x)))
    cos = staticmethod(_unary(np.cos, lambda x: -np.sin(x), lambda x: -np.cos(x)))
    tan = staticmethod(
        _unary(np.tan, lambda x: 1.0 / np.cos(x) ** 2, lambda x: 2.0 * np.tan(x) / np.cos(x) ** 2)
    )
    exp = staticmethod(_unary(np.exp, np.exp, np.exp))
    log = staticmethod(_unary(np.log, lambda x: 1.0 / x, lambda x: -1.0 / (x * x)))
    sqrt = staticmethod(
        _unary(np.sqrt, lambda x: 0.5 / np.sqrt(x), lambda x: -0.25 / (x * np.sqrt(x)))
    )
    asin = staticmethod(
        _unary(
            np.arcsin,
            lambda x: 1.0 / np.sqrt(1.0 - x * x),
            lambda x: x / (1.0 - x * x) ** 1.5,
        )
    )
    acos = staticmethod(
        _unary(
            np.arccos,
            lambda x: -1.0 / np.sqrt(1.0 - x * x),
            lambda x: -x / (1.0 - x * x) ** 1.5,
        )
    )
    atan = staticmethod(
        _unary(np.arctan, lambda x: 1.0 / (1.0 + x * x), lambda x: -2.0 * x / (1.0 + x * x) ** 2)
    )
    sinh = staticmethod(_unary(np.sinh, np.cosh, np.sinh))
    cosh = staticmethod(_unary(np.cosh, np.sinh, np.cosh))
    tanh = staticmethod(
        _unary(
            np.tanh,
            lambda x: 1.0 - np.tanh(x) ** 2,
            lambda x: -2.0 * np.tanh(x) * (1.0 - np.tanh(x) ** 2),
        )
    )
    abs = staticmethod(_unary(np.abs, np.sign, np.zeros_like))
    atan2 = staticmethod(_atan2)

    @staticmethod
    def pow(x, p):
        return x**p


def first_order_hessian_batch(pair: RollingPair, Q: np.ndarray, W: np.ndarray):
    """q' = F(q) Omega with its exact first and second derivatives at N states at once.

    q' is linear in Omega, so only F(q) needs second derivatives, and only in q: one
    second-order pass over q (5 derivative directions, the geometry evaluated once) gives the
    columns F_j = q'(q, e_j) with dF/dq and d2F/dq2, from which
    d2q'/dq2 = sum_j Omega_j d2F_j/dq2, d2q'/dq dOmega_j = dF_j/dq and d2q'/dOmega2 = 0.

    Args:
        pair: the rolling pair.
        Q: (N, 5) states; W: (N, 2) controls.

    Returns:
        (qdot (N, 5), J (N, 5, 7), H (N, 5, 7, 7)) with derivatives with respect to (q, Omega).
    """
    Q = np.asarray(Q, dtype=float)
    W = np.asarray(W, dtype=float)
    n = Q.shape[0]
    eye = np.eye(5)
    zero_h = np.zeros((n, 5, 5))
    x = [HyperDual(Q[:, i], np.broadcast_to(eye[i], (n, 5)), zero_h) for i in range(5)]
    ev = ContactEvaluation(pair, x, HyperDualMath, False, check_range=False)
    F, dF, d2F = np.zeros((n, 5, 2)), np.zeros((n, 5, 2, 5)), np.zeros((n, 5, 2, 5, 5))
    for j, unit in enumerate(([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])):
        for i, c in enumerate(ev.first_order(unit)):
            if isinstance(c, HyperDual):
                F[:, i, j], dF[:, i, j], d2F[:, i, j] = c.val, c.der, c.hes
            else:  # a constant entry
                F[:, i, j] = c
    qdot = np.einsum("nij,nj->ni", F, W)
    J = np.concatenate([np.einsum("nijl,nj->nil", dF, W), F], axis=2)
    H = np.zeros((n, 5, 7, 7))
    H[:, :, :5, :5] = np.einsum("nijab,nj->niab", d2F, W)
    H[:, :, :5, 5:] = dF.transpose(0, 1, 3, 2)
    H[:, :, 5:, :5] = dF
    return qdot, J, H


def knot_gramian(J: np.ndarray, h: float) -> np.ndarray:
    """W of the knot recursion (module docstring) from the knots' Jacobians J (N+1, 5, 7)."""
    X = np.zeros((5, 5))
    eye = np.eye(5)
    for k in range(J.shape[0] - 1):
        A, B = eye + h * J[k, :, :5], J[k, :, 5:]
        X = A @ X @ A.T + h * B @ B.T
    return 0.5 * (X + X.T)


def trace_inverse_cost(pair: RollingPair, Q: np.ndarray, W: np.ndarray, h: float, gradient=True):
    """(tr((W_knots + eps I)^-1), its gradient (N+1, 7) with respect to (q_k, Omega_k) or None)."""
    if not gradient:
        compiled = compiled_first_order(pair)
        if compiled is not None:
            _, J = compiled.jacobian_batch(Q, W)
        else:
            _, J = first_order_jacobian_batch(pair, Q, W)
        Wg = knot_gramian(J, h) + GRAMIAN_REGULARIZATION * np.eye(5)
        return float(np.trace(np.linalg.inv(Wg))), None
    _, J, H = first_order_hessian_batch(pair, Q, W)
    n_knots = J.shape[0]
    eye = np.eye(5)
    A = eye + h * J[:, :, :5]
    B = J[:, :, 5:]
    X = [np.zeros((5, 5))]
    for k in range(n_knots - 1):
        X.append(A[k] @ X[k] @ A[k].T + h * B[k] @ B[k].T)
    Winv = np.linalg.inv(0.5 * (X[-1] + X[-1].T) + GRAMIAN_REGULARIZATION * eye)
    value = float(np.trace(Winv))
    Lam = -Winv @ Winv  # d tr(W^-1) / dW
    dA = np.zeros((n_knots, 5, 5))
    dB = np.zeros((n_knots, 5, 2))
    for k in range(n_knots - 2, -1, -1):
        dA[k] = 2.0 * Lam @ A[k] @ X[k]
        dB[k] = 2.0 * h * Lam @ B[k]
        Lam = A[k].T @ Lam @ A[k]
    # A = I + h J[:, :, :5] and B = J[:, :, 5:], with dJ_ij / dz_l = H_ijl.
    grad = h * np.einsum("kij,kijl->kl", dA, H[:, :, :5, :]) + np.einsum(
        "kij,kijl->kl", dB, H[:, :, 5:, :]
    )
    return value, grad


def add_controllability_cost(prog, pair: RollingPair, q, w, h: float, weight: float):
    """Adds weight * tr((W_knots + eps I)^-1) over the knot variables q (K, 5), w (K, 2)."""
    variables = np.concatenate([q.ravel(), w.ravel()])
    n_knots = q.shape[0]

    def split(v):
        return v[: 5 * n_knots].reshape(n_knots, 5), v[5 * n_knots :].reshape(n_knots, 2)

    def cost(x):
        if x.dtype != object:
            value, _ = trace_inverse_cost(pair, *split(np.asarray(x, dtype=float)), h, False)
            return weight * value
        value, grad = trace_inverse_cost(pair, *split(ExtractValue(x).ravel()), h)
        G = np.concatenate([grad[:, :5].ravel(), grad[:, 5:].ravel()])[None, :]
        return autodiff_result(x, np.array([weight * value]), weight * G).ravel()[0]

    return prog.AddCost(cost, variables, description="controllability")
