"""The 3D hybrid modes (rolling_drake.hybrid.spatial) and SpatialHybridPlant: Montana's
kinematics with slip against the pose's derivative, sliding against an independent Newton-Euler
derivation in maximal coordinates, a sphere's slide to roll, impacts that gain no energy and
conserve the angular momentum about the contact, drops that land at the analytic time, and
every guard firing where its domain ends."""

import dataclasses as dc
import json
import math
from types import SimpleNamespace as NS

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig

from rolling_drake.dynamics.rolling_dynamics import RollingDynamics
from rolling_drake.geometry import Ellipsoid, Plane, Sphere
from rolling_drake.hybrid import HybridError, PainleveError, TransitionMap
from rolling_drake.hybrid.spatial import (
    CHART_MARGIN,
    CHART_STOP,
    EDGE,
    FLIGHT,
    IMPACT,
    ROLLING,
    SLIDING,
    SpatialHybridModel,
    plastic_impulse_3d,
    quaternion_matrix,
    relative_twist,
    routh_impulse_3d,
    shapes_from_spec,
    slip_first_order,
    slip_kinematics,
)
from rolling_drake.kinematics import RollingPair
from rolling_drake.systems.spatial_hybrid_plant import SpatialHybridPlant

G = 9.81
PLANE = NS(shape="plane", inward=False, rotation_rpy=None)


def _sphere_spec(r):
    return NS(shape="sphere", radius=r, inward=False, rotation_rpy=None)


def _ellipsoid_spec(a, c):
    return NS(shape="ellipsoid", a=a, b=a, c=c, inward=False, rotation_rpy=None)


def _model(kind="sphere_plane", mu=0.3, plate=None, **kw):
    """(model, hand radius): a solid sphere (r = 0.05) or an ellipsoid (0.05, 0.05, 0.08) on a
    plane, or the sphere on a sphere of radius 0.3."""
    m = 1.0
    if kind.startswith("sphere"):
        r = 0.05
        obj, spec, inertia = Sphere(r), _sphere_spec(r), [0.4 * m * r * r] * 3
    else:
        a, c = 0.05, 0.08
        obj, spec = Ellipsoid(a, a, c), _ellipsoid_spec(a, c)
        inertia = [m * (a * a + c * c) / 5, m * (a * a + c * c) / 5, 2 * m * a * a / 5]
    if kind.endswith("sphere"):
        hand, hand_spec = Sphere(0.3), _sphere_spec(0.3)
    else:
        hand, hand_spec = Plane(), PLANE
    dyn = RollingDynamics(RollingPair(obj, hand), m, inertia, "rolling", mu_s=mu)
    body, hand_shape = shapes_from_spec(spec, hand_spec, plate)
    return SpatialHybridModel(dyn, body, hand_shape, mu_k=mu, **kw)


def _random_contact_state(model, rng, *, hand_moving=True):
    """A sliding state: q near the object's equator (and the hand sphere's), random omega_rel,
    slip, hand pose and twist."""
    x = np.zeros(38)
    x[0:3] = rng.uniform(-0.3, 0.3, 3)
    x[3:6] = rng.uniform(-0.2, 0.2, 3)
    uh = rng.uniform(-0.1, 0.1, 2) if model.hand.kind == "plate" else rng.uniform(1.2, 1.9, 2)
    x[6:11] = [rng.uniform(1.2, 1.9), rng.uniform(-3, 3), uh[0], uh[1], rng.uniform(-3, 3)]
    if hand_moving:
        x[11:17] = rng.uniform(-1, 1, 6)
    ev = model.evaluation(x)
    x[17:22] = slip_first_order(ev, list(rng.uniform(-3, 3, 3)), list(rng.uniform(-1, 1, 2)))
    return model.free_body_from_contact(x)


def _simulate(model, mode, x, t_end, *, u=(0.0,) * 6, accuracy=1e-9):
    plant = SpatialHybridPlant(model, initial_mode=mode)
    simulator = Simulator(plant)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=accuracy), simulator
    )
    context = simulator.get_mutable_context()
    context.SetAccuracy(accuracy)
    plant.GetInputPort("hand_acceleration").FixValue(context, list(u))
    plant.set_state(context, mode, x)
    simulator.AdvanceTo(t_end)
    return plant, context


# ---- first-order kinematics with slip ----------------------------------------------------------
@pytest.mark.parametrize("kind", ["sphere_plane", "ellipsoid_plane", "sphere_sphere"])
def test_montana_with_slip_is_the_pose_derivative(kind):
    """relative_twist(q, q') equals the body twist of X_HO(q(t)) along q' (central differences)
    and slip_first_order inverts slip_kinematics; with v = 0 it is RollingPair.first_order."""
    model = _model(kind)
    pair = model.pair
    rng = np.random.default_rng(3)
    for _ in range(6):
        x = _random_contact_state(model, rng)
        q, qd = x[6:11], x[17:22]
        h = 1e-6
        Xp, Xm = pair.object_pose(q + h * qd), pair.object_pose(q - h * qd)
        X0 = pair.object_pose(q)
        R0 = X0.rotation().matrix()
        dR = (Xp.rotation().matrix() - Xm.rotation().matrix()) / (2 * h)
        dp = (Xp.translation() - Xm.translation()) / (2 * h)
        W = R0.T @ dR
        expected = np.r_[W[2, 1], W[0, 2], W[1, 0], R0.T @ dp]
        ev = model.evaluation(x)
        np.testing.assert_allclose(relative_twist(ev, list(qd)), expected, atol=1e-7)
        omega, v = slip_kinematics(ev, list(qd))
        np.testing.assert_allclose(slip_first_order(ev, omega, v), qd, atol=1e-12)
        np.testing.assert_allclose(
            slip_first_order(ev, omega, [0.0, 0.0]), pair.first_order(q, omega), atol=1e-12
        )


