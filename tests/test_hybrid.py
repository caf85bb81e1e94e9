"""rolling_drake.hybrid: the transition map as data, and the planar modes' physics (sliding
against Newton-Euler in maximal coordinates, impacts against angular momentum about the contact,
energy through every impact)."""

import math

import numpy as np
import pytest

from rolling_drake.dynamics.planar_curve import (
    EllipseCurve,
    PlanarRollingModel,
    object_pose_from_contact,
)
from rolling_drake.errors import RollingDrakeError
from rolling_drake.hybrid import Guard, HybridError, Mode, TransitionMap
from rolling_drake.hybrid.planar import (
    CONTACT_MODES,
    FLIGHT,
    IMPACT,
    ROLLING,
    SLIDING_BACKWARD,
    SLIDING_FORWARD,
    PainleveError,
    PlanarHybridModel,
    plastic_impulse,
    routh_impulse,
)

A, C, MASS = 0.08, 0.05, 0.4
INERTIA = MASS * (A * A + C * C) / 4.0  # a uniform elliptical disk


def _model(mu_s=0.8, mu_k=0.6, restitution=0.0, rolling_resistance=0.0, **kw):
    rolling = PlanarRollingModel(
        EllipseCurve(A, C), MASS, INERTIA, mu_s=mu_s, rolling_resistance=rolling_resistance
    )
    return PlanarHybridModel(rolling, mu_k=mu_k, restitution=restitution, **kw)


def _rot(t):
    return np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])


def _jay(v):
    return np.array([v[1], -v[0]])


# ---- the framework ----
def _dyn(x, u):
    return x


def test_transition_map_checks_its_edges():
    a = Mode("a", _dyn, (Guard("g", lambda x, u: 1.0, "b"),))
    with pytest.raises(HybridError, match="unknown mode 'b'"):
        TransitionMap([a])
    with pytest.raises(HybridError, match="duplicate mode"):
        TransitionMap([Mode("b", _dyn), Mode("b", _dyn)])
    tm = TransitionMap([a, Mode("b", _dyn)])
    assert [(e.source, e.guard, e.target) for e in tm.edges()] == [("a", "g", "b")]
    assert tm.reachable("a") == {"a", "b"} and tm.reachable("b") == {"b"}
    with pytest.raises(HybridError, match="kind"):
        Guard("g", lambda x, u: 1.0, "b", kind="sometimes")
    with pytest.raises(HybridError, match="instantaneous"):
        Mode("i", None, instantaneous=True)
    assert issubclass(HybridError, RollingDrakeError)


def test_planar_transition_map():
    tm = _model().transition_map
    assert set(tm.names) == {ROLLING, SLIDING_FORWARD, SLIDING_BACKWARD, FLIGHT, IMPACT, "edge"}
    edges = {(e.source, e.guard, e.target) for e in tm.edges()}
    assert (ROLLING, "friction_cone_exceeded", SLIDING_FORWARD) in edges
    assert (ROLLING, "contact_lost", FLIGHT) in edges
    assert (SLIDING_FORWARD, "slip_stopped", ROLLING) in edges
    assert (SLIDING_FORWARD, "slip_stopped", SLIDING_BACKWARD) in edges
    assert (FLIGHT, "touchdown", IMPACT) in edges
    assert {(IMPACT, "stick", ROLLING), (IMPACT, "bounce", FLIGHT)} <= edges
    kinds = {e.guard: (e.kind, e.transition) for e in tm.edges()}
    assert kinds["touchdown"] == ("state_determined", "impact")
    assert kinds["contact_lost"] == ("controlled", "smooth")
    assert kinds["friction_cone_exceeded"] == ("partially_controlled", "smooth")
    for mode in (ROLLING, SLIDING_FORWARD, FLIGHT):
        assert tm.reachable(mode) >= {ROLLING, SLIDING_FORWARD, SLIDING_BACKWARD, FLIGHT}
    assert tm[IMPACT].guards[-1].condition is None  # the impact's choices are exhaustive


def test_bad_arguments_are_named():
    with pytest.raises(HybridError, match="rolling must be a PlanarRollingModel"):
        PlanarHybridModel(None)
    with pytest.raises(HybridError, match="restitution"):
        _model(restitution=1.5)
    with pytest.raises(HybridError, match="impact_law 'algebraic' is plastic"):
        _model(restitution=0.5, impact_law="algebraic")
    with pytest.raises(HybridError, match="plate_width"):
        _model(plate_width=0.0)
    with pytest.raises(HybridError, match="16 finite"):
        _model().check_state([0.0] * 15)


