"""The throw-and-catch experiments (experiments/throw_catch.py): registration in RD-6's contract,
the judge's named failures on constructed logs, the closed loop's flight fit on camera frames,
and (slow) whole trials on the hybrid station (the arm coupled exactly)."""

import math
import types

import numpy as np
import pytest

from rolling_drake import experiments
from rolling_drake.experiments import throw_catch as tc
from rolling_drake.planning import throw
from rolling_drake.scenarios import LoadScenario


def test_both_experiments_are_registered_with_their_own_trials():
    for name, target in ((tc.THROW_CATCH, 0.99), (tc.THROW_CATCH_BALANCE, 0.90)):
        spec = experiments.experiment_spec(name)
        assert spec.trial is tc.run_throw_trial
        assert spec.write_artifacts is tc.write_artifacts
        assert spec.target_closed_loop == target
        assert spec.thesis["section"] == "5.9.5"


def _design(name, landing_angle=-math.pi / 2, s_rest=-math.pi / 2):
    plan = types.SimpleNamespace(landing=np.array([-0.1, 0.0252, landing_angle]), t_land=1.0)
    return tc.ThrowCatchDesign(name, plan, np.zeros((3, 10)), s_rest, 4.2, {})


def _log(t, angle, contact, modes, history, catch=(-0.1, 0.0), takeover=math.nan):
    n = len(t)
    return tc.ThrowTrialLog(
        t=t,
        object_pose=np.zeros((n, 3)),
        object_state=np.zeros((n, 6)),
        world_angle=angle,
        contact_point=contact,
        mode=np.array(modes),
        history=history,
        arm_state=np.zeros((n, 6)),
        catch_point=np.array(catch),
        takeover=takeover,
        events={},
        event="",
        wall_time=0.0,
    )


def _history(*entries):
    return [{"mode": m, "time": t, "guard": g} for m, t, g in entries]


CAUGHT = _history(
    ("rolling", 0.0, ""), ("flight", 0.2, "contact_lost"), ("impact", 1.0, "touchdown"),
    ("rolling", 1.0, "stick"),
)  # fmt: skip


def test_throw_catch_judge_success_and_named_failures():
    t = np.linspace(0.0, 4.2, 2101)
    design = _design(tc.THROW_CATCH)
    rocking = -math.pi / 2 + 0.1 * np.sin(2 * math.pi * 3 * t)  # mean 0 over whole periods
    contact = np.full(t.size, -0.1)
    modes = ["rolling"] * t.size
    ok, failure, metrics = tc.judge(
        tc.THROW_CATCH, None, design, _log(t, rocking, contact, modes, CAUGHT)
    )
    assert ok and failure is None
    assert abs(metrics["mean_angle_error"]) < 1e-3
    # Turned by -pi is turned by pi: the same pose, 2 pi away.
    shifted = rocking + 2 * math.pi
    assert tc.judge(tc.THROW_CATCH, None, design, _log(t, shifted, contact, modes, CAUGHT))[0]
    # Lying 0.05 rad off: not caught in the planned pose.
    off = tc.judge(tc.THROW_CATCH, None, design, _log(t, rocking + 0.05, contact, modes, CAUGHT))
    assert off[1] == "missed_catch"
    # 2 cm from the catch point after a slide: slid_off; without one: missed_catch.
    slid = CAUGHT + _history(
        ("sliding_forward", 1.1, "friction_cone_exceeded"), ("rolling", 1.2, "slip_stopped")
    )
    far = contact + 0.02
    assert (
        tc.judge(tc.THROW_CATCH, None, design, _log(t, rocking, far, modes, slid))[1] == "slid_off"
    )
    assert (
        tc.judge(tc.THROW_CATCH, None, design, _log(t, rocking, far, modes, CAUGHT))[1]
        == "missed_catch"
    )
    # Back in flight after the touch-down: bounced.
    bounce = CAUGHT + _history(("flight", 1.3, "contact_lost"))
    assert (
        tc.judge(tc.THROW_CATCH, None, design, _log(t, rocking, contact, modes, bounce))[1]
        == "bounced"
    )
    # The plate's edge: slid_off; never touching down: missed_catch.
    edge = CAUGHT + _history(("edge", 1.5, "off_plate_edge"))
    assert (
        tc.judge(tc.THROW_CATCH, None, design, _log(t, rocking, contact, modes, edge))[1]
        == "slid_off"
    )
    flying = CAUGHT[:2]
    assert (
        tc.judge(tc.THROW_CATCH, None, design, _log(t, rocking, contact, modes, flying))[1]
        == "missed_catch"
    )
    corner = CAUGHT[:3] + _history(("edge", 1.0, "edge_contact"))
    assert (
        tc.judge(tc.THROW_CATCH, None, design, _log(t, rocking, contact, modes, corner))[1]
        == "missed_catch"
    )


