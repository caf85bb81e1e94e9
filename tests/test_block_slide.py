"""The sliding regrasp (control.block_slide): its reduced dynamics against the model's KKT, the
admissible theta_m'' interval of the moment balance, the collocation's defect and domain at
every knot, the slip stopping, and the full model reproducing the plan."""

import dataclasses as dc
import math

import numpy as np
import pytest

from rolling_drake.control.block_slide import (
    admissible_thetaddot,
    domain_margins,
    plan_regrasp,
    plan_slide,
    slide_coordinates,
    slide_dynamics,
    slide_forces,
    slide_state,
    slide_tvlqr,
    stuck_forces,
)
from rolling_drake.hybrid.block import BlockError, BlockModel
from rolling_drake.planning.block_grasp import grasp_forces

MODEL = BlockModel()
PLANNER = BlockModel(
    dc.replace(MODEL.params, block=dc.replace(MODEL.params.block, mu=0.4, mu_ledge=0.4))
)
RNG = np.random.default_rng(7)


def _random_z(face, sign):
    return np.array([0.55, 0.5, RNG.uniform(-0.8, 0.8), RNG.uniform(-0.1, 0.05),
                     *RNG.normal(size=2), 3 * RNG.normal(),
                     -sign * RNG.uniform(0.01, 0.3)])  # fmt: skip


@pytest.mark.parametrize("face", range(4))
def test_slide_forces_and_slip_acceleration_equal_the_kkt(face):
    for state, sign in (("L", 1.0), ("R", -1.0)):
        for _ in range(15):
            z, u = _random_z(face, sign), RNG.normal(size=3) * [5, 5, 50]
            x = slide_state(MODEL, face, state, z)
            np.testing.assert_allclose(slide_coordinates(MODEL, face, x), z, atol=1e-12)
            sol = MODEL.solve(f"plate.face{face}.{state}", x, u)
            n_a, n_b, F_t, F_n, sdd = slide_forces(MODEL, face, sign, 0.5, z, u, math)
            assert n_a == pytest.approx(sol.normal(face), abs=1e-12)
            assert n_b == pytest.approx(sol.normal((face + 1) % 4), abs=1e-12)
            assert F_t == pytest.approx(sign * 0.5 * F_n)
            _, _, A_o, A_m, b = MODEL.corner_terms("plate", face, x)
            assert sdd == pytest.approx(A_o[0] @ sol.qdd_o + A_m[0] @ u + b[0], abs=1e-10)
            # Stuck with no slip rate, the forces are the dynamic grasp's.
            z0 = z.copy()
            z0[7] = 0.0
            hand = np.concatenate([z0[:3], z0[4:7]])
            np.testing.assert_allclose(stuck_forces(MODEL, face, z0, u, math),
                                       grasp_forces(MODEL, face, z0[3], hand, u, math),
                                       atol=1e-12)  # fmt: skip


