"""Fine re-simulation of piecewise-linear controls, and contact-path lengths."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from rolling_drake.compiled.kinematics import compiled_first_order
from rolling_drake.errors import RollingDrakeError
from rolling_drake.kinematics import RollingPair


def control_at(t_knots: np.ndarray, omega: np.ndarray, t: float) -> tuple[float, float]:
    """Omega(t) of the first-order hold through the knots."""
    return (
        float(np.interp(t, t_knots, omega[:, 0])),
        float(np.interp(t, t_knots, omega[:, 1])),
    )


def resimulate(
    pair: RollingPair,
    q0,
    t_knots: np.ndarray,
    omega: np.ndarray,
    *,
    rtol: float = 1e-10,
    samples: int = 0,
):
    """Integrates q' = F(q) Omega(t) for the piecewise-linear Omega with DOP853.

    Each segment is integrated on its own (the controls' kinks are not smooth), from the previous
    segment's end state, at tolerances rtol / (rtol / 100). With the compiled kinematics
    (rolling_drake.compiled.kinematics) the whole trajectory is one C call running scipy's
    DOP853 step for step (same tableau, step-size control and dense output); else scipy's
    solve_ivp with the Python kinematics.

    Args:
        pair: the rolling pair.
        q0: the initial state.
        t_knots: (K,) knot times; omega: (K, 2) controls at the knots.
        samples: if > 0, also return q at `samples` points per segment (end points included).

    Returns:
        (q at the knots (K, 5), (t_dense, q_dense) or None). Raises RollingDrakeError if the
        trajectory leaves the chart or meets a singularity.
    """
    t_knots = np.asarray(t_knots, dtype=float)
    omega = np.asarray(omega, dtype=float)
    compiled = compiled_first_order(pair)
    if compiled is not None:  # the same DOP853 steps, in one C call
        q_knots, dense_q, _ = compiled.integrate(
            q0, t_knots, omega, rtol=rtol, atol=rtol * 1e-2, samples=samples
        )
        if samples <= 0:
            return q_knots, None
        s = np.linspace(0.0, 1.0, samples)
        dense_t = t_knots[:-1, None] + s[None, :] * np.diff(t_knots)[:, None]
        return q_knots, (dense_t.ravel(), dense_q.reshape(-1, 5))
    q = np.array(q0, dtype=float)
    out = [q.copy()]
    dense_t, dense_q = [], []
    atol = rtol * 1e-2
    for k in range(len(t_knots) - 1):
        t0, t1 = t_knots[k], t_knots[k + 1]
        w0, w1 = omega[k], omega[k + 1]
        h = t1 - t0

        def rhs(t, x, t0=t0, h=h, w0=w0, w1=w1):
            s = (t - t0) / h
            return pair.first_order(
                x, ((1.0 - s) * w0[0] + s * w1[0], (1.0 - s) * w0[1] + s * w1[1])
            )

        t_eval = np.linspace(t0, t1, samples) if samples > 0 else None
        sol = solve_ivp(rhs, (t0, t1), q, method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval)
        if sol.status != 0:
            raise RollingDrakeError(f"re-simulation failed on segment {k}: {sol.message}")
        q = sol.y[:, -1].copy()
        out.append(q.copy())
        if samples > 0:
            dense_t.append(sol.t)
            dense_q.append(sol.y.T)
    dense = (np.concatenate(dense_t), np.concatenate(dense_q)) if samples > 0 else None
    return np.array(out), dense


def path_lengths(pair: RollingPair, q_dense: np.ndarray) -> tuple[float, float]:
    """(hand, object) metric lengths of the contact paths, as the length of the polyline through
    the contact points (body frames) of densely sampled states."""
    p_h = np.asarray(pair.hand.position(q_dense[:, 2], q_dense[:, 3]))
    p_o = np.asarray(pair.object.position(q_dense[:, 0], q_dense[:, 1]))
    length = lambda p: float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))  # noqa: E731
    return length(p_h), length(p_o)
