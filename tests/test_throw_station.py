"""The throw experiments' station path: StationHandCommand (the encoders' hand, the camera's
frames, the arm's reference and the command's timing) and the hand-level model's predicted
plate wrench, the torque commander's feed-forward (experiments/throw_catch.py)."""

import math
import types

import numpy as np
import pytest

from rolling_drake.dynamics.planar_arm import build_planar_arm
from rolling_drake.experiments import throw_catch as tc
from rolling_drake.hybrid.framework import HybridError
from rolling_drake.scenarios import LoadScenario
from rolling_drake.systems.contact_estimator import hand_state_from_joints
from rolling_drake.systems.hand_command import StationHandCommand

PERIOD = 1e-3


def _command_system(command, reference=None):
    scenario = LoadScenario("planar_station_hybrid")
    arm = build_planar_arm(scenario.station.arm)
    system = StationHandCommand(
        command, scenario.station.arm.link_lengths, arm.home_hand_position, PERIOD
    )
    context = system.CreateDefaultContext()
    q = np.array(scenario.station.arm.home_positions) + [0.1, -0.05, 0.02]
    v = np.array([0.3, -0.2, 0.5])
    system.GetInputPort("arm.position_measured").FixValue(context, q)
    system.GetInputPort("arm.velocity_estimated").FixValue(context, v)
    home = arm.home_hand_position
    system.GetInputPort("camera.object_pose").FixValue(
        context, [home[0] + 0.01, home[1] + 0.03, 0.4]
    )
    system.GetInputPort("camera.capture_time").FixValue(context, [0.25])
    if reference is not None:
        system.GetInputPort("hand_reference").FixValue(context, reference)
    return system, context, scenario, arm, q, v


def test_the_command_reads_encoders_camera_and_reference_and_acts_later():
    calls = []

    def command(t, hand, frame, reference):
        calls.append((t, hand, frame, reference))
        return np.array([1.0, 2.0, 3.0]), np.array([-0.1, 0.2, -0.5])

    ref_T = [0.05, 0.6, 0.45, 0.1, 0.2, 0.3]
    system, context, scenario, arm, q, v = _command_system(command, ref_T)
    context.SetTime(0.2)
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context).value())
    t, hand, frame, reference = calls[-1]
    # The command acts over [t + h, t + 2 h]: it is evaluated at that interval's midpoint.
    assert t == pytest.approx(0.2 + 1.5 * PERIOD, abs=1e-15)
    pose, twist = hand_state_from_joints(
        scenario.station.arm.link_lengths, arm.home_hand_position, q, v
    )
    np.testing.assert_allclose(hand, [*pose, *twist], atol=1e-15)
    # The camera's pose in T -> {s}: the home hand's offset and theta_s = -theta_T.
    assert frame == pytest.approx((0.25, 0.01, 0.03, -0.4), abs=1e-12)
    home = arm.home_hand_position
    np.testing.assert_allclose(
        reference, [-0.05, 0.6 - home[0], 0.45 - home[1], 0.1, 0.2, 0.3], atol=1e-15
    )
    np.testing.assert_allclose(system.GetOutputPort("hand_acceleration").Eval(context), [1, 2, 3])
    np.testing.assert_allclose(
        system.GetOutputPort("predicted_wrench").Eval(context), [-0.1, 0.2, -0.5]
    )


def test_no_frame_before_the_first_and_a_bad_command_is_named():
    seen = []
    system, context, *_ = _command_system(
        lambda t, hand, frame, reference: seen.append((frame, reference)) or (np.zeros(3),) * 2
    )
    system.GetInputPort("camera.capture_time").FixValue(context, [-math.inf])
    system.EvalUniquePeriodicDiscreteUpdate(context)
    assert seen[-1] == (None, None)
    bad, bad_context, *_ = _command_system(
        lambda t, hand, frame, reference: (np.array([math.nan, 0, 0]), np.zeros(3))
    )
    with pytest.raises(HybridError, match="StationHandCommand"):
        bad.EvalUniquePeriodicDiscreteUpdate(bad_context)
    with pytest.raises(HybridError, match="period"):
        StationHandCommand(lambda *a: None, (0.4, 0.35, 0.15), (0.5, 0.5), period=0.0)


def test_the_predicted_plate_wrench_is_the_weight_at_rest_and_none_in_flight():
    """A plan that holds the hand still: the hand-level model's object lies at rest at u_h, so
    the wrench it puts on the plate is its weight, -m g along z_h, with the torque u_h m g about
    H; in the flight window none; from the touch-down the weight at the catch point."""
    scenario = LoadScenario("planar_station_hybrid")
    model = tc._hybrid_model(scenario)
    u_h = -0.1
    start = model.from_rolling_state(
        model.rolling.consistent_state((0.0, 0.0, 0.0), -math.pi / 2, u_h)
    )
    plan = types.SimpleNamespace(
        hand_acceleration=lambda t: np.zeros(3),
        start=start,
        t_throw=0.03,
        t_land=0.5,
        catch_point=np.array([0.05, 0.0]),
        catch_pose=np.array([0.0, 0.0, 0.0]),
    )
    times, wrenches = tc.predicted_plate_wrench(model, plan, -math.pi / 2)
    weight = model.mass * float(np.linalg.norm(model.gravity))
    before = times < plan.t_land
    np.testing.assert_allclose(
        wrenches[before], [[u_h * weight, 0.0, -weight]] * before.sum(), atol=1e-9
    )
    np.testing.assert_allclose(wrenches[-1], [0.05 * weight, 0.0, -weight], atol=1e-9)
    command = tc.PlannedCommand(types.SimpleNamespace(plan=plan, prediction=(times, wrenches)))
    np.testing.assert_allclose(command.planned_wrench(0.7), wrenches[-1])
    np.testing.assert_allclose(command.planned_wrench(0.01), wrenches[0], atol=1e-9)