def test_balance_judge_window_and_takeover_rule():
    t = np.linspace(0.0, 8.4, 4201)
    upright = -math.pi
    design = _design(tc.THROW_CATCH_BALANCE, s_rest=upright)
    # Rolls up from the catch at t = 1, within 0.3 rad moving toward upright at t = 1.5, then
    # held within 0.01 rad.
    angle = np.where(t < 1.0, -1.4, upright + 0.6 * np.exp(-(t - 1.0) / 0.36))
    contact = np.zeros(t.size)
    modes = ["rolling"] * t.size
    ok, failure, metrics = tc.judge(
        tc.THROW_CATCH_BALANCE, None, design, _log(t, angle, contact, modes, CAUGHT)
    )
    assert ok, (failure, metrics)
    assert metrics["takeover_time"] == pytest.approx(1.0 + 0.36 * math.log(2), abs=0.01)
    # Falling away after 4 s: fell_from_balance.
    fall = angle + np.where(t > 4.0, 0.5 * (t - 4.0), 0.0)
    result = tc.judge(tc.THROW_CATCH_BALANCE, None, design, _log(t, fall, contact, modes, CAUGHT))
    assert result[1] == "fell_from_balance"


def test_the_closed_loop_fits_the_flight_from_camera_frames():
    """Noisy 250 Hz frames of a ballistic flight: the least-squares parabola and spin recover
    the release state within a few noise levels, and the re-planned catch makes the object land
    lying flat (angle pi/2 from the landing's) at the planned contact on the plate."""
    scenario = LoadScenario("planar_station")
    model = tc._hybrid_model(scenario)
    body0 = np.array([-0.1207, 0.1571, 1.5404, 0.0268, 1.3662, -4.0378])
    t_fly = throw.flat_landing(model.curve, body0, model.gravity, 0.0, 0.02)
    landing = throw.ballistic_flight(body0, model.gravity, t_fly)
    plan = types.SimpleNamespace(
        t_throw=0.2,
        t_land=0.2 + t_fly,
        landing=landing,
        catch_pose=np.zeros(3),
        catch_point=throw.catch_point(model.curve, landing, np.zeros(3)),
        info={"budget": {"settle": 0.05, "min_return": 0.12}},
    )
    design = tc.ThrowCatchDesign(
        tc.THROW_CATCH,
        plan,
        np.zeros((3, 10)),
        -math.pi / 2,
        4.0,
        {},
        (np.zeros(1), np.zeros((1, 3))),
    )
    controller = tc.CatchController(tc.THROW_CATCH, design, model)
    # A slightly different flight (the truth): 0.05 rad/s more spin; frames at the camera's
    # rate with its noise, each offered at every 1 kHz tick until the next (kept once).
    truth0 = body0 + np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.05])
    camera = scenario.station.camera
    rng = np.random.default_rng(3)
    noise = [camera.position_noise, camera.position_noise, camera.angle_noise]
    for k in range(int(0.2 * camera.rate), int(controller.t_replan * camera.rate)):
        t = k / camera.rate
        pose = (
            throw.ballistic_flight(truth0, model.gravity, t - 0.2)[0:3] + rng.normal(size=3) * noise
        )
        for _ in range(4):
            controller.add_frame((t, *pose))
    assert len(controller.frames) == int(controller.t_replan * camera.rate) - int(0.2 * camera.rate)
    fit = controller._fit_flight(controller.t_replan)
    assert np.all(np.abs(fit[0:2] - truth0[0:2]) < 5 * camera.position_noise)
    assert abs(fit[5] - truth0[5]) < 0.02
    pose, t_catch = controller._catch_on(fit)
    at_catch = throw.ballistic_flight(truth0, model.gravity, t_catch - 0.2)
    assert at_catch[2] == pytest.approx(landing[2], abs=0.01)  # lying flat again
    assert at_catch[1] - throw.lowest_depth(model.curve, at_catch[2]) == pytest.approx(
        pose[2], abs=1e-3
    )


