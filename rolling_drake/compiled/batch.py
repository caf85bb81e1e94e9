"""Vectorized dynamics with exact Jacobians over many knots, for a model or a reduced view.

Trajectory optimization evaluates x' = f(x, u) and the contact wrench w(x, u) at every knot, with
their Jacobians. `BatchDynamics` does that for RollingDynamics (22 states) or a view
(ReducedRollingModel: fixed states, completed inputs): on the compiled model one C call for all
knots (without a C compiler, knot by knot in the Python model, with AutoDiffXd Jacobians: the
same numbers, slower), then the chain rule through the view's state embedding s = E x + s_fixed
and its input map u6 = g(x, u) (whose Jacobians the view provides exactly).
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd

from rolling_drake.compiled.dynamics import NJ, NS, NU, CompiledRollingDynamics, fast_dynamics
from rolling_drake.dynamics.reduced import ReducedRollingModel
from rolling_drake.dynamics.rolling_dynamics import RollingDynamics


class PythonBatchDynamics:
    """The batch interface of CompiledRollingDynamics on the Python model, knot by knot
    (Jacobians by AutoDiffXd through the model's implicitly differentiated solve).

    Args:
        model: a RollingDynamics.
    """

    def __init__(self, model: RollingDynamics):
        self.model = model

    def derivative_and_wrench_batch(self, S, U, check_range: bool = True):
        """S (N, 22), U (N, 6) -> (s' (N, 22), wrench (N, 6))."""
        S, U = np.asarray(S, dtype=float), np.asarray(U, dtype=float)
        rows = [
            self.model.derivative_and_wrench(s, u, check_range) for s, u in zip(S, U, strict=True)
        ]
        return (
            np.array([r[0] for r in rows], dtype=float).reshape(-1, NS),
            np.array([r[1] for r in rows], dtype=float).reshape(-1, NU),
        )

    def jacobian_batch(self, S, U, check_range: bool = True, with_wrench: bool = False):
        """As CompiledRollingDynamics.jacobian_batch: (s', d s'/d(s, u) (N, 22, 28)) and with
        with_wrench also (wrench, its (N, 6, 28))."""
        S, U = np.asarray(S, dtype=float), np.asarray(U, dtype=float)
        n = len(S)
        SD, W = np.empty((n, NS)), np.empty((n, NU))
        J, JW = np.empty((n, NS, NJ)), np.empty((n, NU, NJ))
        eye = np.eye(NJ)
        for k in range(n):
            su = np.concatenate([S[k], U[k]])
            x = [AutoDiffXd(v, eye[i]) for i, v in enumerate(su)]
            sdot, wrench = self.model.derivative_and_wrench(x[:NS], x[NS:], check_range)
            for out, grad, values in ((SD, J, sdot), (W, JW, wrench)):
                for i, v in enumerate(values):
                    out[k, i] = v.value()
                    d = v.derivatives()
                    grad[k, i] = d if d.size == NJ else 0.0
        return (SD, J, W, JW) if with_wrench else (SD, J)


class BatchDynamics:
    """x' and the contact wrench, with Jacobians, at N knots at once.

    Args:
        model: a RollingDynamics, a CompiledRollingDynamics, or a ReducedRollingModel view of
            either.
        compiled: the batch backend of the full model: a CompiledRollingDynamics (or
            PythonBatchDynamics); when None, the compiled model if a C compiler is present,
            else PythonBatchDynamics (with the one FastPathWarning of the process).

    Attributes:
        full_model: the Python RollingDynamics. backend: the batch backend in use.
    """

    def __init__(self, model, compiled=None):
        if isinstance(model, ReducedRollingModel):
            full, self.view = model.model, model
        else:
            full, self.view = model, None
        if isinstance(full, CompiledRollingDynamics):
            compiled = full if compiled is None else compiled
            full = full.model
        if not isinstance(full, RollingDynamics):
            raise TypeError(f"BatchDynamics: needs a RollingDynamics or a view, got {model!r}")
        self.full_model = full
        self.model = model
        if compiled is None:
            fast = fast_dynamics(full)
            compiled = fast if fast is not full else PythonBatchDynamics(full)
        self.backend = compiled
        if self.view is None:
            self.state_indices = np.arange(NS)
            self.fixed_state = np.zeros(NS)
            self.num_states, self.num_inputs = NS, NU
        else:
            self.state_indices = np.asarray(self.view.state_indices)
            self.fixed_state = self.view.fixed_state
            self.num_states, self.num_inputs = self.view.num_states, self.view.num_inputs

    def full_states(self, X: np.ndarray) -> np.ndarray:
        """(N, 22) full states of the view's states X (N, n)."""
        S = np.tile(self.fixed_state, (len(X), 1))
        S[:, self.state_indices] = X
        return S

    def full_inputs(self, X: np.ndarray, U: np.ndarray):
        """(U6 (N, 6), dU6/dX (N, 6, n), dU6/dU (N, 6, m))."""
        if self.view is None:
            N = len(X)
            return U, np.zeros((N, NU, NS)), np.broadcast_to(np.eye(NU), (N, NU, NU))
        return self.view.input_map_batch(X, U)

    def evaluate(self, X: np.ndarray, U: np.ndarray, jacobians: bool = False):
        """(F (N, n), W (N, 6)) and, with jacobians, (dF/d(x, u) (N, n, n + m),
        dW/d(x, u) (N, 6, n + m))."""
        X, U = np.asarray(X, dtype=float), np.asarray(U, dtype=float)
        S = self.full_states(X)
        U6, dU6_dX, dU6_dU = self.full_inputs(X, U)
        idx = self.state_indices
        if not jacobians:
            SD, W = self.backend.derivative_and_wrench_batch(S, U6, check_range=False)
            return SD[:, idx], W
        SD, J, W, JW = self.backend.jacobian_batch(S, U6, check_range=False, with_wrench=True)
        Js, Ju = J[:, :, :NS], J[:, :, NS:]
        JWs, JWu = JW[:, :, :NS], JW[:, :, NS:]
        # d/dx = (d/ds) E + (d/du6) du6/dx ; d/du = (d/du6) du6/du.
        dF_dx = Js[:, idx][:, :, idx] + Ju[:, idx] @ dU6_dX
        dF_du = Ju[:, idx] @ dU6_dU
        dW_dx = JWs[:, :, idx] + JWu @ dU6_dX
        dW_du = JWu @ dU6_dU
        return (
            SD[:, idx],
            W,
            np.concatenate([dF_dx, dF_du], axis=2),
            np.concatenate([dW_dx, dW_du], axis=2),
        )
