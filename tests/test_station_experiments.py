"""The station's controller diagram, closed loop and experiments (RD-6 items 7-8): the
controller reads only the station's contract ports, goes to a safe mode on a stale status or an
e-stop, and the damping experiment damps closed loop and not open loop on the full station."""

import json
import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from rolling_drake import experiments
from rolling_drake.cli import main
from rolling_drake.config.station import TrialDraw
from rolling_drake.control.planar_designs import design_damping
from rolling_drake.diagrams import (
    CONTROLLER_INPUTS,
    MakePlanarClosedLoop,
    MakePlanarController,
    MakePlanarStation,
)
from rolling_drake.scenarios import LoadScenario
from rolling_drake.scenarios.builders import make_planar_model
from rolling_drake.systems import PlanarRollingController
from rolling_drake.systems.rolling_controller import ESTOP, RUNNING, SAFE, STALE_STATUS


@pytest.fixture(scope="module")
def scenario():
    return LoadScenario("planar_station")


@pytest.fixture(scope="module")
def design(scenario):
    return design_damping(scenario)


def _port_names(system, kind):
    count = system.num_input_ports() if kind == "input" else system.num_output_ports()
    get = system.get_input_port if kind == "input" else system.get_output_port
    return {get(i).get_name() for i in range(count)}


def test_the_controller_reads_exactly_the_station_contract_and_no_truth(scenario, design):
    controller = MakePlanarController(scenario, design)
    inputs = _port_names(controller, "input")
    assert inputs == set(CONTROLLER_INPUTS)
    assert not any(name.startswith("truth.") for name in inputs)
    station = MakePlanarStation(scenario)
    assert set(CONTROLLER_INPUTS) <= _port_names(station, "output")
    loop = MakePlanarClosedLoop(station, controller)
    outputs = _port_names(loop, "output")
    assert {"truth.object_state", "controller.mode", "controller.state_estimate"} <= outputs
    assert _port_names(loop, "input") == {"disturbance_wrench"}


def _controller_step(design, scenario, *, status_time, estop, valid=1.0):
    model = make_planar_model(scenario)
    builder = DiagramBuilder()
    rc = builder.AddNamedSystem("rc", PlanarRollingController(design, model))
    x = design.x_final.copy()
    x[3] += 0.1  # tilted: the law commands a nonzero acceleration
    for name, value in (
        ("state", x),
        ("quality", [0.0, valid, 0.0]),
        ("status_time", [status_time]),
        ("estop", [estop]),
    ):
        source = builder.AddSystem(ConstantVectorSource(np.asarray(value, dtype=float)))
        builder.Connect(source.get_output_port(), rc.GetInputPort(name))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    rc_context = rc.GetMyMutableContextFromRoot(context)
    for _ in range(2):  # WAITING -> RUNNING (or SAFE), then a command
        context.SetTime(context.get_time() + 1e-3)
        state = rc.EvalUniquePeriodicDiscreteUpdate(rc_context)
        rc_context.SetDiscreteState(state.get_vector().value())
    return (
        rc.GetOutputPort("mode").Eval(rc_context),
        rc.GetOutputPort("hand_acceleration").Eval(rc_context),
        design.command(rc_context.get_time(), x),
    )


def test_the_rolling_controller_runs_the_law_and_fails_safe(scenario, design):
    mode, u, expected = _controller_step(design, scenario, status_time=0.0015, estop=0.0)
    assert mode[0] == RUNNING
    np.testing.assert_allclose(u, expected, rtol=1e-12)
    assert np.linalg.norm(u) > 0.1
    mode, u, _ = _controller_step(design, scenario, status_time=-1.0, estop=0.0)
    assert (mode[0], mode[1]) == (SAFE, STALE_STATUS) and not np.any(u)
    mode, u, _ = _controller_step(design, scenario, status_time=0.0015, estop=1.0)
    assert (mode[0], mode[1]) == (SAFE, ESTOP) and not np.any(u)


