"""`collocation: hermite_simpson` is Drake's DirectCollocation scheme, written vectorized: at its
solution Drake's own transcription (on the KinematicRollingPlant) is satisfied, and solving that
transcription from there keeps the same optimum."""

import numpy as np
import pytest
from pydrake.planning import DirectCollocationConstraint
from worked_example_3_8_1 import GOAL, PAIR, START, collocation_problem

from rolling_drake.planning import PlannerOptions
from rolling_drake.planning.collocation import (
    direct_collocation_program,
    make_solver,
    solve_collocation,
    solver_options,
)
from rolling_drake.planning.initial_guess import initial_guess

N = 10


@pytest.fixture(scope="module")
def hermite_simpson():
    problem = collocation_problem(N)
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
    prog, q, w, _keep = direct_collocation_program(problem)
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
    PlannerOptions(collocation="direct_collocation").validate()  # raises OptionsError if not
