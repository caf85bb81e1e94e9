"""The native planar rolling model (dynamics.planar_curve) against PlanarView and the physics."""

import math

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, InitializeAutoDiff
from pydrake.math import RigidTransform
from pydrake.symbolic import Evaluate, Variable
from scipy.integrate import solve_ivp

from rolling_drake.dynamics import (
    EllipseCurve,
    PlanarModelError,
    PlanarRollingModel,
    RollingDynamics,
    object_pose_from_contact,
)
from rolling_drake.dynamics.reduced import PlanarView
from rolling_drake.geometry import Ellipsoid, Plane, Surface
from rolling_drake.kinematics import RollingPair

# The thesis's ellipse (Ch. 5.9): full axes 0.0754 m and 0.0504 m, 0.0553 kg, a uniform disk.
A, C, MASS = 0.0252, 0.0377, 0.0553
INERTIA = MASS * (A * A + C * C) / 4.0
GRAVITIES = [(0.0, 0.0, -9.81), (0.7, 0.0, -3.99)]


def planar(gravity=GRAVITIES[0], **kwargs):
    return PlanarRollingModel(EllipseCurve(A, C), MASS, INERTIA, gravity=gravity, **kwargs)


def planar_view(gravity, com_offset=(0.0, 0.0)):
    # The disk's in-plane inertias (about x: m c^2/4, about z: m a^2/4) do not enter planar motion.
    # A centre of mass off the ellipse's centre: the 3D model's {o} is at the centre of mass, so
    # its chart is the spheroid's translated by -p_OG (still orthogonal).
    ox, oz = com_offset

    def chart(u, v):
        return np.array(
            [A * np.sin(u) * np.cos(v) - ox, A * np.sin(u) * np.sin(v), C * np.cos(u) - oz]
        )

    spheroid = (
        Ellipsoid(A, A, C)
        if com_offset == (0.0, 0.0)
        else Surface(chart, (0.0, math.pi), (-math.pi, math.pi), name="offset_spheroid")
    )
    full = RollingDynamics(
        RollingPair(object=spheroid, hand=Plane()),
        MASS,
        [MASS * C * C / 4.0, INERTIA, MASS * A * A / 4.0],
        gravity=gravity,
    )
    return full, PlanarView(full)


def random_state(model, rng, s_range=(0.2, math.pi - 0.2)):
    return model.consistent_state(
        rng.uniform(-1.0, 1.0, 3),
        rng.uniform(*s_range),
        rng.uniform(-0.1, 0.1),
        rng.uniform(-2.0, 2.0, 3),
        rng.uniform(-5.0, 5.0),
    )


@pytest.mark.parametrize(
    "gravity, com_offset",
    [(GRAVITIES[0], (0.0, 0.0)), (GRAVITIES[1], (0.0, 0.0)), (GRAVITIES[1], (4e-4, -3e-4))],
)
def test_equals_planar_view_away_from_the_pole(gravity, com_offset):
    model = planar(gravity, com_offset=com_offset)
    full, view = planar_view(gravity, com_offset)
    X_OG = RigidTransform([com_offset[0], 0.0, com_offset[1]])
    rng = np.random.default_rng(1)
    for _ in range(20):
        x, u = random_state(model, rng), rng.uniform(-3.0, 3.0, 3)
        xdot_3d, wrench_3d = view.derivative_and_wrench(x, u)
        xdot, _ = model.derivative_and_wrench(x, u)
        np.testing.assert_allclose(xdot, xdot_3d, rtol=1e-10, atol=1e-10 * np.abs(xdot_3d).max())
        wrench = model.contact_wrench_spatial(x, u)
        np.testing.assert_allclose(
            wrench, wrench_3d, rtol=1e-10, atol=1e-10 * np.abs(wrench_3d).max()
        )
        s = view.full_state(x)
        assert model.energy(x) == pytest.approx(full.energy(s), rel=1e-12, abs=1e-14)
        np.testing.assert_allclose(
            (model.object_pose(x) @ X_OG).GetAsMatrix4(),
            full.object_pose(s).GetAsMatrix4(),
            atol=1e-14,
        )
        np.testing.assert_allclose(
            model.com_position_planar(x), full.object_pose(s).translation()[[0, 2]], atol=1e-15
        )


