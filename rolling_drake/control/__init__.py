"""Linearization, controllability and time-varying LQR about nominal rolling trajectories."""

from rolling_drake.control.controllability import (
    GRAMIAN_RTOL,
    RANK_TOLERANCE,
    RANK_TOLERANCE_FACTOR,
    Gramian,
    controllability_gramian,
    discrete_gramian_metrics,
    kalman_controllability_matrix,
    kalman_rank,
    piecewise_controllability_gramian,
)
from rolling_drake.control.linearization import (
    LinearizedTrajectory,
    TrajectoryLinearization,
    linearize_along,
)
from rolling_drake.control.nominal import (
    ConstantCommandTrajectory,
    NominalTrajectory,
    simulate_nominal,
)
from rolling_drake.control.tvlqr import (
    ComputeTvlqr,
    MakeLinearizedPlant,
    MakeTvlqrController,
    TvlqrOptions,
    periodic_state_indices,
)

__all__ = [
    "GRAMIAN_RTOL",
    "RANK_TOLERANCE",
    "RANK_TOLERANCE_FACTOR",
    "ComputeTvlqr",
    "ConstantCommandTrajectory",
    "Gramian",
    "LinearizedTrajectory",
    "MakeLinearizedPlant",
    "MakeTvlqrController",
    "piecewise_controllability_gramian",
    "NominalTrajectory",
    "TrajectoryLinearization",
    "TvlqrOptions",
    "controllability_gramian",
    "discrete_gramian_metrics",
    "kalman_controllability_matrix",
    "kalman_rank",
    "linearize_along",
    "periodic_state_indices",
    "simulate_nominal",
]
