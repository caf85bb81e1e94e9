"""The RD-6 controller, unchanged, against the hardware simulator through LCM (RD-9): one
shared memq:// DrakeLcm, the hardware-sim and the controller-side closed loop (hardware station
+ MakePlanarController) in two simulators advanced in 1 ms lockstep on one clock, the
controller started through the start gate. A damping trial's start (0.3 rad of rocking) is
damped below RD-6's criterion (amplitude < 0.03 rad at 2 s)."""

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from rolling_drake.config.station import TrialDraw
from rolling_drake.control.planar_designs import design_damping
from rolling_drake.diagrams import MakePlanarClosedLoop, MakePlanarController, MakePlanarStation
from rolling_drake.dynamics.station_truth import station_truth
from rolling_drake.experiments import experiment_spec
from rolling_drake.experiments.definitions import rest_angle
from rolling_drake.experiments.trials import amplitude
from rolling_drake.hardware.watchdog import StreamWatchdog
from rolling_drake.scenarios import LoadScenario
from rolling_drake.systems.rolling_controller import RUNNING
from rolling_drake.workflows.hardware_sim import MakeHardwareSimulator


def test_the_rd6_controller_damps_rocking_through_lcm():
    scenario = LoadScenario("planar_station")
    design = design_damping(scenario)
    setup = experiment_spec("damping").setup(scenario, design, TrialDraw())
    lcm = DrakeLcm("memq://")
    now = [0.0]
    watchdog = StreamWatchdog().subscribe(lcm, scenario.station.lcm.channels, lambda: now[0])
    sim_diagram, driver_sim = MakeHardwareSimulator(
        scenario, lcm, 0.0, s_o=setup.s_o, u_h=setup.u_h
    )
    # The controller side, on the same bus.
    builder = DiagramBuilder()
    loop = builder.AddNamedSystem(
        "loop",
        MakePlanarClosedLoop(
            MakePlanarStation(scenario, hardware=True, lcm=lcm),
            MakePlanarController(scenario, design),
        ),
    )
    mode_log = builder.AddSystem(VectorLogSink(3, 0.01))
    builder.Connect(loop.GetOutputPort("controller.mode"), mode_log.get_input_port())
    controller_sim = Simulator(builder.Build())
    driver_sim.Initialize()
    # The start gate on the shared clock: the driver runs alone until both streams are fresh.
    context = driver_sim.get_mutable_context()
    while not watchdog.check(now[0]).ready:
        driver_sim.AdvanceTo(context.get_time() + 0.001)
        lcm.HandleSubscriptions(0)
        now[0] = context.get_time()
        assert now[0] < 0.1, watchdog.check(now[0])
    start = watchdog.check(now[0]).driver_time
    assert start <= now[0] <= start + 0.002
    controller_context = controller_sim.get_mutable_context()
    controller_context.SetTime(context.get_time())
    controller_sim.Initialize()
    station = sim_diagram.GetSubsystemByName("station")
    model = station_truth(scenario).object_model()
    t, angle = [], []
    end = context.get_time() + 2.0
    while context.get_time() < end - 1e-9:
        t_next = context.get_time() + 0.001
        driver_sim.AdvanceTo(t_next)
        controller_sim.AdvanceTo(t_next)
        x = station.GetOutputPort("truth.object_state").Eval(station.GetMyContextFromRoot(context))
        t.append(t_next - start)
        angle.append(float(model.object_pose_planar(x)[2]))
    t, angle = np.array(t), np.array(angle)
    mode = mode_log.FindLog(controller_sim.get_context()).data()
    assert mode[0, -1] == RUNNING and np.all(mode[0, 1:] == RUNNING)  # never safe
    rest = rest_angle(scenario)
    assert abs(angle[0] - rest) == pytest.approx(0.3, abs=0.01)
    assert amplitude(t, angle, 2.0 - 0.01, 0.5) < 0.03
    driver = sim_diagram.GetSubsystemByName("driver")
    state = driver.GetOutputPort("driver").Eval(driver.GetMyContextFromRoot(context))
    assert state[0] == 0.0 and state[2] > 1900 and state[3] == 0  # running, ~2000 applied