@pytest.mark.parametrize("kind", ["ellipsoid_plane", "sphere_sphere"])
def test_sliding_qdd_is_the_second_order_kinematics_with_a_rel(kind):
    """At the instant slip starts (v = 0), and with slip on a flat hand, the sliding q'' is Ch.
    4's second-order kinematics (RollingPair.second_order) at the dynamics' alpha_rel and
    a_rel; on a curved hand with slip the two differ (the implemented Eq 4.1-4.3 take no slip
    velocity), and the exact derivative is the one Newton-Euler confirms (below)."""
    model = _model(kind, mu=0.4)
    rng = np.random.default_rng(2)
    for _ in range(4):
        for no_slip in (True, False):
            x = _random_contact_state(model, rng)
            if no_slip:
                omega, _ = model.contact_motion(x)
                x[17:22] = slip_first_order(model.evaluation(x), list(omega), [0.0, 0.0])
            terms = model.sliding_terms(x, rng.uniform(-2, 2, 6))
            qdd = model.pair.second_order(x[6:11], terms.omega, terms.alpha_rel, terms.a_rel)
            error = np.abs(qdd - terms.qdd).max() / np.abs(terms.qdd).max()
            if no_slip or model.hand.kind == "plate":
                assert error < 1e-9
            else:
                assert error > 1e-3


def test_painleve_is_a_named_error():
    """With a friction coefficient large enough, sliding at an ellipsoid's off-axis contact has
    no consistent motion (the normal force's rate along the cone's edge n . K (n - mu s) <= 0):
    PainleveError, never a silent negative-compliance solve."""
    model = _model("ellipsoid_plane", mu=50.0)
    rng = np.random.default_rng(4)
    raised = 0
    for _ in range(20):
        x = _random_contact_state(model, rng)
        try:
            model.sliding_terms(x, np.zeros(6))
        except PainleveError:
            raised += 1
    assert 0 < raised < 20


# ---- sliding against maximal coordinates --------------------------------------------------------
def _expmap(theta) -> np.ndarray:
    """exp([theta]x) (Rodrigues)."""
    angle = np.linalg.norm(theta)
    if angle == 0.0:
        return np.eye(3)
    k = theta / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _maximal_sliding(model, x, u):
    """(a_G, alpha_s, f_z) by Newton-Euler of the free body in {s} with the contact kept by the
    gap function's second derivative (central differences of the gap along second-order Taylor
    motions of both bodies) and Coulomb friction against the slip of the material points."""
    R_sh, p_sh = model.hand_pose(x)
    w_hb, v_hb = x[11:14], x[14:17]
    w_h, a_h0 = R_sh @ w_hb, R_sh @ (u[3:6] + np.cross(w_hb, v_hb))
    dw_h, v_h0 = R_sh @ u[0:3], R_sh @ v_hb
    R_so, p = model.body_pose(x)
    v_G, w_o = x[29:32], R_so @ x[32:35]
    body, hand = model.body, model.hand
    S = body.axes @ np.diag([body.a**2, body.a**2, body.c**2]) @ body.axes.T

    def gap(t, a_G, alpha):
        Rh = _expmap(w_h * t + 0.5 * dw_h * t * t) @ R_sh
        ph = p_sh + v_h0 * t + 0.5 * a_h0 * t * t
        Ro = _expmap(w_o * t + 0.5 * alpha * t * t) @ R_so
        po = p + v_G * t + 0.5 * a_G * t * t
        if hand.kind == "plate":
            n = Rh[:, 2]
            mvec = Ro.T @ n
            return n @ (po - ph) - math.sqrt(mvec @ S @ mvec)
        return np.linalg.norm(po - ph) - hand.radius - body.a

    h = 2e-4

    def second(a_G, alpha):
        return (gap(h, a_G, alpha) - 2 * gap(0, a_G, alpha) + gap(-h, a_G, alpha)) / h**2

    base = second(np.zeros(3), np.zeros(3))
    J = [second(e, np.zeros(3)) - base for e in np.eye(3)]
    J += [second(np.zeros(3), e) - base for e in np.eye(3)]
    if hand.kind == "plate":
        n = R_sh[:, 2]
        c = p + R_so @ body.support(R_so.T @ -n)
    else:
        n = (p - p_sh) / np.linalg.norm(p - p_sh)
        c = p - body.a * n
    v_c = v_G + np.cross(w_o, c - p) - (v_h0 + np.cross(w_h, c - p_sh))
    v_t = v_c - (v_c @ n) * n
    assert abs(v_c @ n) < 1e-9  # the state is in contact, not separating
    fdir = n - model.mu_k * v_t / np.linalg.norm(v_t)
    J_s = R_so @ model.inertia @ R_so.T
    A = np.zeros((7, 7))
    b = np.zeros(7)
    A[0:3, 0:3] = model.mass * np.eye(3)
    A[0:3, 6] = -fdir
    b[0:3] = model.mass * model.gravity
    A[3:6, 3:6] = J_s
    A[3:6, 6] = -np.cross(c - p, fdir)
    b[3:6] = -np.cross(w_o, J_s @ w_o)
    A[6, 0:6] = J
    b[6] = -base
    y = np.linalg.solve(A, b)
    return y[0:3], y[3:6], y[6]