def test_admissible_thetaddot_is_where_both_kkt_normal_forces_are_positive():
    inside = outside = 0
    for _ in range(400):
        sign = RNG.choice([1.0, -1.0])
        mu = RNG.uniform(0.3, 0.7)
        model = BlockModel(dc.replace(MODEL.params, block=dc.replace(MODEL.params.block, mu=mu)))
        z, u = _random_z(3, sign), RNG.normal(size=3) * [3, 3, 150]
        x = slide_state(model, 3, "L" if sign > 0 else "R", z)
        sol = model.solve(f"plate.face3.{'L' if sign > 0 else 'R'}", x, u)
        n_a, n_b = sol.normal(3), sol.normal(0)
        N = n_a + n_b
        if N <= 0:
            continue
        lo, hi = admissible_thetaddot(model, 3, sign, mu, N)
        ok = lo < u[2] < hi
        assert ok == (min(n_a, n_b) > 0)
        inside += ok
        outside += not ok
    assert inside > 50 and outside > 50
    # The numbers of the brief: with a level plate the block tips while sliding (mu h_c >= w_f/2
    # for mu >= 0.5 on face 3); turning the plate, mu = 0.6 has an interval of positive
    # theta_m'' under 100 rad/s^2 at the resting normal force, and the whole range 0.4..0.6 too.
    N = MODEL.mass * MODEL.g
    assert admissible_thetaddot(MODEL, 3, 1.0, 0.5, N)[0] == pytest.approx(0.0, abs=1e-9)
    lo6, hi6 = admissible_thetaddot(MODEL, 3, 1.0, 0.6, N)
    assert 0 < lo6 < 100 < hi6
    assert lo6 == pytest.approx(N * (0.6 * 0.03 - 0.015) / MODEL.inertia)
    assert admissible_thetaddot(MODEL, 3, 1.0, 0.4, N)[1] > lo6
    # The margin shrinks it by margin w_f / j at each end.
    lo, hi = admissible_thetaddot(MODEL, 3, 1.0, 0.6, N, margin=0.01)
    assert lo - lo6 == pytest.approx(0.01 * 0.03 / MODEL.inertia)


@pytest.fixture(scope="module")
def slide():
    x = MODEL.place("plate.face3.F", MODEL.params.home_hand_pose(), s=-0.06)
    return x, plan_regrasp(PLANNER, x, "plate.face3.L")


def test_planned_slide_keeps_its_domain_at_every_knot_and_stops(slide):
    x0, p = slide
    assert p.success and p.mode == "plate.face3.L"
    assert p.mu_range == pytest.approx((0.4, 0.6))
    h = p.times[1] - p.times[0]
    for k in range(len(p.times) - 1):
        f0 = slide_dynamics(PLANNER, 3, 1.0, 0.4, p.states[k], p.inputs[k], math)
        f1 = slide_dynamics(PLANNER, 3, 1.0, 0.4, p.states[k + 1], p.inputs[k + 1], math)
        np.testing.assert_allclose(p.states[k + 1] - p.states[k], 0.5 * h * (f0 + f1), atol=1e-7)
    margin = 0.025 * MODEL.mass * MODEL.g
    for mu in (0.4, 0.5, 0.6):  # sliding with any drawn friction, neither corner lifts
        for z, u in zip(p.states, p.inputs, strict=True):
            assert min(slide_forces(PLANNER, 3, 1.0, mu, z, u, math)[:2]) >= margin - 1e-7
    assert p.force_margin >= margin - 1e-7
    assert np.all(p.states[1:-1, 7] <= -2e-3 + 1e-9)  # slides left all along
    assert p.states[0, 7] == 0 and abs(p.states[-1, 7]) < 1e-9  # from rest, slip stopped
    assert p.states[-1, 3] - p.states[0, 3] == pytest.approx(-0.02)
    assert np.all(np.abs(p.inputs[:, :2]) <= 30 + 1e-6) and np.all(np.abs(p.inputs[:, 2]) <= 100)
    # It starts sliding at the cone's edge for mu 0.6, and it sticks at the end for mu 0.4.
    assert slide_forces(PLANNER, 3, 1.0, 0.6, p.states[0], p.inputs[0], math)[4] < 0
    assert PLANNER.fits("plate.face3.F", slide_state(PLANNER, 3, "F", p.states[-1]), p.inputs[-1])
    assert not PLANNER.fits("plate.face3.F", x0, p.inputs[0])
    assert MODEL.fits("plate.face3.L", x0, p.inputs[0])
    # The plate turns the friction's way: theta_m'' > 0 all along (its moment needs it at 0.6).
    assert np.all(p.inputs[:, 2] > 0)
    assert min(domain_margins(PLANNER, 3, 1.0, p.mu_range, p.states[-1], p.inputs[-1])) > 0


