"""CPU cost of the two RD-9 processes per simulated second, on one memq:// bus in lockstep.

The hardware simulator's diagram (workflows.hardware_sim.MakeHardwareSimulator, unpaced) and
the controller side (MakePlanarStation(hardware=True) + MakePlanarController +
MakePlanarClosedLoop, as experiments/hardware.py builds it) advance 1 ms at a time on one
clock, as in tests/test_hardware_loop.py, through the start gate (whose watchdog then pauses,
as experiments/hardware.py's does). Each side's AdvanceTo is timed with time.process_time
(CPU time, less sensitive than the wall clock to the other processes on the host; still
inflated by contention, so the minimum over the repeats is reported with the median).

    PYTHONPATH=$PWD python benchmarks/hardware_cpu.py [--seconds 1] [--repeats 3]

A real-time pair on 2 cores needs each side well under 1000 ms of CPU per simulated second.
"""

from __future__ import annotations

import argparse
import statistics
import time


def measure(seconds: float) -> tuple[float, float]:
    """(hardware-sim side, controller side) CPU [ms] per simulated second, one run."""
    from pydrake.lcm import DrakeLcm
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from rolling_drake.config.station import TrialDraw
    from rolling_drake.control.planar_designs import design_damping
    from rolling_drake.diagrams import (
        MakePlanarClosedLoop,
        MakePlanarController,
        MakePlanarStation,
    )
    from rolling_drake.experiments import experiment_spec
    from rolling_drake.hardware.watchdog import StreamWatchdog
    from rolling_drake.scenarios import LoadScenario
    from rolling_drake.workflows.hardware_sim import MakeHardwareSimulator

    scenario = LoadScenario("planar_station")
    design = design_damping(scenario)
    setup = experiment_spec("damping").setup(scenario, design, TrialDraw())
    lcm = DrakeLcm("memq://")
    now = [0.0]
    watchdog = StreamWatchdog().subscribe(lcm, scenario.station.lcm.channels, lambda: now[0])
    _, driver_sim = MakeHardwareSimulator(scenario, lcm, 0.0, s_o=setup.s_o, u_h=setup.u_h)
    builder = DiagramBuilder()
    builder.AddNamedSystem(
        "loop",
        MakePlanarClosedLoop(
            MakePlanarStation(scenario, hardware=True, lcm=lcm),
            MakePlanarController(scenario, design),
        ),
    )
    controller_sim = Simulator(builder.Build())
    driver_sim.Initialize()
    context = driver_sim.get_mutable_context()
    while not watchdog.check(now[0]).ready:
        driver_sim.AdvanceTo(context.get_time() + 0.001)
        lcm.HandleSubscriptions(0)
        now[0] = context.get_time()
    watchdog.pause()
    controller_sim.get_mutable_context().SetTime(context.get_time())
    controller_sim.Initialize()
    cpu_sim = cpu_controller = 0.0
    end = context.get_time() + seconds
    while context.get_time() < end - 1e-9:
        t_next = context.get_time() + 0.001
        a = time.process_time()
        driver_sim.AdvanceTo(t_next)
        b = time.process_time()
        controller_sim.AdvanceTo(t_next)
        c = time.process_time()
        cpu_sim += b - a
        cpu_controller += c - b
    return 1000.0 * cpu_sim / seconds, 1000.0 * cpu_controller / seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    runs = [measure(args.seconds) for _ in range(args.repeats)]
    for name, values in zip(("hardware-sim", "controller"), zip(*runs, strict=True), strict=True):
        print(
            f"{name:>12}: CPU per simulated second min {min(values):7.1f} ms, "
            f"median {statistics.median(values):7.1f} ms ({args.repeats} runs of "
            f"{args.seconds:g} s)"
        )


if __name__ == "__main__":
    main()
