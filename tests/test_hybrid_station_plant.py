"""PlanarHybridStationPlant: the arm and the object through rolling, sliding, flight and impacts,
coupled exactly in every mode (energy of the coupled system in flight and rolling, a drop onto the
held plate losing exactly the impact's energy, the arm's velocity jump, the coupled sliding
equations and their friction power, witnesses zero at every transition, input jumps)."""

import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from rolling_drake.dynamics.planar_arm import closed_form_arm_terms, inverse_dynamics_torque
from rolling_drake.dynamics.station_truth import station_truth
from rolling_drake.errors import ArmInputError
from rolling_drake.hybrid import HybridError
from rolling_drake.hybrid.planar import (
    FLIGHT,
    IMPACT,
    ROLLING,
    SLIDING_BACKWARD,
    SLIDING_FORWARD,
)
from rolling_drake.scenarios import LoadScenario
from rolling_drake.systems.planar_hybrid_station_plant import PlanarHybridStationPlant
from rolling_drake.systems.planar_station_plant import conversion_maps


@pytest.fixture(scope="module")
def truth():
    return station_truth(LoadScenario("planar_station"))


@pytest.fixture(scope="module")
def plant(truth):
    return PlanarHybridStationPlant(truth)


def _run(plant, mode, x0, torque, duration, accuracy=1e-10):
    context = plant.CreateDefaultContext()
    plant.set_state(context, mode, x0)
    plant.GetInputPort("torque").FixValue(context, np.asarray(torque, dtype=float))
    simulator = Simulator(plant, context)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=accuracy), simulator
    )
    context.SetAccuracy(accuracy)
    status = simulator.AdvanceTo(duration)
    return context, status


def _state(context):
    return context.get_continuous_state_vector().CopyToVector()


def _jay(v):
    return np.array([v[1], -v[0]])


def _assert_witnesses_zero_at_transitions(plant, context, torque):
    """Each transition out of a continuous mode happened where its guard's witness is zero
    (evaluated at the state before the reset)."""
    u = np.concatenate([torque, np.zeros(3)])
    history = plant.mode_history(context)
    checked = 0
    for before, after in zip(history[:-1], history[1:], strict=True):
        source = plant.transition_map[before.mode]
        if source.instantaneous:
            continue
        guard = next(g for g in source.guards if g.name == after.guard)
        value = guard.witness(np.array(after.state_before), u)
        scale = abs(guard.witness(np.array(before.state), u)) + 1e-9
        assert abs(value) <= 1e-6 * scale + 1e-9, (before.mode, after.guard, value, scale)
        checked += 1
    return checked


def test_ports_state_and_map(plant):
    inputs = {plant.get_input_port(i).get_name() for i in range(plant.num_input_ports())}
    assert inputs == {"torque", "disturbance_wrench"}
    sizes = {
        "arm_state": 6,
        "object_state": 10,
        "contact_wrench": 3,
        "torque_applied": 3,
        "saturation": 3,
        "object_pose_T": 3,
        "object_body_state": 6,
        "state": 16,
        "mode": 1,
    }
    for name, size in sizes.items():
        assert plant.GetOutputPort(name).size() == size
    assert plant.HasOutputPort("mode_history")
    # The same contract as PlanarStationPlant for every port they share.
    for name in ("arm_state", "object_state", "contact_wrench", "torque_applied", "saturation"):
        assert plant.station.GetOutputPort(name).size() == sizes[name]
    assert plant.num_continuous_states() == 16
    assert set(plant.mode_names) >= {ROLLING, SLIDING_FORWARD, FLIGHT, IMPACT, "edge"}
    context = plant.CreateDefaultContext()
    x = plant.contact_state(1.0, 0.02)
    plant.set_state(context, ROLLING, x)
    plant.GetInputPort("torque").FixValue(context, plant.holding_torque(x))
    # In rolling the outputs are PlanarStationPlant's at the same (q, v, contact).
    station_context = plant.station.CreateDefaultContext()
    station_context.SetContinuousState(plant.station_state(x))
    plant.station.GetInputPort("torque").FixValue(station_context, plant.holding_torque(x))
    for name in ("object_state", "contact_wrench", "object_pose_T"):
        np.testing.assert_allclose(
            plant.GetOutputPort(name).Eval(context),
            plant.station.GetOutputPort(name).Eval(station_context),
            atol=1e-12,
        )
    assert plant.GetOutputPort("mode").Eval(context)[0] == plant.mode_names.index(ROLLING)
    (record,) = plant.GetOutputPort("mode_history").Eval(context)
    assert record.mode == ROLLING and record.guard == ""


