"""The hybrid planar model and the hybrid station with the centre of mass off the ellipse's centre
(RD-6's randomized com_offset): the free body is the centre of mass, poses are {o}'s; sliding
against an independent Newton-Euler derivation, energy in rolling, frictionless sliding and
flight, impacts (no energy gained, angular momentum about the contact point), the contact <->
free-body maps, a dropped offset ellipse's rest pose, the station's outputs and drop through the
impact, and planar_station_hybrid's drawn trial rolling as the plain station."""

import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from rolling_drake.control.planar_designs import design_damping
from rolling_drake.diagrams import MakePlanarClosedLoop, MakePlanarController
from rolling_drake.diagrams.planar_station import MakePlanarStation, SetPlanarStationInitialState
from rolling_drake.dynamics.planar_curve import (
    EllipseCurve,
    PlanarRollingModel,
    object_pose_from_contact,
)
from rolling_drake.dynamics.station_truth import station_truth
from rolling_drake.experiments.run import trial_draws
from rolling_drake.hybrid.planar import (
    FLIGHT,
    ROLLING,
    SLIDING_BACKWARD,
    SLIDING_FORWARD,
    PlanarHybridModel,
)
from rolling_drake.scenarios import LoadScenario
from rolling_drake.systems.planar_hybrid_plant import PlanarHybridPlant
from rolling_drake.systems.planar_hybrid_station_plant import PlanarHybridStationPlant

A, C, MASS = 0.08, 0.05, 0.4
INERTIA = MASS * (A * A + C * C) / 4.0
OFFSETS = [(0.004, -0.003), (-0.006, 0.002), (0.0005, 0.0)]


def _model(offset, mu_s=0.8, mu_k=0.6, restitution=0.0, rolling_resistance=0.0, **kw):
    rolling = PlanarRollingModel(
        EllipseCurve(A, C),
        MASS,
        INERTIA,
        mu_s=mu_s,
        rolling_resistance=rolling_resistance,
        com_offset=offset,
    )
    return PlanarHybridModel(rolling, mu_k=mu_k, restitution=restitution, **kw)


def _rot(t):
    return np.array([[math.cos(t), math.sin(t)], [-math.sin(t), math.cos(t)]])


def _jay(v):
    return np.array([v[1], -v[0]])


def _centre(q, offset):
    """{o}'s origin in {s} from the centre of mass (x, z) and the angle theta: the offset
    p_OG = (o_x, o_z) in {o} is R(theta) (o_x, -o_z) in {s} (R_SO = R_y(theta) Rot_x(pi))."""
    return np.array(q[0:2]) - _rot(q[2]) @ np.array([offset[0], -offset[1]])


def _random_contact(h, rng, slip=0.0):
    x = np.zeros(16)
    x[0:6] = [*rng.uniform(-0.4, 0.4, 3), *rng.uniform(-1, 1, 3)]
    s, ds = rng.uniform(-3, 3), rng.normal()
    x[12:16] = [s, rng.uniform(-0.1, 0.1), ds, slip + h.curve.terms(s, math).speed * ds]
    return h.free_body_from_contact(x)


