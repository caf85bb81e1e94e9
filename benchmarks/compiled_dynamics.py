"""Compiled vs Python dynamics: compile time, evaluation cost, ball on the rotating plate (RK5).

Run: python benchmarks/compiled_dynamics.py [--cold] [--duration 120]
--cold compiles into a fresh temporary cache, ROLLING_DRAKE_CACHE_DIR (the full compile time).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
import timeit

import numpy as np


def _models():
    from rolling_drake.dynamics import RollingDynamics
    from rolling_drake.geometry import Ellipsoid, Plane, Sphere
    from rolling_drake.kinematics import RollingPair

    dish = Ellipsoid(4, 4, 8, inward=True, rotation_rpy=(0, math.pi / 2, 0))
    pairs = {
        "sphere(2)/plane": (RollingPair(object=Sphere(2.0), hand=Plane()), [1.6] * 3),
        "ellipsoid/ellipsoid": (
            RollingPair(object=Ellipsoid(1, 1, 1.5), hand=Ellipsoid(3, 3, 5)),
            [0.6, 0.6, 0.4],
        ),
        "ellipsoid/dish": (RollingPair(object=Ellipsoid(1, 1, 1.2), hand=dish), [0.6, 0.6, 0.4]),
    }
    for name, (pair, inertia) in pairs.items():
        for friction in ("rolling", "pure_rolling"):
            yield name, RollingDynamics(pair, 1.0, inertia, friction_model=friction)


def _state(model):
    wz = -7.0 if model.friction_model == "rolling" else 0.0
    q = [math.pi / 2, 0, 0, 0, 0] if model.pair.hand.name == "Plane" else [1.2, 0.3, 1.0, 0.2, 0.4]
    return model.initial_state([0.1, 0.2, 0], [0, 0, 0], q, [0.1, 0, 7, 0, 0, 0], [1, 0, wz])


def timing_table():
    from rolling_drake.compiled import CompiledRollingDynamics

    print(
        "| pair | friction | ready [s] (trace / codegen / cc) | python [us] | compiled [us] "
        "| batch [us/knot] | jacobian [us] | jacobian batch [us/knot] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, model in _models():
        c = CompiledRollingDynamics(model)
        t = c.timings
        s, u = _state(model), np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
        py = (
            timeit.timeit(lambda m=model, s=s, u=u: m.derivative_and_wrench(s, u), number=200) / 200
        )
        one = (
            timeit.timeit(lambda c=c, s=s, u=u: c.derivative_and_wrench(s, u), number=20000) / 20000
        )
        jac = timeit.timeit(lambda c=c, s=s, u=u: c.jacobian(s, u), number=2000) / 2000
        S, U = np.tile(s, (5000, 1)), np.tile(u, (5000, 1))
        start = time.perf_counter()
        c.derivative_and_wrench_batch(S, U)
        batch = (time.perf_counter() - start) / 5000
        start = time.perf_counter()
        c.jacobian_batch(S, U)
        jbatch = (time.perf_counter() - start) / 5000
        print(
            f"| {name} | {model.friction_model} | {t['total']:.2f} ({t['trace']:.2f} / "
            f"{t['codegen']:.2f} / {t['cc']:.2f}) | {py * 1e6:.0f} | {one * 1e6:.1f} | "
            f"{batch * 1e6:.2f} | {jac * 1e6:.1f} | {jbatch * 1e6:.1f} |"
        )


def rotating_plate(duration: float, accuracies, minimal: bool = False):
    """The ball (radius 2) on the plate spinning at 7 rad/s: the contact circles (1, 0), r = 1."""
    from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from rolling_drake.compiled import CompiledRollingDynamics
    from rolling_drake.dynamics import RollingDynamics
    from rolling_drake.geometry import Plane, Sphere
    from rolling_drake.kinematics import RollingPair
    from rolling_drake.systems.dynamic_plant import DynamicRollingPlant

    model = RollingDynamics(RollingPair(object=Sphere(2.0), hand=Plane()), 1.0, [1.6] * 3)
    compiled = CompiledRollingDynamics(model)
    s0 = model.initial_state(
        [0, 0, 0], [0, 0, 0], [math.pi / 2, 0, 0, 0, 0], [0, 0, 7, 0, 0, 0], [1, 0, -7]
    )
    label = "minimal LeafSystem" if minimal else "DynamicRollingPlant"
    print(f"\n{label}, {duration:g} s\n| accuracy | steps | wall [s] | max radius drift [m] |")
    print("|---|---|---|---|")
    for accuracy in accuracies:
        builder = DiagramBuilder()
        system = _minimal_system(compiled) if minimal else DynamicRollingPlant(compiled)
        plant = builder.AddNamedSystem("plant", system)
        logger = LogVectorOutput(plant.GetOutputPort("state"), builder)
        diagram = builder.Build()
        simulator = Simulator(diagram)
        ApplySimulatorConfig(
            SimulatorConfig(integration_scheme="runge_kutta5", accuracy=accuracy), simulator
        )
        context = simulator.get_mutable_context()
        context.SetAccuracy(accuracy)
        if not minimal:
            plant.get_input_port().FixValue(plant.GetMyContextFromRoot(context), np.zeros(6))
        plant.GetMyMutableContextFromRoot(context).SetContinuousState(s0)
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(duration)
        wall = time.perf_counter() - start
        log = logger.FindLog(context).data().T
        drift = max(
            abs(np.linalg.norm(compiled.contact_point_space(x)[:2] - [1.0, 0.0]) - 1.0) for x in log
        )
        steps = simulator.get_num_steps_taken()
        print(f"| {accuracy:g} | {steps} | {wall:.2f} | {drift:.2e} |")


def _minimal_system(compiled):
    """The smallest float LeafSystem around the compiled model (no outputs but the state, no
    witnesses): the Python-callback floor of a Drake simulation."""
    from pydrake.systems.framework import LeafSystem

    class MinimalRollingSystem(LeafSystem):
        def __init__(self):
            super().__init__()
            state = self.DeclareContinuousState(22)
            self.DeclareStateOutputPort("state", state)
            self._u = np.zeros(6)

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            derivatives.SetFromVector(compiled.derivative_and_wrench(x, self._u)[0])

    return MinimalRollingSystem()


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--cold", action="store_true", help="compile into a fresh cache")
    parser.add_argument("--duration", type=float, default=120.0)
    parser.add_argument("--skip-timings", action="store_true")
    args = parser.parse_args()
    if args.cold:
        os.environ["ROLLING_DRAKE_CACHE_DIR"] = tempfile.mkdtemp(prefix="rolling_drake_bench_")
    if not args.skip_timings:
        timing_table()
    rotating_plate(args.duration, (1e-6, 1e-8, 1e-10))
    rotating_plate(args.duration, (1e-8, 1e-10, 1e-12), minimal=True)


if __name__ == "__main__":
    main()