def test_rest_is_an_equilibrium_with_the_weight_on_the_plate():
    model = planar()
    for s_o in (math.pi / 2, math.pi):  # lying on its side; balanced on the major axis's end
        x = model.consistent_state([0.0, 0.0, 0.0], s_o, 0.01)
        xdot, (tau, fx, fz) = model.derivative_and_wrench(x, [0.0, 0.0, 0.0])
        np.testing.assert_allclose(xdot, 0.0, atol=1e-13)  # cos(pi / 2) = 6e-17
        assert (tau, fx) == (0.0, pytest.approx(0.0, abs=1e-15))
        assert fz == pytest.approx(MASS * 9.81, rel=1e-14)
        # The plate accelerating up at a_z pushes with m (g + a_z).
        _, (_, _, fz_up) = model.derivative_and_wrench(x, [0.0, 0.0, 2.0])
        assert fz_up == pytest.approx(MASS * 11.81, rel=1e-14)


def test_no_pole_at_s_pi():
    model = planar()
    rng = np.random.default_rng(2)
    x = random_state(model, rng)
    u = rng.uniform(-3.0, 3.0, 3)
    at_pi = model.consistent_state(x[:3], math.pi, x[4], x[5:8], x[8])
    xdot = model.state_derivative(at_pi, u)
    assert np.all(np.isfinite(xdot))
    for h in (1e-7, -1e-7):  # continuous through s_o = pi
        near = model.consistent_state(x[:3], math.pi + h, x[4], x[5:8], x[8])
        np.testing.assert_allclose(model.state_derivative(near, u), xdot, rtol=1e-5, atol=1e-5)


def _simulate(model, x0, duration=2.0):
    sol = solve_ivp(
        lambda t, x: model.state_derivative(x, [0.0, 0.0, 0.0]),
        (0.0, duration),
        x0,
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
        dense_output=False,
        t_eval=np.linspace(0.0, duration, 201),
    )
    assert sol.success
    return sol.y.T


@pytest.mark.parametrize("tilted", [False, True])
def test_energy_is_conserved_rolling_over_the_top_through_s_pi(tilted):
    # 25 rad/s on its side is above the 21.8 rad/s needed to roll over the major axis's end
    # (ΔPE = m g (c - a)): the ellipse rolls over and over, through s_o = pi, 2 pi, ... Tilted:
    # the plate at rest at 0.3 rad, away from {s}'s origin, under the station's inclined gravity,
    # and the centre of mass 0.5 mm off the centre.
    if tilted:
        model = planar(GRAVITIES[1], com_offset=(3e-4, 4e-4))
    else:
        model = planar(GRAVITIES[0])
    hand = [0.3, 0.1, 0.2] if tilted else [0.0, 0.0, 0.0]
    x0 = model.consistent_state(hand, math.pi / 2, 0.0, ds_o=25.0)
    X = _simulate(model, x0)
    assert X[-1, 3] > 4 * math.pi
    energies = np.array([model.energy(x) for x in X])
    # Relative to the energy in play: E0 on the flat plate; on the tilted one the ellipse rolls
    # 3 m downhill and its kinetic energy grows from 0.009 J to 0.33 J (E0 = 0.054 J).
    scale = max(abs(energies[0]), max(model.kinetic_energy(x) for x in X))
    assert np.max(np.abs(energies - energies[0])) < 1e-9 * scale
    # The rolling constraint holds, at the velocity and at the position (holonomic) level.
    # (relative to the contact's largest speed [m/s] and distance rolled [m]).
    speed, rolled = np.max(np.abs(X[:, 9])), np.max(np.abs(X[:, 4] - x0[4]))
    assert max(abs(model.rolling_constraint_residual(x)) for x in X) < 1e-9 * speed
    assert max(abs(model.arc_length_residual(x, x0)) for x in X) < 1e-9 * rolled
    # The contact stays on the plate: the curve just touches the line z_h = 0.
    for x in X[::20]:
        px, pz, theta = model.object_pose_planar(x)
        s = np.linspace(0.0, 2.0 * math.pi, 20001)
        ox, oz = A * np.sin(s), C * np.cos(s)  # the curve in {o}; R_SO = R_y(theta) Rot_x(pi)
        # The curve's points in {s}, then their height above the plate along z_h.
        wx = px + math.cos(theta) * ox - math.sin(theta) * oz
        wz = pz - math.sin(theta) * ox - math.cos(theta) * oz
        beta = hand[0]
        height = math.sin(beta) * (wx - hand[1]) + math.cos(beta) * (wz - hand[2])
        assert height.min() == pytest.approx(0.0, abs=1e-8)