# ---- the maps ----
@pytest.mark.parametrize("offset", OFFSETS)
def test_free_body_is_the_centre_of_mass_and_round_trips(offset):
    h = _model(offset)
    rng = np.random.default_rng(11)
    for i in range(20):
        x = _random_contact(h, rng, slip=rng.normal() if i % 2 else 0.0)
        y = h.contact_from_free_body(x)
        np.testing.assert_allclose(y, x, atol=1e-12)
        assert h.signed_distance(x) == pytest.approx(0.0, abs=1e-14)
        np.testing.assert_allclose(h.relative_contact_velocity(x)[1], 0.0, atol=1e-12)
        if i % 2 == 0:  # rolling: PlanarRollingModel's centre of mass, pose, velocity, energy
            x10 = h.rolling_state(x)
            np.testing.assert_allclose(x[6:8], h.rolling.com_position_planar(x10), atol=1e-14)
            np.testing.assert_allclose(
                h.object_pose_planar(ROLLING, x), h.rolling.object_pose_planar(x10), atol=1e-14
            )
            np.testing.assert_allclose(x[9:12], h.rolling.object_velocity(x10), atol=1e-13)
            assert h.energy(ROLLING, x) == pytest.approx(h.rolling.energy(x10), abs=1e-14)
        # {o}'s pose is the contact placement's; the free body is offset from it by p_OG.
        pose = object_pose_from_contact(h.curve, x[0:3], x[12], x[13])
        np.testing.assert_allclose(h.object_pose_planar(FLIGHT, x), pose, atol=1e-14)
        np.testing.assert_allclose(_centre(x[6:9], offset), pose[0:2], atol=1e-14)
        assert np.linalg.norm(x[6:8] - pose[0:2]) == pytest.approx(math.hypot(*offset))
        # {o}'s velocity by finite differences of its pose along the free body's motion.
        eps = 1e-7
        xp, xm = x.copy(), x.copy()
        xp[6:9] += eps * x[9:12]
        xm[6:9] -= eps * x[9:12]
        v_o = (h.body_pose(xp) - h.body_pose(xm)) / (2 * eps)
        body = h.free_body_from_object_pose(pose, v_o)
        np.testing.assert_allclose(body, x[6:12], atol=1e-8)
        # A free body placed anywhere touching the plate maps back to the same contact.
        x2 = h.from_free_body(x[0:6], body)
        np.testing.assert_allclose(h.contact_from_free_body(x2)[12:14], x[12:14], atol=1e-10)


def test_offset_changes_the_contact_of_a_given_body():
    """The same free body (centre of mass) with and without an offset touches the plate at
    different points: the offset is not ignored."""
    a, b = _model((0.0, 0.0)), _model((0.004, -0.003))
    x = np.zeros(16)
    x[12:16] = [0.7, 0.01, 0.0, 0.0]
    xa = a.free_body_from_contact(x)
    xb = b.free_body_from_contact(x)
    assert np.linalg.norm(xa[6:8] - xb[6:8]) == pytest.approx(0.005, rel=1e-12)
    assert abs(a.signed_distance(xb)) > 1e-4


# ---- sliding against Newton-Euler in maximal coordinates ----
def _gap(q, offset):
    """The plate-to-ellipse gap from the support function, q = (x_G, z_G, theta, beta, x_h, z_h)."""
    n = _rot(q[3]) @ np.array([0.0, 1.0])
    no = _rot(q[2]).T @ n
    support = math.hypot(A * no[0], C * no[1])
    return n @ (_centre(q, offset) - np.array(q[4:6])) - support


def _lowest_point(q, offset):
    n = _rot(q[3]) @ np.array([0.0, 1.0])
    no = _rot(q[2]).T @ n
    support = math.hypot(A * no[0], C * no[1])
    local = -np.array([A * A * no[0], C * C * no[1]]) / support
    return _centre(q, offset) + _rot(q[2]) @ local


