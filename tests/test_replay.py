"""`rolling-drake replay` (RD-9 item 6): a station log written in-process (the hardware
simulator's wiring on one memq bus, with the station's estimator fed directly by the simulated
station beside it) is replayed, and the replayed estimate must equal that in-process estimate;
corrupt events are counted and skipped; bad logs are refused with one line."""

import json
import math

import numpy as np
import pytest

lcm_package = pytest.importorskip("lcm", reason="writing LCM logs needs the hardware extra (lcm)")

from pydrake.lcm import DrakeLcm  # noqa: E402
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator  # noqa: E402
from pydrake.systems.framework import DiagramBuilder  # noqa: E402
from pydrake.systems.lcm import LcmInterfaceSystem  # noqa: E402
from pydrake.systems.primitives import VectorLogSink  # noqa: E402

from rolling_drake.cli import main  # noqa: E402
from rolling_drake.config.station import TrialDraw  # noqa: E402
from rolling_drake.diagrams import (  # noqa: E402
    MakePlanarClosedLoop,
    MakePlanarController,
    MakePlanarStation,
    SetPlanarStationInitialState,
)
from rolling_drake.experiments import experiment_spec  # noqa: E402
from rolling_drake.hardware.driver import ArmDriver, MocapPublisher  # noqa: E402
from rolling_drake.hardware.interface import LcmMessageReceiver  # noqa: E402
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (  # noqa: E402
    arm_command_t,
    arm_status_t,
    experiment_control_t,
    mocap_frame_t,
    object_truth_t,
)
from rolling_drake.hardware.messages import decode_checked, seal  # noqa: E402
from rolling_drake.hardware.watchdog import StreamWatchdog  # noqa: E402
from rolling_drake.scenarios import DumpScenario, LoadScenario  # noqa: E402
from rolling_drake.workflows.hardware_sim import (  # noqa: E402
    SCENARIO_CHANNEL,
    LcmLogWriter,
    MakeHardwareSimulator,
    hardware_sim,
)
from rolling_drake.workflows.replay import (  # noqa: E402
    ReplayError,
    make_replay_estimator,
    read_lcm_log,
    replay,
)

DURATION = 0.6  # [s]
ROCKING = 0.3  # [rad] the object's initial offset from its resting s_o (the damping start)


@pytest.fixture(scope="module")
def scenario():
    return LoadScenario("planar_station")


@pytest.fixture(scope="module")
def run(scenario, tmp_path_factory):
    """A logged run: (log path, the in-process estimator's (t, state, quality), the truth's
    (t, object state))."""
    path = tmp_path_factory.mktemp("replay") / "run.lcmlog"
    return (path, *_logged_station_run(scenario, path, DURATION))


@pytest.fixture(scope="module")
def replayed(run):
    """The replay of the logged run (no trial: one segment, zero input)."""
    return replay(run[0]).trials[0]