@pytest.mark.parametrize("kind", ["ellipsoid_plane", "sphere_sphere"])
def test_sliding_matches_maximal_coordinate_newton_euler(kind):
    model = _model(kind, mu=0.4)
    rng = np.random.default_rng(11)
    for _ in range(8):
        x = _random_contact_state(model, rng)
        u = rng.uniform(-2, 2, 6)
        xdot, wrench = model.contact_derivative_and_wrench(SLIDING, x, u)
        h = 1e-6
        xp = model.free_body_from_contact(x + h * xdot)
        xm = model.free_body_from_contact(x - h * xdot)
        a_G = (xp[29:32] - xm[29:32]) / (2 * h)
        w = [quaternion_matrix(y[25:29]) @ y[32:35] for y in (xp, xm)]
        alpha = (w[0] - w[1]) / (2 * h)
        a_ref, alpha_ref, fz_ref = _maximal_sliding(model, x, u)
        scale = 1.0 + np.abs(a_ref).max()
        np.testing.assert_allclose(a_G, a_ref, atol=1e-5 * scale)
        np.testing.assert_allclose(alpha, alpha_ref, atol=1e-5 * (1 + np.abs(alpha_ref).max()))
        assert wrench[5] == pytest.approx(fz_ref, abs=1e-5 * scale)
        assert math.hypot(wrench[3], wrench[4]) == pytest.approx(model.mu_k * abs(wrench[5]))


# ---- slide to roll -----------------------------------------------------------------------------
def _sliding_sphere(model, v_slip, omega):
    """A sphere touching the horizontal plane at its chart's equator, relative angular velocity
    omega (in {c_h} = {h}) and slip velocity v_slip, its slip direction stored."""
    x = np.zeros(38)
    x[6:11] = [math.pi / 2, 0.0, 0.0, 0.0, 0.0]
    x[17:22] = slip_first_order(model.evaluation(x), list(omega), list(v_slip))
    x[35:37] = np.asarray(v_slip) / np.linalg.norm(v_slip)
    return model.free_body_from_contact(x)


@pytest.mark.parametrize("spin", [False, True])
def test_sphere_slides_then_rolls_at_the_analytic_time(spin):
    """A solid sphere launched at v0 on a horizontal plane: friction -mu m g along the fixed
    slip direction slows the slip v_c = v + w x r_c at (1 + m r^2 / I) mu g, so it rolls at
    t* = 2 |v_c0| / (7 mu g), the centre then at v0 - mu g t* v_c0/|v_c0| (= 5 v0 / 7 without
    spin). A spin about a horizontal axis not normal to v0 makes the slide curve."""
    mu, v0 = 0.3, 1.0
    model = _model("sphere_plane", mu=mu)
    log = _record_resets(model)
    r = model.body.a
    direction = np.array([math.cos(0.7), math.sin(0.7), 0.0])
    omega = np.array([4.0, -3.0, 0.0]) if spin else np.zeros(3)
    # The centre moves at v0 along `direction`; the contact point (at -r z) at v0 + w x (-r z).
    v_c = v0 * direction + np.cross(omega, [0.0, 0.0, -r])
    x = _sliding_sphere(model, v_c[:2], omega)
    np.testing.assert_allclose(x[29:32], v0 * direction, atol=1e-12)
    t_star = 2 * np.linalg.norm(v_c) / (7 * mu * G)
    plant, context = _simulate(model, SLIDING, x, t_star + 0.02)
    history = plant.mode_history(context)
    assert [h.mode for h in history] == [SLIDING, ROLLING]
    assert history[1].time == pytest.approx(t_star, rel=1e-7)
    entry = np.array(history[1].state)
    v_final = v0 * direction - mu * G * t_star * v_c / np.linalg.norm(v_c)
    np.testing.assert_allclose(entry[29:32], v_final, atol=1e-7)
    if not spin:
        np.testing.assert_allclose(np.linalg.norm(entry[29:32]), 5 * v0 / 7, rtol=1e-7)
    else:  # the path curves: the final velocity turned away from v0
        turn = math.acos(entry[29:32] @ direction / np.linalg.norm(entry[29:32]))
        assert turn == pytest.approx(math.acos(v_final @ direction / np.linalg.norm(v_final)))
        assert turn > 0.02
    # Rolling afterwards keeps the speed (no slip, no work on a horizontal plane).
    x_end = model.free_body_from_contact(plant.state(context))
    np.testing.assert_allclose(x_end[29:32], v_final, atol=1e-6)
    # The slip witness (v . d0 [m/s]) is zero at the transition.
    assert _assert_guards_fire(log, np.zeros(6), 1e-7) == 1