@pytest.mark.parametrize("mode", [SLIDING_FORWARD, SLIDING_BACKWARD])
@pytest.mark.parametrize("offset", OFFSETS[:2])
def test_sliding_with_offset_matches_newton_euler(mode, offset):
    mu_r = 1e-3
    h = _model(offset, mu_s=0.8, mu_k=0.5, rolling_resistance=mu_r)
    rr = h.rolling
    direction = 1.0 if mode == SLIDING_FORWARD else -1.0
    rng = np.random.default_rng(17 if mode == SLIDING_FORWARD else 18)
    for _ in range(12):
        x = _random_contact(h, rng, slip=direction * rng.uniform(0.05, 1.0))
        u = rng.uniform(-2, 2, 3)
        xdot, (tau, fx, fz) = h.contact_derivative_and_wrench(mode, x, u)
        eps = 1e-6
        acc = (
            h.free_body_from_contact(x + eps * xdot)[9:12]
            - h.free_body_from_contact(x - eps * xdot)[9:12]
        ) / (2 * eps)
        beta, w, vh = x[0], x[3], x[4:6]
        R = _rot(beta)
        n, t = R @ [0.0, 1.0], R @ [1.0, 0.0]
        q = np.array([x[6], x[7], x[8], beta, x[1], x[2]])
        qd = np.array([x[9], x[10], x[11], w, *(R @ vh)])
        qdd_hand = np.array([u[0], *(R @ (u[1:] + w * _jay(vh)))])
        e = 1e-4
        grad = np.array(
            [(_gap(q + e * ei, offset) - _gap(q - e * ei, offset)) / (2 * e) for ei in np.eye(6)]
        )
        curv = (_gap(q + e * qd, offset) - 2 * _gap(q, offset) + _gap(q - e * qd, offset)) / e**2
        lever = _jay(_lowest_point(q, offset) - q[0:2])  # contact point relative to G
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
        solution = np.linalg.solve(M, rhs)
        np.testing.assert_allclose(acc, solution[0:3], rtol=1e-5, atol=1e-5)
        assert fz == pytest.approx(solution[3], rel=1e-5, abs=1e-6)
        assert fx == pytest.approx(-h.mu_k * direction * fz, rel=1e-12, abs=1e-12)
        assert tau == pytest.approx(-mu_r * sigma * fz, rel=1e-12, abs=1e-14)


# ---- energy ----
def _integrate(h, mode, x0, duration):
    def f(_, x):
        return h.derivative(mode, x, np.zeros(3))

    sol = solve_ivp(
        f, (0.0, duration), x0, method="DOP853", rtol=1e-11, atol=1e-13, dense_output=True
    )
    return sol


@pytest.mark.parametrize("mode", [ROLLING, SLIDING_FORWARD])
def test_energy_is_conserved_rolling_and_sliding_without_friction(mode):
    """Hand at rest: rolling (PlanarRollingModel's equations) and frictionless sliding keep the
    centre of mass's energy; with the offset the object rocks about a point off its centre."""
    h = _model((0.004, -0.003), mu_k=0.0)
    x = np.zeros(16)
    s = 0.6
    x[12:16] = [s, 0.0, 2.0, h.curve.terms(s, math).speed * 2.0 + (0.3 if mode != ROLLING else 0)]
    x = h.free_body_from_contact(x)
    sol = _integrate(h, mode, x, 0.4)
    energies = [h.energy(mode, sol.sol(t)) for t in np.linspace(0.0, 0.4, 41)]
    assert max(energies) - min(energies) < 1e-9 * abs(energies[0]) + 1e-12
    swing = [h.contact_wrench(mode, sol.sol(t), np.zeros(3))[2] for t in np.linspace(0, 0.4, 41)]
    assert min(swing) > 0.0  # stayed in contact: a valid test of the mode
    assert np.ptp([sol.sol(t)[12] for t in np.linspace(0.0, 0.4, 41)]) > 0.2


def test_sliding_with_friction_and_flight_energy():
    h = _model((0.004, -0.003), mu_k=0.5)
    x = np.zeros(16)
    x[12:16] = [0.3, 0.0, 1.0, h.curve.terms(0.3, math).speed * 1.0 + 0.5]
    x = h.free_body_from_contact(x)
    sol = _integrate(h, SLIDING_FORWARD, x, 0.05)
    ts = np.linspace(0.0, 0.05, 21)
    assert all(h.slip_velocity(sol.sol(t)) > 0 for t in ts)
    energies = np.array([h.energy(SLIDING_FORWARD, sol.sol(t)) for t in ts])
    assert np.all(np.diff(energies) < 0.0)  # Coulomb friction dissipates
    # Flight: the free body's energy and the {o} origin circling the centre of mass.
    flying = h.free_body_from_contact(sol.sol(0.05))
    assert h.energy(FLIGHT, flying) == pytest.approx(h.energy(SLIDING_FORWARD, flying), abs=1e-15)
    fl = _integrate(h, FLIGHT, flying, 0.2)
    for t in np.linspace(0.0, 0.2, 11):
        y = fl.sol(t)
        assert h.energy(FLIGHT, y) == pytest.approx(h.energy(FLIGHT, flying), rel=1e-10)
        pose = h.object_pose_planar(FLIGHT, y)
        assert np.linalg.norm(y[6:8] - pose[0:2]) == pytest.approx(0.005, rel=1e-9)
        assert pose[2] == pytest.approx(flying[8] + flying[11] * t, abs=1e-9)