def test_the_balance_re_plan_takes_the_root_rolling_to_upright_nearest_the_plan():
    """Seed 0's trial 0's fitted flight (0.22 rad/s more spin than trial 2's): the balance
    condition has three roots on the descent (0.20 m and 0.07 m above the plan's catch, rolling
    to the design's upright at -pi, and 0.09 m below, rolling to the other end at 0); the
    re-plan takes the one 0.07 m above (beyond the former 0.06 m limit, whose fallback to the
    planned catch touched down nearly lying, with 5 % of the energy needed), and the flight
    meets the condition there."""
    from rolling_drake.planning import catch

    scenario = LoadScenario("planar_station")
    model = tc._hybrid_model(scenario)
    body0 = np.array([-0.12072, 0.134939, 1.598691, 0.030700, 1.273574, -4.732601])
    plan = types.SimpleNamespace(
        t_throw=0.21557,
        t_land=0.87634,
        catch_pose=np.array([0.0, -0.157244, 0.073135]),
        catch_point=np.array([-0.094875, 0.073135]),
        info={"budget": {"settle": 0.05, "min_return": 0.12}},
    )
    design = tc.ThrowCatchDesign(
        tc.THROW_CATCH_BALANCE,
        plan,
        np.zeros((3, 10)),
        -math.pi,
        8.0,
        {},
        (np.zeros(1), np.zeros((1, 3))),
    )
    controller = tc.CatchController(tc.THROW_CATCH_BALANCE, design, model)
    pose, t_catch = controller._catch_on(body0)
    assert pose[2] - plan.catch_pose[2] == pytest.approx(0.068, abs=0.002)
    body = throw.ballistic_flight(body0, model.gravity, t_catch - plan.t_throw)
    cond = catch.balance_residual(model.rolling, body, -model.gravity[1])
    assert abs(cond.residual) < 1e-12
    assert cond.s_upright == -math.pi
    roots = catch.balance_catches(
        model.rolling, body0, model.gravity, plate_z_floor=-0.1, mu_s=model.mu_s, t_min=0.4
    )
    assert sorted(round(bc.condition.s_upright, 6) for bc in roots) == [-3.141593, -3.141593, 0.0]


@pytest.mark.slow
@pytest.mark.parametrize(("closed_loop", "trial"), [(False, 0), (True, 1)])
def test_a_throw_catch_trial(closed_loop, trial):
    """Seed 0 on the hybrid station. Closed loop, trial 1 (a centre-of-mass offset of 0.41 mm
    along the major axis): a success that rolls from the catch on without sliding (the LQR's
    command scaled into the cone) and ends within the tolerances (the hand levelled on the
    camera's angle; unlevelled, the offset's tilted rest ended 11 mm and 0.030 rad off). Open
    loop, trial 0: caught lying on the plate at the catch point (the thesis's sense), though the
    lossless truth's undamped rocking leaves its 1 s mean angle 0.05 rad off (a missed_catch by
    the issue's 0.02 rad)."""
    scenario = LoadScenario("planar_station_hybrid")
    spec = experiments.experiment_spec(tc.THROW_CATCH)
    design = spec.design(scenario, None)
    draw = experiments.trial_draws(scenario, 0, trial + 1)[trial]
    outcome, log = experiments.run_single_trial(
        tc.THROW_CATCH, scenario, design, draw, closed_loop=closed_loop
    )
    modes = [r["mode"] for r in outcome["mode_history"]]
    assert modes[:4] == ["rolling", "flight", "impact", "rolling"]
    assert abs(outcome["mean_point_error"]) < tc.POINT_TOLERANCE
    if closed_loop:
        assert outcome["success"], outcome
        assert modes == ["rolling", "flight", "impact", "rolling"]
        assert abs(outcome["mean_angle_error"]) < tc.ANGLE_TOLERANCE / 2
    else:
        assert outcome["failure_reason"] == "missed_catch"
        assert tc.ANGLE_TOLERANCE < abs(outcome["mean_angle_error"]) < 0.1


