"""Reduced views of the 22-state model: the same RollingDynamics, fewer free states and inputs.

A view fixes some states at constant values and some inputs (or completes them from the state),
and forwards every evaluation to the full model. Orderings follow CONVENTIONS.md.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from rolling_drake.dynamics.rolling_dynamics import (
    INPUT_NAMES,
    STATE_NAMES,
    RollingDynamics,
    pack_values,
)
from rolling_drake.errors import RollingDrakeError

# The free states (indices into STATE_NAMES) and the inputs of the two fixed-size views, and
# their sizes (n states, m inputs), which the scenario schema reads without building a model.
BALL_ON_PLATE_STATE_INDICES = (0, 1, 2, 6, 7, 8, 9, 10, 11, 12, 13, 17, 18, 19, 20, 21)
BALL_ON_PLATE_INPUTS = INPUT_NAMES[:2]
PLANAR_STATE_INDICES = (1, 3, 5, 6, 8, 12, 14, 16, 17, 19)
PLANAR_INPUTS = ("alpha_y", "a_x", "a_z")
VIEW_SIZES = {
    "ball_on_plate": (len(BALL_ON_PLATE_STATE_INDICES), len(BALL_ON_PLATE_INPUTS)),
    "planar": (len(PLANAR_STATE_INDICES), len(PLANAR_INPUTS)),
}


class ReducedRollingModel:
    """A thin view of a RollingDynamics model with a subset of its states and inputs.

    Args:
        model: the full 22-state model.
        state_indices: indices of the free states, in the view's order.
        fixed_state: the full 22-vector supplying every state that is not free.
        input_completion: maps (full state s, reduced input u) to the full 6-vector input.
        input_names: names of the reduced inputs.
        name: for messages.
        input_map_batch: (X (N, n), U (N, m)) -> (U6 (N, 6), dU6/dX (N, 6, n), dU6/dU (N, 6, m)),
            the input completion over many knots with its exact Jacobians (for optimization).
    """

    def __init__(
        self,
        model: RollingDynamics,
        state_indices: Sequence[int],
        fixed_state: Sequence[float],
        input_completion: Callable,
        input_names: Sequence[str],
        name: str,
        input_map_batch: Callable | None = None,
    ):
        self.model = model
        self.state_indices = tuple(int(i) for i in state_indices)
        self.fixed_state = np.asarray(fixed_state, dtype=float)
        self._complete = input_completion
        self.input_names = tuple(input_names)
        self.state_names = tuple(STATE_NAMES[i] for i in self.state_indices)
        self.name = name
        self.num_states = len(self.state_indices)
        self.num_inputs = len(self.input_names)
        self.pair = model.pair
        self.friction_model = model.friction_model
        self._input_map_batch = input_map_batch

    def input_map_batch(self, X, U):
        """(U6 (N, 6), dU6/dX (N, 6, n), dU6/dU (N, 6, m)) for knots X (N, n), U (N, m)."""
        if self._input_map_batch is None:
            raise NotImplementedError(f"{self.name}: no batch input map with Jacobians")
        return self._input_map_batch(np.asarray(X, float), np.asarray(U, float))

    def full_state(self, x: Sequence) -> list:
        """The 22-state vector of the view's state x (scalar-generic)."""
        s = [float(v) for v in self.fixed_state]
        for value, i in zip(x, self.state_indices, strict=True):
            s[i] = value
        return s

    def reduce_state(self, s: Sequence) -> np.ndarray:
        """The view's state from a full 22-state vector."""
        return np.asarray([s[i] for i in self.state_indices])

    def full_input(self, x: Sequence, u: Sequence) -> list:
        return list(self._complete(self.full_state(x), list(u)))

    def derivative_and_wrench(
        self, x: Sequence, u: Sequence, check_range: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x', contact wrench) of the view (one solve of the full model)."""
        s = self.full_state(x)
        sdot, wrench = self.model.derivative_and_wrench(s, self._complete(s, list(u)), check_range)
        return pack_values([sdot[i] for i in self.state_indices]), wrench

    def state_derivative(self, x: Sequence, u: Sequence) -> np.ndarray:
        return self.derivative_and_wrench(x, u)[0]

    def contact_wrench(self, x: Sequence, u: Sequence) -> np.ndarray:
        s = self.full_state(x)
        return self.model.contact_wrench(s, self._complete(s, list(u)))

    def invariance_residual(self, x: Sequence, u: Sequence) -> float:
        """max |s'_i| over the fixed states: zero when the view's subspace is invariant."""
        s = self.full_state(x)
        sdot = np.asarray(self.model.state_derivative(s, self._complete(s, list(u))), float)
        fixed = [i for i in range(22) if i not in self.state_indices]
        return float(np.max(np.abs(sdot[fixed])))

    def __getattr__(self, attribute):
        # Everything else (energy, poses, margins...) is the full model's, on the full state.
        return getattr(self.model, attribute)


def BallOnPlateView(model: RollingDynamics) -> ReducedRollingModel:
    """Ch. 5.7.1: hand fixed in position, rotating about its x and y axes (16 states).

    State (theta, beta, gamma, u_o, v_o, u_h, v_h, psi, w_hx, w_hy, w_hz, du_o, dv_o, du_h, dv_h,
    dpsi); inputs (alpha_hx, alpha_hy); the hand's world-z angular acceleration is held at zero,
    (R_sh alpha_h)_z = 0, which fixes alpha_hz; the linear input is zero (r_sh, v_sh stay 0).
    """
    from rolling_drake.dynamics.lie import rpy_rotation
    from rolling_drake.geometry.surface import math_namespace

    def complete(s, u):
        R = rpy_rotation(s[0], s[1], s[2], math_namespace(*s[:3]))
        r22 = R[2, 2]
        if isinstance(r22, float) and abs(r22) < 1e-9:
            raise RollingDrakeError(
                "BallOnPlateView: the plate is vertical (R_sh[2,2] = 0): zero world-z angular "
                "acceleration cannot be imposed with alpha_hz"
            )
        alpha_z = -(R[2, 0] * u[0] + R[2, 1] * u[1]) / r22
        zero = 0.0 * u[0]
        return [u[0], u[1], alpha_z, zero, zero, zero]

    def input_map_batch(X, U):
        # alpha_z = (sin b alpha_x - cos b sin t alpha_y) / (cos b cos t)
        #         = tan b / cos t alpha_x - tan t alpha_y   (theta = X[:, 0], beta = X[:, 1]).
        t, b = X[:, 0], X[:, 1]
        ax, ay = U[:, 0], U[:, 1]
        ct, tt, tb, cb = np.cos(t), np.tan(t), np.tan(b), np.cos(b)
        N = len(X)
        U6 = np.zeros((N, 6))
        U6[:, 0], U6[:, 1] = ax, ay
        U6[:, 2] = tb / ct * ax - tt * ay
        dX = np.zeros((N, 6, X.shape[1]))
        dX[:, 2, 0] = tb * tt / ct * ax - ay / ct**2
        dX[:, 2, 1] = ax / (cb**2 * ct)
        dU = np.zeros((N, 6, 2))
        dU[:, 0, 0] = dU[:, 1, 1] = 1.0
        dU[:, 2, 0], dU[:, 2, 1] = tb / ct, -tt
        return U6, dX, dU

    return ReducedRollingModel(
        model,
        BALL_ON_PLATE_STATE_INDICES,
        np.zeros(22),
        complete,
        BALL_ON_PLATE_INPUTS,
        "ball_on_plate_16",
        input_map_batch,
    )


def PlanarView(model: RollingDynamics, v_o: float = 0.0, v_h: float = 0.0, psi: float = 0.0):
    """Ch. 5.9.2: motion in the xz-plane (10 states), all rotations about y.

    State (beta_sh, x_sh, z_sh, u_o, u_h, w_sh_y, v_sh_x, v_sh_z, du_o, du_h) (the thesis prints
    v_sh,y: a misprint); inputs (alpha_y, a_x, a_z). The other states are held at zero (v_o, v_h,
    psi at the given constants); the geometry must keep that plane invariant, which
    `invariance_residual` checks (e.g. a body of revolution's meridian on a plane).
    """
    fixed = np.zeros(22)
    fixed[7], fixed[9], fixed[10] = v_o, v_h, psi

    def complete(s, u):
        zero = 0.0 * u[0]
        return [zero, u[0], zero, u[1], zero, u[2]]

    return ReducedRollingModel(
        model,
        PLANAR_STATE_INDICES,
        fixed,
        complete,
        PLANAR_INPUTS,
        "planar_10",
        _constant_input_map([1, 3, 5], 10),
    )


def ControlSubsetView(model: RollingDynamics, input_indices: Sequence[int], name=None):
    """All 22 states, only the inputs `input_indices` (the others held at zero): e.g. (0, 1, 2)
    for rotational control, (3, 4, 5) for linear control."""
    input_indices = [int(i) for i in input_indices]
    if not input_indices or any(not 0 <= i < 6 for i in input_indices):
        raise ValueError(f"ControlSubsetView: input indices must be in 0..5, got {input_indices}")

    def complete(s, u):
        zero = 0.0 * u[0]
        full = [zero] * 6
        for i, value in zip(input_indices, u, strict=True):
            full[i] = value
        return full

    return ReducedRollingModel(
        model,
        range(22),
        np.zeros(22),
        complete,
        tuple(INPUT_NAMES[i] for i in input_indices),
        name or f"inputs_{'_'.join(map(str, input_indices))}",
        _constant_input_map(input_indices, 22),
    )


def _constant_input_map(input_indices: Sequence[int], n: int) -> Callable:
    G = np.zeros((6, len(input_indices)))
    for j, i in enumerate(input_indices):
        G[i, j] = 1.0

    def input_map_batch(X, U):
        N = len(X)
        return U @ G.T, np.zeros((N, 6, n)), np.broadcast_to(G, (N, 6, len(input_indices)))

    return input_map_batch