# ---- impacts ----
def _approach(h, rng, hand, twist):
    s_o = rng.uniform(-math.pi, math.pi)
    x = np.zeros(16)
    x[0:6] = [*hand, *twist]
    x[12:16] = [s_o, rng.uniform(-0.1, 0.1), 0.0, 0.0]
    x = h.free_body_from_contact(x)
    r, _, _ = h.relative_motion(x)
    u_rel, rel_omega = rng.normal(size=2), rng.normal() * 10
    contact = h.plate_contact(x)
    vn = u_rel[1] + rel_omega * _jay(contact.point - r)[1]
    if vn >= 0:
        u_rel[1] -= vn + rng.uniform(0.05, 1.0)
    x[9:11] = _rot(hand[0]) @ (u_rel + twist[1:] + twist[0] * _jay(r))
    x[11] = rel_omega + twist[0]
    return x


def test_no_energy_gained_at_random_impacts_with_offset():
    rng = np.random.default_rng(23)
    count = {"stuck": 0, "slid": 0}
    for i in range(300):
        e = (0.0, 0.4, 1.0, 0.0)[i % 4]
        law = "routh" if i % 4 == 3 else "auto"
        mu = rng.uniform(0.0, 1.5)
        offset = rng.uniform(-0.006, 0.006, 2)
        h = _model(offset, mu_s=mu, mu_k=mu * rng.uniform(0.5, 1.0), restitution=e,
                   capture_speed=0.0, impact_law=law, plate_width=1.0)  # fmt: skip
        moving = i % 2 == 1
        twist = rng.uniform(-1, 1, 3) if moving else np.zeros(3)
        x = _approach(h, rng, rng.uniform(-0.5, 0.5, 3), twist)
        result = h.impact(x)
        assert h.relative_kinetic_energy(result.x) <= h.relative_kinetic_energy(x) * (1 + 1e-12)
        assert result.impulse[1] >= 0.0 and result.v_after[1] >= -1e-12
        if not moving:
            assert h.energy(FLIGHT, result.x) <= h.energy(FLIGHT, x) * (1 + 1e-12) + 1e-15
        count["stuck" if result.stuck else "slid"] += 1
    assert count["stuck"] > 20 and count["slid"] > 20


@pytest.mark.parametrize("offset", OFFSETS[:2])
def test_impact_conserves_angular_momentum_about_the_contact_point(offset):
    """Any impulse at the contact point c leaves the angular momentum about c (fixed hand)
    unchanged, H_c = I omega + m (J rho) . v_G with rho = G - c; a plastic stick leaves the
    object rotating about c with T+ = H_c^2 / (2 (I + m |rho|^2)) (the offset's rho, not the
    ellipse centre's)."""
    rng = np.random.default_rng(29)
    for mu in (20.0, 0.3):
        h = _model(offset, mu_s=mu, mu_k=mu, plate_width=1.0)
        stuck = 0
        for _ in range(20):
            x = _approach(h, rng, (0.0, 0.0, 0.0), np.zeros(3))
            contact = h.plate_contact(x)
            rho = x[6:8] - contact.point
            H_c = INERTIA * x[11] + MASS * (_jay(rho) @ x[9:11])
            result = h.impact(x)
            y = result.x
            rho_after = y[6:8] - contact.point
            np.testing.assert_allclose(rho_after, rho, atol=1e-15)
            H_after = INERTIA * y[11] + MASS * (_jay(rho) @ y[9:11])
            assert H_after == pytest.approx(H_c, rel=1e-10, abs=1e-14)
            if result.stuck:
                stuck += 1
                t_after = 0.5 * MASS * (y[9:11] @ y[9:11]) + 0.5 * INERTIA * y[11] ** 2
                assert t_after == pytest.approx(H_c**2 / (2 * (INERTIA + MASS * rho @ rho)))
                np.testing.assert_allclose(y[9:11], y[11] * _jay(rho), atol=1e-12)
                # Into rolling: the contact coordinates reproduce the same body.
                z = h.contact_from_free_body(y)
                np.testing.assert_allclose(z[6:12], y[6:12], atol=1e-11)
                assert h.slip_velocity(z) == 0.0
        assert stuck >= 15 if mu > 1 else 0 < stuck < 20  # both kinds of impact exercised