def test_a_trials_draw_depends_only_on_the_seed_and_its_index(scenario):
    five = experiments.trial_draws(scenario, 7, 5)
    two = experiments.trial_draws(scenario, 7, 2)
    assert five[:2] == two
    r = scenario.station.randomization
    for d in five:
        assert abs(d.s_o_offset) <= r.initial_s_o and abs(d.inertia_scale) <= r.inertia
        assert math.hypot(*d.com_offset) <= r.com_offset and abs(d.mu_s_delta) <= r.mu_s
    assert experiments.trial_draws(scenario, 8, 1)[0] != five[0]


def test_damping_on_the_full_station_damps_closed_loop_and_not_open_loop(
    scenario, design, tmp_path
):
    """RD-6 5.9.3: from 0.3 rad of rocking the closed loop is below 0.03 rad at 2 s and after
    the poke at 4.5 s; the lossless open loop keeps rocking (and the poke adds to it)."""
    outcome = {}
    for closed in (True, False):
        outcome[closed], log = experiments.run_single_trial(
            "damping", scenario, design, TrialDraw(), closed_loop=closed
        )
        assert log.t[-1] == pytest.approx(5.0, abs=0.01) and not log.event
        assert np.all(log.contact_wrench[:, 2] > 0)  # the contact held throughout
    closed, opened = outcome[True], outcome[False]
    assert closed["success"] and closed["failure_reason"] is None
    assert closed["initial_amplitude"] == pytest.approx(0.3, abs=0.01)
    assert closed["amplitude_at_2s"] < 0.03 and closed["amplitude_at_4.5s"] < 0.03
    assert not opened["success"] and opened["failure_reason"] == "not_damped"
    assert opened["amplitude_at_2s"] > 0.25  # lossless: still ~0.3 rad
    assert opened["max_hand_offset"] < 1e-3  # the hand held still


def test_the_experiment_cli_contract(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["experiment", "no_such_thing", "--output-dir", str(out)]) == 2
    assert "unknown experiment 'no_such_thing'" in capsys.readouterr().err
    assert main(["experiment", "damping", "--trials", "0", "--output-dir", str(out)]) == 2
    assert "--trials" in capsys.readouterr().err


@pytest.mark.slow
def test_the_damping_experiment_writes_the_contract(tmp_path):
    out = tmp_path / "damping"
    code = main(["experiment", "damping", "--trials", "1", "--seed", "3", "--output-dir", str(out)])
    result = json.loads((out / "result.json").read_text())
    assert code == (0 if result["target_met"] else 1)
    assert result["experiment"] == "damping" and result["trials"] == 1 and result["seed"] == 3
    for loop in ("closed_loop", "open_loop"):
        assert set(result[loop]) == {"successes", "success_rate", "outcomes"}
        assert {"success", "failure_reason"} <= set(result[loop]["outcomes"][0])
    assert {"world_angle.png", "filmstrip.png", "trials.npz", "result.json"} <= set(
        result["artifacts"]
    )


@pytest.mark.meshcat
def test_the_station_animation_is_standalone_html(scenario, tmp_path):
    import os

    allowed = os.environ.get("DRAKE_ALLOW_NETWORK")
    if allowed is not None and "meshcat" not in allowed.split(":"):
        pytest.skip("DRAKE_ALLOW_NETWORK does not allow meshcat")
    from rolling_drake.visualization.station_animation import ExportStationAnimation

    t = np.linspace(0.0, 1.0, 11)
    arm = np.tile(np.r_[scenario.station.arm.home_positions, 0, 0, 0], (t.size, 1))
    x = np.zeros((t.size, 10))
    x[:, 3] = np.linspace(np.pi / 2, np.pi, t.size)  # rolling up on the plate
    path = ExportStationAnimation(tmp_path / "a.html", scenario, t, arm, x)
    html = path.read_text()
    assert "<html" in html[:1000].lower() and len(html) > 100_000
    # A flight (the throw experiments): the ellipse's poses in {s}, rising and turning.
    poses = np.column_stack([np.zeros(t.size), np.linspace(0.03, 0.3, t.size), np.pi * t])
    path = ExportStationAnimation(tmp_path / "b.html", scenario, t, arm, object_poses=poses)
    assert len(path.read_text()) > 100_000
    with pytest.raises(ValueError, match="not both"):
        ExportStationAnimation(tmp_path / "c.html", scenario, t, arm, x, object_poses=poses)