# ---- conversions ----
def test_contact_and_free_body_round_trip():
    h = _model()
    rng = np.random.default_rng(1)
    for _ in range(10):
        x = np.zeros(16)
        x[0:6] = rng.uniform(-0.5, 0.5, 6)
        x[12:16] = [rng.uniform(-3, 3), rng.uniform(-0.1, 0.1), rng.normal(), rng.normal()]
        x = h.free_body_from_contact(x)
        y = h.contact_from_free_body(x)
        np.testing.assert_allclose(y, x, atol=1e-12)
        # Rolling states agree with PlanarRollingModel's pose and velocity.
        x[15] = h.curve.terms(x[12], math).speed * x[14]
        x = h.free_body_from_contact(x)
        x10 = h.rolling_state(x)
        np.testing.assert_allclose(x[6:9], h.rolling.object_pose_planar(x10), atol=1e-14)
        np.testing.assert_allclose(x[9:12], h.rolling.object_velocity(x10), atol=1e-13)
        assert h.signed_distance(x) == pytest.approx(0.0, abs=1e-14)


# ---- sliding against Newton-Euler in maximal coordinates ----
def _gap(q, a, c):
    """The plate-to-ellipse gap from the support function (independent of the contact chart):
    q = (x, z, theta, beta, x_h, z_h); n = R(beta) e_z the plate normal in {s}."""
    x, z, th, be, xh, zh = q
    n = _rot(be) @ np.array([0.0, 1.0])
    no = _rot(th).T @ n  # n in (x_o, -z_o)
    support = math.hypot(a * no[0], c * no[1])
    return n @ (np.array([x, z]) - np.array([xh, zh])) - support


def _lowest_point(q, a, c):
    x, z, th, be, _, _ = q
    n = _rot(be) @ np.array([0.0, 1.0])
    no = _rot(th).T @ n
    support = math.hypot(a * no[0], c * no[1])
    local = -np.array([a * a * no[0], c * c * no[1]]) / support  # in (x_o, -z_o)
    return np.array([x, z]) + _rot(th) @ local


@pytest.mark.parametrize("mode", [SLIDING_FORWARD, SLIDING_BACKWARD])
def test_sliding_matches_newton_euler(mode):
    mu_r = 1e-3
    h = _model(mu_s=0.8, mu_k=0.5, rolling_resistance=mu_r)
    rr = h.rolling
    rng = np.random.default_rng(7 if mode == SLIDING_FORWARD else 8)
    direction = 1.0 if mode == SLIDING_FORWARD else -1.0
    for _ in range(12):
        x = np.zeros(16)
        x[0:6] = [*rng.uniform(-0.4, 0.4, 3), *rng.uniform(-1, 1, 3)]
        s, ds = rng.uniform(-3, 3), rng.normal()
        slip = direction * rng.uniform(0.05, 1.0)
        x[12:16] = [s, rng.uniform(-0.1, 0.1), ds, slip + h.curve.terms(s, math).speed * ds]
        x = h.free_body_from_contact(x)
        u = rng.uniform(-2, 2, 3)
        xdot, (tau, fx, fz) = h.contact_derivative_and_wrench(mode, x, u)
        # The model's object acceleration: d/dt of its free-body velocity along x'.
        eps = 1e-6
        acc = (
            h.free_body_from_contact(x + eps * xdot)[9:12]
            - h.free_body_from_contact(x - eps * xdot)[9:12]
        ) / (2 * eps)
        # Newton-Euler: unknowns (x'', z'', theta'', f_n); f = f_n (n - mu_k sign(w_s) t).
        beta, w, vh = x[0], x[3], x[4:6]
        R = _rot(beta)
        n, t = R @ [0.0, 1.0], R @ [1.0, 0.0]
        q = np.array([x[6], x[7], x[8], beta, x[1], x[2]])
        qd = np.array([x[9], x[10], x[11], w, *(R @ vh)])
        qdd_hand = np.array([u[0], *(R @ (u[1:] + w * _jay(vh)))])
        e = 1e-4
        grad = np.array(
            [(_gap(q + e * ei, A, C) - _gap(q - e * ei, A, C)) / (2 * e) for ei in np.eye(6)]
        )
        curv = (_gap(q + e * qd, A, C) - 2 * _gap(q, A, C) + _gap(q - e * qd, A, C)) / e**2
        lever = _jay(_lowest_point(q, A, C) - q[0:2])
        sigma = math.tanh(h.curve.terms(x[12], math).turn * x[14] / rr.rolling_resistance_rate)
        fdir = n - h.mu_k * direction * t
        M = np.zeros((4, 4))
        rhs = np.zeros(4)
        M[0:2, 0:2] = MASS * np.eye(2)
        M[0:2, 3] = -fdir
        rhs[0:2] = MASS * h.gravity
        M[2, 2] = INERTIA
        M[2, 3] = -(lever @ fdir - mu_r * sigma)
        M[3, 0:3] = grad[0:3]
        rhs[3] = -curv - grad[3:] @ qdd_hand
        qdd_o, fn = np.linalg.solve(M, rhs)[0:3], np.linalg.solve(M, rhs)[3]
        np.testing.assert_allclose(acc, qdd_o, rtol=1e-5, atol=1e-5)
        assert fz == pytest.approx(fn, rel=1e-5, abs=1e-6)
        assert fx == pytest.approx(-h.mu_k * direction * fz, rel=1e-12, abs=1e-12)
        assert tau == pytest.approx(-mu_r * sigma * fz, rel=1e-12, abs=1e-14)