# ---- the station ----
@pytest.fixture(scope="module")
def offset_plant():
    scenario = LoadScenario("planar_station_hybrid")
    truth = dc.replace(station_truth(scenario), com_offset=(0.0004, -0.0003))
    return PlanarHybridStationPlant(truth, mu_k=0.6, fast_path=False)


def test_station_outputs_keep_their_meaning(offset_plant):
    plant = offset_plant
    x = plant.contact_state(1.2, 0.02, q=plant.arm.home_positions + [0.1, -0.2, 0.1])
    x10 = plant.station_state(x)
    xo = plant.station.kinematics(x10).object_state
    model = plant.station.object_model
    # The camera's pose is {o}'s, as the plain station's; the body state the centre of mass's.
    np.testing.assert_allclose(
        plant.object_pose_T(ROLLING, x), plant.station.object_pose_T(x10), atol=1e-12
    )
    body = plant.object_body_state(ROLLING, x)
    np.testing.assert_allclose(body[0:2], model.com_position_planar(xo), atol=1e-12)
    np.testing.assert_allclose(body[3:6], model.object_velocity(xo), atol=1e-12)
    assert plant.energy(ROLLING, x) == pytest.approx(sum(plant.station.energy(x10)), abs=1e-12)


def test_station_drop_with_offset_goes_through_the_impact(offset_plant):
    """Dropped 1 cm onto the plate held at the holding torque: flight -> impact -> rolling, the
    arm-coupled impact losing energy, E - tau . q constant in flight and in rolling."""
    plant = offset_plant
    context = plant.CreateDefaultContext()
    xc = plant.contact_state(1.3, 0.03)
    torque = plant.holding_torque(xc)
    body = plant.object_body_state(ROLLING, xc).copy()
    body[1] += 0.01
    x0 = plant.flight_state(body)
    plant.set_state(context, FLIGHT, x0)
    plant.get_input_port(0).FixValue(context, torque)
    simulator = Simulator(plant, context)
    context.SetAccuracy(1e-9)
    simulator.AdvanceTo(0.12)
    history = plant.mode_history(context)
    assert [(r.mode, r.guard) for r in history] == [
        (FLIGHT, ""),
        ("impact", "touchdown"),
        (ROLLING, "stick"),
    ]

    def work(mode, x):
        x = np.asarray(x)
        return plant.energy(mode, x) - torque @ x[:3]

    impact = history[1]
    loss = work(FLIGHT, impact.state_before) - work(FLIGHT, impact.state)
    assert loss > 0.0
    assert work(FLIGHT, x0) == pytest.approx(work(FLIGHT, impact.state_before), abs=1e-8)
    x_end = context.get_continuous_state_vector().CopyToVector()
    assert work(FLIGHT, impact.state) == pytest.approx(work(ROLLING, x_end), abs=1e-8)


