"""Dynamic rolling model: Newton-Euler in maximal coordinates, analytic ball-on-plate solutions."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from scipy.integrate import solve_ivp

from rolling_drake.dynamics import InconsistentStateError, RollingDynamics
from rolling_drake.dynamics.lie import ad, adjoint, rpy_rotation
from rolling_drake.geometry import Ellipsoid, Plane, Sphere
from rolling_drake.geometry.surface import math_namespace
from rolling_drake.kinematics import RollingPair

PI = math.pi


def ball_on_plate(friction_model="rolling", tilt=0.0):
    pair = RollingPair(object=Sphere(2.0), hand=Plane())
    model = RollingDynamics(pair, 1.0, [1.6] * 3, friction_model=friction_model)
    wz = -7.0 if friction_model == "rolling" else 0.0
    s0 = model.initial_state(
        [tilt, 0, 0], [0, 0, 0], [PI / 2, 0, 0, 0, 0], [0, 0, 7, 0, 0, 0], [1, 0, wz]
    )
    return model, s0


def ellipsoid_on_ellipsoid(friction_model):
    pair = RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5))
    J = np.diag([1.0 / 5 * (1 + 1.5**2), 1.0 / 5 * (1 + 1.5**2), 1.0 / 5 * 2])
    # An off-diagonal (still PD) inertia exercises the general Newton-Euler terms.
    J[0, 1] = J[1, 0] = 0.05
    return RollingDynamics(pair, 1.3, J, friction_model=friction_model, gravity=(0.3, -1.0, -9.81))


def _vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


@pytest.mark.parametrize("friction_model", ["rolling", "pure_rolling"])
def test_newton_euler_in_maximal_coordinates_on_general_states(friction_model):
    """On random states with a moving, accelerating hand: (1) the model's object twist is the one of
    the pose T_SO(s) differentiated along s'; (2) the object's material contact point moves with
    the hand's; (3) G V_o' - ad_{V_o}^T G V_o = gravity + contact wrench, with V_o' the exact time
    derivative of the twist along s' (AutoDiffXd), which does not use K4 at all."""
    model = ellipsoid_on_ellipsoid(friction_model)
    rng = np.random.default_rng(7)
    for _ in range(4):
        omega = rng.normal(size=3)
        if friction_model == "pure_rolling":
            omega[2] = 0.0
        s = model.initial_state(
            rng.normal(scale=0.5, size=3),
            rng.normal(size=3),
            [
                rng.uniform(0.6, 2.5),
                rng.uniform(-3, 3),
                rng.uniform(0.6, 2.5),
                rng.uniform(-3, 3),
                rng.uniform(-3, 3),
            ],
            rng.normal(size=6),
            omega,
        )
        u = rng.normal(size=6)
        sdot = model.state_derivative(s, u)
        wrench = model.contact_wrench(s, u)
        s_ad = [AutoDiffXd(s[i], [sdot[i]]) for i in range(22)]
        R_ad, p_ad = model.object_pose_arrays(s_ad)
        R = np.vectorize(lambda e: e.value())(R_ad)
        Rd = np.vectorize(lambda e: e.derivatives()[0])(R_ad)
        pd = np.vectorize(lambda e: e.derivatives()[0])(p_ad)
        V_pose = np.concatenate([_vee(R.T @ Rd), R.T @ pd])
        V_model = model.object_twist(s)
        np.testing.assert_allclose(V_model, V_pose, atol=1e-10)
        # (2) no slip: the material points of o and h at the contact have equal velocities.
        p_c = model.contact_point_space(s)
        R_sh = rpy_rotation(*s[:3], math_namespace(*s[:3]))
        w_h_s = R_sh @ s[11:14]
        v_hand = R_sh @ s[14:17] + np.cross(w_h_s, p_c - s[3:6])
        _, p_so = model.object_pose_arrays(s)
        v_obj = pd + np.cross(R @ V_pose[:3], p_c - np.asarray(p_so, float))
        np.testing.assert_allclose(v_obj, v_hand, atol=1e-10)
        # (3) Newton-Euler with V_o' = d/dt V_o(s(t)).
        V_ad = model.object_twist(s_ad)
        Vdot = np.array([e.derivatives()[0] for e in V_ad])
        G = model.spatial_inertia
        R_hc = model.pair.contact_frames(s[6:11])[0][1]
        R_HO, p_HO = model.pair.object_pose_arrays(s[6:11])
        p_oc = R_HO.T @ (model.pair.contact_point_hand(s[6:11]) - p_HO)
        R_oc = R_HO.T @ R_hc
        Ad_co = adjoint(R_oc.T, -(R_oc.T @ p_oc))
        F_g = np.concatenate([np.zeros(3), model.mass * R.T @ model.gravity])
        lhs = G @ Vdot - ad(V_model).T @ G @ V_model
        np.testing.assert_allclose(lhs, F_g + Ad_co.T @ wrench, atol=1e-9)
        assert wrench[0] == 0.0 and wrench[1] == 0.0
        if friction_model == "rolling":
            assert wrench[2] == 0.0
        # The rolling constraints are preserved to first order: d/dt residual = 0.
        q_ad = s_ad[6:11]
        qd_ad = [AutoDiffXd(s[17 + i], [sdot[17 + i]]) for i in range(5)]
        res = model.pair.rolling_constraint_residual(q_ad, qd_ad)
        np.testing.assert_allclose([e.derivatives()[0] for e in res], 0.0, atol=1e-9)
        if friction_model == "pure_rolling":
            spin = model.pair.spin_rate(q_ad, qd_ad)
            assert abs(spin.derivatives()[0]) < 1e-9