def test_rolling_resistance_dissipates():
    model = planar(rolling_resistance=2e-4)
    x0 = model.consistent_state([0.0, 0.0, 0.0], math.pi / 2 + 0.3, 0.0)
    X = _simulate(model, x0, 1.0)
    energies = np.array([model.energy(x) for x in X])
    assert np.all(np.diff(energies) <= 1e-12)
    assert energies[-1] < energies[0] - 1e-5
    # The torque opposes the rotation relative to the plate; the wrench maps to (0, tau, 0, ...).
    x = model.consistent_state([0.0, 0.0, 0.0], 2.0, 0.0, ds_o=3.0)
    tau, fx, fz = model.contact_wrench(x, [0.0, 0.0, 0.0])
    assert tau == pytest.approx(-2e-4 * fz * math.tanh(3.0 * A * C / 0.01 / _g2(2.0)), rel=1e-12)
    np.testing.assert_array_equal(
        model.contact_wrench_spatial(x, [0.0, 0.0, 0.0]), [0.0, tau, 0.0, fx, 0.0, fz]
    )
    assert planar().contact_wrench(x, [0.0, 0.0, 0.0])[0] == 0.0


def _g2(s):
    return A * A * math.cos(s) ** 2 + C * C * math.sin(s) ** 2


def test_autodiff_gradient_matches_finite_differences():
    model = planar(GRAVITIES[1], rolling_resistance=1e-4)
    rng = np.random.default_rng(4)
    x, u = random_state(model, rng, (0.0, 2.0 * math.pi)), rng.uniform(-3.0, 3.0, 3)
    z = np.concatenate([x, u])
    z_ad = InitializeAutoDiff(z).ravel()
    xdot_ad, wrench_ad = model.derivative_and_wrench(z_ad[:10], z_ad[10:])
    J = np.array([e.derivatives() for e in [*xdot_ad, *wrench_ad]])
    values = np.array([e.value() for e in [*xdot_ad, *wrench_ad]])

    def f(zz):
        return np.concatenate(model.derivative_and_wrench(zz[:10], zz[10:]))

    np.testing.assert_allclose(values, f(z), rtol=1e-15, atol=1e-15)
    h = 1e-6
    J_fd = np.column_stack([(f(z + h * e) - f(z - h * e)) / (2 * h) for e in np.eye(13)])
    np.testing.assert_allclose(J, J_fd, rtol=1e-6, atol=1e-6 * np.abs(J).max())
    energy = model.energy(z_ad[:10])
    assert isinstance(energy, AutoDiffXd)


def test_symbolic_evaluation_matches_float():
    model = planar(GRAVITIES[1])
    xs = [Variable(name) for name in model.state_names]
    us = [Variable(name) for name in model.input_names]
    xdot_sym = model.state_derivative(xs, us)
    rng = np.random.default_rng(5)
    x, u = random_state(model, rng), rng.uniform(-3.0, 3.0, 3)
    env = dict(zip(xs + us, [*x, *u], strict=True))
    np.testing.assert_allclose(
        Evaluate(xdot_sym, env).ravel(), model.state_derivative(x, u), rtol=1e-13, atol=1e-13
    )


