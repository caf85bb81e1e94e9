"""Tests of the planar station's damping and flip-up designs on the ideal-hand native model
(rolling_drake.control.planar_designs): closed loop meets RD-6's success criteria, open loop
does not."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rolling_drake.control.planar_designs import (
    MINIMAL_STATE_INDICES,
    PlanarDesignError,
    PlanarPlanningModel,
    constraint_embedding,
    design_damping,
    design_flip_up,
    equilibrium_lqr,
    flip_up_options,
    flip_up_states,
    linearization,
    minimal_linearization,
    rest_state_at_angle,
    world_angle,
)
from rolling_drake.errors import ScenarioError
from rolling_drake.scenarios import LoadScenario
from rolling_drake.scenarios.builders import make_planar_model

REST_ANGLE = math.pi / 2
POKE_TIME, POKE_IMPULSE = 2.5, 0.5 * 0.010  # 0.5 N for 10 ms [N s]


@pytest.fixture(scope="module")
def scenario():
    return LoadScenario("planar_station")


@pytest.fixture(scope="module")
def model(scenario):
    return make_planar_model(scenario)


@pytest.fixture(scope="module")
def damping(scenario):
    return design_damping(scenario)


def simulate(model, command, t0, t1, x0):
    """The ideal-hand closed loop x' = f(x, command(t, x)) (DOP853, tight tolerances)."""
    sol = solve_ivp(
        lambda t, x: model.state_derivative(x, command(t, x)),
        (t0, t1),
        x0,
        method="DOP853",
        rtol=1e-9,
        atol=1e-11,
        max_step=0.005,
    )
    assert sol.status == 0, sol.message
    return sol.t, sol.y.T


def poke(model, x, impulse):
    """The state after a horizontal impulse (along x_s) at the object's top (the point opposite
    the contact): with the hand ideal (unmoved) and the contact rolling, the angular impulse
    about the contact changes phi' by (p x J)_y / (I + m |d|^2), p the top relative to the
    contact in {h} (a 10 ms push of 0.5 N, taken as impulsive: 10 ms << the 0.6 s period)."""
    x = np.array(x, dtype=float)
    t = model.curve.terms(x[3], math)
    dx, dz = t.offset_x, t.offset_z
    px, pz = 2 * dx, 2 * dz
    jx, jz = math.cos(x[0]) * impulse, math.sin(x[0]) * impulse  # R_y(beta)^T (J, 0)
    dphi = (pz * jx - px * jz) / (model.inertia + model.mass * (dx * dx + dz * dz))
    x[8] += dphi / t.turn
    x[9] = t.speed * x[8]
    return x


def damping_trial(model, command):
    x0 = rest_state_at_angle(model, REST_ANGLE + 0.3)
    t1, x1 = simulate(model, command, 0.0, POKE_TIME, x0)
    t2, x2 = simulate(model, command, POKE_TIME, 5.0, poke(model, x1[-1], POKE_IMPULSE))
    T, X = np.concatenate([t1, t2]), np.concatenate([x1, x2])
    U = np.array([command(t, x) for t, x in zip(T, X, strict=True)])
    W = np.array([model.contact_wrench(x, u) for x, u in zip(X, U, strict=True)])
    ratio = np.array([model.friction_ratio(x, u) for x, u in zip(X, U, strict=True)])
    theta = np.array([world_angle(model, x) for x in X]) - REST_ANGLE

    def amplitude(t):  # RD-6: the peak |theta - rest| over the preceding 0.5 s
        return float(np.max(np.abs(theta[(T > t - 0.5) & (T <= t)])))

    return dict(T=T, X=X, W=W, ratio=ratio, amplitude=amplitude)


