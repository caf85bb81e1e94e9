"""rolling_drake.control: linearization (Eq 3.8-3.11), Gramian (Eq 3.12, 3.7.3), TVLQR (Eq 3.14)."""

import math

import numpy as np
import pytest
from pydrake.trajectories import PiecewisePolynomial
from scipy.integrate import quad_vec
from scipy.linalg import expm

from rolling_drake.control import (
    ComputeTvlqr,
    TvlqrOptions,
    controllability_gramian,
    discrete_gramian_metrics,
    kalman_rank,
    linearize_along,
    simulate_nominal,
)
from rolling_drake.geometry import Ellipsoid, Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.systems import KinematicRollingPlant

PI = math.pi
Q0 = [PI / 2, 0.0, PI / 2, 0.0, 0.0]
OMEGA_EQUATOR = [4 * PI / 3, 0.0]
A_EQ_3_13 = np.array(
    [[0, 0, 0, 0, PI], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [-PI, 0, PI / 3, 0, 0]]
)
B_EQ_3_13 = np.array([[0, 0.75], [0.75, 0], [0, 0.25], [-0.25, 0], [0, 0]])


def equator_nominal():
    plant = KinematicRollingPlant(RollingPair(object=Sphere(1.0), hand=Sphere(3.0)))
    return plant, simulate_nominal(plant, Q0, OMEGA_EQUATOR, 1.0)


def generic_ellipsoid_command() -> PiecewisePolynomial:
    """A smooth open-loop Omega(t) = 6 (sin 2 pi t, cos 2 pi t) [rad/s] on [0, 1] s."""
    t = np.linspace(0.0, 1.0, 21)
    values = np.vstack([6 * np.sin(2 * PI * t), 6 * np.cos(2 * PI * t)])
    return PiecewisePolynomial.CubicShapePreserving(t, values, True)


def generic_ellipsoid_nominal():
    """Ellipsoid(1, 1, 1.5) on Ellipsoid(3, 3, 5) (the 3.8.2 pair) from q_start of 3.8.2."""
    pair = RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5))
    plant = KinematicRollingPlant(pair)
    return plant, simulate_nominal(plant, Q0, generic_ellipsoid_command(), 1.0)


@pytest.fixture(scope="module")
def generic():
    return generic_ellipsoid_nominal()


# ---- linearization ---------------------------------------------------------------------------
def test_equator_linearization_is_eq_3_13():
    plant, nominal = equator_nominal()
    times = np.linspace(0.0, 1.0, 5)
    for model in (plant, plant.pair):
        lin = linearize_along(model, nominal.state, nominal.command, times)
        assert lin.A.shape == (5, 5, 5) and lin.B.shape == (5, 5, 2)
        for A, B in zip(lin.A, lin.B, strict=True):
            np.testing.assert_allclose(A, A_EQ_3_13, atol=1e-7)
            np.testing.assert_allclose(B, B_EQ_3_13, atol=1e-7)
    np.testing.assert_allclose(lin.A_trajectory().value(0.3), A_EQ_3_13, atol=1e-7)
    np.testing.assert_allclose(lin.B_trajectory().value(0.7), B_EQ_3_13, atol=1e-7)


def test_linearization_matches_central_differences(generic):
    plant, nominal = generic
    pair = plant.pair
    times = np.linspace(0.0, 1.0, 7)
    lin = linearize_along(plant, nominal.state, nominal.command, times)
    lin_pair = linearize_along(pair, nominal.state, nominal.command, times)
    h = 1e-6
    for k, t in enumerate(times):
        q, w = nominal.state.value(t).ravel(), nominal.command.value(t).ravel()
        A_fd = np.column_stack(
            [
                (pair.first_order(q + h * e, w) - pair.first_order(q - h * e, w)) / (2 * h)
                for e in np.eye(5)
            ]
        )
        B_fd = np.column_stack(
            [
                (pair.first_order(q, w + h * e) - pair.first_order(q, w - h * e)) / (2 * h)
                for e in np.eye(2)
            ]
        )
        np.testing.assert_allclose(lin.A[k], A_fd, atol=1e-7)
        np.testing.assert_allclose(lin.B[k], B_fd, atol=1e-7)
        np.testing.assert_allclose(lin_pair.A[k], lin.A[k], atol=1e-14)
        # B~ = F(q) (Eq 3.11).
        np.testing.assert_allclose(lin.B[k], pair.F(q), atol=1e-14)


