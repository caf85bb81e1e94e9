"""Contact coordinates from poses: rolling_drake.estimation.contact_coordinates."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from rolling_drake.dynamics import (
    EllipseCurve,
    PlanarRollingModel,
    object_pose_from_contact,
    planar_to_rigid_transform,
)
from rolling_drake.errors import ContactEstimationError, NonFiniteError, RollingDrakeError
from rolling_drake.estimation import (
    ContactSolveError,
    InterpenetrationError,
    SeparatedBodiesError,
    contact_coordinates,
    planar_contact_coordinates,
)
from rolling_drake.geometry import Ellipsoid, EllipticCylinder, Plane, Sphere, Torus
from rolling_drake.kinematics import RollingPair

PAIRS = {
    "sphere/sphere": lambda: RollingPair(object=Sphere(0.05), hand=Sphere(0.2)),
    "ellipsoid/ellipsoid": lambda: RollingPair(
        object=Ellipsoid(0.03, 0.03, 0.06), hand=Ellipsoid(0.1, 0.1, 0.05)
    ),
    "ellipsoid/plane": lambda: RollingPair(object=Ellipsoid(0.0252, 0.0252, 0.0377), hand=Plane()),
    "turned_ellipsoid/plane": lambda: RollingPair(
        object=Ellipsoid(0.0252, 0.0252, 0.0377, rotation_rpy=(math.pi / 2, 0.0, 0.0)),
        hand=Plane(rotation_rpy=(0.1, -0.2, 0.3)),
    ),
    "sphere/plane": lambda: RollingPair(object=Sphere(0.05), hand=Plane()),
    "sphere/torus": lambda: RollingPair(object=Sphere(0.03), hand=Torus(0.2, 0.05)),
    "sphere/elliptic_cylinder": lambda: RollingPair(
        object=Sphere(0.03), hand=EllipticCylinder(0.1, 0.06)
    ),
    "ellipsoid/dish": lambda: RollingPair(
        object=Ellipsoid(0.03, 0.03, 0.05), hand=Sphere(0.3, inward=True)
    ),
}


def _coordinate(surface, which, rng):
    lo, hi = surface.u_range if which == "u" else surface.v_range
    if surface.u_periodic if which == "u" else surface.v_periodic:
        return rng.uniform(-math.pi, math.pi)
    if math.isinf(lo) or math.isinf(hi):
        return rng.uniform(-0.1, 0.1)  # [m] on planes and cylinders
    return rng.uniform(lo + 0.3, hi - 0.3)  # away from the poles


def _random_case(pair, rng):
    q = np.array(
        [
            _coordinate(pair.object, "u", rng),
            _coordinate(pair.object, "v", rng),
            _coordinate(pair.hand, "u", rng),
            _coordinate(pair.hand, "v", rng),
            rng.uniform(-math.pi, math.pi),
        ]
    )
    X_SH = RigidTransform(RollPitchYaw(rng.uniform(-3, 3, 3)), rng.uniform(-1, 1, 3))
    return q, X_SH, X_SH @ pair.object_pose(q)


@pytest.mark.parametrize("name", sorted(PAIRS))
def test_recovers_q_from_a_guess_within_0_2(name):
    pair = PAIRS[name]()
    rng = np.random.default_rng(sorted(PAIRS).index(name))
    for k in range(8):
        q, X_SH, X_SO = _random_case(pair, rng)
        # Half the guesses at a corner of the +-0.2 box, half inside it.
        offset = 0.2 * rng.choice([-1.0, 1.0], 5) if k % 2 else rng.uniform(-0.2, 0.2, 5)
        q_est, residual = contact_coordinates(pair, X_SO, X_SH, q + offset)
        assert np.max(np.abs(pair.coordinate_error(q_est, q))) < 1e-7
        assert residual < 1e-12
        np.testing.assert_array_equal(q_est, pair.wrap(q_est))


@pytest.mark.parametrize("name", ["ellipsoid/plane", "sphere/sphere", "ellipsoid/dish"])
def test_recovers_q_without_a_guess(name):
    pair = PAIRS[name]()
    rng = np.random.default_rng(100 + sorted(PAIRS).index(name))
    for _ in range(5):
        q, X_SH, X_SO = _random_case(pair, rng)
        q_est, residual = contact_coordinates(pair, X_SO, X_SH)
        assert np.max(np.abs(pair.coordinate_error(q_est, q))) < 1e-7
        assert residual < 1e-12


def _shifted_along_normal(pair, q, X_SH, X_SO, gap):
    """X_SO moved by `gap` [m] along the hand's outward normal at the contact."""
    _, R_h = pair.hand.frame(q[2], q[3])
    n_S = X_SH.rotation().matrix() @ R_h[:, 2]
    return RigidTransform(X_SO.rotation(), X_SO.translation() + gap * n_S)