def test_damping_linearization_is_minimal(model):
    # Against central differences of the model.
    x = np.array([0.1, 0.0, 0.0, 1.4, 0.01, 0.2, 0.1, -0.1, 0.5, 0.0])
    x[9] = model.curve.terms(x[3], math).speed * x[8]
    A, B = linearization(model, x, [0.3, -0.2, 0.1])
    h = 1e-6
    for j in range(10):
        e = np.zeros(10)
        e[j] = h
        fd = (model.state_derivative(x + e, [0.3, -0.2, 0.1])
              - model.state_derivative(x - e, [0.3, -0.2, 0.1])) / (2 * h)  # fmt: skip
        np.testing.assert_allclose(A[:, j], fd, rtol=1e-6, atol=1e-6)
    # The 10-state rest linearization is not controllable (the constraint direction), the
    # 8-state minimal one is.
    rest = np.array([0, 0, 0, math.pi / 2, 0, 0, 0, 0, 0, 0], float)
    A, B = linearization(model, rest, np.zeros(3))
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(10)])
    assert np.linalg.matrix_rank(ctrb, tol=1e-8 * np.linalg.norm(ctrb)) < 10
    Az, Bz = minimal_linearization(model, rest, np.zeros(3))
    ctrb = np.hstack([np.linalg.matrix_power(Az, k) @ Bz for k in range(8)])
    assert np.linalg.matrix_rank(ctrb, tol=1e-8 * np.linalg.norm(ctrb)) == 8
    # The embedding keeps the rolling constraint to first order.
    E = constraint_embedding(model, x)
    for j in range(8):
        r = [model.rolling_constraint_residual(x + s * 1e-6 * E[:, j]) for s in (1, -1)]
        assert abs(r[0] - r[1]) < 1e-12


def test_damping_lqr_rest_mode_and_gain(model, damping):
    # The rest state rocks at w^2 = m g (rho - a) / (I + m a^2), rho = c^2 / a the radius of
    # curvature at the minor axis's end, a the centre's height (lossless: eigenvalues +-i w).
    a, c = model.curve.a, model.curve.c
    g = -model.gravity[2]
    w = math.sqrt(model.mass * g * (c * c / a - a) / (model.inertia + model.mass * a * a))
    lqr = equilibrium_lqr(model, np.array(damping.x_final), np.zeros(3), [1.0] * 8, [1.0] * 3)
    ol = lqr["open_loop_eigenvalues"]
    assert np.max(np.abs(ol.real)) < 1e-9
    assert np.max(np.abs(ol.imag)) == pytest.approx(w, rel=1e-9)
    cl = np.array([complex(*v) for v in damping.info["closed_loop_eigenvalues"]])
    assert np.all(cl.real < -1.0)
    K = damping.gain_final
    assert K.shape == (3, 10)
    assert np.all(K[:, [4, 9]] == 0.0)
    assert np.all(np.isfinite(K)) and damping.info["gain_max"] > 0
    assert sorted(set(range(10)) - set(MINIMAL_STATE_INDICES)) == [4, 9]


def test_damping_closed_loop_meets_rd6(model, damping):
    trial = damping_trial(model, damping.command)
    assert trial["amplitude"](2.0) < 0.03
    assert trial["amplitude"](POKE_TIME) < 0.03
    assert trial["amplitude"](4.5) < 0.03
    # The poke did disturb it (the test can fail): the peak after it is well above 0.03.
    T, X = trial["T"], trial["X"]
    theta = np.array([world_angle(model, x) for x in X]) - REST_ANGLE
    assert np.max(np.abs(theta[T > POKE_TIME])) > 0.1
    assert np.min(trial["W"][:, 2]) > 0.0  # contact never lost
    assert np.max(trial["ratio"]) < 1.0  # static friction holds
    assert np.max(np.abs(X[:, 4])) < 0.1875  # the contact stays on the plate
    assert np.max(np.hypot(X[:, 1], X[:, 2])) < 0.05  # the hand stays a few cm from home
    assert np.max(np.abs(X[:, 0])) < 0.3


def test_damping_open_loop_keeps_rocking(model):
    trial = damping_trial(model, lambda t, x: np.zeros(3))
    # Lossless: the 0.3 rad rocking keeps its amplitude; the poke adds to it.
    assert trial["amplitude"](2.0) == pytest.approx(0.3, abs=0.005)
    assert trial["amplitude"](4.5) > 0.25
    assert np.min(trial["W"][:, 2]) > 0.0
    e0 = model.energy(trial["X"][0])
    before = trial["T"] < POKE_TIME
    assert np.max(np.abs([model.energy(x) - e0 for x in trial["X"][before]])) < 1e-9