# ---- controllability (3.7.3) -------------------------------------------------------------------
def test_gramian_matches_eq_3_12_by_quadrature():
    """For the LTI equator roll, Eq 3.12 is int expm(A (T - tau)) B B^T expm(...)^T dtau."""
    plant, nominal = equator_nominal()
    g = controllability_gramian(plant, nominal.state, nominal.command)
    A, B = A_EQ_3_13, B_EQ_3_13

    def integrand(tau):
        E = expm(A * (1.0 - tau)) @ B
        return E @ E.T

    W, _ = quad_vec(integrand, 0.0, 1.0, epsabs=1e-13, epsrel=1e-12)
    np.testing.assert_allclose(g.W, W, atol=1e-9)
    np.testing.assert_allclose(g.transition, expm(A), atol=1e-9)


def test_equator_roll_is_rank_4():
    """Eq 3.13: the Kalman matrix and the Gramian of the Fig 3.3 roll are rank 4."""
    plant, nominal = equator_nominal()
    assert kalman_rank(A_EQ_3_13, B_EQ_3_13) == 4
    g = controllability_gramian(plant, nominal.state, nominal.command)
    assert g.rank() == 4
    assert not g.is_controllable()
    assert g.trace_inverse == math.inf
    assert g.min_eigenvalue < 1e-12 * g.max_eigenvalue
    # The degenerate direction is far below the tolerance, the 4th well above it.
    s = g.singular_values / g.singular_values[0]
    assert s[3] > 1e3 * g.rank_tolerance and s[4] < 1e-3 * g.rank_tolerance


@pytest.mark.parametrize(
    "q0, command",
    [
        (Q0, [1.0, 0.5]),
        ([1.0, 0.3, 2.0, -0.5, 0.4], [-0.7, 1.2]),
        ([2.0, -1.0, 1.2, 2.5, -1.0], "varying"),
    ],
)
def test_equal_spheres_are_uncontrollable(q0, command):
    """3.7.3.1: two spheres of equal radius, any trajectory: rank < 5."""
    plant = KinematicRollingPlant(RollingPair(object=Sphere(2.0), hand=Sphere(2.0)))
    if command == "varying":
        command = generic_ellipsoid_command()
    nominal = simulate_nominal(plant, q0, command, 1.0)
    g = controllability_gramian(plant, nominal.state, nominal.command)
    assert g.rank() < 5


def _mirror_residual(pair, q) -> float:
    """Max over hand points of the object's implicit equation at their mirror images.

    The hand's surface reflected through the contact tangent plane lies on the object's surface
    (both Ellipsoid(1, 1, 1.5): x^2 + y^2 + (z / 1.5)^2 = 1 in the object frame) iff the bodies
    are symmetric about the tangent plane.
    """
    R_HO, p_HO = (np.asarray(a, dtype=float) for a in pair.object_pose_arrays(q))
    p_c, R_c = (np.asarray(a, dtype=float) for a in pair.hand.frame(q[2], q[3]))
    n = R_c[:, 2]
    worst = 0.0
    for u in np.linspace(0.2, 2.9, 7):
        for v in np.linspace(-3.0, 3.0, 9):
            p = np.asarray(pair.hand.position(u, v), dtype=float)
            m = p - 2.0 * np.dot(p - p_c, n) * n
            x = R_HO.T @ (m - p_HO)
            worst = max(worst, abs(x[0] ** 2 + x[1] ** 2 + (x[2] / 1.5) ** 2 - 1.0))
    return worst


def test_symmetric_identical_ellipsoids_are_degenerate():
    """3.7.3.2 / Fig 3.5: identical ellipsoids touching symmetrically about the tangent plane.

    With R_{c_h c_o} = [[c, -s, 0], [-s, -c, 0], [0, 0, -1]], at u_o = u_h = pi/2, v_o = v_h = 0
    both Gauss frames are (-z, y, x) of their bodies; psi = 0 makes R_{c_h c_o} = diag(1, -1, -1),
    so the object's z axis is the hand's: the object is the hand mirrored through the tangent
    plane. Rolling preserves the symmetry, so every trajectory from there is degenerate.
    """
    pair = RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(1, 1, 1.5))
    assert _mirror_residual(pair, Q0) < 1e-12
    assert _mirror_residual(pair, [PI / 2, 0, PI / 2, 0, 0.3]) > 1e-2  # psi != 0: not mirrored
    plant = KinematicRollingPlant(pair)
    for command in ([1.0, 0.7], generic_ellipsoid_command()):
        nominal = simulate_nominal(plant, Q0, command, 1.0)
        assert _mirror_residual(pair, nominal.state.value(1.0).ravel()) < 1e-6  # stays symmetric
        g = controllability_gramian(plant, nominal.state, nominal.command)
        assert g.rank() < 5


