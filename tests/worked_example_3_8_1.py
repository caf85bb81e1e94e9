"""Thesis Sec 3.8.1 (sphere rho = 2 on sphere rho = 10) as a collocation problem with Table 3.1's
weights, shared by the collocation-level tests."""

import math

import numpy as np

from rolling_drake.geometry import Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning.collocation import CollocationProblem

PI = math.pi
PAIR = RollingPair(object=Sphere(2.0), hand=Sphere(10.0))
START = np.array([1.5707963, 0.7853982, 1.5707963, 0.0, 0.0])
GOAL = np.array([2.19, -2.3561945, 0.96, 0.7853982, 0.0])


def collocation_problem(segments: int) -> CollocationProblem:
    """3.8.1 with T = 1 s, hard goal, the chart margin 0.2 on both colatitudes."""
    return CollocationProblem(
        pair=PAIR,
        q_start=START,
        q_goal=GOAL,
        duration=1.0,
        segments=segments,
        P1=np.full(5, 100.0),
        Q=np.ones(5),
        R=np.full(2, 0.1),
        control_limit=30.0,
        q_lower=np.array([0.2, -np.inf, 0.2, -np.inf, -np.inf]),
        q_upper=np.array([PI - 0.2, np.inf, PI - 0.2, np.inf, np.inf]),
        hard_goal=True,
    )