def _record_resets(model):
    """Wraps every continuous mode's guard resets to log (source mode, guard, the state before
    the reset) and rebuilds the model's map with them (plants built afterwards use it)."""
    log = []

    def wrap(mode, guard):
        def reset(x, u):
            log.append((mode.name, guard, np.array(x, dtype=float)))
            return guard.reset(x, u)

        return dc.replace(guard, reset=reset)

    modes = [
        m if m.instantaneous else dc.replace(m, guards=[wrap(m, g) for g in m.guards])
        for m in model.transition_map.modes.values()
    ]
    model.transition_map = TransitionMap(modes, initial=model.transition_map.initial)
    return log


def _assert_guards_fire(log, u, scale=1e-6):
    """Each transition out of a continuous mode happened where its guard's witness is zero."""
    for mode, guard, x in log:
        value = guard.witness(x, u)
        assert abs(value) <= scale, (mode, guard.name, value)
    return len(log)


# ---- impacts -----------------------------------------------------------------------------------
def _random_compliance(rng):
    """K = I/m - [r]x J^-1 [r]x of a random body (m = 1) hit at a random point r."""
    A = rng.normal(size=(3, 3))
    J = 0.01 * (A @ A.T + 0.01 * np.eye(3))
    r = 0.1 * rng.normal(size=3)
    S = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    return np.eye(3) - S @ np.linalg.inv(J) @ S


def test_impulses_gain_no_energy():
    """At random approaches (v_n < 0) neither law gains kinetic energy: the change is
    P . v0 + P . K P / 2 <= 0 (plastic: algebraic and Routh; Poisson e = 0.5 and 1); both end
    at v = v0 + K P with v_n = 0 (plastic) or the Poisson impulse; sticking and sliding impacts
    both occur."""
    rng = np.random.default_rng(5)
    outcomes = set()
    for _ in range(40):
        K = _random_compliance(rng)
        v0 = rng.normal(size=3)
        v0[2] = -abs(v0[2])
        mu = rng.uniform(0.05, 1.5)
        energy = 0.5 * v0 @ np.linalg.solve(K, v0)
        for law, e in (("algebraic", 0.0), ("routh", 0.0), ("routh", 0.5), ("routh", 1.0)):
            if law == "algebraic":
                P, v, stuck = plastic_impulse_3d(K, v0, mu, mu)
            else:
                P, v, stuck = routh_impulse_3d(K, v0, mu, mu, e)
            outcomes.add((law, e, stuck))
            np.testing.assert_allclose(v, v0 + K @ P, atol=1e-9)
            assert P[2] > 0 and math.hypot(P[0], P[1]) <= mu * P[2] * (1 + 1e-9)
            assert P @ v0 + 0.5 * P @ K @ P <= 1e-9 * energy, (law, e)
            if e == 0.0:
                assert abs(v[2]) <= 1e-9
    assert {("algebraic", 0.0, True), ("algebraic", 0.0, False)} <= outcomes
    assert {("routh", 0.5, True), ("routh", 0.5, False)} <= outcomes


def test_impulse_special_cases():
    """Frictionless Poisson is Newton's law (v_n+ = -e v_n-, no tangential impulse); for a
    sphere (K_tn = 0, the slip keeps its direction) the algebraic and Routh plastic impulses
    agree; a sticking impact zeroes the relative contact velocity."""
    rng = np.random.default_rng(8)
    for _ in range(5):
        K = _random_compliance(rng)
        v0 = np.array([0.3, -0.2, -1.0])
        P, v, _ = routh_impulse_3d(K, v0, 0.0, 0.0, 0.5)
        assert v[2] == pytest.approx(0.5, rel=1e-9)
        np.testing.assert_allclose(P[:2], 0.0, atol=1e-12)
    r = 0.05
    K = np.diag([1 + r * r / (0.4 * r * r), 1 + r * r / (0.4 * r * r), 1.0])
    for v0 in (np.array([2.0, 1.0, -1.0]), np.array([0.1, 0.05, -1.0])):
        P1, v1, s1 = plastic_impulse_3d(K, v0, 0.3, 0.3)
        P2, v2, s2 = routh_impulse_3d(K, v0, 0.3, 0.3, 0.0)
        np.testing.assert_allclose(P1, P2, atol=1e-8)
        assert s1 == s2
    assert s1 and np.allclose(v1, 0.0)