def test_a_small_gap_keeps_q_and_is_the_residual():
    # Moving the object along the common normal keeps the points with opposed normals: the same q,
    # and the residual is the gap.
    pair = PAIRS["ellipsoid/ellipsoid"]()
    rng = np.random.default_rng(7)
    for gap in (4e-4, -4e-4):
        q, X_SH, X_SO = _random_case(pair, rng)
        X_SO_gap = _shifted_along_normal(pair, q, X_SH, X_SO, gap)
        q_est, residual = contact_coordinates(pair, X_SO_gap, X_SH, q + 0.1)
        assert np.max(np.abs(pair.coordinate_error(q_est, q))) < 1e-7
        assert residual == pytest.approx(abs(gap), rel=1e-9)


def test_apart_and_interpenetrating_bodies_raise():
    pair = PAIRS["sphere/torus"]()
    q, X_SH, X_SO = _random_case(pair, np.random.default_rng(3))
    with pytest.raises(SeparatedBodiesError, match="apart by 0.002"):
        contact_coordinates(pair, _shifted_along_normal(pair, q, X_SH, X_SO, 2e-3), X_SH, q)
    with pytest.raises(InterpenetrationError, match="interpenetrate by 0.002"):
        contact_coordinates(pair, _shifted_along_normal(pair, q, X_SH, X_SO, -2e-3), X_SH, q)
    # The tolerance is a keyword: 2 mm is accepted with a 3 mm tolerance.
    X_far = _shifted_along_normal(pair, q, X_SH, X_SO, 2e-3)
    _, residual = contact_coordinates(pair, X_far, X_SH, q, gap_tolerance=3e-3)
    assert residual == pytest.approx(2e-3, rel=1e-9)
    for error in (SeparatedBodiesError, InterpenetrationError, ContactSolveError):
        assert issubclass(error, ContactEstimationError)
        assert issubclass(error, RollingDrakeError)


def test_a_solve_that_does_not_converge_raises():
    pair = PAIRS["ellipsoid/ellipsoid"]()
    q, X_SH, X_SO = _random_case(pair, np.random.default_rng(11))
    with pytest.raises(ContactSolveError, match="did not converge in 1 iterations"):
        contact_coordinates(pair, X_SO, X_SH, q + 0.2, max_iterations=1)


def test_a_guess_at_the_far_side_raises_parallel_normals():
    # For a ball on a plate, the ball's top point has the plate's normal: Newton converges there
    # from a guess near it, and the function refuses parallel (not opposed) normals.
    pair = PAIRS["sphere/plane"]()
    q = np.array([1.0, 0.5, 0.02, -0.03, 0.3])
    X_SH = RigidTransform()
    X_SO = pair.object_pose(q)
    far = [math.pi - q[0], q[1] + math.pi, q[2], q[3], q[4]]
    with pytest.raises(ContactSolveError, match="parallel, not opposed"):
        contact_coordinates(pair, X_SO, X_SH, far)


def test_bad_arguments_raise_named_errors():
    pair = PAIRS["sphere/plane"]()
    X = pair.object_pose([1.0, 0.5, 0.0, 0.0, 0.0])
    with pytest.raises(ContactEstimationError, match="pair"):
        contact_coordinates("pair", X, RigidTransform())
    with pytest.raises(ContactEstimationError, match="X_SH"):
        contact_coordinates(pair, X, np.eye(4))
    with pytest.raises(ContactEstimationError, match="q_guess must have 5"):
        contact_coordinates(pair, X, RigidTransform(), [1.0, 0.5])
    with pytest.raises(NonFiniteError, match="q_guess"):
        contact_coordinates(pair, X, RigidTransform(), [1.0, np.nan, 0.0, 0.0, 0.0])
    with pytest.raises(ContactEstimationError, match="gap_tolerance"):
        contact_coordinates(pair, X, RigidTransform(), gap_tolerance=-1.0)