def _logged_station_run(scenario, path, duration):
    """The hardware simulator's wiring (workflows.hardware_sim.MakeHardwareSimDiagram: the
    simulated station, the arm driver holding the arm, the mocap publisher, on one memq bus
    logged by LcmLogWriter), plus the station's estimator connected to the simulated station's
    ports, and logs of its outputs and of the truth at the estimator's rate."""
    lcm = DrakeLcm("memq://")
    params = scenario.station
    channels = params.lcm.channels
    period = 1.0 / params.encoders.rate
    builder = DiagramBuilder()
    builder.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))
    station = builder.AddNamedSystem("station", MakePlanarStation(scenario))
    commands = builder.AddNamedSystem(
        "commands", LcmMessageReceiver(lcm, channels.arm_command, arm_command_t, period)
    )
    driver = builder.AddNamedSystem(
        "driver",
        ArmDriver(
            lcm,
            channels.arm_status,
            params.arm,
            period,
            params.lcm.command_timeout,
            params.lcm.hold_frequency,
            params.lcm.hold_damping_ratio,
        ),
    )
    mocap = builder.AddNamedSystem(
        "mocap", MocapPublisher(lcm, channels.mocap_frame, params.camera.rate, period)
    )
    estimator = builder.AddNamedSystem("estimator", make_replay_estimator(scenario))
    builder.Connect(commands.GetOutputPort("message"), driver.GetInputPort("command"))
    builder.Connect(commands.GetOutputPort("counts"), driver.GetInputPort("command_counts"))
    builder.Connect(commands.GetOutputPort("latched"), driver.GetInputPort("estop"))
    for name in ("position_measured", "velocity_estimated", "status_time", "torque_measured"):
        builder.Connect(station.GetOutputPort(f"arm.{name}"), driver.GetInputPort(name))
    builder.Connect(driver.GetOutputPort("torque"), station.GetInputPort("arm.torque"))
    for name in ("object_pose", "capture_time"):
        builder.Connect(station.GetOutputPort(f"camera.{name}"), mocap.GetInputPort(name))
    for source, target in (
        ("arm.position_measured", "position_measured"),
        ("arm.velocity_estimated", "velocity_estimated"),
        ("camera.object_pose", "object_pose"),
        ("camera.capture_time", "capture_time"),
        ("camera.fresh", "camera_fresh"),
    ):
        builder.Connect(station.GetOutputPort(source), estimator.GetInputPort(target))
    sinks = {}
    for name, port in (
        ("state", estimator.GetOutputPort("state")),
        ("quality", estimator.GetOutputPort("quality")),
        ("truth", station.GetOutputPort("truth.object_state")),
    ):
        sinks[name] = builder.AddNamedSystem(
            name, VectorLogSink(port.size(), 1.0 / params.controller_rate)
        )
        builder.Connect(port, sinks[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    SetPlanarStationInitialState(
        station, context, scenario, s_o=scenario.station.initial.s_o + ROCKING
    )
    plant = station.GetSubsystemByName("plant")
    x0 = plant.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector()
    driver.SetInitialTorque(driver.GetMyMutableContextFromRoot(context), plant.holding_torque(x0))
    with LcmLogWriter(path, lcm, scenario):
        simulator.Initialize()
        simulator.AdvanceTo(duration)
        lcm.HandleSubscriptions(0)

    def read(name):
        log = sinks[name].FindLog(context)
        return log.sample_times().copy(), log.data().T.copy()

    (t, state), (_, quality) = read("state"), read("quality")
    return (t, state, quality), read("truth")


def _write_log(path, events):
    log = lcm_package.EventLog(str(path), "w", overwrite=True)
    for i, (channel, data) in enumerate(events):
        log.write_event(1000 * i, channel, bytes(data))
    log.close()
    return path


def _events(path):
    return [(e.channel, e.data) for e in read_lcm_log(path)]


def test_the_reader_agrees_with_lcm_eventlog(run):
    path = run[0]
    ours = read_lcm_log(path)
    theirs = list(lcm_package.EventLog(str(path), "r"))
    assert [(e.eventnum, e.timestamp, e.channel, e.data) for e in ours] == [
        (e.eventnum, e.timestamp, e.channel, e.data) for e in theirs
    ]
    assert ours[0].channel == SCENARIO_CHANNEL


def test_replay_equals_the_in_process_estimator(run, replayed):
    _, (t_ref, state_ref, quality_ref), (_, truth) = run
    result = replayed
    assert not result.interrupted and result.estimator_input == "zero"
    # One sample per status tick, from the first status (0) to the last (0.599 s).
    n = round(DURATION * 1000)
    assert result.t.size == n
    np.testing.assert_array_equal(result.t, t_ref[:n])
    np.testing.assert_allclose(result.estimate, state_ref[:n], rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.quality, quality_ref[:n], rtol=0, atol=1e-9)
    # The object rocks (0.3 rad from rest): the estimate follows the truth within a few mrad
    # once the first frames are fused; the camera's noise alone is 3 mrad per frame.
    moving = np.ptp(truth[:n, 3])
    assert moving > 0.1
    late = result.t > 0.05
    assert np.max(np.abs(result.estimate[late, 3] - truth[:n][late, 3])) < 0.01
    # Counts: one status per ms, one frame per 4 ms less the camera's drops.
    counts = result.segment.counts
    assert counts["arm_status"] == dict(counts["arm_status"], received=n, accepted=n)
    assert sum(v for k, v in counts["arm_status"].items() if k not in ("received", "accepted")) == 0
    frames = counts["mocap_frame"]["accepted"]
    assert 0.9 * 250 * DURATION <= frames <= 250 * DURATION + 1
    assert result.frames_fused == frames - 1  # frame 0 (captured at t = 0) is never new


def test_residuals_are_the_cameras_noise(scenario, replayed):
    stats = replayed.residual_stats()
    k = stats["frames"]
    assert k >= 0.9 * 250 * DURATION - 5
    camera = scenario.station.camera
    # Against the truth the estimate errs far less than the camera (above), so the residual is
    # the camera's noise: zero mean (within 4 standard errors), its standard deviation.
    for key, sigma in (
        ("x_T_m", camera.position_noise),
        ("y_T_m", camera.position_noise),
        ("theta_T_rad", camera.angle_noise),
    ):
        assert abs(stats[key]["mean"]) < 4 * sigma / math.sqrt(k), key
        assert 0.75 * sigma < stats[key]["std"] < 1.3 * sigma, key


def test_corrupt_events_are_counted_and_skipped(scenario, run, tmp_path):
    channels = scenario.station.lcm.channels
    events = _events(run[0])
    status_at = [i for i, (c, _) in enumerate(events) if c == channels.arm_status]
    frame_at = [i for i, (c, _) in enumerate(events) if c == channels.mocap_frame]
    corrupted, removed = list(events), set()
    # Status 100: one payload byte flipped (its checksum fails); status 200 cut short
    # (malformed); status 300 with a NaN angle, sealed (invalid); status 400 sent twice
    # (out of sequence).
    flipped = bytearray(events[status_at[100]][1])
    flipped[20] ^= 0x40
    corrupted[status_at[100]] = (channels.arm_status, flipped)
    corrupted[status_at[200]] = (channels.arm_status, events[status_at[200]][1][:-3])
    bad = arm_status_t.decode(events[status_at[300]][1])
    bad.joint_position = [math.nan, 0.0, 0.0]
    corrupted[status_at[300]] = (channels.arm_status, seal(bad))
    removed |= {status_at[100], status_at[200], status_at[300]}
    # Frame 50 corrupted; frame 60 reported untracked (accepted, unusable).
    flipped = bytearray(events[frame_at[50]][1])
    flipped[-6] ^= 0x01
    corrupted[frame_at[50]] = (channels.mocap_frame, flipped)
    untracked = mocap_frame_t.decode(events[frame_at[60]][1])
    untracked.tracking_valid = False
    corrupted[frame_at[60]] = (channels.mocap_frame, seal(untracked))
    removed |= {frame_at[50], frame_at[60]}
    duplicate = events[status_at[400]]
    corrupted.insert(status_at[400] + 1, duplicate)
    # A frame numbered after the last but captured no later (out of sequence), an e-stop, and
    # a channel replay does not decode.
    late = mocap_frame_t.decode(events[frame_at[-1]][1])
    late.frame_number += 1
    estop = experiment_control_t()
    estop.utime, estop.sequence, estop.command = 250_000, 1, experiment_control_t.ESTOP
    corrupted += [
        (channels.mocap_frame, seal(late)),
        (channels.experiment_control, seal(estop)),
        ("TRUTH", b"not decoded"),
    ]
    noisy = replay(_write_log(tmp_path / "corrupt.lcmlog", corrupted))
    clean = replay(
        _write_log(tmp_path / "clean.lcmlog", [e for i, e in enumerate(events) if i not in removed])
    )
    counts = noisy.log.counts
    n = len(status_at)
    assert counts["arm_status"] == {
        "received": n + 1,
        "accepted": n - 3,
        "malformed": 1,
        "bad_checksum": 1,
        "invalid": 1,
        "out_of_sequence": 1,
        "unusable": 0,
    }
    m = len(frame_at)
    assert counts["mocap_frame"]["received"] == m + 1
    assert counts["mocap_frame"]["accepted"] == m - 1
    assert counts["mocap_frame"]["unusable"] == 1
    assert counts["mocap_frame"]["out_of_sequence"] == 1
    assert counts["mocap_frame"]["bad_checksum"] + counts["mocap_frame"]["malformed"] == 1
    assert counts["experiment_control"]["accepted"] == 1
    # Skipped means skipped: the replay equals that of the log without those events.
    np.testing.assert_array_equal(noisy.trials[0].estimate, clean.trials[0].estimate)
    data = noisy.to_json_dict()
    assert data["experiment_control"] == [
        {
            "utime_s": 0.25,
            "command": "estop",
            "trial_number": 0,
            "seed": 0,
            "experiment": "",
            "log_position": len(corrupted) - 2,
        }
    ]
    assert data["other_channels"] == {"TRUTH": 1}  # not the scenario's truth channel
    assert data["trials"][0]["truth"]["available"] is False


def test_write_and_the_cli(run, replayed, tmp_path, capsys):
    result = replay(run[0])
    written = result.write(tmp_path / "api", animation=False)
    for name in ("world_angle.png", "residual.png", "filmstrip.png", "replay.npz", "scenario.yaml"):
        assert name in written["artifacts"] and (tmp_path / "api" / name).stat().st_size > 0
    text = (tmp_path / "api" / "result.json").read_text()
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
    assert data["status"] == "replayed" and data["command"] == "replay"
    assert data["messages"]["arm_status"]["accepted"] == round(DURATION * 1000)
    (trial,) = data["trials"]
    assert trial["trial"] is None and trial["estimator_input"] == "zero"
    assert "no START_TRIAL" in trial["estimator"]["reason"]
    assert trial["time_span"]["status_first_s"] == 0.0
    assert trial["time_span"]["driver_duration_s"] == pytest.approx(DURATION - 0.001)
    # No controller: the driver held the arm for want of a command all along.
    n = round(DURATION * 1000)
    assert trial["driver"]["statuses_by_state"] == {"holding": n}
    assert trial["driver"]["statuses_by_reason"] == {"no_command": n}
    assert trial["driver"]["final"] == {"state": "holding", "reason": "no_command"}
    frames = result.trials[0].residual_stats()["frames"]
    assert trial["residual_estimate_minus_camera"]["frames"] == frames
    assert data["animation"] == {"written": False, "reason": "disabled (no_animation)"}
    assert np.load(tmp_path / "api" / "replay.npz")["estimate"].shape == (600, 10)
    out = tmp_path / "cli"
    assert main(["replay", str(run[0]), "--output-dir", str(out), "--no-animation"]) == 0
    assert "replay run.lcmlog: replayed" in capsys.readouterr().out
    assert json.loads((out / "result.json").read_text())["status"] == "replayed"
    # The output directory must not hold the log it reads.
    assert main(["replay", str(run[0]), "--output-dir", str(run[0].parent)]) == 2
    assert "overlaps" in capsys.readouterr().err


def test_ctrl_c_keeps_what_was_replayed(run, tmp_path):
    _, (t_ref, state_ref, _), _ = run

    def interrupt(line):
        raise KeyboardInterrupt

    result = replay(run[0], progress=interrupt)  # called once 0.5 s are replayed
    assert result.status == "interrupted" and not result.success
    n = result.trials[0].t.size
    assert 400 < n < 600
    np.testing.assert_allclose(result.trials[0].estimate, state_ref[:n], rtol=0, atol=1e-9)
    written = result.write(tmp_path / "out", animation=False)
    assert written["status"] == "interrupted" and "world_angle.png" in written["artifacts"]


def test_a_log_on_a_real_drivers_clock_replays_the_same(scenario, run, replayed, tmp_path):
    # A real driver's monotonic clock is far from 0 (here 1.7e12 us, off the camera's 4 ms
    # grid): the replay counts from the first status, so it is the same to the bit.
    shift = 1_700_000_001_500
    channels = scenario.station.lcm.channels
    shifted = []
    for channel, data in _events(run[0]):
        if channel == channels.arm_status:
            status = arm_status_t.decode(data)
            status.utime += shift
            data = seal(status)
        elif channel == channels.mocap_frame:
            frame = mocap_frame_t.decode(data)
            frame.capture_utime += shift
            frame.frame_number += 10**9
            data = seal(frame)
        shifted.append((channel, data))
    whole = replay(_write_log(tmp_path / "shifted.lcmlog", shifted))
    result, reference = whole.trials[0], replayed
    np.testing.assert_array_equal(result.t, reference.t)
    np.testing.assert_array_equal(result.estimate, reference.estimate)
    np.testing.assert_array_equal(result.residual, reference.residual)
    data = whole.to_json_dict()["trials"][0]
    assert data["time_span"]["status_first_s"] == shift / 1e6
    assert data["replayed"]["clock_origin_s"] == shift / 1e6


def test_a_hardware_sim_log_replays(scenario, tmp_path):
    path = tmp_path / "sim.lcmlog"
    sim = hardware_sim(scenario, lcm=DrakeLcm("memq://"), duration=0.1, log=path)
    result = replay(path)
    assert result.log.counts["arm_status"]["accepted"] == sim.statuses == 100
    assert result.log.counts["mocap_frame"]["accepted"] == sim.frames
    # hardware-sim publishes the truth (trial -1, no trial started): compared with the estimate
    (trial,) = result.trials
    assert result.log.counts["truth"]["accepted"] == len(trial.segment.truths) >= 25
    assert trial.t.size == 100 and trial.residual_stats()["frames"] > 15
    assert trial.truth_error.shape[0] > 15 and trial.truth("PLANAR_TRUTH")["available"]


def _bad_logs(scenario, run, tmp_path):
    channels = scenario.station.lcm.channels
    events = _events(run[0])
    statuses = [e for e in events if e[0] == channels.arm_status]
    frames = [e for e in events if e[0] == channels.mocap_frame]
    head = [(SCENARIO_CHANNEL, DumpScenario(scenario).encode())]
    raw = run[0].read_bytes()
    (tmp_path / "garbage.lcmlog").write_text("time,x,y\n0,1,2\n" * 5)
    (tmp_path / "truncated.lcmlog").write_bytes(raw[:-5])
    (tmp_path / "dir.lcmlog").mkdir()
    other = DumpScenario(LoadScenario("sphere_on_plane")).encode()
    return {
        "missing": (tmp_path / "missing.lcmlog", "no such file"),
        "directory": (tmp_path / "dir.lcmlog", "not a regular file"),
        "garbage": (
            tmp_path / "garbage.lcmlog",
            "not an LCM log: no LCM event sync word at byte 0",
        ),
        "truncated": (tmp_path / "truncated.lcmlog", "truncated: event"),
        "no_scenario": (
            _write_log(tmp_path / "no_scenario.lcmlog", statuses + frames),
            "no ROLLING_DRAKE_SCENARIO event",
        ),
        "bad_scenario": (
            _write_log(tmp_path / "bad_scenario.lcmlog", [(SCENARIO_CHANNEL, b"pair: [")]),
            "its ROLLING_DRAKE_SCENARIO event:",
        ),
        "not_station": (
            _write_log(tmp_path / "not_station.lcmlog", [(SCENARIO_CHANNEL, other), *statuses]),
            "is not a station scenario",
        ),
        "no_status": (
            _write_log(tmp_path / "no_status.lcmlog", head + frames),
            f"no valid arm_status_t on channel {channels.arm_status} (0 event(s))",
        ),
        "corrupt_status": (
            _write_log(
                tmp_path / "corrupt_status.lcmlog",
                head + [(channels.arm_status, s[1][:-1]) for s in statuses[:3]] + frames,
            ),
            "(3 event(s): malformed 3)",
        ),
        "no_frames": (
            _write_log(tmp_path / "no_frames.lcmlog", head + statuses),
            f"no tracked, valid mocap_frame_t on channel {channels.mocap_frame}",
        ),
    }


def test_bad_logs_are_refused_with_one_line(scenario, run, tmp_path, capsys):
    for name, (path, message) in _bad_logs(scenario, run, tmp_path).items():
        with pytest.raises(ReplayError, match=None) as error:
            replay(path)
        assert str(error.value).startswith(f"LOG {path}: "), name
        assert message in str(error.value), (name, str(error.value))
        out = tmp_path / f"out-{name}"
        assert main(["replay", str(path), "--output-dir", str(out)]) == 2, name
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, (name, err)
        assert not out.exists(), name  # refused before any work


# ---- a hardware-style run: START_TRIAL, the controller side, the truth (RD-9 item 6) ----------
HW_TRIALS = 2
HW_DURATION = 0.15  # [s] of each trial, on the driver's clock


@pytest.fixture(scope="module")
def hardware_run(scenario, tmp_path_factory):
    """Two damping trials as `experiment damping --hardware` runs them, in-process: START_TRIAL
    logged, the simulator rebuilt at its start (its clock restarting at 0, the truth stamped
    with the trial), the controller side (hardware station + MakePlanarController) started at
    the start gate and advanced in 1 ms lockstep with it on one memq bus, then STOP. Returns
    (log path, design, per trial the controller's (t, estimate, quality), the truth messages
    heard on the bus)."""
    path = tmp_path_factory.mktemp("hardware") / "hardware.lcmlog"
    lcm = DrakeLcm("memq://")
    channels = scenario.station.lcm.channels
    period = 1.0 / scenario.station.controller_rate
    spec = experiment_spec("damping")
    design = spec.design(scenario)
    setup = spec.setup(scenario, design, TrialDraw())
    now = [0.0]
    watchdog = StreamWatchdog().subscribe(lcm, channels, lambda: now[0])
    truths = []
    lcm.Subscribe(channels.truth, lambda b: truths.append(decode_checked(object_truth_t, b)))
    builder = DiagramBuilder()
    loop = builder.AddNamedSystem(
        "loop",
        MakePlanarClosedLoop(
            MakePlanarStation(scenario, hardware=True, lcm=lcm),
            MakePlanarController(scenario, design),
        ),
    )
    sinks = {}
    for name in ("controller.state_estimate", "controller.estimate_quality"):
        port = loop.GetOutputPort(name)
        sinks[name] = builder.AddNamedSystem(name, VectorLogSink(port.size(), period))
        builder.Connect(port, sinks[name].get_input_port())
    diagram = builder.Build()
    sequence = iter(range(1, 100))

    def control(command, trial=0, experiment=""):
        m = experiment_control_t()
        m.utime, m.sequence, m.command = 0, next(sequence), command
        m.trial_number, m.seed, m.experiment = trial, 7 if experiment else 0, experiment
        lcm.Publish(channels.experiment_control, seal(m))

    runs, retired = [], []
    with LcmLogWriter(path, lcm, scenario):
        for trial in range(HW_TRIALS):
            control(experiment_control_t.START_TRIAL, trial, "damping")
            for old in retired:
                for name in ("command_receiver", "control_receiver"):
                    old.GetSubsystemByName(name).detach()
            sim_diagram, driver_sim = MakeHardwareSimulator(
                scenario, lcm, 0.0, s_o=setup.s_o, u_h=setup.u_h, trial_number=trial
            )
            retired.append(sim_diagram)
            driver_sim.Initialize()
            sim_context = driver_sim.get_mutable_context()
            watchdog.reset()
            now[0] = 0.0
            while not watchdog.check(now[0]).ready:  # the start gate
                driver_sim.AdvanceTo(sim_context.get_time() + 0.001)
                lcm.HandleSubscriptions(0)
                now[0] = sim_context.get_time()
            simulator = Simulator(diagram)
            context = simulator.get_mutable_context()
            context.SetTime(sim_context.get_time())
            simulator.Initialize()
            while context.get_time() < HW_DURATION - 1e-9:
                t_next = sim_context.get_time() + 0.001
                driver_sim.AdvanceTo(t_next)
                simulator.AdvanceTo(t_next)
            logs = [sinks[name].FindLog(context) for name in sinks]
            runs.append((logs[0].sample_times().copy(), *(log.data().T.copy() for log in logs)))
            control(experiment_control_t.STOP)
            lcm.HandleSubscriptions(0)
        lcm.HandleSubscriptions(0)
    return path, design, runs, truths


@pytest.fixture(scope="module")
def hardware_replayed(hardware_run):
    path, design, _, _ = hardware_run
    return replay(path, design=lambda name, scenario: design)


def test_a_hardware_log_replays_its_controller_per_trial(hardware_run, hardware_replayed):
    _, _, runs, _ = hardware_run
    result = hardware_replayed
    assert [r.segment.trial for r in result.trials] == list(range(HW_TRIALS))
    for r, (t, estimate, quality) in zip(result.trials, runs, strict=True):
        # Trial 0 starts the log's driver; trial 1 starts at the clock's restart.
        assert r.segment.experiment == "damping"
        assert r.segment.clock_restart == (r.segment.trial > 0)
        assert r.estimator_input == "replayed_controller"
        # Each trial on its own restarted clock, from the gate on: the same samples.
        assert r.segment.statuses[0].utime == 0 and 0.015 < t[0] < 0.03
        n = t.size
        np.testing.assert_array_equal(r.t[:n], t)
        # The whole controller side re-run on the logged schedule: the estimate the controller
        # used, to round-off (here bit for bit), and the joint torques it sent.
        np.testing.assert_allclose(r.estimate[:n], estimate, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.quality[:n], quality, rtol=0, atol=1e-12)
        compared = r.command_comparison()
        # One command per ms from the gate (a tick before the first sample) to the end.
        assert compared["compared"] == round((HW_DURATION - t[0]) * 1000) + 1
        assert compared["max_abs_difference_Nm"] <= 1e-12
        assert compared["max_abs_logged_Nm"] > 1.0  # the arm holds the object up
    data = result.to_json_dict()
    assert data["pre_trial"]["replayed"] is False
    assert [c["command"] for c in data["experiment_control"]] == ["start_trial", "stop"] * 2


def test_truth_errors_equal_the_in_process_ones(scenario, hardware_run, hardware_replayed):
    _, _, runs, truths = hardware_run
    model = make_replay_estimator(scenario).model
    for r, (t, estimate, quality) in zip(hardware_replayed.trials, runs, strict=True):
        mine = [m for m in truths if m.trial_number == r.segment.trial]
        assert len(r.segment.truths) == len(mine) == round(HW_DURATION * 250)
        # Directly: the controller's estimate at each truth time on its sample grid (valid
        # there) minus the truth heard on the bus.
        at = {round(x * 1e6): k for k, x in enumerate(t)}
        rows = []
        for m in mine:
            k = at.get(m.utime)
            if k is None or quality[k, 1] != 1.0:
                continue
            x = estimate[k]
            angle = float(model.object_pose_planar(x)[2])
            wrapped = (angle + m.theta_T + math.pi) % (2 * math.pi) - math.pi
            rows.append([x[3] - m.s_o, x[4] - m.u_h, x[8] - m.ds_o, x[9] - m.du_h, wrapped])
        direct = np.array(rows)
        assert direct.shape[0] >= 0.8 * len(mine) - 8
        np.testing.assert_allclose(r.truth_error, direct, rtol=0, atol=1e-12)
        errors = r.truth("PLANAR_TRUTH")["errors"]
        assert errors["world_angle_rad"]["rms"] == pytest.approx(
            math.sqrt(np.mean(direct[:, 4] ** 2)), rel=1e-12
        )
        # The estimate follows the rocking object: within 10 mrad of the truth's angle.
        assert errors["world_angle_rad"]["max_abs"] < 0.01
        assert errors["u_h_m"]["max_abs"] < 0.002


def test_without_a_design_the_estimator_gets_zero_input(scenario, hardware_run, tmp_path):
    path, design, runs, _ = hardware_run
    zero = replay(path)  # no design: zero input, said so
    (t, estimate, _) = runs[0]
    r = zero.trials[0]
    assert r.estimator_input == "zero" and "no design" in r.input_reason
    assert r.command_comparison()["compared"] == 0
    # Without the controller's hand acceleration the estimate predicts otherwise.
    k = np.searchsorted(r.t, t[-10] - 1e-9)
    assert r.t[k] == pytest.approx(t[-10], abs=1e-9)
    assert np.max(np.abs(r.estimate[k] - estimate[-10])) > 1e-6
    # An experiment the design does not know: zero input, with the reason.
    events = _events(path)
    renamed = []
    for channel, data in events:
        if channel == scenario.station.lcm.channels.experiment_control:
            m = experiment_control_t.decode(data)
            m.experiment = "juggling" if m.experiment else ""
            data = seal(m)
        renamed.append((channel, data))
    unknown = replay(
        _write_log(tmp_path / "juggling.lcmlog", renamed),
        design=lambda name, s: experiment_spec(name).design(s),
    )
    assert [r.estimator_input for r in unknown.trials] == ["zero"] * HW_TRIALS
    assert "juggling" in unknown.trials[0].input_reason


def test_one_trial_and_the_cli_on_a_hardware_log(hardware_run, hardware_replayed, tmp_path, capsys):
    path = hardware_run[0]
    one = replay(path, design=lambda name, s: hardware_run[1], trial=1)
    (r,) = one.trials
    np.testing.assert_array_equal(r.estimate, hardware_replayed.trials[1].estimate)
    with pytest.raises(ReplayError, match="--trial: no trial 5 in it"):
        replay(path, trial=5)
    out = tmp_path / "cli"
    assert main(["replay", str(path), "--output-dir", str(out), "--no-animation"]) == 0
    assert "trial 1:" in capsys.readouterr().out
    data = json.loads((out / "result.json").read_text())
    assert [t["estimator_input"] for t in data["trials"]] == ["replayed_controller"] * HW_TRIALS
    assert data["trials"][1]["commands_replayed_minus_logged"]["max_abs_difference_Nm"] <= 1e-12
    assert data["trials"][0]["truth"]["available"] is True
    for trial in range(HW_TRIALS):
        for name in ("world_angle", "residual", "truth_error", "commands", "filmstrip"):
            assert (out / f"{name}_trial{trial}.png").stat().st_size > 0
    out1 = tmp_path / "cli1"
    assert main(["replay", str(path), "--output-dir", str(out1), "--trial", "1"]) == 0
    assert [t["trial"] for t in json.loads((out1 / "result.json").read_text())["trials"]] == [1]
    capsys.readouterr()
    assert main(["replay", str(path), "--output-dir", str(tmp_path / "x"), "--trial", "9"]) == 2
    assert "no trial 9" in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_a_log_missing_statuses_replays_a_different_schedule_and_says_so(
    scenario, hardware_run, tmp_path
):
    # Trial 1 without the statuses logged before its first command: the replayed controller
    # starts without a status (stale: its safe mode), unlike the run; the replayed commands
    # differ from the logged ones, and result.json reports by how much. Trial 0 is unchanged.
    path, design, runs, _ = hardware_run
    channels = scenario.station.lcm.channels
    events = _events(path)
    starts = [i for i, (c, _) in enumerate(events) if c == channels.experiment_control]
    first_command = next(
        i for i, (c, _) in enumerate(events) if c == channels.arm_command and i > starts[2]
    )
    kept = [
        e
        for i, e in enumerate(events)
        if not (e[0] == channels.arm_status and starts[2] < i < first_command)
    ]
    result = replay(_write_log(tmp_path / "late.lcmlog", kept), design=lambda n, s: design)
    first, second = result.trials
    assert first.stopped is None and second.stopped is None
    np.testing.assert_allclose(first.estimate[: runs[0][0].size], runs[0][1], rtol=0, atol=1e-12)
    assert first.command_comparison()["max_abs_difference_Nm"] <= 1e-12
    data = result.to_json_dict()["trials"][1]["commands_replayed_minus_logged"]
    assert data["max_abs_difference_Nm"] > 1e-3