def test_ball_on_horizontal_plate_wrench_is_mg_and_centripetal():
    model, s0 = ball_on_plate()
    np.testing.assert_allclose(s0[17:], [0, 1, 0, -2, 7], atol=1e-14)  # CONVENTIONS erratum 8
    w = model.contact_wrench(s0, np.zeros(6))
    np.testing.assert_allclose(w, [0, 0, 0, 4.0, 0, 9.81], atol=1e-12)
    m = model.friction_margins(s0, np.zeros(6))
    assert m.normal_force == pytest.approx(9.81)
    assert m.friction_ratio == pytest.approx(4.0 / 9.81)


def _simulate(model, s0, duration, **kwargs):
    return solve_ivp(
        lambda t, s: model.state_derivative(s, np.zeros(6)),
        (0, duration),
        s0,
        method="DOP853",
        rtol=1e-11,
        atol=1e-11,
        dense_output=True,
        **kwargs,
    )


def test_ball_on_horizontal_rotating_plate_orbits_analytic_circle():
    model, s0 = ball_on_plate()
    sol = _simulate(model, s0, PI)
    for t in np.linspace(0, PI, 9):
        p = model.contact_point_space(sol.sol(t))
        # Circle of radius 1 about (1, 0) at omega_c = 2/7 * 7 = 2 rad/s, starting at the origin
        # moving in -y: p(t) = (1 - cos 2t, -sin 2t).
        np.testing.assert_allclose(p[:2], [1 - math.cos(2 * t), -math.sin(2 * t)], atol=1e-7)
    w = model.contact_wrench(sol.sol(2.0), np.zeros(6))
    assert w[5] == pytest.approx(9.81, abs=1e-8)
    assert math.hypot(w[3], w[4]) == pytest.approx(4.0, abs=1e-8)


def test_ball_on_tilted_rotating_plate_drifts_at_analytic_rate():
    """Eq 5.16: drift 5/2 (g / omega) sin(theta) along +x; orbit period pi s."""
    model, s0 = ball_on_plate(tilt=0.1)
    sol = _simulate(model, s0, 4 * PI)
    # Over whole periods the loop closes: the net displacement is the drift alone.
    p0 = model.contact_point_space(sol.sol(PI))
    p1 = model.contact_point_space(sol.sol(3 * PI))
    drift = (p1 - p0) / (2 * PI)
    expected = 2.5 * 9.81 / 7.0 * math.sin(0.1)
    assert drift[0] == pytest.approx(expected, rel=2e-3)
    assert abs(drift[1]) < 1e-2 * expected


@pytest.mark.parametrize("friction_model", ["rolling", "pure_rolling"])
def test_ellipsoid_in_dish_conserves_energy_and_constraints(friction_model):
    pair = RollingPair(
        object=Ellipsoid(1, 1, 1.5),
        hand=Ellipsoid(4, 4, 8, inward=True, rotation_rpy=(0, PI / 2, 0)),
    )
    J = 1.0 / 5 * np.diag([1 + 1.5**2, 1 + 1.5**2, 2.0])
    model = RollingDynamics(pair, 1.0, J, friction_model=friction_model)
    omega = (-2.0, 1.0, 0.0)
    s0 = model.initial_state([0, 0, 0], [0, 0, 0], [PI / 2, 0, PI / 2, 0, 0], [0] * 6, omega)
    sol = _simulate(model, s0, 3.0)
    e0 = model.energy(s0)
    for t in np.linspace(0, 3.0, 7):
        s = sol.sol(t)
        assert model.energy(s) == pytest.approx(e0, abs=1e-7 * abs(e0) + 1e-8)
        np.testing.assert_allclose(model.constraint_residuals(s), 0.0, atol=1e-7)
    assert model.contact_wrench(sol.sol(3.0), np.zeros(6))[5] > 0  # still pressed into the dish


