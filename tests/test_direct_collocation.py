"""`collocation: hermite_simpson` is Drake's DirectCollocation scheme, written vectorized: at its
solution Drake's own transcription (on the KinematicRollingPlant) is satisfied, and solving that
transcription from there keeps the same optimum."""

import math

import numpy as np
import pytest
from pydrake.planning import DirectCollocationConstraint

from rolling_drake.geometry import Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning import PlannerOptions
from rolling_drake.planning.collocation import (
    CollocationProblem,
    _direct_collocation_program,
    make_solver,
    solve_collocation,
    solver_options,
)
from rolling_drake.planning.initial_guess import initial_guess

PI = math.pi
PAIR = RollingPair(object=Sphere(2.0), hand=Sphere(10.0))
START = np.array([1.5707963, 0.7853982, 1.5707963, 0.0, 0.0])
GOAL = np.array([2.19, -2.3561945, 0.96, 0.7853982, 0.0])  # 3.8.1
N = 10


@pytest.fixture(scope="module")
def hermite_simpson():
    problem = CollocationProblem(
        pair=PAIR, q_start=START, q_goal=GOAL, duration=1.0, segments=N,
        P1=np.full(5, 100.0), Q=np.ones(5), R=np.full(2, 0.1), control_limit=30.0,
        q_lower=np.array([0.2, -np.inf, 0.2, -np.inf, -np.inf]),
        q_upper=np.array([PI - 0.2, np.inf, PI - 0.2, np.inf, np.inf]), hard_goal=True,
    )  # fmt: skip
    guess = initial_guess("tsc_hand", PAIR, START, GOAL, np.linspace(0.0, 1.0, N + 1), 1.0)
    options = solver_options("ipopt", {})
    solution = solve_collocation(
        problem, guess.q, guess.omega, make_solver("ipopt"), options, "hermite_simpson"
    )
    assert solution.success, solution.solver_status
    return problem, solution


def test_drakes_direct_collocation_constraints_hold_at_our_hermite_simpson_solution(
    hermite_simpson,
):
    problem, solution = hermite_simpson
    prog, q, w, _keep = _direct_collocation_program(problem)
    x = np.zeros(prog.num_vars())
    x[prog.FindDecisionVariableIndices(q.ravel())] = solution.q.ravel()
    x[prog.FindDecisionVariableIndices(w.ravel())] = solution.omega.ravel()
    timesteps = [v for v in prog.decision_variables() if v.get_name().startswith("h(")]
    assert len(timesteps) == N
    x[prog.FindDecisionVariableIndices(timesteps)] = 1.0 / N
    residuals = [
        prog.EvalBinding(b, x)
        for b in prog.GetAllConstraints()
        if isinstance(b.evaluator(), DirectCollocationConstraint)
    ]
    assert len(residuals) == N
    # Drake's constraint is our defect times 3 / (2 h); ours hold to constr_viol_tol 1e-8.
    assert np.max(np.abs(residuals)) <= 1.5 * N * 1e-8
    # A trapezoidal solution is not a Hermite-Simpson one: the check can fail.
    guess = initial_guess("tsc_hand", PAIR, START, GOAL, np.linspace(0.0, 1.0, N + 1), 1.0)
    trapezoidal = solve_collocation(
        problem, guess.q, guess.omega, make_solver("ipopt"), solver_options("ipopt", {})
    )
    x[prog.FindDecisionVariableIndices(q.ravel())] = trapezoidal.q.ravel()
    x[prog.FindDecisionVariableIndices(w.ravel())] = trapezoidal.omega.ravel()
    worst = max(
        np.max(np.abs(prog.EvalBinding(b, x)))
        for b in prog.GetAllConstraints()
        if isinstance(b.evaluator(), DirectCollocationConstraint)
    )
    assert worst > 1e-3


def test_direct_collocation_keeps_the_hermite_simpson_optimum(hermite_simpson):
    problem, solution = hermite_simpson
    drake = solve_collocation(
        problem, solution.q, solution.omega, make_solver("ipopt"), solver_options("ipopt", {}),
        "direct_collocation",
    )  # fmt: skip
    assert drake.success, drake.solver_status
    assert drake.q == pytest.approx(solution.q, abs=1e-4)
    assert drake.omega == pytest.approx(solution.omega, abs=1e-3)
    assert drake.cost == pytest.approx(solution.cost, rel=1e-5)
    assert PlannerOptions(collocation="direct_collocation").validate() == []