@pytest.mark.slow
@pytest.mark.parametrize("trial", [0, 1])
def test_a_closed_loop_balance_trial(trial):
    """Seed 0 on the hybrid station, the balance catch re-planned on the camera's fit of the
    flight, the energy shaped until the takeover. Both used to fail (fell_from_balance after
    the 1 s takeover): trial 0's root lay 7 cm above the plan, beyond the former shift limit,
    and its fallback caught it nearly lying; trial 1's catch left 3 % too little energy and the
    roll stopped 0.315 rad short. Now each is taken over within 0.3 rad of upright, moving
    toward it, well within 1 s of the catch, and balanced."""
    scenario = LoadScenario("planar_station_hybrid")
    spec = experiments.experiment_spec(tc.THROW_CATCH_BALANCE)
    design = spec.design(scenario, None)
    assert abs(design.info["balance_catch"]["residual"]) < 1e-12
    draw = experiments.trial_draws(scenario, 0, trial + 1)[trial]
    outcome, _ = experiments.run_single_trial(
        tc.THROW_CATCH_BALANCE, scenario, design, draw, closed_loop=True
    )
    assert outcome["success"], outcome
    assert outcome["takeover_time"] < outcome["catch_time"] + 0.6 * tc.TAKEOVER_DELAY
    assert "energy_start" in outcome["controller_events"]
    assert outcome["max_upright_error"] < 0.5 * tc.UPRIGHT_TOLERANCE


@pytest.mark.slow
def test_the_cli_runs_a_throw_catch_trial_under_the_contract(tmp_path):
    import json

    from rolling_drake.cli import main

    out = tmp_path / "tc"
    code = main(
        ["experiment", "throw_catch", "--trials", "1", "--seed", "3", "--output-dir", str(out),
         "--no-animation"]
    )  # fmt: skip
    result = json.loads((out / "result.json").read_text())
    assert code == (0 if result["target_met"] else 1)
    assert result["experiment"] == "throw_catch" and result["seed"] == 3
    outcome = result["closed_loop"]["outcomes"][0]
    assert outcome["mode_history"][1]["guard"] == "contact_lost"
    assert {"filmstrip.png", "world_angle.png", "trials.npz"} <= set(result["artifacts"])
    assert len(result["randomization"]["draws"]) == 1


def _lying_controller():
    scenario = LoadScenario("planar_station")
    model = tc._hybrid_model(scenario)
    plan = types.SimpleNamespace(
        t_throw=0.2,
        t_land=0.9,
        landing=np.array([0.0, 0.1, -math.pi / 2]),
        catch_pose=np.zeros(3),
        catch_point=np.zeros(2),
    )
    design = tc.ThrowCatchDesign(
        tc.THROW_CATCH,
        plan,
        np.zeros((3, 10)),
        -math.pi / 2,
        4.0,
        {},
        (np.zeros(1), np.zeros((1, 3))),
    )
    return tc.CatchController(tc.THROW_CATCH, design, model), model


def test_the_post_catch_command_is_scaled_into_the_friction_cone():
    """Lying at rest on the level hand: a command whose rolling-model friction leaves the cone
    is scaled along itself until the friction is CONE_SHARE of the mu_s cone (the wrench is
    affine in u); a command well inside is unchanged."""
    controller, model = _lying_controller()
    est = np.zeros(10)
    est[3] = -math.pi / 2
    big = np.array([80.0, 12.0, 0.0])
    assert model.rolling.friction_ratio(est, big) > 1.0
    scaled = controller._in_cone(est, big)
    factor = scaled[0] / big[0]
    assert 0.0 < factor < 1.0
    assert np.allclose(scaled, factor * big, rtol=1e-12)
    assert model.rolling.friction_ratio(est, scaled) == pytest.approx(tc.CONE_SHARE, rel=1e-9)
    small = np.array([0.5, 0.05, 0.0])
    assert model.rolling.friction_ratio(est, small) < tc.CONE_SHARE
    assert np.array_equal(controller._in_cone(est, small), small)


def test_the_hand_levels_on_the_cameras_world_angle_error():
    """A constant world-angle error e in the frames (2 pi wrapped): no offset before
    LEVEL_START after the catch, then the offset integrates -LEVEL_RATE e per second."""
    controller, _ = _lying_controller()
    error = 0.01
    controller.add_frame((1.0, 0.0, 0.1, -math.pi / 2 + 2 * math.pi + error))
    t_catch, dt = 0.9, 1e-3
    steps = 1000
    for k in range(steps + 1):
        t = t_catch + k * dt
        level = controller._level(t, t_catch)
        if t < t_catch + tc.LEVEL_START - 1e-9:
            assert level == 0.0
    integrated = (steps * dt - tc.LEVEL_START) * tc.LEVEL_RATE * error
    assert level == pytest.approx(-integrated, rel=0.01)