def test_control_affine_split_is_exact():
    model = ellipsoid_on_ellipsoid("rolling")
    s = model.initial_state(
        [0.1, 0.2, 0.3],
        [0, 0, 0],
        [1.2, 0.3, 1.4, -0.5, 0.4],
        [0.1, -0.2, 0.3, 0.0, 0.1, 0.2],
        [0.5, -0.3, 0.2],
    )
    f0, B = model.control_affine(s)
    u = np.array([0.3, -1.0, 2.0, 0.5, 0.1, -0.7])
    np.testing.assert_allclose(f0 + B @ u, model.state_derivative(s, u), atol=1e-10)
    np.testing.assert_allclose(B[11:17], np.eye(6), atol=1e-12)


def test_autodiff_through_the_solve_matches_finite_differences():
    model = ellipsoid_on_ellipsoid("pure_rolling")
    s = model.initial_state(
        [0.1, 0.2, 0.3],
        [0, 0, 0],
        [1.2, 0.3, 1.4, -0.5, 0.4],
        [0.1, -0.2, 0.3, 0.0, 0.1, 0.2],
        [0.5, -0.3, 0.0],
    )
    u = np.array([0.3, -1.0, 2.0, 0.5, 0.1, -0.7])
    x = np.concatenate([s, u])
    x_ad = [AutoDiffXd(x[i], np.eye(28)[i]) for i in range(28)]
    J = np.array([e.derivatives() for e in model.state_derivative(x_ad[:22], x_ad[22:])])
    h = 1e-6
    J_fd = np.column_stack(
        [
            (
                model.state_derivative((x + h * e)[:22], (x + h * e)[22:])
                - model.state_derivative((x - h * e)[:22], (x - h * e)[22:])
            )
            / (2 * h)
            for e in np.eye(28)
        ]
    )
    np.testing.assert_allclose(J, J_fd, atol=2e-6, rtol=1e-6)


def test_bad_parameters_and_inconsistent_states_are_rejected():
    pair = RollingPair(object=Sphere(1.0), hand=Plane())
    with pytest.raises(ValueError, match="mass"):
        RollingDynamics(pair, -1.0, [1, 1, 1])
    with pytest.raises(ValueError, match="positive definite"):
        RollingDynamics(pair, 1.0, [1, -1, 1])
    with pytest.raises(ValueError, match="friction_model"):
        RollingDynamics(pair, 1.0, [1, 1, 1], friction_model="sliding")
    model = RollingDynamics(pair, 1.0, [0.4] * 3, friction_model="pure_rolling")
    with pytest.raises(InconsistentStateError, match="w_z"):
        model.initial_state([0] * 3, [0] * 3, [PI / 2, 0, 0, 0, 0], [0] * 6, [1, 0, 2])
    s = model.initial_state([0] * 3, [0] * 3, [PI / 2, 0, 0, 0, 0], [0] * 6, [1, 0, 0])
    s[18] += 0.1  # v_o' no longer matches the hand's contact velocity
    with pytest.raises(InconsistentStateError, match="Eq 5.32"):
        model.check_consistent(s)


def test_K4_is_the_printed_eq_5_46_plus_the_two_missing_terms():
    """CONVENTIONS erratum 7: K4 = K4_printed + [0; R_oh (w_h x v_h)] - [0; w_o x v_o]."""
    model = ellipsoid_on_ellipsoid("rolling")
    rng = np.random.default_rng(11)
    s = model.initial_state(
        rng.normal(scale=0.4, size=3),
        rng.normal(size=3),
        [1.2, 0.3, 1.4, -0.5, 0.4],
        rng.normal(size=6),
        rng.normal(size=3),
    )
    q = s[6:11]
    R_ho, p_ho = model.pair.object_pose_arrays(q)
    R_oh, p_oh = R_ho.T, -R_ho.T @ p_ho
    (p_hc, R_hc), (p_oc, _) = model.pair.contact_frames(q)
    R_oc = R_oh @ R_hc
    p_oc_o = R_oh @ (p_hc - p_ho)
    np.testing.assert_allclose(p_oc_o, p_oc, atol=1e-12)
    w_h, v_h = s[11:14], s[14:17]
    omega = model.pair.omega_from_qdot(q, s[17:22])
    V_o = model.object_twist(s)
    w_o, v_o = V_o[:3], V_o[3:]
    Ad_oh = adjoint(R_oh, p_oh)
    Ad_oc = adjoint(R_oc, p_oc_o)
    printed = (
        Ad_oh @ np.concatenate([np.zeros(3), np.cross(w_h, np.cross(w_h, p_hc))])
        - Ad_oc @ np.concatenate([np.cross(omega, R_oc.T @ w_o), np.zeros(3)])
        - np.concatenate([np.zeros(3), np.cross(w_o, np.cross(w_o, p_oc_o))])
    )
    corrected = (
        printed
        + np.concatenate([np.zeros(3), R_oh @ np.cross(w_h, v_h)])
        - np.concatenate([np.zeros(3), np.cross(w_o, v_o)])
    )
    np.testing.assert_allclose(model.K4(s), corrected, atol=1e-10)
    assert np.linalg.norm(model.K4(s) - printed) > 1e-2  # the printed form is wrong here
