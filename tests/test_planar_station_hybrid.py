"""MakePlanarStation with `hybrid.enabled` (the built-in planar_station_hybrid): the same contract
plus truth.mode / truth.object_body_state / truth.mode_history, a drop onto the held plate that
goes on through the impact into rolling on the scenario's own simulator settings, and the
non-hybrid station unchanged."""

import dataclasses as dc
import math

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator

from rolling_drake.control.planar_designs import design_damping
from rolling_drake.diagrams import MakePlanarClosedLoop, MakePlanarController
from rolling_drake.diagrams.planar_station import (
    HYBRID_STATION_OUTPUTS,
    STATION_INPUTS,
    STATION_OUTPUTS,
    MakePlanarStation,
    SetPlanarStationInitialState,
)
from rolling_drake.errors import OptionsError
from rolling_drake.hybrid.planar import FLIGHT, IMPACT, ROLLING
from rolling_drake.scenarios import LoadScenario
from rolling_drake.systems.planar_hybrid_station_plant import PlanarHybridStationPlant
from rolling_drake.systems.planar_station_plant import PlanarStationPlant


@pytest.fixture(scope="module")
def scenario():
    return LoadScenario("planar_station_hybrid")


@pytest.fixture(scope="module")
def station(scenario):
    return MakePlanarStation(scenario)


def _ports(system, kind):
    count = getattr(system, f"num_{kind}_ports")()
    ports = [getattr(system, f"get_{kind}_port")(i) for i in range(count)]
    return {port.get_name(): port for port in ports}


def test_builtin_variant_is_planar_station_with_hybrid(scenario):
    base = LoadScenario("planar_station")
    assert base.hybrid is None or not base.hybrid.enabled
    assert scenario.hybrid.enabled
    assert (scenario.hybrid.mu_k, scenario.hybrid.restitution) == (0.6, 0.0)
    assert scenario.station.arm == base.station.arm
    assert scenario.station.object == base.station.object
    assert scenario.station.randomization == base.station.randomization
    assert scenario.simulator.accuracy == 1e-6


def test_ports_are_the_contract_plus_the_modes(scenario, station):
    outputs = _ports(station, "output")
    vector = {name: p.size() for name, p in outputs.items() if name != "truth.mode_history"}
    assert vector == {**STATION_OUTPUTS, **HYBRID_STATION_OUTPUTS}
    assert "truth.mode_history" in outputs
    assert {name: p.size() for name, p in _ports(station, "input").items()} == STATION_INPUTS
    assert isinstance(station.GetSubsystemByName("plant"), PlanarHybridStationPlant)
    plain = MakePlanarStation(LoadScenario("planar_station"))
    assert isinstance(plain.GetSubsystemByName("plant"), PlanarStationPlant)
    assert {n: p.size() for n, p in _ports(plain, "output").items()} == STATION_OUTPUTS
    # A hybrid station with the trials' centre-of-mass offset builds; a bad one is named.
    truth = station.GetSubsystemByName("plant").truth
    offset = MakePlanarStation(scenario, truth=dc.replace(truth, com_offset=(0.0005, 0.0)))
    assert offset.GetSubsystemByName("plant").model.rolling.com_offset.tolist() == [0.0005, 0.0]
    with pytest.raises(OptionsError, match="truth.com_offset"):
        MakePlanarStation(scenario, truth=dc.replace(truth, com_offset=(math.nan, 0.0)))


def test_initial_state_rolls_at_rest_and_holds(scenario, station):
    simulator = Simulator(station)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    SetPlanarStationInitialState(station, context, scenario)
    plant = station.GetSubsystemByName("plant")
    plant_context = plant.GetMyContextFromRoot(context)
    x0 = plant_context.get_continuous_state_vector().CopyToVector()
    station.GetInputPort("arm.torque").FixValue(context, plant.holding_torque(x0))
    simulator.AdvanceTo(0.2)
    assert station.GetOutputPort("truth.mode").Eval(context)[0] == plant.mode_names.index(ROLLING)
    (record,) = station.GetOutputPort("truth.mode_history").Eval(context)
    assert record.mode == ROLLING
    np.testing.assert_allclose(
        station.GetOutputPort("truth.arm_state").Eval(context), x0[:6], atol=1e-9
    )
    body = station.GetOutputPort("truth.object_body_state").Eval(context)
    np.testing.assert_allclose(body[3:], 0.0, atol=1e-9)
    assert station.GetOutputPort("truth.contact_wrench").Eval(context)[2] == pytest.approx(
        plant.model.mass * -plant.model.gravity[1], rel=1e-9
    )