def _touching_state(model, rng, *, hand_moving=True):
    """A free body touching the hand (distance 0) with a random pose and an approaching
    random velocity; the hand at a random pose and twist."""
    x = np.zeros(38)
    x[0:3] = rng.uniform(-0.3, 0.3, 3)
    x[3:6] = rng.uniform(-0.2, 0.2, 3)
    if hand_moving:
        x[11:17] = rng.uniform(-1, 1, 6)
    R_sh, p_sh = model.hand_pose(x)
    quat = rng.normal(size=4)
    x[25:29] = quat / np.linalg.norm(quat)
    if model.hand.kind == "plate":
        x[22:25] = p_sh + R_sh @ np.r_[rng.uniform(-0.1, 0.1, 2), 0.2]
    else:
        d = rng.normal(size=3)
        x[22:25] = p_sh + 0.5 * d / np.linalg.norm(d)
    x[29:32] = rng.uniform(-1, 1, 3)
    x[32:35] = rng.uniform(-10, 10, 3)
    contact = model.hand_contact(x)
    x[22:25] -= contact.distance * contact.normal
    # Approach: the contact point's relative normal velocity made negative.
    _, p = model.body_pose(x)
    u_G, w_rel = model.relative_motion(x)
    v_n = contact.normal @ (u_G + np.cross(w_rel, contact.point - p))
    x[29:32] -= (v_n + rng.uniform(0.2, 2.0)) * contact.normal
    return x


@pytest.mark.parametrize("kind", ["sphere_plane", "ellipsoid_plane", "sphere_sphere"])
def test_model_impacts(kind):
    """Through the model's impact (hand moving): the object's angular momentum about the
    contact point, with velocities relative to the hand, is conserved (every impulse at the
    contact point), the relative kinetic energy never grows (plastic and Poisson), and a
    plastic impact leaves no normal approach (no slip either when it sticks)."""
    rng = np.random.default_rng(21)
    laws = [_model(kind, mu=0.5)] + [_model(kind, mu=0.5, restitution=e) for e in (0.5, 1.0)]
    for _ in range(8):
        x = _touching_state(laws[0], rng)
        for model in laws:
            before = model.relative_kinetic_energy(x)
            result = model.impact(x)
            after_x = result.x
            H0 = model.angular_momentum_about(x, result.point)
            H1 = model.angular_momentum_about(after_x, result.point)
            np.testing.assert_allclose(H1, H0, atol=1e-10 * (1 + np.abs(H0).max()))
            assert model.relative_kinetic_energy(after_x) <= before * (1 + 1e-10)
            _, p = model.body_pose(after_x)
            u_G, w_rel = model.relative_motion(after_x)
            v_c = u_G + np.cross(w_rel, result.point - p)
            e = model.restitution
            assert v_c @ result.normal == pytest.approx(max(result.v_after[2], 0.0), abs=1e-9)
            if e == 0.0:
                assert abs(v_c @ result.normal) <= 1e-9
                if result.stuck:
                    np.testing.assert_allclose(v_c, 0.0, atol=1e-9)


# ---- landings ----------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["sphere_plane", "ellipsoid_plane"])
def test_dropped_body_lands_at_the_analytic_time(kind):
    """A body dropped without spin or velocity falls freely: it touches the plane when its
    centre has fallen the initial signed distance, t = sqrt(2 d0 / g); the plastic impact
    leaves it at rest in contact (rolling), and the touchdown witness is zero there."""
    model = _model(kind, mu=0.5, plate=(1.0, 1.0))
    log = _record_resets(model)
    R = RotationMatrix(RollPitchYaw(0.3, math.pi / 2 - 0.2, 0.1))
    x = model.from_free_body(
        np.zeros(22), RigidTransform(R, [0.01, -0.02, 0.2]), [0, 0, 0], [0] * 3
    )
    d0 = model.signed_distance(x)
    t_land = math.sqrt(2 * (d0 + model.touchdown_margin) / G)
    plant, context = _simulate(model, FLIGHT, x, t_land + 0.01)
    history = plant.mode_history(context)
    assert [h.mode for h in history][:3] == [FLIGHT, IMPACT, ROLLING]
    assert history[1].time == pytest.approx(t_land, rel=1e-8)
    entry = np.array(history[2].state)
    assert model.signed_distance(entry) == pytest.approx(0.0, abs=1e-9)
    assert _assert_guards_fire(log, np.zeros(6), 1e-9) >= 1


def test_bounces_are_captured_after_the_predicted_impacts():
    """A sphere dropped from rest bounces with e = 0.5 at the analytic times (each flight
    2 e^k v0 / g) until a separation speed e^k v0 <= capture_speed is captured into rolling."""
    e, capture = 0.5, 0.5
    model = _model("sphere_plane", mu=0.5, restitution=e, capture_speed=capture)
    R = RotationMatrix(RollPitchYaw(0.0, math.pi / 2, 0.0))
    x = model.from_free_body(np.zeros(22), RigidTransform(R, [0, 0, 0.3]), [0, 0, 0], [0] * 3)
    d0 = model.signed_distance(x) + model.touchdown_margin
    t1, v0 = math.sqrt(2 * d0 / G), math.sqrt(2 * G * d0)
    n = math.ceil(math.log(capture / v0) / math.log(e))  # the captured impact's number
    times = [t1 + sum(2 * e**k * v0 / G for k in range(1, j)) for j in range(1, n + 1)]
    plant, context = _simulate(model, FLIGHT, x, times[-1] + 0.01)
    impacts = [h.time for h in plant.mode_history(context) if h.mode == IMPACT]
    np.testing.assert_allclose(impacts, times, rtol=1e-6)
    assert plant.mode(context) == ROLLING