def _rk4(model, mode, x, u, h):
    f = lambda y: model.derivative(mode, y, u)  # noqa: E731
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_full_model_in_the_sliding_mode_reproduces_the_plan(slide):
    _, p = slide
    x = slide_state(PLANNER, 3, "L", p.states[0])
    sub = 10  # RK4 steps per knot interval, the plan's inputs linear between the knots
    err = np.zeros(8)
    for k in range(len(p.times) - 1):
        h = (p.times[k + 1] - p.times[k]) / sub
        for j in range(sub):
            u = p.inputs[k] + (j + 0.5) / sub * (p.inputs[k + 1] - p.inputs[k])
            x = _rk4(PLANNER, "plate.face3.L", x, u, h)
            # The block stays flat on the plate (both gaps zero).
            assert abs(PLANNER.gap("plate", 0, x)) < 1e-9 and abs(PLANNER.gap("plate", 3, x)) < 1e-9
        err = np.maximum(err, np.abs(slide_coordinates(PLANNER, 3, x) - p.states[k + 1]))
    # The trapezoid's O(h^2) against RK4 of the KKT: 0.1 mm in s, 0.5 mm/s in the slip rate.
    assert err[3] < 1e-4 and err[7] < 5e-4
    assert np.max(err[[0, 1, 2]]) < 1e-4


def test_slide_tvlqr_gains_are_finite_and_correct_a_slip_error(slide):
    _, p = slide
    K = slide_tvlqr(PLANNER, p)
    assert K.shape == (len(p.times), 3, 8) and np.all(np.isfinite(K))
    # The block behind the plan (s too large, sliding left): the hand accelerates along +t
    # (x_m'' > 0 with the plate nearly level) so it slides more.
    e = np.zeros(8)
    e[3] = 1e-3
    assert (-K[len(p.times) // 2] @ e)[0] > 0


def test_slide_bad_arguments_are_named():
    x = MODEL.place("plate.face3.F", MODEL.params.home_hand_pose(), s=-0.06)
    with pytest.raises(BlockError, match="sign"):
        plan_slide(PLANNER, x, face=3, sign=0.5)
    with pytest.raises(BlockError, match="distance"):
        plan_slide(PLANNER, x, face=3, sign=1.0, distance=-0.01)
    with pytest.raises(BlockError, match="mu_range"):
        plan_slide(PLANNER, x, face=3, sign=1.0, mu_range=(0.6, 0.4))
    with pytest.raises(BlockError, match="mode"):
        plan_regrasp(PLANNER, x, "plate.corner0.L")


@pytest.mark.parametrize("mu", [0.4, 0.5, 0.6])
def test_the_truth_with_any_drawn_mu_slides_then_sticks_without_tipping(slide, mu):
    from rolling_drake.experiments.block_to_ledge import hybrid_step

    x0, p = slide
    truth = BlockModel(
        dc.replace(MODEL.params, block=dc.replace(MODEL.params.block, mu=mu, mu_ledge=mu))
    )
    tm = truth.transition_map()
    x, mode, events, h = x0.copy(), "plate.face3.F", [], 0.004
    # The plan's inputs, then its last one held 0.02 s (at mu_lo the slip stops at the end).
    for t in np.arange(0.0, p.times[-1] + 0.02, h):
        u = np.array([np.interp(t + h / 2, p.times, p.inputs[:, i]) for i in range(3)])
        mode, x, ev = hybrid_step(truth, tm, mode, x, u, h)
        events += [e[2] for e in ev]
    # It slides left at once, the slip stops (into FF) and no corner ever lifts.
    assert events[0] == "plate.face3.L" and events[-1] == "plate.face3.F"
    assert set(events) == {"plate.face3.L", "plate.face3.F"} and mode == "plate.face3.F"
    slid = slide_coordinates(truth, 3, x)[3] - slide_coordinates(truth, 3, x0)[3]
    # More friction stops it sooner: 2 cm at the planner's mu, less above it.
    assert -0.0201 < slid < (-0.019 if mu == 0.4 else -0.012)
