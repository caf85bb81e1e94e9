"""TVLQR of a dynamic rolling plan (thesis Ch. 5.8, Eq 5.17-5.19): the weights and the
controllability report on the rolling constraints' tangent space.

The plan's knots (s_k, u_k) become a first-order-hold nominal; the DynamicRollingPlant (in the
plan's reduced view) is linearized by AutoDiffXd along it, and Drake's
FiniteHorizonLinearQuadraticRegulator gives K(t) (see rolling_drake.workflows.stabilize, which
runs the open and closed loops).

Controllability is reported on the tangent space of the rolling constraints: q' carries the
two (rolling) or three (pure rolling) constraint directions of Eq 5.32/5.33 that no control can
move, so the Gramian is projected onto the null space of the constraints' Jacobian at t_f.
"""

import numpy as np
from pydrake.autodiffutils import AutoDiffXd

from rolling_drake.control.controllability import Gramian
from rolling_drake.control.tvlqr import TvlqrOptions

# States of the dynamic models that are angles (errors in them are wrapped).
ANGLE_STATES = ("theta_sh", "beta_sh", "gamma_sh", "psi")


def default_dynamic_tvlqr_options(plan_options) -> TvlqrOptions:
    """TVLQR weights from the plan's Table 5.2 weights (the thesis prints none for 5.8.1):
    Q_LQR = P1 / 1000, Qf = P1, R_LQR = R, and the plan's control limits. The Riccati equation
    is integrated at accuracy 1e-4 without the square-root form: with these weights (gains up to
    ~1e4) the square-root form takes ~10x longer for the same gains."""
    P1 = np.asarray(plan_options.P1, dtype=float)
    return TvlqrOptions(
        Q=(P1 / 1000.0).tolist(),
        R=list(plan_options.R),
        Qf=P1.tolist(),
        command_limits=list(plan_options.control_limit),
        wrap_angles=True,
        riccati_accuracy=1e-4,
        use_square_root_method=False,
    )


def constraint_tangent_basis(view, x: np.ndarray) -> np.ndarray:
    """An orthonormal basis (n, n - c) of the null space of the rolling constraints' Jacobian."""
    n = len(x)
    x_ad = [AutoDiffXd(float(x[i]), np.eye(n)[i]) for i in range(n)]
    residual = view.model.constraint_residuals(view.full_state(x_ad))
    C = np.array([np.asarray(e.derivatives()) for e in residual])
    _, sv, Vt = np.linalg.svd(C)
    rank = int(np.sum(sv > 1e-9 * max(1.0, sv.max(initial=0.0))))
    return Vt[rank:].T


def _object_size(view) -> float:
    """A characteristic length of the object: |f_o| at a sample point of its chart [m]."""
    surface = view.pair.object
    u = 0.5 * sum(max(min(x, 1.0), -1.0) for x in surface.u_range)
    v = 0.5 * sum(max(min(x, 1.0), -1.0) for x in surface.v_range)
    return float(np.linalg.norm(surface.position(u + 0.3, v + 0.2))) or 1.0


def _hand_is_planar(view) -> bool:
    return view.pair.hand.name == "Plane"


def tangent_space_gramian_metrics(view, gramian: Gramian, s_final, state_names) -> dict:
    """The Gramian's rank and metrics on the rolling constraints' tangent space at s_final.

    Lengths on a plane hand (u_h, v_h [m] and their rates) are scaled by the object's size, so
    the rank test compares like with like (radians against meters of the object's surface).

    Returns:
        gramian_rank, tangent_space_dimension, gramian_singular_values (relative),
        gramian_min_eigenvalue and gramian_trace_inverse (inf when singular).
    """
    n = len(state_names)
    scale = np.ones(n)
    size = _object_size(view)
    for i, name in enumerate(state_names):
        if name in ("u_h", "v_h", "du_h", "dv_h") and _hand_is_planar(view):
            scale[i] = size
    Sinv = np.diag(1.0 / scale)
    T = np.linalg.qr(Sinv @ constraint_tangent_basis(view, np.asarray(s_final, float)))[0]
    W_t = T.T @ (Sinv @ gramian.W @ Sinv) @ T
    sv = np.linalg.svd(W_t, compute_uv=False)
    eig = np.linalg.eigvalsh(0.5 * (W_t + W_t.T))
    return {
        "gramian_rank": int(np.sum(sv > gramian.rank_tolerance * sv.max())),
        "tangent_space_dimension": int(T.shape[1]),
        "gramian_singular_values": (sv / sv.max()).tolist(),
        "gramian_min_eigenvalue": float(eig.min()),
        "gramian_trace_inverse": float(np.sum(1.0 / eig)) if eig.min() > 0 else float("inf"),
    }
