"""Ball on a rotating plate (thesis 5.6.3): our exact rolling dynamics beside a contact engine.

Run: python benchmarks/dynamics.py [--duration 120] [--backend compiled|python] [--skip-peer]
         [--accuracies 1e-8 3e-9 2e-9] [--setups diagram plant] [--repeat 3]
         [--fixed-steps 1e-3 ...] [--skip-command]

Prints, measured in the same run: the relative drift of the contact point's orbit from the
analytic 1 m circle about (1, 0) (max over every accepted integrator step of | |p - (1, 0)| - 1 |,
about 170 samples per second, 550 per period pi s), the wall time (the best of --repeat runs,
taken round robin; the process CPU time of that run beside it is below the wall time when the
process waited for a core), the real-time factor and the steps taken, for
  * ours: DynamicRollingPlant (compiled dynamics) in Drake's Simulator with the Dormand-Prince
    RK5 integrator, error-controlled, at several accuracies, each with the plant's event
    detection (its default: the contact-loss, friction-cone and chart-boundary margins as one
    witness function) and without it (detect_events=False, labelled "no events");
    --fixed-steps adds RK5 in fixed-step mode (the contact point passes near the sphere
    chart's poles, where the chart coordinates' rates grow like 1 / sin u_o: at h = 1-2 ms the
    solution goes wrong there, drift ~1, and the friction-cone event stops it; only an
    adaptive step keeps up); --setups: in a Diagram (source, plant, logger: how the library
    wires it) and the plant alone (input fixed, a monitor logs), see simulate_ours;
  * Drake's MultibodyPlant (a general compliant-contact engine), benchmarks/peer_multibody.py;
  * the user's command, `rolling-drake simulate ball_on_rotating_plate --duration 120
    --no-animation` in a subprocess, with a cold compile cache (a fresh ROLLING_DRAKE_CACHE_DIR:
    the C build included) and warm (the same cache again): its whole wall time, the
    simulation's wall time from its result.json and the radius drift of its trajectory.npz
    (every accepted step is logged).
Targets (RD-2): drift <= 1e-7 in 120 s, wall time <= 2 s (>= 60x real time); RD-10 for the
command: drift <= 1e-7, simulation <= 2 s, the whole command <= 5 s warm and <= 15 s cold.
Thesis: MATLAB ode45, drift < 1e-4 in 120 s, about real time; Bullet: 40 % drift in 10 s.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, VectorLogSink

from rolling_drake.dynamics import RollingDynamics
from rolling_drake.errors import RollingDrakeError
from rolling_drake.geometry import Plane, Sphere
from rolling_drake.kinematics import RollingPair
from rolling_drake.systems import DynamicRollingPlant

sys.path.insert(0, str(Path(__file__).resolve().parent))

TARGET_DRIFT, TARGET_WALL = 1e-7, 2.0  # RD-2, for 120 s simulated
TARGET_COMMAND_WARM, TARGET_COMMAND_COLD = 5.0, 15.0  # RD-10, the whole CLI command [s]


def ball_on_rotating_plate_model():
    model = RollingDynamics(RollingPair(object=Sphere(2.0), hand=Plane()), 1.0, [1.6] * 3)
    s0 = model.initial_state(
        [0, 0, 0], [0, 0, 0], [math.pi / 2, 0, 0, 0, 0], [0, 0, 7, 0, 0, 0], [1, 0, -7]
    )
    return model, s0


def make_backend(model, backend: str):
    if backend == "python":
        return model
    from rolling_drake.compiled import CompiledRollingDynamics

    return CompiledRollingDynamics(model)


def simulate_ours(
    duration: float,
    accuracy: float,
    backend,
    detect_events: bool = True,
    fixed_step: float | None = None,
    setup: str = "diagram",
) -> dict:
    """One run of our plant on the horizontal case.

    Args:
        backend: "compiled", "python" or a model object (reused: no recompilation).
        fixed_step: RK5 in fixed-step mode with this step [s] instead of error control.
        setup: "diagram": a Diagram of a ConstantVectorSource (the zero hand acceleration),
            the plant and a VectorLogSink of its state (how the library wires it); "plant":
            the plant alone in the Simulator, its input fixed at zero (FixValue) and the state
            logged by a Simulator monitor (a Python callback after every step) — the same
            trajectory without the Diagram's overhead (its state vector is a Supervector,
            derivative and input evaluations are routed through the Diagram).

    Returns:
        dict: drift, wall [s], cpu [s] (process time), steps, failure (None, or why the run
        ended early: the drift is then over the part simulated).
    """
    model, s0 = ball_on_rotating_plate_model()
    fast = make_backend(model, backend) if isinstance(backend, str) else backend
    plant = DynamicRollingPlant(fast, detect_events=detect_events)
    # Log every accepted step: a periodic log makes the integrator stop at each sample (at 50 or
    # 100 samples per period it took 4-10 % more steps and was no faster).
    if setup == "diagram":
        builder = DiagramBuilder()
        builder.AddNamedSystem("plant", plant)
        zero = builder.AddNamedSystem("hand_acceleration", ConstantVectorSource(np.zeros(6)))
        builder.Connect(zero.get_output_port(), plant.GetInputPort("hand_acceleration"))
        logger = builder.AddNamedSystem("log", VectorLogSink(22))
        builder.Connect(plant.GetOutputPort("state"), logger.get_input_port())
        simulator = Simulator(builder.Build())
    elif setup == "plant":
        simulator = Simulator(plant)
        plant.get_input_port().FixValue(simulator.get_mutable_context(), np.zeros(6))
        logged = []

        def monitor(context):
            logged.append(context.get_continuous_state_vector().CopyToVector())
            return EventStatus.DidNothing()

        simulator.set_monitor(monitor)
    else:
        raise ValueError(f"setup must be 'diagram' or 'plant', not {setup!r}")
    config = SimulatorConfig(integration_scheme="runge_kutta5", accuracy=accuracy)
    if fixed_step is not None:
        config.use_error_control, config.max_step_size = False, fixed_step
    ApplySimulatorConfig(config, simulator)
    context = simulator.get_mutable_context()
    context.SetAccuracy(accuracy)
    plant.GetMyMutableContextFromRoot(context).SetContinuousState(s0)
    simulator.Initialize()
    failure = None
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        status = simulator.AdvanceTo(duration)
        if status.reason() != status.ReturnReason.kReachedBoundaryTime:
            message = status.FormatMessage()  # the plant's event message, when there is one
            failure = message.split('message: "')[-1].rstrip('"')
    except (RollingDrakeError, RuntimeError) as err:
        failure = f"{type(err).__name__} at t = {context.get_time():.4g} s"
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    states = logger.FindLog(context).data().T if setup == "diagram" else np.array(logged)
    drift = radius_drift(np.array([model.contact_point_space(s) for s in states]))
    steps = simulator.get_integrator().get_num_steps_taken()
    return {"drift": drift, "wall": wall, "cpu": cpu, "steps": steps, "failure": failure}


def radius_drift(points: np.ndarray) -> float:
    """max | |p - (1, 0)| - 1 | over the contact points (N, 3) [m]: the analytic orbit."""
    return float(np.max(np.abs(np.hypot(points[:, 0] - 1.0, points[:, 1]) - 1.0)))


def time_command(duration: float, cache_dir: str, output_dir: str) -> dict:
    """One run of the user's command in a subprocess: whole wall time and CPU time (the command
    and its C compiler; below the wall time only when it waited for a core), the simulation's
    wall time (result.json), the radius drift (trajectory.npz) and the backend it used."""
    command = [sys.executable, "-m", "rolling_drake.cli", "simulate", "ball_on_rotating_plate"]
    command += ["--duration", f"{duration:g}", "--no-animation", "--output-dir", output_dir]
    env = dict(os.environ, ROLLING_DRAKE_CACHE_DIR=cache_dir)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - children.ru_utime - children.ru_stime
    if done.returncode != 0:
        return {"wall": wall, "failure": (done.stderr or done.stdout).strip().splitlines()[-1]}
    result = json.loads((Path(output_dir) / "result.json").read_text())
    points = np.load(Path(output_dir) / "trajectory.npz")["contact_point_space"]
    return {
        "wall": wall,
        "cpu": cpu,
        "simulation": result["wall_time_s"],
        "drift": radius_drift(points),
        "backend": result["dynamics_backend"],
        "failure": None,
    }


def command_rows(duration: float) -> list[tuple[str, dict]]:
    """The user's command with a cold compile cache, then warm."""
    with tempfile.TemporaryDirectory(prefix="rolling_drake_bench_") as tmp:
        cache, out = os.path.join(tmp, "cache"), os.path.join(tmp, "out")
        cold = time_command(duration, cache, out)
        warm = time_command(duration, cache, out)
    return [("cold compile cache", cold), ("warm compile cache", warm)]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=120.0, help="simulated time [s]")
    parser.add_argument("--backend", choices=["compiled", "python"], default="compiled")
    parser.add_argument("--accuracies", type=float, nargs="+", default=[1e-8, 3e-9, 2e-9])
    parser.add_argument("--repeat", type=int, default=3, help="runs per configuration")
    parser.add_argument(
        "--fixed-steps", type=float, nargs="*", default=[], help="RK5 fixed-step rows [s]"
    )
    parser.add_argument(
        "--setups",
        nargs="+",
        choices=["diagram", "plant"],
        default=["diagram", "plant"],
        help="diagram: source + plant + logger; plant: the plant alone (see simulate_ours)",
    )
    parser.add_argument("--skip-peer", action="store_true", help="skip MultibodyPlant")
    parser.add_argument("--skip-command", action="store_true", help="skip the CLI command")
    args = parser.parse_args(argv)
    T = args.duration
    model, _ = ball_on_rotating_plate_model()
    backend = make_backend(model, args.backend)  # compiled once, outside the timed runs
    configurations = [
        (a, None, events, setup)
        for setup in args.setups
        for a in args.accuracies
        for events in (True, False)
    ]
    configurations += [(1e-8, h, True, args.setups[0]) for h in args.fixed_steps]
    best = {}
    # Round robin, keeping each configuration's fastest run: a burst of load from other
    # processes then slows one run of every configuration rather than all runs of one.
    for _ in range(max(1, args.repeat)):
        for accuracy, h, events, setup in configurations:
            run = simulate_ours(T, accuracy, backend, events, fixed_step=h, setup=setup)
            key = (accuracy, h, events, setup)
            if key not in best or run["wall"] < best[key]["wall"]:
                best[key] = run
    rows = []
    for accuracy, h, events, setup in configurations:
        run = best[(accuracy, h, events, setup)]
        integration = f"RK5 {accuracy:g}" if h is None else f"RK5 fixed h = {h:g} s"
        where = "" if setup == "diagram" else ", plant alone"
        label = f"rolling_drake ({integration}{'' if events else ', no events'}{where})"
        rows.append((label, run))
        failed = f", FAILED: {run['failure']}" if run["failure"] else ""
        print(f"  {label}: drift {run['drift']:.3g}, wall {run['wall']:.3g} s{failed}", flush=True)
    if not args.skip_peer:
        from peer_multibody import simulate_ball_on_rotating_plate_multibody

        for h in (1e-3,):
            peer = simulate_ball_on_rotating_plate_multibody(duration=T, time_step=h)
            label = f"MultibodyPlant (point contact, h = {h:g} s)"
            run = {
                "drift": peer["radius_drift"],
                "wall": peer["wall_time_s"],
                "cpu": None,
                "steps": "-",
                "failure": "LOST BALL" if peer["lost_ball"] else None,
            }
            rows.append((label, run))
    print(f"\nBall on a plate spinning at 7 rad/s, {T:g} s simulated (analytic: 1 m circle)")
    print(
        f"ours: {args.backend} dynamics in a Diagram (source, plant, logger) unless 'plant alone';"
        " event detection on (the default) unless 'no events'"
    )
    print(
        f"drift: max over every accepted step; wall: best of {args.repeat} runs; cpu: that run's "
        "process time"
    )
    header = (
        f"{'simulator':<56}{'radius drift':>13}{'wall [s]':>10}{'cpu [s]':>9}"
        f"{'x real time':>13}{'steps':>8}  RD-2 targets"
    )
    print(header)
    for label, run in rows:
        cpu = "-" if run["cpu"] is None else format(run["cpu"], ".3g")
        if run["failure"]:
            verdict = f"failed: {run['failure']}"
        elif T != 120.0:
            verdict = "n/a (120 s only)"
        elif run["drift"] <= TARGET_DRIFT and run["wall"] <= TARGET_WALL:
            verdict = "met"
        else:
            verdict = "-"
        print(
            f"{label:<56}{run['drift']:>13.3g}{run['wall']:>10.3g}{cpu:>9}"
            f"{T / run['wall']:>13.1f}{run['steps']!s:>8}  {verdict}"
        )
    print(
        f"{'thesis: MATLAB ode45 (reported)':<56}{'< 1e-4':>13}{'~' + format(T, 'g'):>10}"
        f"{'':>9}{'~1':>13}"
    )
    print(f"{'thesis: Bullet 2.89 (reported, at 10 s)':<56}{'0.40':>13}")
    print(f"targets (RD-2): drift <= {TARGET_DRIFT:g} and wall <= {TARGET_WALL:g} s for 120 s")
    if args.skip_command:
        return
    print(
        f"\nThe user's command: rolling-drake simulate ball_on_rotating_plate --duration {T:g} "
        "--no-animation (a subprocess; cold: a fresh ROLLING_DRAKE_CACHE_DIR)"
    )
    print(
        f"{'cache':<22}{'backend':>10}{'radius drift':>14}{'simulation [s]':>16}"
        f"{'command [s]':>13}{'cpu [s]':>9}  RD-10 targets"
    )
    for label, run in command_rows(T):
        if run["failure"]:
            print(f"{label:<22}{'':>10}{'':>14}{'':>16}{run['wall']:>13.3g}  {run['failure']}")
            continue
        limit = TARGET_COMMAND_COLD if label.startswith("cold") else TARGET_COMMAND_WARM
        met = run["drift"] <= TARGET_DRIFT and run["simulation"] <= TARGET_WALL
        verdict = "met" if met and run["wall"] <= limit else "-"
        if T != 120.0:
            verdict = "n/a (120 s only)"
        print(
            f"{label:<22}{run['backend']:>10}{run['drift']:>14.3g}{run['simulation']:>16.3g}"
            f"{run['wall']:>13.3g}{run['cpu']:>9.3g}  {verdict}"
        )
    print(
        f"targets (RD-10): drift <= {TARGET_DRIFT:g}, simulation <= {TARGET_WALL:g} s, command "
        f"<= {TARGET_COMMAND_WARM:g} s warm and <= {TARGET_COMMAND_COLD:g} s cold"
    )


if __name__ == "__main__":
    main()