# ---- the planar counterpart --------------------------------------------------------------------
ELLIPSE = EllipseCurve(0.0252, 0.0377)


def test_planar_recovers_s_o_and_u_h():
    rng = np.random.default_rng(21)
    for _ in range(50):
        hand = rng.uniform(-1.0, 1.0, 3)
        s_o, u_h = rng.uniform(-10.0, 10.0), rng.uniform(-0.2, 0.2)
        pose = object_pose_from_contact(ELLIPSE, hand, s_o, u_h)
        (s_est, u_est), residual = planar_contact_coordinates(ELLIPSE, pose, hand)
        assert abs(s_est - s_o) < 1e-9 and abs(u_est - u_h) < 1e-9
        assert residual < 1e-12
    # Through the chart's pole s_o = pi, and from a model's state.
    model = PlanarRollingModel(ELLIPSE, 0.0553, 0.0553 * (0.0252**2 + 0.0377**2) / 4)
    x = model.consistent_state([0.2, 0.1, -0.3], math.pi, 0.05)
    (s_est, u_est), _ = planar_contact_coordinates(model, model.object_pose_planar(x), x[:3])
    assert s_est == pytest.approx(math.pi, abs=1e-12) and u_est == pytest.approx(0.05, abs=1e-12)


def test_planar_gap_rules():
    hand = np.array([0.3, 0.05, -0.02])
    pose = object_pose_from_contact(ELLIPSE, hand, 1.2, 0.03)
    normal = np.array([math.sin(hand[0]), math.cos(hand[0])])  # z_h in {s}'s (x, z)
    for gap in (4e-4, -4e-4):  # moving along the plate's normal keeps (s_o, u_h); residual = |gap|
        moved = [pose[0] + gap * normal[0], pose[1] + gap * normal[1], pose[2]]
        (s_est, u_est), residual = planar_contact_coordinates(ELLIPSE, moved, hand)
        assert s_est == pytest.approx(1.2, abs=1e-12) and u_est == pytest.approx(0.03, abs=1e-12)
        assert residual == pytest.approx(abs(gap), rel=1e-9)
    above = [pose[0] + 2e-3 * normal[0], pose[1] + 2e-3 * normal[1], pose[2]]
    below = [pose[0] - 2e-3 * normal[0], pose[1] - 2e-3 * normal[1], pose[2]]
    with pytest.raises(SeparatedBodiesError, match="0.002 m above"):
        planar_contact_coordinates(ELLIPSE, above, hand)
    with pytest.raises(InterpenetrationError, match="0.002 m into"):
        planar_contact_coordinates(ELLIPSE, below, hand)
    planar_contact_coordinates(ELLIPSE, above, hand, gap_tolerance=3e-3)
    with pytest.raises(ContactEstimationError, match="object_pose must have 3"):
        planar_contact_coordinates(ELLIPSE, [0.0, 0.0], hand)
    with pytest.raises(NonFiniteError, match="hand_pose"):
        planar_contact_coordinates(ELLIPSE, pose, [0.0, np.nan, 0.0])
    with pytest.raises(ContactEstimationError, match="curve"):
        planar_contact_coordinates("ellipse", pose, hand)


def test_planar_and_3d_estimates_agree_on_the_spheroid_meridian():
    # The native model's (s_o, u_h) are the spheroid chart's (u_o, u_h) on v_o = 0 (psi = 0).
    pair = PAIRS["ellipsoid/plane"]()
    rng = np.random.default_rng(22)
    for _ in range(5):
        hand, s_o, u_h = rng.uniform(-1.0, 1.0, 3), rng.uniform(0.2, math.pi - 0.2), 0.05
        px, pz, theta = object_pose_from_contact(ELLIPSE, hand, s_o, u_h)
        X_SO = planar_to_rigid_transform(px, pz, theta)
        X_SH = RigidTransform(RollPitchYaw(0.0, hand[0], 0.0), [hand[1], 0.0, hand[2]])
        q, _ = contact_coordinates(pair, X_SO, X_SH)
        np.testing.assert_allclose(q, [s_o, 0.0, u_h, 0.0, 0.0], atol=1e-9)
        (s_est, u_est), _ = planar_contact_coordinates(ELLIPSE, [px, pz, theta], hand)
        np.testing.assert_allclose([s_est, u_est], [s_o, u_h], atol=1e-12)
