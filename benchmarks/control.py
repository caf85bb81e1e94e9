"""Benchmark of the TVLQR stabilizer (thesis Ch. 3.7.4, Fig 3.9).

Prints: the time of one controller evaluation per control tick inside the closed-loop diagram
(target <= 20 us, 2% of a 1 kHz period), beside Drake's MakeFiniteHorizonLinearQuadraticRegulator
controller; the time to compute the TVLQR gains (both linearization modes); the Gramian's time;
and the closed-loop simulation's real-time factor, for the Fig 3.3 equator roll and a generic
ellipsoid nominal. Run: python benchmarks/control.py
"""

import math
import time

import numpy as np
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulatorOptions,
    MakeFiniteHorizonLinearQuadraticRegulator,
)
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.control import (
    ComputeTvlqr,
    TvlqrOptions,
    controllability_gramian,
    simulate_nominal,
)
from rolling_drake.diagrams import MakeClosedLoopDiagram, simulate_closed_loop
from rolling_drake.geometry import Ellipsoid, Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.systems import KinematicRollingPlant

PI = math.pi
Q0 = [PI / 2, 0.0, PI / 2, 0.0, 0.0]
EPS0 = np.array([0.1, 0.05, -0.05, -0.1, 0.0])
TICKS = 20000


def best_of(fn, repeats=3):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def cases():
    t = np.linspace(0.0, 1.0, 21)
    ellipsoid_command = PiecewisePolynomial.CubicShapePreserving(
        t, np.vstack([6 * np.sin(2 * PI * t), 6 * np.cos(2 * PI * t)]), True
    )
    yield "equator roll (Fig 3.3)", RollingPair(object=Sphere(1), hand=Sphere(3)), [4 * PI / 3, 0]
    yield (
        "ellipsoid (1,1,1.5) on (3,3,5)",
        RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5)),
        ellipsoid_command,
    )


def tick_time(system, context, port, state_port=None, state=None) -> float:
    """Seconds per evaluation of `port` at TICKS distinct times (1 kHz ticks, cache invalidated)."""
    if state_port is not None:
        state_port.FixValue(context, state)
    times = np.linspace(0.0, 1.0, TICKS, endpoint=False)

    def loop():
        for t in times:
            context.SetTime(t)
            port.Eval(context)

    return best_of(loop) / TICKS


def main():
    print(f"{'case':34s} {'quantity':52s} {'value':>12s}")
    for name, pair, command in cases():
        plant = KinematicRollingPlant(pair)
        nominal = simulate_nominal(plant, Q0, command, 1.0)
        q0 = nominal.state.value(0.0).ravel() + EPS0

        def row(what, value, unit, name=name):
            print(f"{name:34s} {what:52s} {value:12.3f} {unit}")

        start = time.perf_counter()
        g = controllability_gramian(plant, nominal.state, nominal.command)
        row(f"Gramian W_c(1, 0) (rank {g.rank()})", time.perf_counter() - start, "s")
        for mode in ("sampled", "plant"):
            start = time.perf_counter()
            tvlqr = ComputeTvlqr(plant, nominal, TvlqrOptions(linearization=mode))
            row(f"TVLQR gains K(t), S(t), linearization={mode!r}", time.perf_counter() - start, "s")
        tvlqr = ComputeTvlqr(plant, nominal, TvlqrOptions())

        diagram = MakeClosedLoopDiagram(
            KinematicRollingPlant(pair), nominal, TvlqrOptions(), tvlqr=tvlqr
        )
        context = diagram.CreateDefaultContext()
        diagram.GetSubsystemByName("plant").GetMyMutableContextFromRoot(context).SetContinuousState(
            q0
        )
        per_tick = tick_time(diagram, context, diagram.GetOutputPort("controller.command"))
        row("controller tick in the diagram (command output)", per_tick * 1e6, "us")
        controller = diagram.GetSubsystemByName("controller")
        c_context = controller.CreateDefaultContext()
        per_tick = tick_time(
            controller, c_context, controller.GetOutputPort("command"),
            controller.GetInputPort("state"), q0,
        )  # fmt: skip
        row("controller sub-diagram alone (wrap, K(t), saturation)", per_tick * 1e6, "us")

        # Drake's own FH-LQR controller system (no wrap, no saturation), for comparison.
        fh = FiniteHorizonLinearQuadraticRegulatorOptions()
        fh.x0, fh.u0, fh.Qf = nominal.state, nominal.command, 1e5 * np.eye(5)
        fh.use_square_root_method = True
        fh.simulator_config = SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-6)
        drake_controller = MakeFiniteHorizonLinearQuadraticRegulator(
            plant, plant.CreateDefaultContext(), 0.0, 1.0, 100 * np.eye(5), 0.1 * np.eye(2), fh
        )
        d_context = drake_controller.CreateDefaultContext()
        per_tick = tick_time(
            drake_controller, d_context, drake_controller.get_output_port(0),
            drake_controller.get_input_port(0), q0,
        )  # fmt: skip
        row("  Drake MakeFiniteHorizonLQR controller alone", per_tick * 1e6, "us")

        for feedback in (True, False):
            diagram = MakeClosedLoopDiagram(
                KinematicRollingPlant(pair), nominal, TvlqrOptions(feedback=feedback), tvlqr=tvlqr
            )
            log = simulate_closed_loop(diagram, q0, 1.0)
            label = "closed" if feedback else "open"
            row(f"{label}-loop real-time factor (RK5, accuracy 1e-8)", log.realtime_factor, "x")
            row(f"{label}-loop ||eps(q(T))|| from ||eps(q(0))|| = 0.158", log.final_error, "")


if __name__ == "__main__":
    main()
