"""RD-6's experiments through LCM (RD-9): `rolling-drake experiment NAME --hardware` against a
`rolling-drake hardware-sim` subprocess on loopback UDP multicast, judged from the TRUTH
channel and checked again here from the run's LCM log; and the controller side's clear errors.

CI limits (two Python 1 kHz processes on two shared cores miss deadlines): the simulator runs
in lockstep with the commands (`--lockstep`: at most 2 ms ahead of the latest command, so in
simulated time statuses, frames and commands stay fresh) and the scenario relaxes the limits to
status 250 ms, camera 250 ms, driver command timeout 50 ms (the real ones: 5, 20, 10 ms): the
controller's wall-clock stall detection (no status for the status limit) must ride out the
host's scheduling hiccups, which reach ~50 ms under load here."""

import dataclasses as dc
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from rolling_drake import cli
from rolling_drake.experiments.definitions import (
    AMPLITUDE_WINDOW,
    BALANCE_TIME,
    DAMPED_AMPLITUDE,
    DAMPING_CHECKS,
    UPRIGHT_TOLERANCE,
    rest_angle,
    upright_angle,
)
from rolling_drake.experiments.hardware import (
    HardwareOptions,
    HardwareRunError,
    run_hardware_experiment,
)
from rolling_drake.experiments.trials import amplitude
from rolling_drake.hardware import messages
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import object_truth_t
from rolling_drake.scenarios import DumpScenario, LoadScenario
from rolling_drake.workflows.hardware_sim import SCENARIO_CHANNEL

PORT = 20000 + (os.getpid() + 5003) % 10000
URL = f"udpm://239.255.76.67:{PORT}?ttl=0"
RELAXED = {"status_stale_limit": 0.25, "camera_stale_limit": 0.25, "command_timeout": 0.05}


def _udp_or_skip():
    allowed = os.environ.get("DRAKE_ALLOW_NETWORK")
    if allowed is not None and "lcm" not in allowed.split(":"):
        pytest.skip(f"DRAKE_ALLOW_NETWORK={allowed!r} forbids LCM (use lcm:meshcat)")
    try:
        lcm = DrakeLcm(URL)
    except RuntimeError as e:
        pytest.skip(f"cannot open {URL}: {e}")
    got = []
    lcm.Subscribe("PROBE", got.append)
    lcm.Publish("PROBE", b"x")
    deadline = time.monotonic() + 0.5
    while not got and time.monotonic() < deadline:
        lcm.HandleSubscriptions(10)
    if not got:
        pytest.skip(
            "no multicast route on loopback (ip link set lo multicast on; "
            "ip route add 224.0.0.0/4 dev lo)"
        )


@pytest.fixture(scope="module")
def relaxed(tmp_path_factory):
    s = LoadScenario("planar_station")
    station = dc.replace(
        s.station,
        status_stale_limit=RELAXED["status_stale_limit"],
        camera_stale_limit=RELAXED["camera_stale_limit"],
        lcm=dc.replace(s.station.lcm, command_timeout=RELAXED["command_timeout"]),
    )
    path = tmp_path_factory.mktemp("scenario") / "relaxed.yaml"
    DumpScenario(dc.replace(s, station=station), path)
    return path