# ---- the contact guards ------------------------------------------------------------------------
def test_tilting_plate_roll_slide_and_lift_off():
    """A sphere at rest on a plate that turns about its x axis at 6 rad/s: it rolls until the
    required friction leaves the cone, slides, and leaves the plate where f_z reaches zero;
    each guard's witness is zero at its transition."""
    model = _model("sphere_plane", mu=0.3)
    log = _record_resets(model)
    s = np.zeros(22)
    s[6:11] = [math.pi / 2, 0.0, 0.0, 0.0, 0.0]
    s[11] = 6.0
    x = model.from_rolling_state(s)
    plant, context = _simulate(model, ROLLING, x, 0.4)
    modes = [h.mode for h in plant.mode_history(context)]
    assert modes[:3] == [ROLLING, SLIDING, FLIGHT]
    names = [guard.name for _, guard, _ in log]
    assert names[:2] == ["friction_cone_exceeded", "contact_lost"]
    _assert_guards_fire(log[:2], np.zeros(6), 1e-6)


def test_ball_rolling_off_a_sphere_leaves_at_the_analytic_angle():
    """A solid ball released at rest at theta0 from the top of a fixed sphere rolls down
    ((7/10) v^2 = g (R + r)(cos theta0 - cos theta)) until the normal force vanishes
    (v^2 = g (R + r) cos theta): cos theta = 10/17 cos theta0. The required friction grows
    without bound there, so with mu = 1000 it slips just before (roll -> slide -> flight); the
    hand sphere's chart is turned so that the path is on its equator. Every transition's state
    describes the ball, and each guard's witness is zero at it."""
    r, R, mu, theta0 = 0.05, 0.3, 1000.0, 0.05
    rpy = [math.pi / 2, 0.0, 0.0]
    hand = NS(shape="sphere", radius=R, inward=False, rotation_rpy=rpy)
    pair = RollingPair(Sphere(r), Sphere(R, rotation_rpy=rpy))
    dyn = RollingDynamics(pair, 1.0, [0.4 * r * r] * 3, "rolling", mu_s=mu)
    model = SpatialHybridModel(dyn, *shapes_from_spec(_sphere_spec(r), hand), mu_k=mu)
    log = _record_resets(model)
    s = np.zeros(22)
    s[6:11] = [math.pi / 2, 0.0, math.pi / 2, math.pi / 2 - theta0, 0.0]
    x = model.from_rolling_state(s)
    G = x[22:25]
    assert G[2] / np.linalg.norm(G) == pytest.approx(math.cos(theta0), rel=1e-12)
    plant, context = _simulate(model, ROLLING, x, 0.9)
    history = plant.mode_history(context)
    assert [h.mode for h in history] == [ROLLING, SLIDING, FLIGHT]
    cosines = [h.state[24] / np.linalg.norm(h.state[22:25]) for h in history[1:]]
    assert cosines[1] == pytest.approx(10 / 17 * math.cos(theta0), rel=1e-4)
    assert cosines[0] == pytest.approx(cosines[1], rel=1e-3)  # the slip starts just before
    assert _assert_guards_fire(log, np.zeros(6), 1e-6) == 2


def test_rolling_off_a_finite_plate_ends_the_run():
    """Rolling at 0.5 m/s from the centre of a 0.1 m plate reaches its edge at 0.1 s
    (off_plate_edge, terminal)."""
    model = _model("sphere_plane", mu=0.5, plate=(0.1, 0.1))
    log = _record_resets(model)
    s = np.zeros(22)
    s[6:11] = [math.pi / 2, 0.0, 0.0, 0.0, 0.0]
    s[17:22] = model.pair.first_order(s[6:11], [0.0, 0.5 / model.body.a, 0.0])
    x = model.from_rolling_state(s)
    assert model.free_body_from_contact(x)[29] == pytest.approx(0.5)
    plant, context = _simulate(model, ROLLING, x, 0.5)
    (last,) = plant.mode_history(context)[-1:]
    assert last.mode == EDGE and last.time == pytest.approx(0.1, rel=1e-7)
    assert _assert_guards_fire(log, np.zeros(6), 1e-8) == 1


def test_rolling_to_a_chart_pole_ends_the_run():
    """Rolling along x_h moves the contact along the sphere chart's u_o towards its pole (at
    the rolling speed over the radius); the run ends within CHART_MARGIN of it."""
    model = _model("sphere_plane", mu=0.5)
    log = _record_resets(model)
    s = np.zeros(22)
    s[6:11] = [2.9, 0.0, 0.0, 0.0, 0.0]
    s[17:22] = model.pair.first_order(s[6:11], [0.0, 2.0, 0.0])
    if s[17] < 0:
        s[17:22] = -s[17:22]
    x = model.from_rolling_state(s)
    plant, context = _simulate(model, ROLLING, x, 1.0)
    last = plant.mode_history(context)[-1]
    assert last.mode == CHART_STOP and last.guard == "chart_boundary"
    assert last.state[6] == pytest.approx(math.pi - CHART_MARGIN, abs=1e-9)
    assert last.time == pytest.approx((math.pi - CHART_MARGIN - 2.9) / abs(s[17]), rel=1e-6)
    assert _assert_guards_fire(log, np.zeros(6), 1e-9) == 1