def test_drop_goes_on_through_the_impact_on_the_scenario_simulator(scenario, station):
    """Dropped from 2 cm onto the plate held at the holding torque, on the scenario's fixed-step
    RK3 (1 ms) with witness isolation at 1e-6 s: flight -> impact -> rolling, E - tau . q
    constant but for the impact's loss (to RK3's truncation error), the camera following the
    flying object."""
    simulator = Simulator(station)
    ApplySimulatorConfig(scenario.simulator, simulator)
    context = simulator.get_mutable_context()
    SetPlanarStationInitialState(station, context, scenario, s_o=1.3, u_h=0.03)
    plant = station.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    xc = plant_context.get_continuous_state_vector().CopyToVector()
    torque = plant.holding_torque(xc)
    body = plant.object_body_state(ROLLING, xc).copy()
    body[1] += 0.02
    x0 = plant.flight_state(body)
    plant.set_state(plant_context, FLIGHT, x0)
    station.GetInputPort("arm.torque").FixValue(context, torque)
    simulator.AdvanceTo(0.05)
    pose = station.GetOutputPort("camera.object_pose").Eval(context)
    g = -plant.model.gravity[1]
    home_y = plant.arm.home_hand_position[1]
    # The camera's latest frame (4 ms latency, 250 Hz) sees the object falling, above the plate.
    assert pose[1] - home_y > body[1] - 0.5 * g * 0.05**2 - 2e-3
    simulator.AdvanceTo(0.3)
    history = station.GetOutputPort("truth.mode_history").Eval(context)
    assert [(r.mode, r.guard) for r in history] == [
        (FLIGHT, ""),
        (IMPACT, "touchdown"),
        (ROLLING, "stick"),
    ]
    impact = history[1]
    assert 0.8 * math.sqrt(0.04 / g) < impact.time < math.sqrt(0.04 / g)
    assert abs(plant.model.signed_distance(plant.model_state(impact.state_before))) < 1e-8

    def work(mode, x):
        x = np.asarray(x)
        return plant.energy(mode, x) - torque @ x[:3]

    loss = work(FLIGHT, impact.state_before) - work(FLIGHT, impact.state)
    assert loss > 1e-4
    x_end = plant_context.get_continuous_state_vector().CopyToVector()
    assert work(FLIGHT, x0) - work(ROLLING, x_end) == pytest.approx(loss, rel=1e-4)


def test_closed_loop_damping_rolls_exactly_as_the_plain_station(scenario):
    """RD-6's damping controller on the hybrid station: while the object rolls the hybrid truth
    is PlanarStationPlant's equations, so the closed loop matches the plain station's step for
    step (same fixed-step RK3, same sensors)."""
    design = design_damping(scenario)
    plain = dc.replace(scenario, hybrid=dc.replace(scenario.hybrid, enabled=False))
    finals = []
    for s in (scenario, plain):
        station = MakePlanarStation(s)
        loop = MakePlanarClosedLoop(station, MakePlanarController(s, design))
        simulator = Simulator(loop)
        ApplySimulatorConfig(s.simulator, simulator)
        context = simulator.get_mutable_context()
        SetPlanarStationInitialState(station, context, s, s_o=math.pi / 2 + 0.2)
        simulator.AdvanceTo(0.5)
        finals.append(
            [loop.GetOutputPort(n).Eval(context) for n in ("truth.arm_state", "truth.object_state")]
        )
        if s is scenario:
            history = loop.GetOutputPort("truth.mode_history").Eval(context)
            assert [r.mode for r in history] == [ROLLING]
    for hybrid_value, plain_value in zip(*finals, strict=True):
        np.testing.assert_allclose(hybrid_value, plain_value, atol=1e-10)
    # It rocked: the object moved from its start.
    assert abs(finals[0][1][3] - (math.pi / 2 + 0.2)) > 1e-3
