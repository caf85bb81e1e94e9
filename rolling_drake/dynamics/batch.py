"""Vectorized dynamics with exact Jacobians over many knots, for a model or a reduced view.

Trajectory optimization evaluates x' = f(x, u) and the contact wrench w(x, u) at every knot, with
their Jacobians. `BatchDynamics` does that for RollingDynamics (22 states) or a view
(ReducedRollingModel: fixed states, completed inputs) on the compiled model: one C call for all
knots, then the chain rule through the view's state embedding s = E x + s_fixed and its input map
u6 = g(x, u) (whose Jacobians the view provides exactly).
"""

from __future__ import annotations

import numpy as np

from rolling_drake.dynamics.reduced import ReducedRollingModel
from rolling_drake.dynamics.rolling_dynamics import RollingDynamics


class BatchDynamics:
    """x' and the contact wrench, with Jacobians, at N knots at once.

    Args:
        model: a RollingDynamics or a ReducedRollingModel view of one.
        compiled: a CompiledRollingDynamics of the full model (built when None).
    """

    def __init__(self, model, compiled=None):
        from rolling_drake.dynamics.compiled import CompiledRollingDynamics

        if isinstance(model, ReducedRollingModel):
            full, self.view = model.model, model
        elif isinstance(model, RollingDynamics):
            full, self.view = model, None
        else:
            raise TypeError(f"BatchDynamics: needs a RollingDynamics or a view, got {model!r}")
        self.full_model = full
        self.model = model
        self.compiled = compiled if compiled is not None else CompiledRollingDynamics(full)
        if self.view is None:
            self.state_indices = np.arange(22)
            self.fixed_state = np.zeros(22)
            self.num_states, self.num_inputs = 22, 6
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
            return U, np.zeros((N, 6, 22)), np.broadcast_to(np.eye(6), (N, 6, 6))
        return self.view.input_map_batch(X, U)

    def evaluate(self, X: np.ndarray, U: np.ndarray, jacobians: bool = False):
        """(F (N, n), W (N, 6)) and, with jacobians, (dF/d(x, u) (N, n, n + m),
        dW/d(x, u) (N, 6, n + m))."""
        X, U = np.asarray(X, dtype=float), np.asarray(U, dtype=float)
        S = self.full_states(X)
        U6, dU6_dX, dU6_dU = self.full_inputs(X, U)
        idx = self.state_indices
        if not jacobians:
            SD, W = self.compiled.derivative_and_wrench_batch(S, U6, check_range=False)
            return SD[:, idx], W
        SD, J, W, JW = self.compiled.jacobian_batch(S, U6, check_range=False, with_wrench=True)
        Js, Ju = J[:, :, :22], J[:, :, 22:]
        JWs, JWu = JW[:, :, :22], JW[:, :, 22:]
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