def test_painleve_is_named():
    # A flat ellipse touching near its end, sliding against a large friction coefficient.
    h = _model(mu_s=5.0, mu_k=5.0)
    x = np.zeros(16)
    x[12:16] = [1.0, 0.0, 0.0, 1.0]
    with pytest.raises(PainleveError, match="Painleve"):
        h.contact_derivative_and_wrench(SLIDING_FORWARD, x, [0.0, 0.0, 0.0])


# ---- impacts ----
def _touching(h, hand_pose, s_o, u_h, velocity, hand_twist=(0.0, 0.0, 0.0)):
    """A free body touching the plate at (s_o, u_h) with the given {s} velocity (x', z', th')."""
    pose = object_pose_from_contact(h.curve, hand_pose, s_o, u_h)
    return h.from_free_body([*hand_pose, *hand_twist], [*pose, *velocity])


@pytest.mark.parametrize("s_o", [0.0, 0.7, -1.1, 2.0])
def test_plastic_impact_loses_the_analytic_energy(s_o):
    """An elliptical disk hitting a fixed line at (v_t, v_n, omega) with enough friction to stick:
    its angular momentum about the contact point is conserved, and it leaves rotating about
    that point, so T+ = H_c^2 / (2 (I + m |rho|^2)), rho = G - c."""
    h = _model(mu_s=20.0, mu_k=20.0, plate_width=1.0)
    for vt, vn, omega in ((0.3, -1.0, 2.0), (-0.5, -0.4, -6.0), (0.0, -2.0, 0.0)):
        x = _touching(h, (0.0, 0.0, 0.0), s_o, 0.02, (vt, vn, omega))
        contact = h.plate_contact(x)
        rho = x[6:8] - contact.point  # G - c (hand at the origin, unrotated)
        v = x[9:11]
        H_c = INERTIA * omega + MASS * (_jay(rho) @ v)
        t_minus = 0.5 * MASS * (v @ v) + 0.5 * INERTIA * omega**2
        t_plus = H_c**2 / (2.0 * (INERTIA + MASS * (rho @ rho)))
        result = h.impact(x)
        y = result.x
        t_after = 0.5 * MASS * (y[9:11] @ y[9:11]) + 0.5 * INERTIA * y[11] ** 2
        assert result.stuck
        assert t_after == pytest.approx(t_plus, rel=1e-10)
        assert t_minus - t_after > 0.0
        np.testing.assert_allclose(result.v_after, 0.0, atol=1e-12)
        # It leaves rotating about the contact point: v_G = omega+ J rho.
        np.testing.assert_allclose(y[9:11], y[11] * _jay(rho), atol=1e-12)


