"""Rolling kinematics: thesis values and an independent no-slip check that does not trust them.

The physical check rebuilds both bodies' poses from q alone (charts + the placement convention),
differentiates them exactly in time with AutoDiffXd, and verifies that the object's material point
at the contact has zero velocity relative to the hand and that the relative angular velocity is the
commanded omega_rel. At second order, q'' is integrated and no-slip must persist.
"""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from scipy.integrate import solve_ivp

from rolling_drake.errors import DegenerateContactError, OutOfChartError
from rolling_drake.geometry import Ellipsoid, Plane, Sphere, Torus
from rolling_drake.kinematics import RollingPair

PI = math.pi

PAIRS = {
    "sphere_sphere": (
        RollingPair(object=Sphere(1.0), hand=Sphere(3.0)),
        [1.2, 0.3, 1.4, -0.5, 0.4],
    ),
    "ellipsoids": (
        RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5)),
        [1.1, 0.2, 1.3, 0.4, -0.7],
    ),
    "sphere_plane": (RollingPair(object=Sphere(2.0), hand=Plane()), [1.0, 0.5, 0.3, -0.2, 0.9]),
    "ellipsoid_torus": (
        RollingPair(object=Ellipsoid(0.5, 0.5, 0.8), hand=Torus(3.0, 1.0)),
        [1.2, -0.4, 0.5, 0.8, 0.3],
    ),
    "sphere_in_dish": (
        RollingPair(
            object=Sphere(1.0), hand=Ellipsoid(4, 4, 8, inward=True, rotation_rpy=(0, PI / 2, 0))
        ),
        [1.3, 0.2, 1.5, 0.1, 0.4],
    ),
}


def _relative_twist(pair, q, qdot):
    """(omega in {c_h}, velocity of o's material contact point relative to h, in {h})."""
    q_ad = [AutoDiffXd(float(q[i]), [float(qdot[i])]) for i in range(5)]
    R, p = pair.object_pose_arrays(q_ad)
    Rv = np.vectorize(lambda e: e.value())(R)
    Rd = np.vectorize(lambda e: e.derivatives()[0])(R)
    pv = np.vectorize(lambda e: e.value())(p)
    pd = np.vectorize(lambda e: e.derivatives()[0])(p)
    S = Rd @ Rv.T
    omega_h = np.array([S[2, 1], S[0, 2], S[1, 0]])
    (p_c, R_hc), _ = pair.contact_frames([float(x) for x in q])
    v_contact = pd + np.cross(omega_h, p_c - pv)
    return R_hc.T @ omega_h, v_contact, S + S.T


@pytest.mark.parametrize("name", sorted(PAIRS))
@pytest.mark.parametrize("omega", [(0.7, -1.1, 0.0), (0.4, 0.9, 1.3)])
def test_first_order_rolls_without_slip(name, omega):
    pair, q = PAIRS[name]
    qdot = pair.first_order(q, omega)
    omega_c, v_contact, skew_error = _relative_twist(pair, q, qdot)
    np.testing.assert_allclose(v_contact, 0.0, atol=1e-12)
    np.testing.assert_allclose(omega_c, omega, atol=1e-12)
    np.testing.assert_allclose(skew_error, 0.0, atol=1e-12)
    np.testing.assert_allclose(pair.rolling_constraint_residual(q, qdot), 0.0, atol=1e-12)
    np.testing.assert_allclose(pair.omega_from_qdot(q, qdot), omega, atol=1e-12)


def test_eq_3_13_equator_roll_control_matrix():
    """Fig 3.3 (rho1 = 1, rho2 = 3, q0 on the equators): v_o' = 3/4 w_x, v_h' = -1/4 w_x."""
    pair = RollingPair(object=Sphere(1.0), hand=Sphere(3.0))
    F = pair.F([PI / 2, 0, PI / 2, 0, 0])
    expected = np.array([[0, 0.75], [0.75, 0], [0, 0.25], [-0.25, 0], [0, 0]])
    np.testing.assert_allclose(F, expected, atol=1e-15)