def test_dropped_offset_ellipse_comes_to_rest_with_its_centre_of_mass_over_the_contact():
    """PlanarHybridPlant: an ellipse with its centre of mass 1 cm off its centre, dropped, lands,
    rocks and (rolling resistance) comes to rest where the centre of mass is above the contact
    point (d_x = 0), tilted by about o_x a / (a^2 - c^2) from the flat side (where the
    symmetric ellipse rests), its energy m g z_G."""
    a, c, mass, ox = 0.08, 0.04, 0.3, 0.01
    rolling = PlanarRollingModel(
        EllipseCurve(a, c),
        mass,
        mass * (a * a + c * c) / 4,
        mu_s=0.8,
        rolling_resistance=2e-3,
        com_offset=(ox, 0.0),
    )
    model = PlanarHybridModel(rolling, mu_k=0.6, plate_width=0.6)
    x = model.from_free_body(np.zeros(6), [0.0, 0.15, 0.6, 0.0, 0.0, 0.0])
    plant = PlanarHybridPlant(model, initial_mode=FLIGHT)
    simulator = Simulator(plant)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-8), simulator
    )
    context = simulator.get_mutable_context()
    context.SetAccuracy(1e-8)
    plant.GetInputPort("hand_acceleration").FixValue(context, [0.0, 0.0, 0.0])
    plant.set_state(context, FLIGHT, x)
    energies = []
    for t in np.linspace(0.2, 6.0, 59):
        simulator.AdvanceTo(t)
        assert plant.mode(context) == ROLLING
        energies.append(model.energy(ROLLING, plant.state(context)))
    assert [rec.mode for rec in plant.mode_history(context)] == [FLIGHT, "impact", ROLLING]
    assert np.all(np.diff(energies) <= 1e-9)
    final = plant.state(context)
    body = model.object_state(ROLLING, final)
    assert abs(body[5]) < 1e-3
    s_rest = brentq(lambda s: model.contact_to_com(model.curve.terms(s, math))[0], -0.5, 0.5)
    assert s_rest == pytest.approx(ox * a / (a * a - c * c), rel=0.1)
    assert final[12] == pytest.approx(s_rest, abs=2e-3)
    assert energies[-1] == pytest.approx(-mass * model.gravity[1] * body[1], rel=1e-9)
    d_rest = model.contact_to_com(model.curve.terms(s_rest, math))
    assert body[1] == pytest.approx(d_rest[1], abs=1e-5)  # G above the contact, at height d_z


def test_planar_station_hybrid_trial_draw_rolls_as_the_plain_station():
    """planar_station_hybrid now draws RD-6's centre-of-mass offset: a trial's drawn truth builds
    the hybrid station, and under RD-6's damping controller it rolls step for step as the plain
    station with the same truth and sensor seed (rolling is PlanarStationPlant's com_offset
    path, unchanged)."""
    scenario = LoadScenario("planar_station_hybrid")
    assert scenario.station.randomization.com_offset == pytest.approx(0.0005)
    draw = trial_draws(scenario, seed=3, count=1)[0]
    assert 0.0 < math.hypot(*draw.com_offset) <= 0.0005
    truth = station_truth(scenario).with_draw(draw)
    design = design_damping(scenario)
    plain = dc.replace(scenario, hybrid=dc.replace(scenario.hybrid, enabled=False))
    finals = []
    for s in (scenario, plain):
        station = MakePlanarStation(s, truth=truth, sensor_seed=draw.seed)
        loop = MakePlanarClosedLoop(station, MakePlanarController(s, design))
        simulator = Simulator(loop)
        ApplySimulatorConfig(s.simulator, simulator)
        context = simulator.get_mutable_context()
        SetPlanarStationInitialState(station, context, s, s_o=math.pi / 2 + 0.2)
        simulator.AdvanceTo(0.4)
        names = ("truth.arm_state", "truth.object_state", "camera.object_pose")
        finals.append([loop.GetOutputPort(n).Eval(context).copy() for n in names])
        if s is scenario:
            assert [r.mode for r in loop.GetOutputPort("truth.mode_history").Eval(context)] == [
                ROLLING
            ]
    for hybrid_value, plain_value in zip(*finals, strict=True):
        np.testing.assert_allclose(hybrid_value, plain_value, atol=1e-10)
    assert abs(finals[0][1][3] - (math.pi / 2 + 0.2)) > 1e-3