def test_damping_bad_weights(scenario):
    with pytest.raises(PlanarDesignError, match="Q"):
        design_damping(scenario, Q=[1.0, 2.0])
    with pytest.raises(PlanarDesignError, match="R"):
        design_damping(scenario, R=[1.0, 0.0, 1.0])


# ---- flip-up -------------------------------------------------------------------------------------
UPRIGHT = math.pi
BALANCE_WINDOW = 5.0  # [s] after the plan ends


def test_planning_model_jacobians_are_exact(model):
    planning = PlanarPlanningModel(model, 0.1875, (0, 2))
    rng = np.random.default_rng(1)
    X = rng.normal(scale=0.3, size=(7, 10))
    X[:, 3] += 2.0
    U = rng.normal(size=(7, 2))
    F, W, dF, dW = planning.evaluate(X, U, jacobians=True)
    for k in range(len(X)):
        u3 = np.array([U[k, 0], 0.0, U[k, 1]])
        np.testing.assert_allclose(F[k], model.state_derivative(X[k], u3), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(W[k], model.contact_wrench_spatial(X[k], u3), atol=1e-14)
        A, B = linearization(model, X[k], u3)
        np.testing.assert_allclose(dF[k], np.hstack([A, B[:, [0, 2]]]), rtol=1e-10, atol=1e-10)
        h = 1e-6
        for j in range(12):
            e = np.zeros(12)
            e[j] = h
            xp, xm = X[k] + e[:10], X[k] - e[:10]
            up, um = U[k] + e[10:], U[k] - e[10:]
            fd = planning.evaluate(xp[None], up[None])[1] - planning.evaluate(xm[None], um[None])[1]
            np.testing.assert_allclose(dW[k, :, j], fd[0] / (2 * h), rtol=1e-5, atol=1e-7)
    with pytest.raises(PlanarDesignError, match="controls"):
        PlanarPlanningModel(model, 0.1875, (0, 3))


def test_flip_up_states_and_balance_lqr(model):
    x_start, x_goal = flip_up_states(model)
    a, c = model.curve.a, model.curve.c
    # u_h = -(circumference) / 4 (Ramanujan's approximation, exact to ~1e-8 here), at rest.
    ramanujan = math.pi * (3 * (a + c) - math.sqrt((3 * a + c) * (a + 3 * c)))
    assert x_start[4] == pytest.approx(-ramanujan / 4, rel=1e-6)
    assert x_start[3] == pytest.approx(math.pi / 2) and np.all(
        x_start[[0, 1, 2, 5, 6, 7, 8, 9]] == 0
    )
    # Rolling the quarter turn ends at the plate centre: the arc-length constraint holds.
    assert model.arc_length_residual(x_goal, x_start) == pytest.approx(0.0, abs=1e-12)
    assert world_angle(model, x_goal) == pytest.approx(UPRIGHT)
    # Upright on the major axis's end is unstable: lambda^2 = m g (c - rho) / (I + m c^2), rho =
    # a^2 / c the radius of curvature there, c the centre's height; the LQR stabilizes it.
    g = -model.gravity[2]
    lam = math.sqrt(model.mass * g * (c - a * a / c) / (model.inertia + model.mass * c * c))
    lqr = equilibrium_lqr(model, x_goal, np.zeros(3), [1.0] * 8, [1.0] * 3)
    ol = lqr["open_loop_eigenvalues"]
    assert np.max(ol.real) == pytest.approx(lam, rel=1e-9)
    assert np.max(lqr["closed_loop_eigenvalues"].real) < -0.1


def test_flip_up_unconverged_plan_raises(scenario):
    options = flip_up_options()
    options.segments, options.max_iterations, options.goal_tolerance = 10, 1, 1e-9
    with pytest.raises(PlanarDesignError, match="flip-up plan: tolerance_not_met"):
        design_flip_up(scenario, options=options)


@pytest.fixture(scope="module")
def flip_up(scenario):
    return design_flip_up(scenario)


def flip_up_trial(model, design, x0, closed):
    t_end = design.end_time
    if closed:
        command = design.command
    else:  # the planned inputs only, then zero

        def command(t, x):
            return design.open_loop_command(t) if t <= t_end else np.zeros(3)

    sol = solve_ivp(
        lambda t, x: model.state_derivative(x, command(t, x)),
        (0.0, t_end + BALANCE_WINDOW),
        x0,
        method="DOP853",
        rtol=1e-8,
        atol=1e-10,
        max_step=0.01,
    )
    assert sol.status == 0, sol.message
    T, X = sol.t, sol.y.T
    U = np.array([command(t, x) for t, x in zip(T, X, strict=True)])
    W = np.array([model.contact_wrench(x, u) for x, u in zip(X, U, strict=True)])
    ratio = np.array([model.friction_ratio(x, u) for x, u in zip(X, U, strict=True)])
    tilt = np.array([world_angle(model, x) for x in X]) - UPRIGHT
    return dict(
        upright=bool(np.max(np.abs(tilt[T >= t_end])) <= 0.05),
        final_tilt=abs(tilt[-1]),
        min_fz=float(np.min(W[:, 2])),
        max_ratio=float(np.max(ratio)),
        max_u_h=float(np.max(np.abs(X[:, 4]))),
    )


@pytest.mark.slow
def test_flip_up_plan_converges(flip_up):
    info = flip_up.info
    assert info["plan_status"] == "converged"
    assert info["plan_final_error"] <= flip_up_options().goal_tolerance
    assert info["planned_inputs"] == ["alpha_y"]
    assert info["plan_min_normal_force"] > 0 and info["plan_max_friction_ratio"] < 1
    # The nominal is the plan re-simulated: it starts at the start and ends near the goal.
    assert np.max(np.abs(flip_up.x_nominal[-1] - flip_up.x_final)) < 0.02
    assert flip_up.gains.shape == (len(flip_up.t), 3, 10)
    assert np.all(flip_up.gains[:, :, [4, 9]] == 0.0)
    # The TVLQR ends in the balancing LQR's cost-to-go: its last gain is the LQR's (up to the
    # linearization's change between the nominal's end, 0.01 from the goal, and the goal).
    scale = np.max(np.abs(flip_up.gain_final))
    np.testing.assert_allclose(flip_up.gains[-1], flip_up.gain_final, atol=1e-3 * scale)
    assert max(v[0] for v in info["open_loop_eigenvalues"]) > 6.0
    assert max(v[0] for v in info["closed_loop_eigenvalues"]) < 0.0


@pytest.mark.slow
def test_flip_up_closed_loop_balances_open_loop_falls(model, flip_up):
    x_nominal, _ = flip_up_states(model)
    closed, open_ = [], []
    for seed in range(20):
        x0 = x_nominal.copy()
        x0[3] += np.random.default_rng(seed).uniform(-0.02, 0.02)
        c = flip_up_trial(model, flip_up, x0, closed=True)
        assert c["upright"] and c["final_tilt"] < 0.01, (seed, c)
        assert c["min_fz"] > 0 and c["max_ratio"] < 1 and c["max_u_h"] < 0.1875, (seed, c)
        closed.append(c["upright"])
        open_.append(flip_up_trial(model, flip_up, x0, closed=False)["upright"])
    assert sum(closed) == 20
    assert sum(open_) <= 2  # <= 10 % (RD-6's target; the thesis: open loop always overshot)


def test_flip_up_bad_input_is_refused_before_planning(scenario):
    with pytest.raises(PlanarDesignError, match="duration"):
        design_flip_up(scenario, duration=-1.0)
    with pytest.raises(PlanarDesignError, match="R_final"):
        design_flip_up(scenario, R_final=[1.0, 0.0, 1.0])
    with pytest.raises(PlanarDesignError, match="controls"):
        design_flip_up(scenario, controls=(5,))
    with pytest.raises(ScenarioError, match="station"):
        design_flip_up(LoadScenario("sphere_on_plane"))