def test_eq_4_10_and_4_12_first_order():
    pair = RollingPair(object=Sphere(2.0), hand=Sphere(3.0))
    w, k1 = 2.5, 1.0 / 5.0
    np.testing.assert_allclose(
        pair.first_order([PI / 2, 0, PI / 2, 0, 0], [w, 0, 0]),
        [0, 3 * w * k1, 0, -2 * w * k1, 0],
        atol=1e-14,
    )
    np.testing.assert_allclose(
        pair.first_order([PI / 4, 0, PI / 2, 0, 0], [w, 0, 0]),
        [0, math.sqrt(2) * 3 * w * k1, 0, -2 * w * k1, 3 * w * k1],
        atol=1e-14,
    )


def test_eq_4_11_4_13_4_14_second_order():
    pair = RollingPair(object=Sphere(2.0), hand=Sphere(3.0))
    rho1, rho2, w = 2.0, 3.0, 2.5
    k2 = rho2**2 * w**2 / (rho1 + rho2) ** 2
    for variant in ("corrected", "sarkar1996"):
        np.testing.assert_allclose(
            pair.second_order([PI / 2, 0, PI / 2, 0, 0], [w, 0, 0], [0, 0, 0], variant=variant),
            0.0,
            atol=1e-13,
        )
    np.testing.assert_allclose(
        pair.second_order([PI / 4, 0, PI / 2, 0, 0], [w, 0, 0], [0, 0, 0]),
        [k2, 0, 0, 0, 0],
        atol=1e-13,
    )
    ratio = 2 * rho1 / (rho1 + rho2)
    np.testing.assert_allclose(
        pair.second_order([PI / 4, 0, PI / 2, 0, 0], [w, 0, 0], [0, 0, 0], variant="sarkar1996"),
        [(1 - ratio) * k2, 0, ratio * k2, 0, 0],
        atol=1e-13,
    )


def _integrate_second_order(pair, q0, omega0, alpha_of_t, duration, pure_rolling=False):
    """Integrates (q, q', omega in {h}) with q'' from second_order and omega' = R_hc alpha."""
    qd0 = pair.first_order(q0, omega0)
    (_, R_hc), _ = pair.contact_frames(q0)
    w_h0 = R_hc @ np.asarray(omega0, dtype=float)

    def rhs(t, x):
        q, qd = x[:5], x[5:10]
        alpha = np.array(alpha_of_t(t), dtype=float)
        if pure_rolling:
            omega = pair.omega_from_qdot(q, qd)
            alpha[2] = pair.pure_rolling_alpha_z(q, omega)
        qdd = pair.second_order_from_qdot(q, qd, alpha)
        (_, R), _ = pair.contact_frames(q)
        return np.concatenate([qd, qdd, R @ alpha])

    sol = solve_ivp(
        rhs, (0, duration), np.concatenate([q0, qd0, w_h0]), method="DOP853", rtol=1e-11, atol=1e-12
    )
    assert sol.success
    return sol.y[:, -1]


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_second_order_keeps_rolling_without_slip(name):
    pair, q0 = PAIRS[name]

    def alpha(t):
        return (0.8 * math.cos(2 * t), -0.5 + 0.3 * t, 0.6 * math.sin(3 * t))

    x = _integrate_second_order(pair, np.array(q0, float), (0.6, -0.4, 0.5), alpha, 0.6)
    q, qd, w_h = x[:5], x[5:10], x[10:]
    omega_c, v_contact, _ = _relative_twist(pair, q, qd)
    (_, R_hc), _ = pair.contact_frames(q)
    np.testing.assert_allclose(v_contact, 0.0, atol=1e-8)
    np.testing.assert_allclose(omega_c, R_hc.T @ w_h, atol=1e-8)


def test_pure_rolling_alpha_z_keeps_spin_zero_on_ellipsoids():
    """Eq 5.45: alpha_z = 0 is wrong for ellipsoid pairs; the helper keeps w_z = 0."""
    pair, q0 = PAIRS["ellipsoids"]

    def alpha(t):
        return (0.5, -0.3 * t, 0.0)

    x = _integrate_second_order(
        pair, np.array(q0, float), (0.6, -0.4, 0.0), alpha, 0.8, pure_rolling=True
    )
    assert abs(pair.spin_rate(x[:5], x[5:10])) < 1e-8
    x0 = _integrate_second_order(pair, np.array(q0, float), (0.6, -0.4, 0.0), alpha, 0.8)
    assert abs(pair.spin_rate(x0[:5], x0[5:10])) > 1e-3  # alpha_z = 0 lets it spin