def test_drop_onto_the_plates_edge_ends_the_run():
    """A sphere dropped with its centre 0.6 r past a 0.2 m plate's edge touches the edge
    when its centre is 0.8 r above it: t = sqrt(2 (z0 - 0.8 r) / g), edge_contact (terminal)."""
    model = _model("sphere_plane", mu=0.5, plate=(0.2, 0.2))
    r = model.body.a
    R = RotationMatrix(RollPitchYaw(0.0, math.pi / 2, 0.0))
    pose = RigidTransform(R, [0.1 + 0.6 * r, 0.0, 0.2])
    x = model.from_free_body(np.zeros(22), pose, [0, 0, 0], [0] * 3)
    contact = model.hand_contact(x)
    assert not contact.on_plate
    assert contact.distance == pytest.approx(math.hypot(0.6 * r, 0.2) - r, abs=1e-9)
    plant, context = _simulate(model, FLIGHT, x, 0.5)
    history = plant.mode_history(context)
    assert [h.mode for h in history] == [FLIGHT, IMPACT, EDGE]
    assert history[-1].guard == "edge_contact"
    dz = 0.8 * r - model.touchdown_margin  # the witness: the height above the edge, + margin
    assert history[1].time == pytest.approx(math.sqrt(2 * (0.2 - dz) / G), rel=1e-7)


def test_plant_ports_and_history():
    model = _model("sphere_plane")
    plant = SpatialHybridPlant(model, initial_mode=FLIGHT)
    assert plant.num_continuous_states() == 38
    assert plant.GetInputPort("hand_acceleration").size() == 6
    for name, size in (("object_state", 13), ("contact_wrench", 6), ("hybrid_state", 38)):
        assert plant.GetOutputPort(name).size() == size
    context = plant.CreateDefaultContext()
    plant.GetInputPort("hand_acceleration").FixValue(context, np.zeros(6))
    pose = RigidTransform(RotationMatrix(RollPitchYaw(0.1, 0.2, 0.3)), [0.0, 0.1, 0.3])
    x = model.from_free_body(np.zeros(22), pose, [1.0, 0.0, 0.0], [0.0, 0.0, 2.0])
    plant.set_state(context, FLIGHT, x)
    X = plant.GetOutputPort("object_pose").Eval(context)
    np.testing.assert_allclose(X.GetAsMatrix4(), pose.GetAsMatrix4(), atol=1e-12)
    state = plant.GetOutputPort("object_state").Eval(context)
    np.testing.assert_allclose(pose.rotation().matrix() @ state[10:13], [0, 0, 2], atol=1e-12)
    np.testing.assert_allclose(plant.GetOutputPort("contact_wrench").Eval(context), 0.0)
    assert plant.GetOutputPort("mode").Eval(context)[0] == model.transition_map.index(FLIGHT)
    (record,) = plant.GetOutputPort("mode_history").Eval(context)
    assert record.mode == FLIGHT and record.time == 0.0 and record.guard == ""
    with pytest.raises(HybridError, match="mode"):
        plant.set_state(context, IMPACT, x)


def test_named_errors():
    with pytest.raises(HybridError, match="rolling"):
        pair = RollingPair(Sphere(0.05), Plane())
        dyn = RollingDynamics(pair, 1.0, [1e-3] * 3, "pure_rolling")
        SpatialHybridModel(dyn, *shapes_from_spec(_sphere_spec(0.05), PLANE))
    with pytest.raises(HybridError, match="stick_speed"):
        _model(mu=0.3, stick_speed=0.0)
    with pytest.raises(HybridError, match="restitution"):
        _model(restitution=1.5)
    with pytest.raises(HybridError, match="plate_size"):
        shapes_from_spec(_sphere_spec(0.05), PLANE, (1.0, -1.0))
    with pytest.raises(HybridError, match="pair.hand"):
        shapes_from_spec(_ellipsoid_spec(0.05, 0.08), _sphere_spec(0.3))
    with pytest.raises(HybridError, match="38"):
        _model().check_state(np.zeros(5))
    model = _model()
    plant = SpatialHybridPlant(model, initial_mode=FLIGHT)
    context = plant.CreateDefaultContext()
    plant.GetInputPort("hand_acceleration").FixValue(context, [np.nan] * 6)
    with pytest.raises(HybridError, match="hand_acceleration"):
        plant.hand_acceleration(context)