@pytest.fixture(scope="module")
def simulator(relaxed):
    _udp_or_skip()
    process = subprocess.Popen(  # the same environment (DRAKE_ALLOW_NETWORK allows lcm)
        [
            sys.executable,
            "-m",
            "rolling_drake.cli",
            "hardware-sim",
            str(relaxed),
            "--lcm-url",
            URL,
            "--lockstep",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    yield process
    process.send_signal(signal.SIGTERM)
    out, err = process.communicate(timeout=60)
    assert process.returncode == 0 and "hardware-sim stopped" in out, (out, err)


def _run(name, relaxed, out_dir):
    code = cli.main(
        [
            "experiment",
            name,
            "--hardware",
            "--lcm-url",
            URL,
            "--scenario",
            str(relaxed),
            "--trials",
            "1",
            "--output-dir",
            str(out_dir),
            "--no-animation",
        ]
    )
    result = json.loads((out_dir / "result.json").read_text())
    return code, result


def _logged_truth(path):
    """The run's LCM log: the scenario first, and trial 0's truth."""
    lcm = pytest.importorskip("lcm", reason="the hardware extra (lcm) writes the log")
    events = list(lcm.EventLog(str(path), "r"))
    assert events[0].channel == SCENARIO_CHANNEL
    scenario = LoadScenario(data=events[0].data.decode())
    channel = scenario.station.lcm.channels.truth
    truth = [
        messages.decode_checked(object_truth_t, e.data) for e in events if e.channel == channel
    ]
    return scenario, [m for m in truth if m.trial_number == 0], {e.channel for e in events}


def _check_hardware_block(result, outcome):
    hardware = result["hardware"]
    assert hardware["limits"]["relaxed"] is True
    assert hardware["limits"]["status_stale_limit_s"] == RELAXED["status_stale_limit"]
    timing = hardware["timing"]
    latency = timing["command_to_status_s"]
    print(
        f"\n{result['experiment']}: command-to-status median {1e3 * latency['median']:.2f} ms "
        f"p99 {1e3 * latency['p99']:.2f} ms (n={latency['n']}); step period median "
        f"{1e3 * timing['controller_step_period_s']['median']:.2f} ms p99 "
        f"{1e3 * timing['controller_step_period_s']['p99']:.2f} ms; realtime rate "
        f"{timing['realtime_rate']}; trial wall time {outcome['wall_time_s']:.1f} s"
    )
    assert latency["n"] > 100 and 0 < latency["median"] <= latency["p99"]
    safety = outcome["safety"]
    assert safety["safe_mode_trips"] == [] and safety["commands_rejected"] == 0
    assert {d["state"] for d in safety["driver_states"]} == {"holding", "running"}


@pytest.mark.lcm_udp
def test_damping_through_lcm_meets_rd6s_criterion(simulator, relaxed, tmp_path):
    code, result = _run("damping", relaxed, tmp_path)
    outcome = result["closed_loop"]["outcomes"][0]
    assert code == 0 and result["status"] == "target_met", outcome
    assert outcome["success"] and outcome["judged_by"] == "truth"
    _check_hardware_block(result, outcome)
    assert {"hardware.lcmlog", "world_angle.png", "filmstrip.png"} <= set(result["artifacts"])
    # RD-6's criterion again, from the logged truth: rocked 0.3 rad, damped below 0.03 rad.
    scenario, truth, channels = _logged_truth(tmp_path / "hardware.lcmlog")
    assert set(vars(scenario.station.lcm.channels).values()) <= channels
    truth = [m for m in truth if m.utime <= 5_000_000]  # the trial (5 s), not what follows
    t = np.array([m.utime / 1e6 for m in truth])
    angle = -np.array([m.theta_T for m in truth])
    assert t[0] == 0.0 and t[-1] >= 5.0 - 0.005 and all(m.stop_event == 0 for m in truth)
    assert len(truth) >= 0.95 * 250 * 5.0  # the log holds (nearly) every truth message
    assert abs(angle[0] - rest_angle(scenario)) == pytest.approx(0.3, abs=0.03)
    for at in DAMPING_CHECKS:
        assert amplitude(t, angle, at, AMPLITUDE_WINDOW) < DAMPED_AMPLITUDE
        judged = outcome[f"amplitude_at_{at:g}s"]  # the judge's, from the same truth
        assert judged == pytest.approx(amplitude(t, angle, at, AMPLITUDE_WINDOW), abs=1e-3)


@pytest.mark.lcm_udp
@pytest.mark.slow  # ~95 s: both processes design the flip-up (16-56 s each) at START_TRIAL
def test_flip_up_through_lcm_meets_rd6s_criterion(simulator, relaxed, tmp_path):
    code, result = _run("flip_up", relaxed, tmp_path)
    outcome = result["closed_loop"]["outcomes"][0]
    assert code == 0 and outcome["success"] and outcome["judged_by"] == "truth", outcome
    _check_hardware_block(result, outcome)
    scenario, truth, _ = _logged_truth(tmp_path / "hardware.lcmlog")
    end = result["design"]["end_time"] + BALANCE_TIME
    truth = [m for m in truth if m.utime <= round(end * 1e6)]
    t = np.array([m.utime / 1e6 for m in truth])
    error = np.abs(-np.array([m.theta_T for m in truth]) - upright_angle(scenario))
    end_of_plan = result["design"]["end_time"]
    assert t[-1] >= end_of_plan + BALANCE_TIME - 0.01 and all(m.stop_event == 0 for m in truth)
    assert np.max(error[t >= end_of_plan]) < UPRIGHT_TOLERANCE


def test_no_simulator_answering_is_a_clear_error():
    with pytest.raises(HardwareRunError, match="no simulator or arm answering on memq://"):
        run_hardware_experiment(
            "damping", lcm=DrakeLcm("memq://"), options=HardwareOptions(gate_timeout=0.3)
        )


def test_unknown_experiment_and_stray_flags_are_bad_input(capsys):
    assert cli.main(["experiment", "juggling", "--hardware"]) == cli.EXIT_BAD_INPUT
    assert cli.main(["experiment", "damping", "--lcm-url", "memq://"]) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "unknown experiment 'juggling'" in err[0]
    assert "--lcm-url: only with --hardware" in err[1]
