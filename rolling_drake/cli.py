"""The `rolling-drake` command: parse arguments, load a scenario, call the library, write results.

Commands:
    demo        the README's main job: simulate the Fig 3.3 equator roll, write a plot + JSON.
    simulate    simulate a scenario: kinematic (constant or tabulated omega_rel) or dynamic
                (object_inertia: gravity, contact wrench, hand acceleration; Ch. 5.5-5.6).
    kinematics  print q' and q'' at a scenario's q_start as JSON.
    scenarios   list the built-in scenarios.

Every command that writes files takes --output-dir (default ./rolling_drake_out/<command>-<name>/)
and writes result.json, whose `artifacts` list names every file written. Bad input (a scenario
error, a chart error, a missing file) is reported as one line on stderr with exit code 2. A
dynamic simulation that stops early (contact lost, friction limit, chart boundary) is a result,
not an error: result.json lists the event and the command exits 0.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rolling_drake.errors import RollingDrakeError

DEMO_SCENARIO = "sphere_equator_roll"
EXIT_BAD_INPUT = 2


class _CommandError(RollingDrakeError):
    """Bad command-line input found after parsing."""


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message: str):  # one line on stderr, exit code 2 (argparse's own code)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _floats(x) -> list[float]:
    return [float(v) for v in np.asarray(x, dtype=float).ravel()]


def _default_output_dir(command: str, scenario_name: str) -> Path:
    return Path("rolling_drake_out") / f"{command}-{scenario_name}"


def _simulate_and_write(
    scenario, *, command: str, output_dir: str | None, duration: float | None, animation: bool
) -> dict:
    """Runs a kinematic scenario and writes result.json, scenario.yaml, trajectory.npz, the
    figure and (if Meshcat can start) animation.html. Returns the result dictionary."""
    from rolling_drake.diagrams import SimulateKinematicScenario
    from rolling_drake.scenarios import DumpScenario
    from rolling_drake.visualization import (
        ExportMeshcatAnimation,
        MeshcatUnavailableError,
        SaveTrajectoryFigure,
    )

    run = SimulateKinematicScenario(scenario, duration=duration)
    out = Path(output_dir) if output_dir else _default_output_dir(command, scenario.name)
    out.mkdir(parents=True, exist_ok=True)
    artifacts: list[str] = []

    DumpScenario(scenario, out / "scenario.yaml")
    artifacts.append("scenario.yaml")
    np.savez(out / "trajectory.npz", t=run.t, q=run.q, omega=run.omega, qdot=run.qdot)
    artifacts.append("trajectory.npz")
    SaveTrajectoryFigure(
        out / "trajectory.png",
        run.pair,
        run.t,
        run.q,
        q_goal=scenario.q_goal,
        title=f"{scenario.name}: {scenario.description}" if scenario.description else None,
    )
    artifacts.append("trajectory.png")

    if not animation:
        animation_status = {"written": False, "reason": "disabled by --no-animation"}
    else:
        try:
            ExportMeshcatAnimation(out / "animation.html", run.pair, run.t, run.q)
            artifacts.append("animation.html")
            animation_status = {"written": True, "file": "animation.html"}
        except MeshcatUnavailableError as e:
            animation_status = {"written": False, "reason": str(e)}
            print(f"{command}: skipped the animation: {e}", file=sys.stderr)

    result = {
        "command": command,
        "scenario": scenario.name,
        "description": scenario.description,
        "friction_model": scenario.pair.friction_model,
        "duration": float(run.t[-1]),
        "num_samples": int(run.t.size),
        "q_start": _floats(scenario.q_start),
        "q_final": _floats(run.q_final),
        "q_final_wrapped": _floats(run.pair.wrap(run.q_final)),
        "omega_rel_final": _floats(run.omega[-1]),
        "max_rolling_constraint_residual": float(np.max(run.rolling_constraint_residual)),
        "integration_scheme": scenario.simulator.integration_scheme,
        "accuracy": float(scenario.simulator.accuracy),
        "wall_time_s": float(run.wall_time),
        "animation": animation_status,
    }
    if scenario.q_goal is not None:
        result["q_goal"] = _floats(scenario.q_goal)
        result["final_error_to_goal"] = _floats(
            run.pair.coordinate_error(run.q_final, scenario.q_goal)
        )
    if command == "demo":
        result["fig_3_3_check"] = _equator_roll_check(scenario, run)
    artifacts.append("result.json")
    result["artifacts"] = artifacts
    result["output_dir"] = str(out)
    (out / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"{command} {scenario.name}: wrote {', '.join(artifacts)} to {out}")
    return result


def _simulate_dynamic_and_write(
    scenario, *, output_dir: str | None, duration: float | None, animation: bool
) -> dict:
    """Runs a dynamic scenario and writes result.json, scenario.yaml, trajectory.npz, the figure
    and (unless disabled, and if Meshcat can start) animation.html. Returns the result."""
    from rolling_drake.diagrams import SimulateDynamicScenario
    from rolling_drake.scenarios import DumpScenario
    from rolling_drake.visualization import (
        ExportDynamicMeshcatAnimation,
        MeshcatUnavailableError,
        SaveDynamicTrajectoryFigure,
    )

    command = "simulate"
    run = SimulateDynamicScenario(scenario, duration=duration)
    model = run.model
    out = Path(output_dir) if output_dir else _default_output_dir(command, scenario.name)
    out.mkdir(parents=True, exist_ok=True)
    artifacts: list[str] = []

    DumpScenario(scenario, out / "scenario.yaml")
    artifacts.append("scenario.yaml")
    np.savez(
        out / "trajectory.npz",
        t=run.t,
        s=run.s,
        state_names=np.array(run.state_names),
        contact_point_space=run.contact_point_space,
        contact_wrench=run.contact_wrench,
        energy=run.energy,
    )
    artifacts.append("trajectory.npz")
    q = run.s[:, 6:11]
    SaveDynamicTrajectoryFigure(
        out / "trajectory.png",
        model.pair,
        run.t,
        q,
        run.contact_point_space,
        run.contact_wrench,
        title=f"{scenario.name}: {scenario.description}" if scenario.description else None,
    )
    artifacts.append("trajectory.png")

    if not animation:
        animation_status = {"written": False, "reason": "disabled by --no-animation"}
    else:
        try:
            ExportDynamicMeshcatAnimation(
                out / "animation.html",
                model.pair,
                run.t,
                q,
                [model.object_pose(si) for si in run.s],
                [model.hand_pose(si) for si in run.s],
                contact_point_space=run.contact_point_space,
            )
            artifacts.append("animation.html")
            animation_status = {"written": True, "file": "animation.html"}
        except MeshcatUnavailableError as e:
            animation_status = {"written": False, "reason": str(e)}
            print(f"{command}: skipped the animation: {e}", file=sys.stderr)

    requested = scenario.duration if duration is None else float(duration)
    # Only a hand at rest does no work on the object: then energy must be conserved.
    spec = scenario.hand_acceleration
    zero_input = spec is None or not np.any(spec.constant or []) and not np.any(spec.values or [])
    hand_at_rest = bool(zero_input and not np.any(run.s[0, 11:17]))
    result = {
        "command": command,
        "kind": "dynamic",
        "scenario": scenario.name,
        "description": scenario.description,
        "friction_model": scenario.pair.friction_model,
        "dynamics_backend": scenario.dynamics_backend or "python",
        "duration": float(requested),
        "simulated_duration": float(run.t[-1]),
        "stopped_early": run.stopped_early,
        "events": run.events,
        "status": run.status,
        "num_samples": int(run.t.size),
        "state_names": list(run.state_names),
        "initial_state": dict(zip(run.state_names, _floats(run.s[0]), strict=True)),
        "final_state": dict(zip(run.state_names, _floats(run.final_state), strict=True)),
        "final_contact_point_space": _floats(run.contact_point_space[-1]),
        "final_contact_wrench": _floats(run.contact_wrench[-1]),
        "energy_initial": float(run.energy[0]),
        "energy_final": float(run.energy[-1]),
        "energy_drift": run.energy_drift,
        "energy_conserved_expected": hand_at_rest,
        "max_constraint_residual": run.max_constraint_residual,
        "integration_scheme": scenario.simulator.integration_scheme,
        "accuracy": float(scenario.simulator.accuracy),
        "wall_time_s": float(run.wall_time),
        "real_time_factor": run.real_time_factor,
        "animation": animation_status,
    }
    artifacts.append("result.json")
    result["artifacts"] = artifacts
    result["output_dir"] = str(out)
    (out / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    ended = (
        f"stopped at t = {run.t[-1]:.6g} s ({', '.join(e['event'] for e in run.events)})"
        if run.stopped_early
        else f"reached t = {run.t[-1]:.6g} s"
    )
    print(f"{command} {scenario.name}: {ended}; wrote {', '.join(artifacts)} to {out}")
    return result


def _equator_roll_check(scenario, run) -> dict:
    """Fig 3.3: v_o and v_h change at rho_h w / (rho_o + rho_h) and -rho_o w / (rho_o + rho_h)."""
    rho_o, rho_h = scenario.pair.object.radius, scenario.pair.hand.radius
    w = float(run.omega[0, 0])
    slope = np.polyfit(run.t, run.q, 1)[0]  # least-squares rate of each coordinate
    return {
        "v_o_rate": float(slope[1]),
        "v_o_rate_expected": rho_h * w / (rho_o + rho_h),
        "v_h_rate": float(slope[3]),
        "v_h_rate_expected": -rho_o * w / (rho_o + rho_h),
        "max_drift_u_o_u_h_psi": float(
            np.max(np.abs(run.q[:, [0, 2, 4]] - np.asarray(scenario.q_start)[[0, 2, 4]]))
        ),
    }


def _cmd_demo(args) -> int:
    from rolling_drake.scenarios import LoadScenario

    scenario = LoadScenario(DEMO_SCENARIO)
    _simulate_and_write(
        scenario,
        command="demo",
        output_dir=args.output_dir,
        duration=None,
        animation=not args.no_animation,
    )
    return 0


def _cmd_simulate(args) -> int:
    from rolling_drake.scenarios import LoadScenario

    scenario = LoadScenario(args.scenario)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise _CommandError(f"--duration: must be positive and finite, got {args.duration}")
    if scenario.is_dynamic:
        _simulate_dynamic_and_write(
            scenario,
            output_dir=args.output_dir,
            duration=args.duration,
            animation=not args.no_animation,
        )
        return 0
    _simulate_and_write(
        scenario,
        command="simulate",
        output_dir=args.output_dir,
        duration=args.duration,
        animation=not args.no_animation,
    )
    return 0


def _cmd_kinematics(args) -> int:
    from rolling_drake.scenarios import LoadScenario

    scenario = LoadScenario(args.scenario)
    pair = scenario.make_pair()
    q = np.asarray(scenario.q_start, dtype=float)
    if scenario.is_dynamic and not scenario.has_omega():
        # A dynamic scenario's omega_rel is its initial one.
        w = list(scenario.initial_spec().omega_rel)
        omega = np.array(w + [0.0] * (3 - len(w)))
    else:
        omega = scenario.omega_rel3_at(0.0)
    qdot = pair.first_order(q, omega)
    qddot = pair.second_order(q, omega, np.zeros(3), a_rel=None)
    result = {
        "scenario": scenario.name,
        "friction_model": scenario.pair.friction_model,
        "q": _floats(q),
        "omega_rel": _floats(omega),
        "alpha_rel": [0.0, 0.0, 0.0],
        "qdot": _floats(qdot),
        "qddot": _floats(qddot),
        "rolling_constraint_residual": _floats(pair.rolling_constraint_residual(q, qdot)),
    }
    print(json.dumps(result, indent=2))
    return 0


def _cmd_scenarios(args) -> int:
    from rolling_drake.scenarios import BuiltinScenarioNames, LoadScenario

    for name in BuiltinScenarioNames():
        print(f"{name:24s} {LoadScenario(name).description}")
    return 0


def _make_parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog="rolling-drake",
        description="Exact rolling contact between smooth rigid bodies, on Drake.",
        epilog="SCENARIO is a YAML file holding one scenario or a built-in name "
        "(see `rolling-drake scenarios`).",
    )
    commands = parser.add_subparsers(
        dest="command", metavar="COMMAND", parser_class=_ArgumentParser
    )
    commands.required = True

    def output_dir(p):
        p.add_argument(
            "--output-dir",
            metavar="DIR",
            help="where to write results (default ./rolling_drake_out/<command>-<scenario>/)",
        )

    def no_animation(p):
        p.add_argument(
            "--no-animation", action="store_true", help="do not write the Meshcat animation.html"
        )

    demo = commands.add_parser(
        "demo", help=f"simulate the Fig 3.3 equator roll ({DEMO_SCENARIO}); write a plot + JSON"
    )
    output_dir(demo)
    no_animation(demo)
    demo.set_defaults(run=_cmd_demo)

    simulate = commands.add_parser(
        "simulate",
        help="simulate a kinematic or a dynamic scenario (one with object_inertia)",
        description="Simulates SCENARIO. Kinematic scenarios integrate the prescribed omega_rel; "
        "dynamic ones (with object_inertia) integrate the rolling dynamics under gravity and "
        "the hand's acceleration and stop early, with a named event in result.json, if the "
        "contact is lost, friction is exceeded or the contact reaches a chart boundary.",
    )
    simulate.add_argument("scenario", metavar="SCENARIO")
    simulate.add_argument(
        "--duration", type=float, metavar="S", help="override the scenario's duration [s]"
    )
    output_dir(simulate)
    no_animation(simulate)
    simulate.set_defaults(run=_cmd_simulate)

    kinematics = commands.add_parser(
        "kinematics", help="print q' and q'' (alpha_rel = 0) at the scenario's q_start as JSON"
    )
    kinematics.add_argument("scenario", metavar="SCENARIO")
    kinematics.set_defaults(run=_cmd_kinematics)

    scenarios = commands.add_parser("scenarios", help="list the built-in scenarios")
    scenarios.set_defaults(run=_cmd_scenarios)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the command line; returns the exit code (0 ok, 2 bad input).

    Args:
        argv: the arguments without the program name (default sys.argv[1:]).
    """
    parser = _make_parser()
    try:
        args = parser.parse_args(argv)
        return args.run(args)
    except SystemExit as e:  # --help and argparse errors
        return e.code if isinstance(e.code, int) else EXIT_BAD_INPUT
    except (RollingDrakeError, OSError) as e:
        message = " ".join(str(e).split())  # one line
        print(f"rolling-drake: error: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