def test_fig_3_3_equator_roll_rates():
    """Constant Omega = (4 pi/3, 0) on the equators: v_o, v_h change at constant rates."""
    pair = RollingPair(object=Sphere(1.0), hand=Sphere(3.0))
    w = 4 * PI / 3
    sol = solve_ivp(
        lambda t, q: pair.first_order(q, (w, 0.0)),
        (0, 1),
        [PI / 2, 0, PI / 2, 0, 0],
        rtol=1e-11,
        atol=1e-12,
        dense_output=True,
    )
    for t in (0.25, 0.5, 1.0):
        q = sol.sol(t)
        np.testing.assert_allclose(q, [PI / 2, PI * t, PI / 2, -PI / 3 * t, 0.0], atol=1e-9)


def test_batch_agrees_with_scalar_to_round_off():
    pair, _ = PAIRS["ellipsoids"]
    rng = np.random.default_rng(0)
    Q = np.column_stack(
        [
            rng.uniform(0.5, 2.6, 50),
            rng.uniform(-3, 3, 50),
            rng.uniform(0.5, 2.6, 50),
            rng.uniform(-3, 3, 50),
            rng.uniform(-3, 3, 50),
        ]
    )
    W, A = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    qd = pair.first_order_batch(Q, W)
    qdd = pair.second_order_batch(Q, W, A)
    for i in range(50):
        np.testing.assert_allclose(qd[i], pair.first_order(Q[i], W[i]), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(
            qdd[i], pair.second_order(Q[i], W[i], A[i]), rtol=1e-12, atol=1e-12
        )


def test_autodiff_derivative_of_first_order_matches_finite_differences():
    pair, q = PAIRS["ellipsoid_torus"]
    omega = (0.3, 0.7, 0.2)
    q_ad = [AutoDiffXd(q[i], np.eye(5)[i]) for i in range(5)]
    J = np.array([e.derivatives() for e in pair.first_order(q_ad, omega)])
    h = 1e-6
    J_fd = np.column_stack(
        [
            (
                pair.first_order(np.add(q, h * e), omega)
                - pair.first_order(np.subtract(q, h * e), omega)
            )
            / (2 * h)
            for e in np.eye(5)
        ]
    )
    np.testing.assert_allclose(J, J_fd, atol=1e-7)


def test_object_pose_places_contact_points_together_with_opposed_normals():
    pair, q = PAIRS["ellipsoid_torus"]
    X_HO = pair.object_pose(q)
    (p_h, R_h), (p_o, R_o) = pair.contact_frames(q)
    np.testing.assert_allclose(X_HO.multiply(p_o), p_h, atol=1e-13)
    np.testing.assert_allclose(X_HO.rotation().matrix() @ R_o[:, 2], -R_h[:, 2], atol=1e-13)


def test_a_roll_normal_component_matches_curvature_terms():
    """a_z = Lbar_o W_o + Lbar_h W_h + 2 (w_y, -w_x) R_psi sqrt(G_o) u_o' (Eq 5.41, full)."""
    pair = RollingPair(object=Sphere(1.0), hand=Plane())
    w = 2.0
    a = pair.a_roll([PI / 2, 0, 0, 0, 0], (w, 0, 0))
    # Ball of radius 1 rolling on a plane at angular rate w: the contact material point's
    # acceleration is w^2 rho towards the centre (+z of the plane's contact frame).
    np.testing.assert_allclose(a, [0, 0, w**2 * 1.0], atol=1e-14)


def test_bad_input_raises_named_errors():
    pair = RollingPair(object=Sphere(1.0), hand=Sphere(3.0))
    with pytest.raises(OutOfChartError, match="Sphere\\(1\\)"):
        pair.first_order([4.0, 0, 1.0, 0, 0], (1, 0))
    with pytest.raises(ValueError, match="omega_rel must have"):
        pair.first_order([1.0, 0, 1.0, 0, 0], (1, 0, 0, 0))
    with pytest.raises(ValueError, match="q must have 5"):
        pair.first_order([1.0, 0, 1.0, 0], (1, 0))
    with pytest.raises(ValueError, match="variant"):
        pair.second_order([1.0, 0, 1.0, 0, 0], (1, 0), (0, 0, 0), variant="bogus")
    socket = RollingPair(object=Sphere(1.0), hand=Sphere(1.0, inward=True))
    with pytest.raises(DegenerateContactError, match="relative curvature"):
        socket.first_order([1.0, 0, 1.0, 0, 0], (1, 0))
