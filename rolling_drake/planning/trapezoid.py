"""Vectorized constraints for direct collocation on MathematicalProgram.

A collocation constraint over a block of K consecutive knots is one Python evaluator whose value
and exact Jacobian come from one batched evaluation of the dynamics at all K knots (no Python per
knot), with its sparsity pattern declared so IPOPT/SNOPT factor a sparse KKT system.

Variables of a block are ordered x = (X_0..X_{K-1}, U_0..U_{K-1}) with X_k in R^n, U_k in R^m.
`evaluate(X (K, n), U (K, m), jacobians: bool)` returns the knot values F (K, p) and, with
jacobians, J (K, p, n + m) (derivatives with respect to (X_k, U_k)).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff


def _seeds_identity(x) -> bool:
    """Whether x's derivatives are the identity, as IPOPT and SNOPT seed them (Drake seeds a
    binding's variables all at once, so the first and last unit vectors tell; the dense check
    would cost O(n^2) per call)."""
    x = np.ravel(x)
    n = len(x)
    first, last = x[0].derivatives(), x[n - 1].derivatives()
    if first.shape != (n,) or last.shape != (n,):
        return False
    return first[0] == 1.0 == last[n - 1] and np.count_nonzero(first) == 1 == np.count_nonzero(last)


def autodiff_result(x, value: np.ndarray, G: np.ndarray):
    """An evaluator's AutoDiffXd result: `value` with gradient G (rows: entries of value,
    columns: the evaluator's variables x), chained through x's own derivatives when the solver
    does not seed the identity.

    Args:
        x: the evaluator's AutoDiffXd input (as the solver passes it).
        value: the evaluator's float values.
        G: d value / d x.
    """
    if not _seeds_identity(x):
        G = G @ ExtractGradient(x)
    return InitializeAutoDiff(value, G)


def trapezoidal_defects(
    evaluate: Callable, n: int, m: int, n_knots: int, h: float, hermite_simpson: bool = False
):
    """(fn, pattern) for the collocation defects of the n_knots - 1 segments of a block:
    trapezoidal x_{k+1} - x_k - h/2 (f_k + f_{k+1}) = 0 (thesis Eq 3.6 / 5.48), or compressed
    Hermite-Simpson x_{k+1} - x_k - h/6 (f_k + 4 f_c + f_{k+1}) = 0 with the cubic's midpoint
    x_c = (x_k + x_{k+1})/2 + h/8 (f_k - f_{k+1}), u_c = (u_k + u_{k+1})/2 (first-order-hold
    controls), its exact gradient by the chain rule through x_c."""
    n_seg, nx = n_knots - 1, n + m
    n_var = nx * n_knots
    k = np.arange(n_seg)
    rows, cols = [], []
    for j_off in (0, 1):  # knot k and k + 1 of segment k
        j = k + j_off
        r = n * k[:, None, None] + np.arange(n)[None, :, None]
        cx = n * j[:, None, None] + np.arange(n)[None, None, :]
        cu = n * n_knots + m * j[:, None, None] + np.arange(m)[None, None, :]
        rows += [
            np.broadcast_to(r, (n_seg, n, n)).ravel(),
            np.broadcast_to(r, (n_seg, n, m)).ravel(),
        ]
        cols += [
            np.broadcast_to(cx, (n_seg, n, n)).ravel(),
            np.broadcast_to(cu, (n_seg, n, m)).ravel(),
        ]
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    eye = np.eye(n)

    def split(v):
        return v[: n * n_knots].reshape(n_knots, n), v[n * n_knots :].reshape(n_knots, m)

    def midpoints(X, U, f):
        return 0.5 * (X[:-1] + X[1:]) + 0.125 * h * (f[:-1] - f[1:]), 0.5 * (U[:-1] + U[1:])

    def defects(x):
        if x.dtype != object:
            X, U = split(np.asarray(x, dtype=float))
            f = evaluate(X, U, False)
            if not hermite_simpson:
                return (X[1:] - X[:-1] - 0.5 * h * (f[1:] + f[:-1])).ravel()
            fc = evaluate(*midpoints(X, U, f), False)
            return (X[1:] - X[:-1] - h / 6.0 * (f[:-1] + 4.0 * fc + f[1:])).ravel()
        X, U = split(ExtractValue(x).ravel())
        f, J = evaluate(X, U, True)
        Jx, Ju = J[:, :, :n], J[:, :, n:]
        if not hermite_simpson:
            d = (X[1:] - X[:-1] - 0.5 * h * (f[1:] + f[:-1])).ravel()
            blocks = (-eye - 0.5 * h * Jx[:-1], -0.5 * h * Ju[:-1], eye - 0.5 * h * Jx[1:],
                      -0.5 * h * Ju[1:])  # fmt: skip
        else:
            fc, Jc = evaluate(*midpoints(X, U, f), True)
            Jxc, Juc = Jc[:, :, :n], Jc[:, :, n:]
            d = (X[1:] - X[:-1] - h / 6.0 * (f[:-1] + 4.0 * fc + f[1:])).ravel()
            dfc_dxa = Jxc @ (0.5 * eye + 0.125 * h * Jx[:-1])
            dfc_dxb = Jxc @ (0.5 * eye - 0.125 * h * Jx[1:])
            dfc_dua = Jxc @ (0.125 * h * Ju[:-1]) + 0.5 * Juc
            dfc_dub = Jxc @ (-0.125 * h * Ju[1:]) + 0.5 * Juc
            blocks = (
                -eye - h / 6.0 * (Jx[:-1] + 4.0 * dfc_dxa),
                -h / 6.0 * (Ju[:-1] + 4.0 * dfc_dua),
                eye - h / 6.0 * (Jx[1:] + 4.0 * dfc_dxb),
                -h / 6.0 * (Ju[1:] + 4.0 * dfc_dub),
            )
        G = np.zeros((n * n_seg, n_var))
        G[rows, cols] = np.concatenate([b.ravel() for b in blocks])
        return autodiff_result(x, d, G)

    return defects, list(zip(rows.tolist(), cols.tolist(), strict=True))


def knot_constraints(evaluate: Callable, n: int, m: int, n_knots: int, p: int):
    """(fn, pattern) for p constraints g(X_k, U_k) at each knot of a block (block diagonal)."""
    nx = n + m
    k = np.arange(n_knots)
    r = p * k[:, None, None] + np.arange(p)[None, :, None]
    cx = n * k[:, None, None] + np.arange(n)[None, None, :]
    cu = n * n_knots + m * k[:, None, None] + np.arange(m)[None, None, :]
    rows = np.concatenate([np.broadcast_to(r, (n_knots, p, n)).ravel(),
                           np.broadcast_to(r, (n_knots, p, m)).ravel()])  # fmt: skip
    cols = np.concatenate([np.broadcast_to(cx, (n_knots, p, n)).ravel(),
                           np.broadcast_to(cu, (n_knots, p, m)).ravel()])  # fmt: skip

    def split(v):
        return v[: n * n_knots].reshape(n_knots, n), v[n * n_knots :].reshape(n_knots, m)

    def constraints(x):
        if x.dtype != object:
            X, U = split(np.asarray(x, dtype=float))
            return evaluate(X, U, False).ravel()
        X, U = split(ExtractValue(x).ravel())
        g, J = evaluate(X, U, True)
        G = np.zeros((p * n_knots, nx * n_knots))
        G[rows, cols] = np.concatenate([J[:, :, :n].ravel(), J[:, :, n:].ravel()])
        return autodiff_result(x, g.ravel(), G)

    return constraints, list(zip(rows.tolist(), cols.tolist(), strict=True))