# ---- simulate through transitions --------------------------------------------------------------
def test_simulate_cli_tosses_catches_slides_and_rolls(tmp_path, capsys):
    """`rolling-drake simulate ball_toss_slide_roll` (hybrid.enabled): flight after the toss,
    a sliding impact on the sideways-moving hand, sliding, rolling. The slide lasts
    2 |v_slip| / (7 mu_k g) (the hand no longer accelerates), and the angular momentum about the
    contact point (relative to the hand) makes the ball roll at 5/7 of its landing's sideways
    speed relative to the hand: 0.7 - 5/7 0.7 = 0.2 m/s in space."""
    from rolling_drake.cli import main
    from rolling_drake.diagrams.hybrid_rolling import MakeHybridModel
    from rolling_drake.scenarios import LoadScenario

    out = tmp_path / "toss"
    argv = ["simulate", "ball_toss_slide_roll", "--no-animation", "--output-dir", str(out)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "(hybrid): rolling -> flight (contact_lost" in printed
    result = json.loads((out / "result.json").read_text())
    for name in result["artifacts"]:
        assert (out / name).is_file()
    history = result["mode_history"]
    assert [h["mode"] for h in history] == [ROLLING, FLIGHT, IMPACT, SLIDING, ROLLING]
    assert [h["guard"] for h in history] == [
        "",
        "contact_lost",
        "touchdown",
        "slip",
        "slip_stopped",
    ]
    assert result["status"] == "completed" and result["final_mode"] == ROLLING
    assert result["hybrid"]["mu_k"] == 0.12 and result["hybrid"]["impact_law"] == "algebraic"
    names = result["state_names"]
    model = MakeHybridModel(LoadScenario("ball_toss_slide_roll"))
    slide = np.array([history[3]["state"][n] for n in names])
    slip = np.linalg.norm(model.slip_velocity_hand(slide))
    assert history[4]["time"] - history[3]["time"] == pytest.approx(
        2 * slip / (7 * 0.12 * G), rel=1e-6
    )
    final = result["final_state"]
    assert final["vy_o"] == pytest.approx(0.7 - 5 / 7 * 0.7, abs=1e-6)
    assert final["vx_o"] == pytest.approx(0.0, abs=1e-9)
    data = np.load(out / "trajectory.npz")
    assert data["x"].shape == (data["t"].size, 38) and data["mode"].size == data["t"].size
    assert set(data["mode"]) == {ROLLING, FLIGHT, SLIDING}


def test_simulate_without_hybrid_keeps_the_named_stop(tmp_path):
    """hybrid.enabled false: the same toss stops at contact_lost (the rolling plant's event)."""
    from rolling_drake.scenarios import LoadScenario
    from rolling_drake.workflows.simulate import simulate

    scenario = LoadScenario("ball_toss_slide_roll")
    scenario = dc.replace(scenario, hybrid=dc.replace(scenario.hybrid, enabled=False))
    result = simulate(scenario)
    assert result.status == "stopped"
    assert [e["event"] for e in result.run.events] == ["contact_lost"]
    assert "mode_history" not in result.to_json_dict()


def test_simulate_hybrid_with_an_unsupported_pair_is_a_one_line_error(tmp_path, capsys):
    from rolling_drake.cli import main

    path = tmp_path / "torus.yaml"
    path.write_text(
        """\
name: torus_hybrid
pair: {object: {shape: sphere, radius: 0.1}, hand: {shape: torus, R: 1.0, r: 0.2},
       friction_model: rolling}
object_inertia: {mass: 1.0, inertia: [0.004, 0.004, 0.004]}
initial: {q: [1.5707963267948966, 0, 0, 1.5707963267948966, 0]}
hybrid: {enabled: true}
duration: 0.1
"""
    )
    assert main(["simulate", str(path), "--no-animation", "--output-dir", str(tmp_path / "o")]) != 0
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "pair.hand" in err[0] and "Traceback" not in err[0]


ROLLING_TO_EDGE = """\
name: roll_to_plate_edge
pair: {object: {shape: sphere, radius: 0.05}, hand: {shape: plane}, friction_model: rolling}
object_inertia: {mass: 1.0, inertia: [0.001, 0.001, 0.001]}
initial: {q: [1.5707963267948966, 0, 0, 0, 0], omega_rel: [0.0, 10.0, 0.0]}
hybrid: {enabled: true, plate_size: [0.1, 0.3]}
duration: 1.0
"""


def test_simulate_stops_at_the_scenarios_plate_edge(tmp_path):
    """hybrid.plate_size bounds a plane hand: rolling at omega r = 0.5 m/s from the centre of
    a 0.1 m long plate reaches its edge at 0.1 s (before the chart's pole at pi/20 s), where
    the run ends in `edge` (the final mode)."""
    from rolling_drake.scenarios import LoadScenario
    from rolling_drake.workflows.simulate import simulate

    path = tmp_path / "edge.yaml"
    path.write_text(ROLLING_TO_EDGE)
    result = simulate(LoadScenario(str(path)))
    data = result.to_json_dict()
    assert data["final_mode"] == EDGE
    assert data["mode_history"][-1]["time"] == pytest.approx(0.1, rel=1e-6)


@pytest.mark.parametrize(
    ("replace", "field"),
    [
        ("plate_size: [0.1, 0.3]", "plate_size: [0.1]"),
        ("plate_size: [0.1, 0.3]", "plate_size: [0.1, -0.3]"),
        ("hand: {shape: plane}", "hand: {shape: sphere, radius: 1.0}"),
    ],
)
def test_a_bad_plate_size_is_a_one_line_error(tmp_path, capsys, replace, field):
    from rolling_drake.cli import main

    path = tmp_path / "bad.yaml"
    path.write_text(ROLLING_TO_EDGE.replace(replace, field))
    assert main(["simulate", str(path), "--no-animation", "--output-dir", str(tmp_path / "o")]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and "hybrid.plate_size" in err[0], err
