"""The shooting correction of collocation plans (planning/shooting_correction.py)."""

from __future__ import annotations

import numpy as np
import pytest
from worked_example_3_8_1 import GOAL, PAIR, START, collocation_problem

from rolling_drake.planning import PlannerOptions, plan_kinematic_problem
from rolling_drake.planning.collocation import (
    collocation_cost,
    make_solver,
    solve_collocation,
    solver_options,
)
from rolling_drake.planning.idc import format_progress
from rolling_drake.planning.initial_guess import initial_guess
from rolling_drake.planning.resimulation import resimulate
from rolling_drake.planning.shooting_correction import (
    bounded_step,
    correct_controls,
    knot_sensitivities,
)


@pytest.fixture(scope="module")
def coarse_plan():
    """3.8.1 by trapezoidal collocation at N = 25 from the TSC guess: the hard goal holds at
    the knots, its fine re-simulation misses the goal."""
    problem = collocation_problem(25)
    t = np.linspace(0.0, 1.0, 26)
    guess = initial_guess("tsc_hand", PAIR, START, GOAL, t, 1.0)
    solution = solve_collocation(
        problem, guess.q, guess.omega, make_solver("ipopt"), solver_options("ipopt", {})
    )
    assert solution.success
    return problem, solution


def _fine_final_state(omega, t):
    return resimulate(PAIR, START, t, omega, rtol=1e-12)[0][-1]


def test_knot_sensitivities_match_central_differences(coarse_plan):
    """d q_k / d Omega_j of the dense trapezoidal recursion against central differences of the
    fine re-simulation, converging as (h / samples)^2."""
    _, sol = coarse_plan
    t, w = sol.t, sol.omega
    errors = []
    for samples in (9, 17):
        q_knots, (_, dense) = resimulate(PAIR, START, t, w, rtol=1e-12, samples=samples)
        Z = knot_sensitivities(PAIR, t, w, dense.reshape(len(t) - 1, samples, 5))
        step = 1e-6
        reference = np.zeros_like(Z)
        for j in range(len(t)):
            for i in range(2):
                plus, minus = w.copy(), w.copy()
                plus[j, i] += step
                minus[j, i] -= step
                q_plus = resimulate(PAIR, START, t, plus, rtol=1e-12)[0]
                q_minus = resimulate(PAIR, START, t, minus, rtol=1e-12)[0]
                reference[:, :, j, i] = (q_plus - q_minus) / (2 * step)
        errors.append(np.abs(Z - reference).max() / np.abs(reference).max())
        # Causality: a knot state does not depend on later controls.
        assert np.abs(Z[3, :, 5:]).max() == 0.0
    # 200 and 400 substeps: 16 % and 2.4 % on this coarse plan (|Omega| h up to 1.2 rad); the
    # correction runs on N >= 50 with dense_samples(N) (>= 800 substeps).
    assert errors[0] < 0.25 and errors[1] < 0.04
    assert errors[0] / errors[1] > 4.0  # second order in the substep


def test_collocation_cost_is_the_solvers_cost(coarse_plan):
    problem, sol = coarse_plan
    assert collocation_cost(problem, sol.q, sol.omega) == pytest.approx(sol.cost, rel=1e-9)


def test_correction_meets_the_goal_in_the_fine_simulation():
    """A 3.8.1 solution at N = 50 misses eta = 0.01 in its fine re-simulation; the corrected
    controls meet it (checked by a fresh re-simulation), at about the iDC's final cost."""
    problem = collocation_problem(50)
    t = np.linspace(0.0, 1.0, 51)
    guess = initial_guess("tsc_hand", PAIR, START, GOAL, t, 1.0)
    sol = solve_collocation(
        problem, guess.q, guess.omega, make_solver("ipopt"), solver_options("ipopt", {})
    )
    before = np.linalg.norm(PAIR.coordinate_error(_fine_final_state(sol.omega, t), GOAL))
    assert before > 0.01
    fix = correct_controls(problem, t, sol.omega, tolerance=0.01)
    assert fix.converged and fix.steps >= 1 and fix.reason == ""
    assert fix.error_before == pytest.approx(before, rel=1e-6)
    after = np.linalg.norm(PAIR.coordinate_error(_fine_final_state(fix.omega, t), GOAL))
    assert after <= 0.01
    assert after == pytest.approx(fix.error_after, abs=1e-8)
    assert np.abs(fix.omega).max() <= 30.0
    # The knots are the corrected controls' own fine trajectory.
    assert fix.q_fine == pytest.approx(resimulate(PAIR, START, t, fix.omega)[0], abs=1e-7)
    cost = collocation_cost(problem, fix.q_fine, fix.omega)
    assert cost == pytest.approx(sol.cost, rel=0.05)