@pytest.mark.parametrize(
    "pair, q0",
    [
        (RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5)), Q0),
        (
            RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5)),
            [1.0, 0.3, 2, -0.5, 0.4],
        ),
        (RollingPair(object=Sphere(1.0), hand=Sphere(3.0)), [1.2, -0.4, 2.2, 1.0, 0.7]),
    ],
)
def test_stationary_trajectories_are_rank_2(pair, q0):
    """3.7.3.3: q' = 0: A~ = 0, B~ constant and full rank, so W_c = T B B^T is rank 2."""
    plant = KinematicRollingPlant(pair)
    nominal = simulate_nominal(plant, q0, [0.0, 0.0], 1.0)
    g = controllability_gramian(plant, nominal.state, nominal.command)
    assert g.rank() == 2
    B = pair.F(q0)
    np.testing.assert_allclose(g.W, B @ B.T, atol=1e-12)


def test_generic_ellipsoid_trajectory_is_full_rank(generic):
    plant, nominal = generic
    g = controllability_gramian(plant, nominal.state, nominal.command)
    assert g.rank() == 5 and g.is_controllable()
    metrics = g.metrics()
    assert metrics["gramian_rank"] == 5
    assert 1e-4 < g.min_eigenvalue < g.max_eigenvalue
    assert math.isfinite(g.trace_inverse) and g.trace_inverse > 1.0 / g.min_eigenvalue
    assert g.determinant > 0
    # A tighter integration moves the metrics only at the integrator's accuracy.
    g2 = controllability_gramian(plant, nominal.state, nominal.command, rtol=1e-12, atol=1e-15)
    assert g2.min_eigenvalue == pytest.approx(g.min_eigenvalue, rel=1e-6)


def test_discrete_gramian_metric_approximates_the_gramian(generic):
    """The planner-side metric from knots (Beyond the thesis) agrees with Eq 3.12."""
    plant, nominal = generic
    g = controllability_gramian(plant, nominal.state, nominal.command)
    N = 50
    knots = (np.arange(N) + 0.5) / N  # midpoints of N equal steps
    lin = linearize_along(plant, nominal.state, nominal.command, knots)
    d = discrete_gramian_metrics(lin.A, lin.B, 1.0 / N)
    assert d.rank() == 5
    np.testing.assert_allclose(d.W, g.W, atol=5e-3 * np.abs(g.W).max())
    assert d.min_eigenvalue == pytest.approx(g.min_eigenvalue, rel=0.1)


# ---- TVLQR ----------------------------------------------------------------------------------
def test_tvlqr_terminal_gain_and_linearization_modes():
    """K(T) = R^-1 B~^T P1 (Eq 3.14); the sampled and the plant linearizations give one K(t)."""
    plant, nominal = equator_nominal()
    sampled = ComputeTvlqr(plant, nominal, TvlqrOptions())
    exact = ComputeTvlqr(plant, nominal, TvlqrOptions(linearization="plant"))
    # The Riccati integration runs at accuracy 1e-6 (TvlqrOptions.riccati_accuracy).
    np.testing.assert_allclose(sampled.K.value(1.0), 10.0 * B_EQ_3_13.T * 1e5, atol=7.5)
    np.testing.assert_allclose(sampled.S.value(1.0), 1e5 * np.eye(5), atol=1.0)
    for t in np.linspace(0.0, 0.99, 12):
        K = exact.K.value(t)
        np.testing.assert_allclose(sampled.K.value(t), K, atol=1e-5 * np.abs(K).max())
        # The affine term Drake adds for x_nom' != f(x_nom, u_nom) is negligible (it is dropped).
        assert np.abs(sampled.k0.value(t)).max() < 1e-5 * max(OMEGA_EQUATOR)
    with pytest.raises(ValueError, match="linearization"):
        ComputeTvlqr(plant, nominal, TvlqrOptions(linearization="finite_differences"))
    with pytest.raises(ValueError, match="Q"):
        ComputeTvlqr(plant, nominal, TvlqrOptions(Q=[1.0, 2.0]))
