"""Initial trajectories for the iDC (thesis 3.6.1 and 3.9.2)."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from rolling_drake.compiled.kinematics import compiled_first_order
from rolling_drake.errors import RollingDrakeError
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning.options import TrajectoryArrays

# A two-state-control guess whose start controls exceed the control limit this many times is
# not integrated: its state turns that much faster than any feasible plan's, the integration
# would take as many more steps, and the iDC would have to bring it back within the limit.
GUESS_CONTROL_RATIO = 100.0


class GuessOutOfScaleError(RollingDrakeError):
    """A two-state-control guess needs controls far beyond the control limit."""


def straight_line(q_start, q_goal_rep, t: np.ndarray, duration: float) -> np.ndarray:
    """q_des(t): the straight line from q_start to the goal's nearest representative."""
    s = (np.asarray(t, dtype=float) / duration)[:, None]
    return (1.0 - s) * np.asarray(q_start) + s * np.asarray(q_goal_rep)


def two_state_start_control(
    pair: RollingPair, q_start, q_goal_rep, duration: float, rows: slice
) -> np.ndarray:
    """Omega [rad/s] of the two-state control (Eq 3.4) at q_start: F(q_start)[rows] Omega =
    the constant rate of the coordinates in `rows` (2:4 hand, 0:2 object)."""
    q_start = np.asarray(q_start, dtype=float)
    rate = (np.asarray(q_goal_rep, dtype=float) - q_start)[rows] / duration
    return np.linalg.solve(np.asarray(pair.F(q_start), dtype=float)[rows], rate)


def two_state_control(
    pair: RollingPair,
    q_start,
    q_goal_rep,
    t: np.ndarray,
    duration: float,
    rows: slice,
    control_limit: float | None = None,
) -> TrajectoryArrays:
    """Two-state control (Eq 3.4): the two coordinates in `rows` (2:4 hand, 0:2 object) move on
    a straight line to the goal; Omega solves F(q)[rows] Omega = their rate, and the other three
    coordinates follow by integrating q' = F(q) Omega from q_start.

    Raises:
        GuessOutOfScaleError: the start control exceeds GUESS_CONTROL_RATIO x control_limit
            (when a limit is given), before any integration.
    """
    q_start = np.asarray(q_start, dtype=float)
    rate = (np.asarray(q_goal_rep, dtype=float) - q_start)[rows] / duration
    if control_limit is not None:
        omega0 = two_state_start_control(pair, q_start, q_goal_rep, duration, rows)
        if np.abs(omega0).max() > GUESS_CONTROL_RATIO * control_limit:
            raise GuessOutOfScaleError(
                f"the two-state-control guess needs |omega| = {np.abs(omega0).max():.3g} rad/s "
                f"at the start, more than {GUESS_CONTROL_RATIO:g} x control_limit "
                f"{control_limit:g}"
            )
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
    kind: str,
    pair: RollingPair,
    q_start,
    q_goal_rep,
    t: np.ndarray,
    duration: float,
    control_limit: float | None = None,
) -> TrajectoryArrays:
    """The iDC's initial trajectory: tsc_hand | tsc_object | linear | stationary (a
    two-state control far beyond control_limit raises GuessOutOfScaleError, see
    two_state_control)."""
    t = np.asarray(t, dtype=float)
    if kind in ("tsc_hand", "tsc_object"):
        rows = slice(2, 4) if kind == "tsc_hand" else slice(0, 2)
        return two_state_control(pair, q_start, q_goal_rep, t, duration, rows, control_limit)
    if kind == "linear":
        q = straight_line(q_start, q_goal_rep, t, duration)
    elif kind == "stationary":
        q = np.tile(np.asarray(q_start, dtype=float), (len(t), 1))
    else:
        raise ValueError(f"unknown initial guess {kind!r}")
    return TrajectoryArrays(t=t, q=q, omega=np.zeros((len(t), 2)))
