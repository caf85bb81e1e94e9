"""Ball on a rotating plate (thesis 5.6.3): our exact rolling dynamics beside a contact engine.

Run: python benchmarks/dynamics.py [--duration 120] [--backend compiled|python] [--skip-peer]

Prints, measured in the same run: the relative drift of the contact point's orbit from the
analytic 1 m circle about (1, 0) (max over time of | |p - (1, 0)| - 1 |), the wall time and the
real-time factor, for
  * ours: DynamicRollingPlant in Drake's Simulator with the Dormand-Prince RK5 integrator
    (error-controlled) at several accuracies, with the plant's event detection (contact loss,
    friction cone, chart boundary witnesses) and without it (detect_events=False);
  * Drake's MultibodyPlant (a general compliant-contact engine), benchmarks/peer_multibody.py.
Targets (RD-2): drift <= 1e-7 in 120 s, wall time <= 2 s (>= 60x real time). Thesis: MATLAB
ode45, drift < 1e-4 in 120 s, about real time; Bullet: 40 % drift in 10 s.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from rolling_drake.dynamics import RollingDynamics
from rolling_drake.geometry import Plane, Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.systems import DynamicRollingPlant

sys.path.insert(0, str(Path(__file__).resolve().parent))


def ball_on_rotating_plate_model():
    model = RollingDynamics(RollingPair(object=Sphere(2.0), hand=Plane()), 1.0, [1.6] * 3)
    s0 = model.initial_state(
        [0, 0, 0], [0, 0, 0], [math.pi / 2, 0, 0, 0, 0], [0, 0, 7, 0, 0, 0], [1, 0, -7]
    )
    return model, s0


def make_backend(model, backend: str):
    if backend == "python":
        return model
    from rolling_drake.dynamics.compiled import CompiledRollingDynamics

    return CompiledRollingDynamics(model)


def simulate_ours(duration: float, accuracy: float, backend: str, detect_events: bool = True):
    """(drift, wall time [s], steps) of our plant on the horizontal case."""
    model, s0 = ball_on_rotating_plate_model()
    fast = make_backend(model, backend)
    builder = DiagramBuilder()
    plant = builder.AddNamedSystem("plant", DynamicRollingPlant(fast, detect_events=detect_events))
    zero = builder.AddNamedSystem("hand_acceleration", ConstantVectorSource(np.zeros(6)))
    builder.Connect(zero.get_output_port(), plant.GetInputPort("hand_acceleration"))
    # Log every accepted step (a periodic log would force the integrator to stop at each sample).
    logger = builder.AddNamedSystem("log", VectorLogSink(22))
    builder.Connect(plant.GetOutputPort("state"), logger.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ApplySimulatorConfig(
        SimulatorConfig(integration_scheme="runge_kutta5", accuracy=accuracy), simulator
    )
    context = simulator.get_mutable_context()
    context.SetAccuracy(accuracy)
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(s0)
    t0 = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - t0
    states = logger.FindLog(context).data().T
    points = np.array([model.contact_point_space(s) for s in states])
    drift = float(np.max(np.abs(np.hypot(points[:, 0] - 1.0, points[:, 1]) - 1.0)))
    return drift, wall, simulator.get_integrator().get_num_steps_taken()


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=120.0, help="simulated time [s]")
    parser.add_argument("--backend", choices=["compiled", "python"], default="compiled")
    parser.add_argument("--accuracies", type=float, nargs="+", default=[1e-6, 1e-8, 1e-10])
    parser.add_argument("--skip-peer", action="store_true", help="skip MultibodyPlant")
    args = parser.parse_args(argv)
    T = args.duration
    rows = []
    for accuracy in args.accuracies:
        for events in (True, False):
            drift, wall, steps = simulate_ours(T, accuracy, args.backend, events)
            label = (
                f"rolling_drake ({args.backend}, RK5 {accuracy:g}{'' if events else ', no events'})"
            )
            rows.append((label, drift, wall, steps))
            print(f"  {label}: drift {drift:.3g}, wall {wall:.3g} s", flush=True)
    if not args.skip_peer:
        from peer_multibody import simulate_ball_on_rotating_plate_multibody

        for h in (1e-3,):
            peer = simulate_ball_on_rotating_plate_multibody(duration=T, time_step=h)
            label = f"MultibodyPlant (point contact, h = {h:g} s)"
            if peer["lost_ball"]:
                label += " LOST BALL"
            rows.append((label, peer["radius_drift"], peer["wall_time_s"], "-"))
    print(f"\nBall on a plate spinning at 7 rad/s, {T:g} s simulated (analytic: 1 m circle)")
    print(f"{'simulator':<52}{'radius drift':>14}{'wall [s]':>10}{'x real time':>13}{'steps':>8}")
    for label, drift, wall, steps in rows:
        print(f"{label:<52}{drift:>14.3g}{wall:>10.3g}{T / wall:>13.1f}{steps!s:>8}")
    print(
        f"{'thesis: MATLAB ode45 (reported)':<52}{'< 1e-4':>14}{'~' + format(T, 'g'):>10}{'~1':>13}"
    )
    print(f"{'thesis: Bullet 2.89 (reported, at 10 s)':<52}{'0.40':>14}")
    print("targets: drift <= 1e-7, wall <= 2 s for 120 s")


if __name__ == "__main__":
    main()