def test_bounded_step_holds_saturated_and_fixed_controls_and_meets_the_linear_goal():
    rng = np.random.default_rng(3)
    n = 8
    M = rng.normal(size=(n, n))
    hessian = M @ M.T + n * np.eye(n)
    gradient = rng.normal(size=n)
    Z_T = rng.normal(size=(5, n))
    e = rng.normal(size=5)
    none_fixed = np.zeros(n, dtype=bool)
    free = bounded_step(hessian, gradient, Z_T, e, np.zeros(n), 30.0, none_fixed)[0]
    omega = np.zeros(n)
    omega[0] = 30.0 * np.sign(free[0])  # saturated where the free step pushes outward
    d, _ = bounded_step(hessian, gradient, Z_T, e, omega, 30.0, none_fixed)
    assert d[0] == 0.0
    assert Z_T @ d == pytest.approx(-e, abs=1e-10)
    assert Z_T @ free == pytest.approx(-e, abs=1e-10)
    fixed = none_fixed.copy()
    fixed[[1, n - 1]] = True  # e.g. the junction controls of a pole approach
    d_fixed, _ = bounded_step(hessian, gradient, Z_T, e, np.zeros(n), 30.0, fixed)
    assert d_fixed[1] == 0.0 == d_fixed[n - 1] and free[1] != 0.0
    assert Z_T @ d_fixed == pytest.approx(-e, abs=1e-10)


def test_planner_records_the_correction_and_the_thesis_idc_stays_available():
    """3.8.1: with the correction, the iDC stops once a corrected plan meets eta; without it,
    the thesis's iDC doubles N until the collocation solution itself does."""
    corrected = plan_kinematic_problem(PAIR, START, GOAL, 1.0)
    options = PlannerOptions(shooting_correction=False)
    thesis = plan_kinematic_problem(PAIR, START, GOAL, 1.0, options)
    for result in (corrected, thesis):
        assert result.status == "converged", result.message
        fine = _fine_final_state(result.omega, result.t)
        assert np.linalg.norm(PAIR.coordinate_error(fine, GOAL)) <= 0.01
    assert not any("correction_steps" in it for it in thesis.iterations)
    last = corrected.iterations[-1]
    assert "shooting correction" in corrected.message
    assert last["correction_steps"] >= 1
    assert last["fine_error_before_correction"] > 0.01 >= last["fine_final_error"]
    line = format_progress(last)
    assert "no improvement" not in line
    assert (f"shooting correction: fine error {last['fine_error_before_correction']:.3g} -> "
            f"{last['fine_final_error']:.3g}") in line  # fmt: skip
    assert len(corrected.iterations) < len(thesis.iterations)
    assert corrected.cost == pytest.approx(thesis.cost, rel=0.05)
    # The returned knots are the corrected controls' fine trajectory.
    assert corrected.q == pytest.approx(resimulate(PAIR, START, corrected.t, corrected.omega)[0],
                                        abs=1e-7)  # fmt: skip


def test_a_non_boolean_switch_is_an_invalid_problem():
    result = plan_kinematic_problem(PAIR, START, GOAL, 1.0, PlannerOptions(shooting_correction=1))
    assert result.status == "invalid_problem"
    assert "planner.shooting_correction: must be true or false" in result.message


def _corrected_record(before, after, converged, note=""):
    return {
        "iteration": 2, "segments": 50, "solver_status": "kSolutionFound", "solve_time_s": 0.1,
        "fine_final_error": after if converged else before,
        "fine_error_before_correction": before, "fine_error_after_correction": after,
        "correction_converged": converged, "correction_steps": 2, "correction_time_s": 0.05,
        "correction_note": note,
    }  # fmt: skip


def test_progress_line_says_when_the_correction_did_not_improve():
    line = format_progress(
        _corrected_record(0.02, 0.02, False, "no step length reduced the goal error")
    )
    assert line.startswith("iDC iteration 2: N =   50, solver kSolutionFound, fine error 0.02")
    assert line.endswith(
        "; shooting correction: no improvement (fine error 0.02 -> 0.02 in 2 step(s), 0.05 s: "
        "no step length reduced the goal error)"
    )
    worse = format_progress(_corrected_record(0.02, 0.03, False))
    assert "shooting correction: no improvement (fine error 0.02 -> 0.03" in worse
    better = format_progress(_corrected_record(0.02, 0.015, False, "8 steps reached"))
    assert "no improvement" not in better
    assert better.endswith(
        "shooting correction: fine error 0.02 -> 0.015 in 2 step(s), 0.05 s (goal tolerance "
        "not met: 8 steps reached; kept the collocation's controls)"
    )
    met = format_progress(_corrected_record(0.02, 0.004, True))
    assert met.endswith("shooting correction: fine error 0.02 -> 0.004 in 2 step(s), 0.05 s")