def test_no_energy_gained_at_any_impact():
    rng = np.random.default_rng(3)
    count = {"stuck": 0, "slid": 0}
    for i in range(400):
        e = (0.0, 0.4, 1.0, 0.0)[i % 4]
        law = "routh" if i % 4 == 3 else "auto"  # plastic: both laws
        mu = rng.uniform(0.0, 1.5)
        h = _model(
            mu_s=mu,
            mu_k=mu * rng.uniform(0.5, 1.0),
            restitution=e,
            capture_speed=0.0,
            impact_law=law,
        )
        moving = i % 2 == 1
        twist = rng.uniform(-1, 1, 3) if moving else np.zeros(3)
        hand = rng.uniform(-0.5, 0.5, 3)
        x = _touching(h, hand, rng.uniform(-math.pi, math.pi), 0.0, (0.0, 0.0, 0.0), twist)
        # A random approach velocity relative to the hand (normal part toward the plate).
        r, _, _ = h.relative_motion(x)
        u_rel = rng.normal(size=2)
        rel_omega = rng.normal() * 10
        contact = h.plate_contact(x)
        vn = u_rel[1] + rel_omega * _jay(contact.point - r)[1]
        if vn >= 0:
            u_rel[1] -= vn + rng.uniform(0.05, 1.0)
        R = _rot(hand[0])
        x[9:11] = R @ (u_rel + twist[1:] + twist[0] * _jay(r))
        x[11] = rel_omega + twist[0]
        before = h.relative_kinetic_energy(x)
        result = h.impact(x)
        after = h.relative_kinetic_energy(result.x)
        assert after <= before * (1 + 1e-12) + 1e-15
        assert result.impulse[1] >= 0.0
        assert abs(result.impulse[0]) <= max(h.mu_s, h.mu_k) * result.impulse[1] * (1 + 1e-9)
        assert result.v_after[1] >= -1e-12  # no approach left
        if not moving:
            assert h.energy(FLIGHT, result.x) <= h.energy(FLIGHT, x) * (1 + 1e-12) + 1e-15
        count["stuck" if result.stuck else "slid"] += 1
    assert count["stuck"] > 20 and count["slid"] > 20  # both impact laws exercised


def test_plastic_laws_agree_when_the_slip_keeps_its_direction():
    """Routh's plastic impact equals the algebraic rule (P* in the cone: stick; else the cone's
    edge) unless the slip stops and reverses within the impact (then only Routh's follows
    Coulomb's law at every instant)."""
    rng = np.random.default_rng(5)
    agree = 0
    for _ in range(2000):
        L = rng.normal(size=(2, 2))
        K = L @ L.T + 0.05 * np.eye(2)
        v = rng.normal(size=2)
        v[1] = -abs(v[1])
        mu = rng.uniform(0.0, 2.0)
        P_r, v_r, stuck_r = routh_impulse(K, v, mu, mu, 0.0)
        P_a, v_a, stuck_a = plastic_impulse(K, v, mu, mu)
        P_star = -np.linalg.solve(K, v)
        if stuck_a:
            np.testing.assert_allclose(P_a, P_star, rtol=1e-12, atol=1e-14)
        else:
            assert abs(P_a[0]) == pytest.approx(mu * P_a[1], rel=1e-12)
        assert v_a[1] == 0.0 and v_r[1] == pytest.approx(0.0, abs=1e-12)
        reversed_slip = v[0] * v_r[0] < 0.0 or (stuck_r != stuck_a)
        if not reversed_slip:
            np.testing.assert_allclose(P_r, P_a, rtol=1e-9, atol=1e-12)
            agree += 1
        for P, w in ((P_r, v_r), (P_a, v_a)):  # no energy gained
            assert P @ (v + w) / 2 <= 1e-12 * (v @ np.linalg.solve(K, v))
    assert agree > 1300  # 1464 of 2000 on this seed


def test_frictionless_poisson_is_newton():
    K = np.array([[3.0, 0.7], [0.7, 2.0]])
    for e in (0.0, 0.3, 1.0):
        P, v, _ = routh_impulse(K, [0.4, -1.5], 0.0, 0.0, e)
        assert P[0] == 0.0
        assert v[1] == pytest.approx(1.5 * e, rel=1e-12)
        # e = 1 and no friction: elastic, the relative kinetic energy is conserved.
        if e == 1.0:
            Kinv = np.linalg.inv(K)
            v0 = np.array([0.4, -1.5])
            assert v @ Kinv @ v == pytest.approx(v0 @ Kinv @ v0, rel=1e-12)


