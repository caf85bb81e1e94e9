"""The dynamic rolling diagram: wiring, the thesis's analytic solutions, and named stop events."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from rolling_drake.diagrams import (
    MakeDynamicRollingDiagram,
    MakeHandAccelerationSource,
    SimulateDynamicScenario,
)
from rolling_drake.dynamics import STATE_NAMES
from rolling_drake.scenarios import DumpScenario, LoadScenario

PI = math.pi
G = 9.81

BALL_AT_REST = """\
name: ball_at_rest
pair: {object: {shape: sphere, radius: 1.0}, hand: {shape: plane}, friction_model: rolling}
object_inertia: {mass: 1.0, inertia: [0.4, 0.4, 0.4]}
initial: {q: [1.5707963267948966, 0, 0, 0, 0], omega_rel: OMEGA}
duration: 1.0
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-8}
"""


def _ball(omega="[0, 0, 0]", extra=""):
    return LoadScenario(data=BALL_AT_REST.replace("OMEGA", omega) + extra)


def test_diagram_names_its_subsystems_and_exports_the_plant_ports():
    scenario = LoadScenario("ball_on_rotating_plate")
    diagram = MakeDynamicRollingDiagram(scenario)
    assert diagram.get_name() == "dynamic_rolling"
    for name in ("plant", "hand_acceleration_source", "state_log", "contact_wrench_log"):
        diagram.GetSubsystemByName(name)
    outputs = {diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())}
    assert outputs == {
        "plant.state",
        "plant.contact_wrench",
        "plant.object_pose",
        "plant.hand_pose",
    }
    assert diagram.num_input_ports() == 0
    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    s0 = scenario.initial_state()
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(s0)
    np.testing.assert_allclose(diagram.GetOutputPort("plant.state").Eval(context), s0)
    # The horizontal plate: f_z = m g and the 4 N centripetal force of the 1 m, 2 rad/s orbit.
    wrench = diagram.GetOutputPort("plant.contact_wrench").Eval(context)
    np.testing.assert_allclose(wrench, [0, 0, 0, 4.0, 0, G], atol=1e-9)
    X_SO = diagram.GetOutputPort("plant.object_pose").Eval(context)
    np.testing.assert_allclose(X_SO.translation(), [0, 0, 2.0], atol=1e-12)


def test_hand_acceleration_source_is_constant_or_a_first_order_hold():
    const = MakeHandAccelerationSource(
        _ball(extra="hand_acceleration: {constant: [1, 2, 3, 4, 5, 6]}\n")
    )
    np.testing.assert_allclose(
        const.get_output_port(0).Eval(const.CreateDefaultContext()), [1, 2, 3, 4, 5, 6]
    )
    table = MakeHandAccelerationSource(
        _ball(
            extra="hand_acceleration: {t: [0, 2],"
            " values: [[0, 0, 0, 0, 0, 0], [0, 0, 2, 0, 0, -4]]}\n"
        )
    )
    context = table.CreateDefaultContext()
    for t, expected in ((0.5, [0, 0, 0.5, 0, 0, -1]), (3.0, [0, 0, 2, 0, 0, -4])):
        context.SetTime(t)
        np.testing.assert_allclose(table.get_output_port(0).Eval(context), expected, atol=1e-12)
    zero = MakeHandAccelerationSource(_ball())
    np.testing.assert_allclose(
        zero.get_output_port(0).Eval(zero.CreateDefaultContext()), np.zeros(6)
    )


def test_ball_on_rotating_plate_traces_the_analytic_circle():
    """Sec 5.6.3: radius 1 m about (1, 0), period pi s; wrench f_z = m g, |f_t| = 4 N."""
    run = SimulateDynamicScenario(LoadScenario("ball_on_rotating_plate"), duration=0.5)
    assert not run.events and run.t[-1] == pytest.approx(0.5)
    assert run.s.shape == (run.t.size, 22) and run.state_names == STATE_NAMES
    p = run.contact_point_space
    np.testing.assert_allclose(np.hypot(p[:, 0] - 1.0, p[:, 1]), 1.0, atol=1e-6)
    np.testing.assert_allclose(p[:, 2], 0.0, atol=1e-12)
    # Angular position about the centre advances at 2 rad/s (period pi s).
    angle = np.unwrap(np.arctan2(p[:, 1], p[:, 0] - 1.0))
    np.testing.assert_allclose(np.abs(angle - angle[0]), 2.0 * run.t, atol=1e-5)
    np.testing.assert_allclose(run.contact_wrench[:, 5], G, atol=1e-6)
    np.testing.assert_allclose(
        np.hypot(run.contact_wrench[:, 3], run.contact_wrench[:, 4]), 4.0, atol=1e-6
    )
    assert run.max_constraint_residual < 1e-7
    assert run.wall_time > 0 and run.real_time_factor > 0


def test_tilted_plate_drifts_along_plus_x():
    """Sec 5.6.3: after one period pi s the orbit has drifted ~ 5/2 (g/w) sin(0.1) pi ~ 1.1 m."""
    run = SimulateDynamicScenario(LoadScenario("ball_on_tilted_rotating_plate"), duration=PI)
    assert not run.events
    drift_rate = (run.contact_point_space[-1, 0] - run.contact_point_space[0, 0]) / PI
    assert drift_rate == pytest.approx(2.5 * G / 7.0 * math.sin(0.1), rel=0.05)
    assert abs(run.contact_point_space[-1, 1] - run.contact_point_space[0, 1]) < 0.1


def test_ellipsoid_in_dish_conserves_energy_with_the_hand_at_rest():
    run = SimulateDynamicScenario(LoadScenario("ellipsoid_in_dish"), duration=1.0)
    assert not run.events
    assert run.energy_drift < 1e-7
    assert run.max_constraint_residual < 1e-7
    assert np.ptp(run.s[:, 6:11], axis=0).max() > 0.1  # it does roll


def test_plate_falling_faster_than_gravity_loses_contact_at_a_named_time():
    # a_z ramps 0 -> -12 m/s^2 over 1 s: f_z = m (g + a_z) reaches zero at t = g / 12.
    ramp = "hand_acceleration: {t: [0, 1], values: [[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, -12]]}\n"
    run = SimulateDynamicScenario(_ball(extra=ramp))
    assert run.events, run.status
    assert run.events[0]["event"] in ("contact_lost", "friction_cone_exceeded")
    assert run.events[0]["time"] == pytest.approx(G / 12.0, abs=1e-6)
    assert run.t[-1] == pytest.approx(G / 12.0, abs=1e-6)
    assert "contact_lost" in run.events[0]["message"]


def test_contact_broken_at_the_start_stops_at_once():
    run = SimulateDynamicScenario(
        _ball(extra="hand_acceleration: {constant: [0, 0, 0, 0, 0, -12]}\n")
    )
    assert [e["event"] for e in run.events][0] == "contact_lost"
    assert run.events[0]["time"] == 0.0 and run.t[-1] == 0.0
    assert run.contact_wrench[-1, 5] == pytest.approx(G - 12.0)


def test_rolling_onto_the_sphere_charts_pole_is_a_chart_boundary_event():
    # A unit ball rolling at 3 rad/s on a plate at rest: u_o runs from pi/2 to the pole 0.
    run = SimulateDynamicScenario(_ball(omega="[0, -3, 0]"))
    assert [e["event"] for e in run.events] == ["chart_boundary:u_o"]
    assert run.events[0]["time"] == pytest.approx((PI / 2 - 1e-3) / 3.0, abs=1e-6)
    assert run.s[-1, 6] == pytest.approx(1e-3, abs=1e-6)
    assert run.energy_drift < 1e-7  # free rolling on a plate at rest conserves energy


def test_simulation_context_can_be_driven_directly():
    # Callers can build their own Simulator on the diagram (as the closed-loop builders do).
    scenario = _ball(omega="[1, 0, 0]")
    diagram = MakeDynamicRollingDiagram(scenario, duration=0.1)
    simulator = Simulator(diagram)
    plant = diagram.GetSubsystemByName("plant")
    context = simulator.get_mutable_context()
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(scenario.initial_state())
    simulator.AdvanceTo(0.1)
    log = diagram.GetSubsystemByName("state_log").FindLog(context)
    assert log.data().shape[0] == 22 and log.num_samples() > 10


def test_compiled_backend_matches_the_python_model():
    compiled = pytest.importorskip("rolling_drake.compiled")
    if compiled.find_c_compiler() is None:
        pytest.skip("no C compiler: the compiled backend is unavailable")
    builtin = DumpScenario(LoadScenario("ball_on_rotating_plate"))
    python = LoadScenario(data=builtin + "dynamics_backend: python\n")
    fast = LoadScenario(data=builtin + "dynamics_backend: compiled\n")
    assert type(fast.make_dynamics()).__name__ == "CompiledRollingDynamics"
    a = SimulateDynamicScenario(python, duration=0.3)
    b = SimulateDynamicScenario(fast, duration=0.3)
    np.testing.assert_allclose(b.s[-1], a.s[-1], atol=1e-6)
    np.testing.assert_allclose(b.contact_wrench[-1], a.contact_wrench[-1], atol=1e-6)