def test_generic_coupled_solve_is_the_station_rolling_solve(truth, plant):
    # The coupled solve with the rolling model's affine terms equals PlanarStationPlant.solve
    # (the sliding mode uses the same solve with its own terms).
    rng = np.random.default_rng(2)
    for _ in range(4):
        q = plant.arm.home_positions + rng.uniform(-0.3, 0.3, 3)
        x = plant.contact_state(rng.uniform(-3, 3), 0.03, q=q, v=rng.normal(size=3), ds_o=2.0)
        torque, disturbance = rng.normal(size=3), rng.normal(size=3) * 0.1
        generic = plant.coupled_solve(
            x, torque, disturbance, plant.station.object_model.derivative_and_wrench
        )
        exact = plant.solve(ROLLING, x, torque, disturbance)
        np.testing.assert_allclose(generic.xdot, exact.xdot, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(generic.contact_wrench, exact.contact_wrench, atol=1e-10)


@pytest.mark.parametrize("mode", [SLIDING_FORWARD, SLIDING_BACKWARD])
def test_coupled_sliding_satisfies_both_bodies_and_dissipates(truth, mode):
    """In sliding the arm's equation M vdot + b = tau + J^T K w_c and the object's sliding
    equations at the hand's acceleration hold together, and d/dt (E - tau . q) equals the
    friction power f_x w_s (<= 0) plus the disturbance's."""
    plant = PlanarHybridStationPlant(dc.replace(truth, mu_s=0.3), mu_k=0.25)
    rng = np.random.default_rng(4)
    direction = 1.0 if mode == SLIDING_FORWARD else -1.0
    for _ in range(4):
        q = plant.arm.home_positions + rng.uniform(-0.2, 0.2, 3)
        x = plant.contact_state(rng.uniform(0.5, 2.5), 0.02, q=q, v=rng.normal(size=3) * 0.3)
        x[15] += direction * rng.uniform(0.05, 0.3)  # slipping
        torque = plant.holding_torque(x) + rng.normal(size=3) * 0.05
        sol = plant.solve(mode, x, torque)
        kin = plant.station.kinematics(plant.station_state(x))
        terms, xo = kin.terms, kin.object_state
        vdot = sol.xdot[3:6]
        _, _, K = conversion_maps(terms.pose[0], kin.twist, xo[4])
        np.testing.assert_allclose(
            terms.M @ vdot + terms.bias, torque + terms.J.T @ (K @ sol.contact_wrench), atol=1e-9
        )
        xdot10, wrench = plant.model.sliding_derivative_and_wrench(
            xo, sol.hand_acceleration, direction
        )
        np.testing.assert_allclose(sol.xdot[14:16], xdot10[8:10], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(sol.contact_wrench, wrench, rtol=1e-9, atol=1e-12)
        assert sol.contact_wrench[1] == pytest.approx(-direction * 0.25 * sol.contact_wrench[2])
        # Power: central difference of E - tau . q along x' equals f_x w_s.
        h = 1e-6

        def work(y, torque=torque):
            return plant.energy(mode, y) - torque @ y[:3]

        rate = (work(x + h * sol.xdot) - work(x - h * sol.xdot)) / (2 * h)
        slip = plant.model.slip_velocity(plant.model_state(x))
        friction_power = sol.contact_wrench[1] * slip
        assert friction_power < 0.0
        assert rate == pytest.approx(friction_power, rel=1e-5, abs=1e-9)


def test_energy_conserved_in_rolling_and_flight_without_torques(truth):
    # Rolling: the arm on a level table (gravity off), zero torque, spinning: the coupled
    # system's energy is conserved and it rolls throughout.
    lossless = dc.replace(truth, arm=dc.replace(truth.arm, gravity=0.0))
    plant = PlanarHybridStationPlant(lossless)
    x0 = plant.contact_state(1.2, 0.02, v=[0.3, -0.5, 0.6], ds_o=2.0)
    context, _ = _run(plant, ROLLING, x0, np.zeros(3), 0.5)
    assert [r.mode for r in plant.mode_history(context)] == [ROLLING]
    e0 = plant.energy(ROLLING, x0)
    assert plant.energy(ROLLING, _state(context)) == pytest.approx(e0, rel=1e-9)
    # Flight: gravity on, zero torque, the arm falling and the object thrown spinning high
    # above the plate: the arm alone and the free body each conserve their energy.
    plant = PlanarHybridStationPlant(truth)
    body = plant.object_body_state(ROLLING, plant.contact_state(math.pi / 2, 0.0))
    body = np.array([*body[:3], 0.1, 0.5, 3.0]) + [0.0, 0.3, 0.0, 0.0, 0.0, 0.0]
    x0 = plant.flight_state(body, v=[0.5, 0.2, -0.3])
    context, _ = _run(plant, FLIGHT, x0, np.zeros(3), 0.3)
    assert [r.mode for r in plant.mode_history(context)] == [FLIGHT]
    x1 = _state(context)
    assert plant.energy(FLIGHT, x1) == pytest.approx(plant.energy(FLIGHT, x0), rel=1e-9)
    # The free body's ballistic motion, exactly.
    g = plant.model.gravity
    np.testing.assert_allclose(x1[6:8], body[:2] + 0.3 * body[3:5] + 0.045 * g, atol=1e-9)
    assert x1[8] == pytest.approx(body[2] + 0.3 * 3.0, abs=1e-9)
    assert np.abs(x1[3:6]).max() > 0.5  # the arm did fall


def test_drop_onto_the_held_plate_loses_exactly_the_impact_energy(truth, plant):
    """The object dropped from 2 cm onto the plate held by the arm (the holding torque, held
    constant): E - tau . q is conserved in flight and in rolling (a constant torque's work is
    tau . dq), and drops at the impact by exactly the impact's loss; the arm's velocity jumps
    by M^-1 J_c^T F at the contact point; the relative contact velocity after is zero."""
    xc = plant.contact_state(1.3, 0.03)
    torque = plant.holding_torque(xc)
    body = plant.object_body_state(ROLLING, xc).copy()
    body[1] += 0.02
    x0 = plant.flight_state(body)
    context, _ = _run(plant, FLIGHT, x0, torque, 0.3)
    history = plant.mode_history(context)
    assert [(r.mode, r.guard) for r in history] == [
        (FLIGHT, ""),
        (IMPACT, "touchdown"),
        (ROLLING, "stick"),
    ]

    def work(mode, x):
        return plant.energy(mode, np.asarray(x)) - torque @ np.asarray(x)[:3]

    impact = history[1]
    w0 = work(FLIGHT, x0)
    loss = work(FLIGHT, impact.state_before) - work(FLIGHT, impact.state)
    assert work(FLIGHT, impact.state_before) == pytest.approx(w0, abs=1e-10)  # flight
    assert loss > 1e-4  # about m g_eff h' for a plastic landing
    w_end = work(ROLLING, _state(context))
    assert w0 - w_end == pytest.approx(loss, rel=1e-7)
    # Touch-down time: the plate rises under the holding torque (the object's weight is off
    # it), so it is met before the free-fall time sqrt(2 h / g).
    g = -plant.model.gravity[1]
    assert 0.8 * math.sqrt(0.04 / g) < impact.time < math.sqrt(0.04 / g)
    # The arm's velocity jump against the MultibodyPlant's Jacobian at the contact point.
    before, after = np.array(impact.state_before), np.array(impact.state)
    contact = plant.model.plate_contact(plant.model_state(before))
    arm = plant.arm
    arm_context = arm.plant.CreateDefaultContext()
    arm.plant.SetPositionsAndVelocities(arm_context, before[:6])
    p_H = np.array([contact.point[0], contact.point[1], 0.0])
    Jc = arm.plant.CalcJacobianTranslationalVelocity(
        arm_context, JacobianWrtVariable.kV, arm.hand_frame, p_H, arm.world_frame, arm.world_frame
    )[:2]
    R_TH = arm.hand_frame.CalcPoseInWorld(arm_context).rotation().matrix()[:2, :2]
    normal = contact.normal
    P_h = np.column_stack([_jay(normal), normal]) @ np.array(impact.impulse)
    dv = np.linalg.solve(arm.plant.CalcMassMatrix(arm_context), Jc.T @ -(R_TH @ P_h))
    # (rtol 1e-6: the impact acts at the point re-placed from the ~1 nm touch-down margin.)
    np.testing.assert_allclose(after[3:6] - before[3:6], dv, atol=1e-12, rtol=1e-6)
    assert np.abs(dv).max() > 1e-3  # the hand's velocity did jump
    rel = plant.model.relative_contact_velocity(plant.model_state(after))
    np.testing.assert_allclose(rel, 0.0, atol=1e-10)
    # The touch-down witness was zero (within its 1 nm margin) at the impact.
    assert abs(plant.model.signed_distance(plant.model_state(before))) < 2e-9
    # Entering rolling, the contact coordinates place the object where the free body was.
    entry = np.array(history[2].state)
    np.testing.assert_allclose(
        plant.object_body_state(ROLLING, entry), after[6:12], atol=1e-9, rtol=1e-9
    )


def test_tilting_plate_rolls_then_slides_where_the_cone_is_left(truth):
    plant = PlanarHybridStationPlant(dc.replace(truth, mu_s=0.1), mu_k=0.08)
    xc = plant.contact_state(math.pi / 2, 0.0)
    torque = plant.holding_torque(xc) + np.array([0.0, 0.0, 0.02])
    context, _ = _run(plant, ROLLING, xc, torque, 0.1)
    history = plant.mode_history(context)
    assert [(r.mode, r.guard) for r in history] == [
        (ROLLING, ""),
        (SLIDING_FORWARD, "friction_cone_exceeded"),
    ]
    assert 0.01 < history[1].time < 0.1
    assert _assert_witnesses_zero_at_transitions(plant, context, torque) == 1
    # At the transition |f_x| = mu_s f_z.
    _, fx, fz = plant.solve(ROLLING, np.array(history[1].state_before), torque).contact_wrench
    assert abs(fx) == pytest.approx(0.1 * fz, rel=1e-6)


class _HandToss(LeafSystem):
    """Task-space inverse dynamics (the arm alone) for a hand that holds its angle and x, and
    moves along y_T with a_y = A sin(2 pi t / T) for t < T (up, then braking harder than
    gravity), then a PD back to rest."""

    def __init__(self, params, x0, amplitude=8.0, period=0.1):
        super().__init__()
        self.params, self.x0 = params, np.asarray(x0, dtype=float)
        self.amplitude, self.period = amplitude, period
        self._arm = self.DeclareVectorInputPort("arm_state", 6)
        self.DeclareVectorOutputPort("torque", 3, self._calc)

    def acceleration(self, t, pose, velocity):
        kp, kd = 400.0, 40.0
        a = -kp * (pose - self.x0) - kd * velocity
        if t < self.period:
            a[2] = self.amplitude * math.sin(2.0 * math.pi * t / self.period)
        return a

    def _calc(self, context, output):
        state = self._arm.Eval(context)
        terms = closed_form_arm_terms(self.params, state[:3], state[3:])
        a_des = self.acceleration(context.get_time(), terms.pose, terms.velocity)
        output.SetFromVector(inverse_dynamics_torque(terms, a_des)[0])


def test_toss_releases_lands_and_every_witness_is_zero(plant):
    """The hand tossed up and braked harder than gravity: the object leaves the plate where
    f_z = 0 (flight), flies, lands (impact, the arm's velocity jumping) and rolls; every guard
    out of a continuous mode fired at its witness's zero."""
    xc = plant.contact_state(math.pi / 2, 0.0)
    builder = DiagramBuilder()
    station = builder.AddSystem(plant)
    pose0 = plant.station.kinematics(plant.station_state(xc)).terms.pose
    toss = builder.AddSystem(_HandToss(plant.arm.params, pose0))
    builder.Connect(station.GetOutputPort("arm_state"), toss.get_input_port())
    builder.Connect(toss.get_output_port(), station.GetInputPort("torque"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-9), simulator
    )
    context = simulator.get_mutable_context()
    context.SetAccuracy(1e-9)
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.set_state(plant_context, ROLLING, xc)
    simulator.AdvanceTo(0.4)
    history = plant.mode_history(plant_context)
    # As f_z falls to zero any tangential force leaves the cone first: a short slide, then the
    # release.
    assert [(r.mode, r.guard) for r in history] == [
        (ROLLING, ""),
        (SLIDING_FORWARD, "friction_cone_exceeded"),
        (FLIGHT, "contact_lost"),
        (IMPACT, "touchdown"),
        (ROLLING, "stick"),
    ]
    slide, lost, land = history[1], history[2], history[3]
    # Released while braking: the hand's a_y passes -g_eff (the object's weight alone) near
    # T/2 + asin(g/A) T / (2 pi).
    g = -plant.model.gravity[1]
    t_release = 0.05 + math.asin(g / 8.0) * 0.1 / (2.0 * math.pi)
    assert lost.time == pytest.approx(t_release, abs=2e-3)
    assert 0.0 < lost.time - slide.time < 1e-3
    checked = 0
    for before, record in zip(history[:-1], history[1:], strict=True):
        source = plant.transition_map[before.mode]
        if source.instantaneous:
            continue
        guard = next(g for g in source.guards if g.name == record.guard)
        x = np.array(record.state_before)
        terms = closed_form_arm_terms(plant.arm.params, x[:3], x[3:6])
        torque = inverse_dynamics_torque(
            terms, toss.acceleration(record.time, terms.pose, terms.velocity)
        )[0]
        value = guard.witness(x, np.concatenate([torque, np.zeros(3)]))
        tolerance = {FLIGHT: 2e-9, ROLLING: 1e-8}.get(before.mode, 1e-7)
        assert abs(value) < tolerance, (record.guard, value)
        checked += 1
    assert checked == 3
    assert land.time > lost.time + 0.05
    dv = np.array(land.state)[3:6] - np.array(land.state_before)[3:6]
    assert np.abs(dv).max() > 1e-4  # the arm's velocity jumped at the landing
    assert plant.mode(plant_context) == ROLLING


def test_input_jump_beyond_a_guard_is_taken_at_the_next_step(plant):
    # The torque pulls the plate down at 12 m/s^2 at once (more than the object's 3.99):
    # f_z < 0 from the start, no crossing for a witness to isolate; the per-step check takes
    # contact_lost at the first step.
    xc = plant.contact_state(math.pi / 2, 0.0)
    terms = plant.station.kinematics(plant.station_state(xc)).terms
    torque = inverse_dynamics_torque(terms, [0.0, 0.0, -12.0])[0]
    assert plant.solve(ROLLING, xc, torque).contact_wrench[2] < 0.0
    context, _ = _run(plant, ROLLING, xc, torque, 0.01)
    history = plant.mode_history(context)
    assert (history[1].mode, history[1].guard, history[1].time) == (FLIGHT, "contact_lost", 0.0)


def test_velocity_limit_and_bad_inputs_are_named(truth, plant):
    xc = plant.contact_state(math.pi / 2, 0.0)
    context, status = _run(plant, ROLLING, xc, plant.holding_torque(xc) + [0.0, 0.0, 0.3], 0.3)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert "joint_velocity_limit" in status.message()
    assert plant.mode(context) == "joint_velocity_limit"
    assert max(abs(_state(context)[3:6])) == pytest.approx(6.0, abs=1e-6)
    with pytest.raises(ArmInputError, match="torque"):
        plant.solve(ROLLING, xc, [math.nan, 0.0, 0.0])
    with pytest.raises(HybridError, match="16 finite"):
        plant.set_state(plant.CreateDefaultContext(), FLIGHT, np.zeros(15))
    with pytest.raises(HybridError, match="mode must be one of"):
        plant.set_state(plant.CreateDefaultContext(), IMPACT, xc)


@pytest.mark.parametrize("restitution, mu", [(0.5, 0.8), (1.0, 0.8), (1.0, 0.0)])
def test_bounces_on_the_held_plate_never_gain_energy(truth, restitution, mu):
    """Dropped from 2 cm with Poisson restitution: E - tau . q is constant in every flight and
    never rises at an impact; with e = 0.5 the bounces are captured (the capture rule) and it
    rolls; frictionless and elastic, no impact loses energy either."""
    plant = PlanarHybridStationPlant(
        dc.replace(truth, mu_s=mu), mu_k=mu, restitution=restitution, capture_speed=0.05
    )
    xc = plant.contact_state(1.3, 0.03)
    torque = plant.holding_torque(xc)
    body = plant.object_body_state(ROLLING, xc).copy()
    body[1] += 0.02
    x0 = plant.flight_state(body)
    context, _ = _run(plant, FLIGHT, x0, torque, 0.4)
    history = plant.mode_history(context)

    def work(mode, x):
        x = np.asarray(x)
        return plant.energy(mode, x) - torque @ x[:3]

    impacts = [r for r in history if r.mode == IMPACT]
    assert len(impacts) >= 2
    # The impact puts the object back from the touch-down margin's penetration (<= 2 nm) onto
    # the plate: a potential energy of at most m g 2 nm.
    slack = plant.model.mass * np.linalg.norm(plant.model.gravity) * 2e-9
    level = work(FLIGHT, x0)
    for record in impacts:
        before, after = work(FLIGHT, record.state_before), work(FLIGHT, record.state)
        assert before == pytest.approx(level, abs=1e-11)  # conserved in the flight before
        assert after <= before + slack
        if mu == 0.0:
            assert after == pytest.approx(before, abs=slack)  # elastic and frictionless
        level = after
    final_mode = plant.mode(context)
    if restitution < 1.0:
        assert final_mode == ROLLING and history[-1].guard == "stick"
        assert work(ROLLING, _state(context)) == pytest.approx(level, abs=1e-11)
    else:
        assert final_mode == FLIGHT and all(r.guard != "stick" for r in history)


def test_flight_free_body_and_disturbance(plant):
    x = plant.flight_state([0.01, 0.1, 0.3, 0.2, -0.1, 1.0])
    torque, disturbance = np.array([1.0, -0.5, 0.2]), np.array([0.002, 0.1, -0.05])
    sol = plant.solve(FLIGHT, x, torque, disturbance)
    m, inertia, g = plant.model.mass, plant.model.inertia, plant.model.gravity
    np.testing.assert_allclose(sol.xdot[6:9], x[9:12])
    np.testing.assert_allclose(sol.xdot[9:11], g + disturbance[1:] / m, atol=1e-12)
    assert sol.xdot[11] == pytest.approx(disturbance[0] / inertia)
    np.testing.assert_allclose(sol.xdot[12:], 0.0)  # the contact part is held
    np.testing.assert_allclose(sol.contact_wrench, 0.0)
    # The arm alone: M vdot + b = tau.
    terms = plant.station.kinematics(plant.station_state(x)).terms
    np.testing.assert_allclose(terms.M @ sol.xdot[3:6] + terms.bias, torque, atol=1e-10)


def test_landing_with_forward_speed_slides_then_rolls(truth):
    """Thrown 1 cm above the held plate at 0.3 m/s with mu = 0.3: a sliding impact on the mu_k
    cone's edge, a Coulomb slide (coupled) that dissipates, and the slip stopping (its witness
    zero) into rolling, where E - tau . q is constant again."""
    plant = PlanarHybridStationPlant(dc.replace(truth, mu_s=0.3), mu_k=0.24)
    xc = plant.contact_state(math.pi / 2, -0.05)
    torque = plant.holding_torque(xc)
    body = plant.object_body_state(ROLLING, xc).copy()
    body[1] += 0.01
    body[3] = 0.3
    context, _ = _run(plant, FLIGHT, plant.flight_state(body), torque, 0.15, accuracy=1e-8)
    history = plant.mode_history(context)
    assert [(r.mode, r.guard) for r in history] == [
        (FLIGHT, ""),
        (IMPACT, "touchdown"),
        (SLIDING_FORWARD, "slip_forward"),
        (ROLLING, "slip_stopped"),
    ]
    impact, slide, roll = history[1], history[2], history[3]
    assert abs(impact.impulse[0]) == pytest.approx(0.24 * impact.impulse[1], rel=1e-12)
    assert slide.time == impact.time < roll.time

    def work(mode, x):
        x = np.asarray(x)
        return plant.energy(mode, x) - torque @ x[:3]

    assert work(FLIGHT, impact.state) < work(FLIGHT, impact.state_before)
    assert work(SLIDING_FORWARD, roll.state_before) < work(SLIDING_FORWARD, slide.state) - 1e-5
    slip = plant.model.slip_velocity(plant.model_state(roll.state_before))
    assert abs(slip) < 1e-8
    assert work(ROLLING, _state(context)) == pytest.approx(work(ROLLING, roll.state), abs=1e-9)


def test_landing_on_the_plate_corner_ends_the_run(truth, plant):
    xc = plant.contact_state(math.pi / 2, 0.0)
    body = plant.object_body_state(ROLLING, xc).copy()
    body[0] += 0.5 * plant.model.plate_width + 0.01  # past the edge, over the corner
    body[1] += 0.01
    context, status = _run(plant, FLIGHT, plant.flight_state(body), plant.holding_torque(xc), 0.3)
    assert status.reason() == status.ReturnReason.kReachedTerminationCondition
    assert "edge_contact" in status.message()
    assert [r.mode for r in plant.mode_history(context)] == [FLIGHT, IMPACT, "edge"]
    before = np.array(plant.mode_history(context)[1].state_before)
    assert not plant.model.plate_contact(plant.model_state(before)).on_plate