def test_sliding_impact_is_on_the_cone_edge():
    h = _model(mu_s=0.1, mu_k=0.1, plate_width=1.0)
    x = _touching(h, (0.0, 0.0, 0.0), 0.0, 0.0, (2.0, -1.0, 0.0))
    result = h.impact(x)
    assert not result.stuck
    assert result.impulse[0] == pytest.approx(-0.1 * result.impulse[1], rel=1e-12)
    assert result.v_after[1] == pytest.approx(0.0, abs=1e-12)
    assert result.v_after[0] > 0.0  # still slipping forward, slowed


def test_capture_rule_turns_a_slow_bounce_into_contact():
    for e, captured in ((0.5, True), (0.5, False)):
        speed = 0.1 if captured else 1.0
        h = _model(mu_s=2.0, mu_k=2.0, restitution=e, capture_speed=0.06)
        x = _touching(h, (0.0, 0.0, 0.0), 0.0, 0.0, (0.0, -speed, 0.0))
        result = h.impact(x)
        if captured:  # e v_n = 0.05 <= 0.06: plastic
            assert result.v_after[1] == pytest.approx(0.0, abs=1e-12)
            mode = h.transition_map[IMPACT].select_guard(result.x, np.zeros(3))
            assert mode.target == ROLLING
        else:
            assert result.v_after[1] == pytest.approx(e * speed, rel=1e-12)
            mode = h.transition_map[IMPACT].select_guard(result.x, np.zeros(3))
            assert mode.target == FLIGHT


def test_plate_distance_includes_the_edge():
    h = _model(plate_width=0.2)
    x = h.from_free_body(np.zeros(6), [0.0, C + 0.03, 0.0, 0.0, 0.0, 0.0])
    assert h.signed_distance(x) == pytest.approx(0.03, abs=1e-14)
    assert h.plate_contact(x).on_plate
    # Beyond the edge: the distance from the corner (0.1, 0) to the ellipse centred at (0.15, C).
    x = h.from_free_body(np.zeros(6), [0.1 + 0.05, C, 0.0, 0.0, 0.0, 0.0])
    contact = h.plate_contact(x)
    assert not contact.on_plate
    s = np.linspace(-math.pi, math.pi, 200001)
    brute = np.min(np.hypot(0.15 + A * np.sin(s) - 0.1, C - C * np.cos(s)))
    inside = (0.05 / A) ** 2 + (C / C) ** 2 < 1.0
    assert contact.distance == pytest.approx(-brute if inside else brute, abs=1e-9)
    # Continuous where the lowest point passes the edge.
    x_edge = h.from_free_body(np.zeros(6), [0.0, C + 0.01, 0.3, 0.0, 0.0, 0.0])
    r = h.plate_contact(x_edge).point[0]  # the lowest point's x_h
    x_edge[6] += 0.1 - r - 1e-9
    below = h.plate_contact(x_edge)
    x_edge[6] += 2e-9
    past = h.plate_contact(x_edge)
    assert below.on_plate and not past.on_plate
    assert past.distance == pytest.approx(below.distance, abs=1e-8)


def test_contact_modes_are_listed():
    assert CONTACT_MODES == (ROLLING, SLIDING_FORWARD, SLIDING_BACKWARD)


def test_touchdown_witness_sees_the_corner_even_past_it():
    h = _model(plate_width=0.2)
    margin = h.touchdown_margin
    on = h.from_free_body(np.zeros(6), [0.0, C + 0.03, 0.4, 0.0, 0.0, 0.0])
    assert h.touchdown_witness(on) == pytest.approx(h.signed_distance(on) + margin, abs=1e-15)
    # A circle of radius C centred 0.03 past the edge: the corner's vertical line meets its
    # lower boundary sqrt(C^2 - 0.03^2) below the centre; the witness is that point's height
    # above the corner (zero at the touch, negative inside and after passing below).
    circle = PlanarHybridModel(
        PlanarRollingModel(EllipseCurve(C, C), MASS, INERTIA), plate_width=0.2
    )
    for z in (0.2, 0.04, 0.0, -0.3):
        x = circle.from_free_body(np.zeros(6), [0.13, z, 0.0, 0.0, 0.0, 0.0])
        lower = z - math.sqrt(C * C - 0.03**2)  # the boundary's height above the corner
        assert circle.touchdown_witness(x) == pytest.approx(lower + margin, abs=1e-12)
    far = circle.from_free_body(np.zeros(6), [0.2, -0.3, 0.0, 0.0, 0.0, 0.0])
    assert circle.touchdown_witness(far) > 0.0  # passing beside the plate: no touch