@pytest.mark.parametrize("rolling_resistance", [0.0, 2e-4])
def test_derivative_and_wrench_are_affine_in_the_hand_acceleration(rolling_resistance):
    model = planar(GRAVITIES[1], rolling_resistance=rolling_resistance)
    rng = np.random.default_rng(6)
    x, u = random_state(model, rng), rng.uniform(-3.0, 3.0, 3)
    f0, B = model.control_affine(x)
    np.testing.assert_allclose(f0 + B @ u, model.state_derivative(x, u), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(B[5:8], np.eye(3))
    w0, W = model.wrench_affine(x)
    np.testing.assert_allclose(w0 + W @ u, model.contact_wrench(x, u), rtol=1e-12, atol=1e-14)


def test_wrench_on_hand_is_the_reaction_about_the_hand_origin():
    model = planar()
    # At rest on the horizontal plate at u_h: the weight pushes down at x_h = u_h, a torque
    # u_h m g about +y on the plate.
    x = model.consistent_state([0.0, 0.0, 0.0], math.pi / 2, 0.03)
    np.testing.assert_allclose(
        model.wrench_on_hand(x, [0.0, 0.0, 0.0]), [0.03 * MASS * 9.81, 0.0, -MASS * 9.81],
        rtol=1e-13, atol=1e-16,
    )  # fmt: skip
    # In general: the plate's momentum balance about its origin with the contact at (u_h, 0).
    rng = np.random.default_rng(9)
    x, u = random_state(model, rng), rng.uniform(-3.0, 3.0, 3)
    tau, fx, fz = model.contact_wrench(x, u)
    r = np.array([x[4], 0.0, 0.0])
    torque = -tau - np.cross(r, [fx, 0.0, fz])[1]
    np.testing.assert_allclose(model.wrench_on_hand(x, u), [torque, -fx, -fz], rtol=1e-14)


def test_pose_map_places_the_contact_on_the_plate():
    curve = EllipseCurve(A, C)
    rng = np.random.default_rng(8)
    for _ in range(10):
        hand, s_o, u_h = rng.uniform(-1.0, 1.0, 3), rng.uniform(-10.0, 10.0), rng.uniform(-0.1, 0.1)
        px, pz, theta = object_pose_from_contact(curve, hand, s_o, u_h)
        ox, oz = curve.point(s_o)
        # The contact point, mapped from {o} (R_SO = R_y(theta) Rot_x(pi)) and from {h}.
        contact_o = (px + math.cos(theta) * ox - math.sin(theta) * oz,
                     pz - math.sin(theta) * ox - math.cos(theta) * oz)  # fmt: skip
        beta = hand[0]
        contact_h = (hand[1] + math.cos(beta) * u_h, hand[2] - math.sin(beta) * u_h)
        np.testing.assert_allclose(contact_o, contact_h, atol=1e-15)
        assert curve.parameter_from_angle(theta - beta) == pytest.approx(s_o, abs=1e-12)


def test_arc_length_is_the_integral_of_the_speed():
    curve = EllipseCurve(A, C)
    s = np.linspace(0.0, 7.0, 7001)
    g = np.sqrt(A * A * np.cos(s) ** 2 + C * C * np.sin(s) ** 2)
    trapezoid = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(s))])
    np.testing.assert_allclose(curve.arc_length(s), trapezoid, atol=1e-9)
    # The circumference: 4 a E(1 - c^2/a^2) ~ pi (3 (a + c) - sqrt((3a + c)(a + 3c))) (Ramanujan).
    ramanujan = math.pi * (3 * (A + C) - math.sqrt((3 * A + C) * (A + 3 * C)))
    assert curve.arc_length(2 * math.pi) == pytest.approx(ramanujan, rel=1e-6)


def test_bad_parameters_raise_named_errors():
    with pytest.raises(PlanarModelError, match="a must be positive"):
        EllipseCurve(-1.0, 0.1)
    with pytest.raises(PlanarModelError, match="mass"):
        PlanarRollingModel(EllipseCurve(A, C), 0.0, INERTIA)
    with pytest.raises(PlanarModelError, match="gravity"):
        PlanarRollingModel(EllipseCurve(A, C), MASS, INERTIA, gravity=(0.0, 1.0, -9.81))
    with pytest.raises(PlanarModelError, match="rolling_resistance"):
        PlanarRollingModel(EllipseCurve(A, C), MASS, INERTIA, rolling_resistance=-1.0)
    with pytest.raises(PlanarModelError, match="com_offset"):
        PlanarRollingModel(EllipseCurve(A, C), MASS, INERTIA, com_offset=(0.0, np.nan))
    with pytest.raises(PlanarModelError, match="state must have 10"):
        planar().state_derivative(np.zeros(9), np.zeros(3))
