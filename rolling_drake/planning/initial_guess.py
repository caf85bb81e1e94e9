"""Initial trajectories for the iDC (thesis 3.6.1 and 3.9.2)."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from rolling_drake.compiled.kinematics import compiled_first_order
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning.options import TrajectoryArrays


def straight_line(q_start, q_goal_rep, t: np.ndarray, duration: float) -> np.ndarray:
    """q_des(t): the straight line from q_start to the goal's nearest representative."""
    s = (np.asarray(t, dtype=float) / duration)[:, None]
    return (1.0 - s) * np.asarray(q_start) + s * np.asarray(q_goal_rep)


def two_state_control(
    pair: RollingPair, q_start, q_goal_rep, t: np.ndarray, duration: float, rows: slice
) -> TrajectoryArrays:
    """Two-state control (Eq 3.4): the two coordinates in `rows` (2:4 hand, 0:2 object) move on
    a straight line to the goal; Omega solves F(q)[rows] Omega = their rate, and the other three
    coordinates follow by integrating q' = F(q) Omega from q_start."""
    q_start = np.asarray(q_start, dtype=float)
    rate = (np.asarray(q_goal_rep, dtype=float) - q_start)[rows] / duration
    compiled = compiled_first_order(pair)
    F = pair.F if compiled is None else compiled.F  # the same F(q), in C when available

    def control(q):
        return np.linalg.solve(F(q)[rows], rate)

    def rhs(_, q):
        Fq = F(q)  # q' = F(q) Omega with Omega from the same F
        return Fq @ np.linalg.solve(Fq[rows], rate)

    sol = solve_ivp(rhs, (0.0, duration), q_start, method="DOP853", rtol=1e-9, atol=1e-11, t_eval=t)
    if sol.status != 0 or sol.y.shape[1] != len(t):
        raise RuntimeError(f"two-state control integration failed: {sol.message}")
    q = sol.y.T
    omega = np.array([control(qk) for qk in q])
    return TrajectoryArrays(t=np.asarray(t, dtype=float), q=q, omega=omega)


def initial_guess(
    kind: str, pair: RollingPair, q_start, q_goal_rep, t: np.ndarray, duration: float
) -> TrajectoryArrays:
    """The iDC's initial trajectory: tsc_hand | tsc_object | linear | stationary."""
    t = np.asarray(t, dtype=float)
    if kind == "tsc_hand":
        return two_state_control(pair, q_start, q_goal_rep, t, duration, slice(2, 4))
    if kind == "tsc_object":
        return two_state_control(pair, q_start, q_goal_rep, t, duration, slice(0, 2))
    if kind == "linear":
        q = straight_line(q_start, q_goal_rep, t, duration)
    elif kind == "stationary":
        q = np.tile(np.asarray(q_start, dtype=float), (len(t), 1))
    else:
        raise ValueError(f"unknown initial guess {kind!r}")
    return TrajectoryArrays(t=t, q=q, omega=np.zeros((len(t), 2)))
