"""The `rolling-drake` command: parse arguments, load a scenario, call the library, write results.

Commands:
    demo        the README's main job: plan the Sec 3.8.2 ellipsoid task, stabilize it by TVLQR
                from the Fig 3.9 perturbation, write the report (JSON, plots, animation).
    simulate    simulate a scenario: kinematic (constant or tabulated omega_rel) or dynamic
                (object_inertia: gravity, contact wrench, hand acceleration; Ch. 5.5-5.6).
    plan        plan a scenario's task: the kinematic planner (Ch. 3.6) or, for a dynamic
                scenario with `goal`, the dynamic planner (Ch. 5.7).
    stabilize   controllability Gramian and TVLQR about a nominal (Ch. 3.7-3.8.3): open- and
                closed-loop runs from a perturbed start (Fig 3.9).
    kinematics  print q' and q'' at a scenario's q_start as JSON.
    scenarios   list the built-in scenarios.

Every command that writes files takes --output-dir (default ./rolling_drake_out/<command>-<name>/;
the demo's is ./rolling_drake_out/demo/) and writes result.json, whose `artifacts` list names
every file written. Exit codes: 0 done; 1 a plan or stabilization that did not succeed (its
status is in result.json: e.g. invalid_problem, uncontrollable, tolerance_not_met, interrupted);
2 bad input (a scenario error, a chart error, a missing file), reported as one line on stderr.
A dynamic simulation that stops early (contact lost, friction limit, chart boundary) is a
result, not an error: result.json lists the event and the command exits 0.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rolling_drake.errors import RollingDrakeError

DEMO_SCENARIO = "ellipsoid_on_ellipsoid"
DEMO_OUTPUT_DIR = Path("rolling_drake_out") / "demo"
EXIT_NOT_SUCCESSFUL = 1
EXIT_BAD_INPUT = 2
# Thesis numbers for the demo task (Sec 3.8.2 and Fig 3.9(b)), reported beside ours.
DEMO_THESIS = {
    "plan_final_error": 0.003,
    "plan_cost": 12.8,
    "plan_time_s": 61.0,
    "final_error_closed_loop": 0.0004,
}


class _CommandError(RollingDrakeError):
    """Bad command-line input found after parsing."""


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message: str):  # one line on stderr, exit code 2 (argparse's own code)
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _floats(x) -> list[float]:
    return [float(v) for v in np.asarray(x, dtype=float).ravel()]


def _default_output_dir(command: str, scenario_name: str) -> Path:
    return Path("rolling_drake_out") / f"{command}-{scenario_name}"


def _number(x) -> float | None:
    """A float for JSON; None for inf/nan (strict JSON has neither)."""
    x = float(x)
    return x if math.isfinite(x) else None


def _jsonable(value):
    """Floats made JSON-safe (non-finite -> None) through dicts, lists and numpy values."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_jsonable(v) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return _number(value)
    return value


def _write_result(out: Path, result: dict, artifacts: list[str]) -> dict:
    """Adds result.json to `artifacts`, stores the list and the directory, writes the file."""
    if "result.json" not in artifacts:
        artifacts.append("result.json")
    result["artifacts"] = artifacts
    result["output_dir"] = str(out)
    (out / "result.json").write_text(json.dumps(_jsonable(result), indent=2) + "\n")
    return result


def _animation(command: str, enabled: bool, export) -> dict:
    """Runs export() (which writes animation.html) unless disabled; Meshcat failing to start
    is recorded, not fatal. Returns the `animation` entry of result.json."""
    from rolling_drake.visualization import MeshcatUnavailableError

    if not enabled:
        return {"written": False, "reason": "disabled by --no-animation"}
    try:
        export()
        return {"written": True, "file": "animation.html"}
    except MeshcatUnavailableError as e:
        print(f"{command}: skipped the animation: {e}", file=sys.stderr)
        return {"written": False, "reason": str(e)}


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
    from rolling_drake.compiled import CompiledRollingDynamics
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
        "dynamics_backend": "compiled" if isinstance(model, CompiledRollingDynamics) else "python",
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
    out = Path(args.output_dir) if args.output_dir else DEMO_OUTPUT_DIR
    result = _stabilize_kinematic_and_write(
        scenario,
        out,
        command="demo",
        plan_dir=None,
        perturbation=None,
        animation=not args.no_animation,
    )
    return 0 if result["status"] == "stabilized" else EXIT_NOT_SUCCESSFUL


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


def _plan_kinematic_and_write(scenario, out: Path, *, command: str, animation: bool):
    """Plans a kinematic scenario (progress per iDC iteration on stdout) and writes
    result.json, trajectory.npz, plan.png (Fig 3.8 style), scenario.yaml and (unless disabled)
    animation.html. Returns (PlanResult, the result dictionary)."""
    from rolling_drake.planning import (
        PlannerOptions,
        PlanResult,
        plan_kinematic,
        write_plan_artifacts,
    )
    from rolling_drake.scenarios import DumpScenario
    from rolling_drake.visualization import ExportMeshcatAnimation

    pair = scenario.make_pair()  # a chart error is bad input (exit 2), not a plan status
    out.mkdir(parents=True, exist_ok=True)
    options = scenario.planner or PlannerOptions()
    print(
        f"{command} {scenario.name}: planning (N = {options.segments}, up to "
        f"{options.max_iterations} iDC iterations, eta = {options.goal_tolerance:g}, "
        f"{options.solver})",
        flush=True,
    )
    try:
        plan = plan_kinematic(scenario, progress=True)
    except KeyboardInterrupt:  # the planner catches its own; this covers its set-up
        plan = PlanResult(
            status="interrupted",
            message="interrupted by the user",
            q_start=list(scenario.q_start),
            q_goal=list(scenario.q_goal or []),
            duration=float(scenario.duration),
        )
    artifacts = list(write_plan_artifacts(plan, pair, out))
    DumpScenario(scenario, out / "scenario.yaml")
    artifacts.append("scenario.yaml")
    if len(plan.t):
        status = _animation(
            command,
            animation,
            lambda: ExportMeshcatAnimation(out / "animation.html", pair, plan.t, plan.q),
        )
    else:
        status = {"written": False, "reason": f"no trajectory ({plan.status})"}
    if status["written"]:
        artifacts.append("animation.html")
    result = {
        "command": command,
        "kind": "kinematic",
        "scenario": scenario.name,
        "description": scenario.description,
        **plan.to_json_dict(),
        "planner": dc.asdict(options),
        "animation": status,
    }
    _write_result(out, result, artifacts)
    print(
        f"{command} {scenario.name}: {plan.status}: {plan.message}; final error "
        f"{plan.final_error:.3g}, {plan.solve_time_s:.2f} s; wrote {', '.join(artifacts)} to {out}"
    )
    return plan, result


def _dynamic_plan_margins(scenario, plan):
    """(f_z, |f_t| / (mu_s f_z)) at the plan's knots, from the scenario's Python model; None
    when there is no trajectory or the model rejects a knot."""
    from rolling_drake.planning.dynamic_planner import DynamicPlannerOptions, planning_model

    if not len(plan.t):
        return None
    try:
        full = scenario.make_dynamics()
        full = getattr(full, "model", full)
        view = planning_model(full, scenario.dynamic_planner or DynamicPlannerOptions())
        fz, ratio, states = [], [], []
        for x, u in zip(plan.s, plan.u, strict=True):
            if hasattr(view, "full_state"):
                s, u6 = view.full_state(x), view.full_input(x, u)
            else:
                s, u6 = list(x), list(u)
            m = full.friction_margins(s, u6)
            fz.append(m.normal_force)
            ratio.append(m.friction_ratio)
            states.append(np.asarray(s, dtype=float))
    except (RollingDrakeError, ValueError) as e:
        print(f"plan: no wrench margins along the plan: {e}", file=sys.stderr)
        return None
    return np.array(fz), np.array(ratio), np.array(states), full


def _plan_dynamic_and_write(scenario, out: Path, *, animation: bool) -> dict:
    """Plans a dynamic scenario (Ch. 5.7) and writes result.json, trajectory.npz, plan.png
    (states, controls, wrench margins), scenario.yaml and (unless disabled) animation.html."""
    from rolling_drake.planning.dynamic_planner import DynamicPlanResult, plan_dynamic
    from rolling_drake.scenarios import DumpScenario
    from rolling_drake.visualization import ExportDynamicMeshcatAnimation, SaveDynamicPlanFigure

    command = "plan"
    out.mkdir(parents=True, exist_ok=True)
    print(f"{command} {scenario.name}: dynamic planning", flush=True)
    try:
        plan = plan_dynamic(scenario, progress=True, output_dir=out)
    except KeyboardInterrupt:  # the planner catches its own; this covers its set-up
        plan = DynamicPlanResult(status="interrupted", message="interrupted by the user")
    plan.save(out)
    artifacts = ["result.json", "trajectory.npz"]
    DumpScenario(scenario, out / "scenario.yaml")
    artifacts.append("scenario.yaml")
    margins = _dynamic_plan_margins(scenario, plan)
    status = {"written": False, "reason": f"no trajectory ({plan.status})"}
    if len(plan.t):
        SaveDynamicPlanFigure(
            out / "plan.png",
            plan.t,
            plan.s,
            plan.u,
            state_names=plan.state_names,
            input_names=plan.input_names,
            normal_force=None if margins is None else margins[0],
            friction_ratio=None if margins is None else margins[1],
            title=f"{scenario.name}: {plan.status}, final error {plan.final_error:.3g}",
        )
        artifacts.append("plan.png")
        if margins is not None:
            _, _, states, model = margins

            def export():
                ExportDynamicMeshcatAnimation(
                    out / "animation.html",
                    model.pair,
                    plan.t,
                    states[:, 6:11],
                    [model.object_pose(si) for si in states],
                    [model.hand_pose(si) for si in states],
                    contact_point_space=np.array([model.contact_point_space(si) for si in states]),
                )

            status = _animation(command, animation, export)
            if status["written"]:
                artifacts.append("animation.html")
    result = {
        "command": command,
        "kind": "dynamic",
        "scenario": scenario.name,
        "description": scenario.description,
        **plan.to_json_dict(),
        "dynamic_planner": dc.asdict(scenario.dynamic_planner)
        if scenario.dynamic_planner
        else None,
        "animation": status,
    }
    _write_result(out, result, artifacts)
    print(
        f"{command} {scenario.name}: {plan.status}: {plan.message}; final error "
        f"{plan.final_error:.3g}, {plan.solve_time_s:.1f} s; wrote {', '.join(artifacts)} to {out}"
    )
    return result


def _cmd_plan(args) -> int:
    from rolling_drake.scenarios import LoadScenario

    scenario = LoadScenario(args.scenario)
    out = Path(args.output_dir) if args.output_dir else _default_output_dir("plan", scenario.name)
    if scenario.is_dynamic:
        result = _plan_dynamic_and_write(scenario, out, animation=not args.no_animation)
    else:
        _, result = _plan_kinematic_and_write(
            scenario, out, command="plan", animation=not args.no_animation
        )
    return 0 if result["success"] else EXIT_NOT_SUCCESSFUL


def _load_saved_plan(plan_dir: str, num_inputs: int):
    """(t, q, omega, result.json or {}) of a saved kinematic plan (PLAN_DIR/trajectory.npz)."""
    path = Path(plan_dir) / "trajectory.npz"
    if not path.is_file():
        raise _CommandError(f"--plan: {path}: no such file (a `rolling-drake plan` directory)")
    try:
        data = np.load(path)
        t, q, omega = (np.asarray(data[k], dtype=float) for k in ("t", "q", "omega"))
    except (OSError, ValueError, KeyError) as e:
        raise _CommandError(f"--plan: {path}: not a kinematic plan (needs t, q, omega): {e}") from e
    if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
        raise _CommandError(f"--plan: {path}: t must hold >= 2 increasing times (no trajectory)")
    if q.shape != (t.size, 5) or omega.shape != (t.size, num_inputs):
        raise _CommandError(
            f"--plan: {path}: q must be ({t.size}, 5) and omega ({t.size}, {num_inputs}) for "
            f"this scenario, got {q.shape} and {omega.shape}"
        )
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(omega))):
        raise _CommandError(f"--plan: {path}: q or omega is not finite")
    saved = {}
    if (Path(plan_dir) / "result.json").is_file():
        try:
            saved = json.loads((Path(plan_dir) / "result.json").read_text())
        except ValueError:
            saved = {}
    return t - t[0], q, omega, saved


def _omega_command(scenario):
    """The scenario's omega_rel over [0, duration] as a Drake trajectory (constant, or the
    table as a first-order hold, held constant outside its times)."""
    from pydrake.trajectories import PiecewisePolynomial

    from rolling_drake.control import ConstantCommandTrajectory

    T = float(scenario.duration)
    if scenario.omega_rel is not None:
        return ConstantCommandTrajectory(scenario.omega_rel, 0.0, T)
    times = [x for x in scenario.omega_rel_table.t if 0.0 < x < T]
    times = [0.0, *times, T]
    values = np.column_stack([scenario.omega_at(x) for x in times])
    return PiecewisePolynomial.FirstOrderHold(times, values)


def _stabilize_kinematic_and_write(
    scenario,
    out: Path,
    *,
    command: str,
    plan_dir: str | None,
    perturbation,
    animation: bool,
) -> dict:
    """Stabilizes a kinematic nominal by TVLQR (Ch. 3.7.4) and writes the report.

    The nominal: the saved plan `plan_dir` if given; else a fresh plan (written to out/plan/)
    when the scenario has a `planner` block or no omega_rel; else the scenario's omega_rel
    (constant or tabulated) from q_start. Then the Gramian metrics, the TVLQR gains once, and
    the open- and closed-loop runs from q_nom(0) + perturbation. Writes result.json,
    trajectory.npz, stabilization.png (Fig 3.9 style), scenario.yaml and animation.html.
    """
    from pydrake.trajectories import PiecewisePolynomial

    from rolling_drake.control import ComputeTvlqr, simulate_nominal
    from rolling_drake.diagrams import MakeClosedLoopDiagram, simulate_closed_loop
    from rolling_drake.scenarios import DumpScenario
    from rolling_drake.systems import KinematicRollingPlant
    from rolling_drake.visualization import ExportMeshcatAnimation, SaveStabilizationFigure

    start = time.perf_counter()
    pair = scenario.make_pair()
    n, m = scenario.state_and_input_sizes()
    eps = scenario.perturbation_vector() if perturbation is None else np.asarray(perturbation)
    if eps.shape != (n,):
        raise _CommandError(f"--perturbation: needs one value per state ({n}), got {eps.size}")
    if not np.all(np.isfinite(eps)):
        raise _CommandError(f"--perturbation: not finite: {eps.tolist()}")
    options = scenario.stabilize_options()
    out.mkdir(parents=True, exist_ok=True)
    artifacts: list[str] = []
    DumpScenario(scenario, out / "scenario.yaml")
    artifacts.append("scenario.yaml")
    wall: dict[str, float] = {}
    result = {
        "command": command,
        "kind": "kinematic",
        "scenario": scenario.name,
        "description": scenario.description,
        "status": "stabilized",
        "perturbation": _floats(eps),
    }
    q_goal = None if scenario.q_goal is None else np.asarray(scenario.q_goal, dtype=float)
    try:
        tick = time.perf_counter()
        if plan_dir is not None:
            t, q, omega, saved = _load_saved_plan(plan_dir, m)
            q_start, duration = q[0], float(t[-1])
            nominal_command = PiecewisePolynomial.FirstOrderHold(t, omega.T)
            if saved.get("q_goal"):
                q_goal = np.asarray(saved["q_goal"], dtype=float)
            nominal = {"source": "saved_plan", "plan_dir": str(plan_dir)}
            nominal |= {k: saved[k] for k in ("status", "final_error", "cost") if k in saved}
        elif scenario.planner is not None or not scenario.has_omega():
            plan, plan_json = _plan_kinematic_and_write(
                scenario, out / "plan", command=f"{command} (plan)", animation=animation
            )
            artifacts += [f"plan/{name}" for name in plan_json["artifacts"]]
            wall["plan"] = time.perf_counter() - tick
            nominal = {
                "source": "plan",
                "plan_dir": "plan",
                "status": plan.status,
                "message": plan.message,
                "final_error": plan.final_error,
                "cost": plan.cost,
                "iterations": len(plan.iterations),
                "segments": int(len(plan.t) - 1) if len(plan.t) else 0,
            }
            if not len(plan.t):
                result["status"] = "plan_failed"
                result["message"] = f"the plan failed ({plan.status}): {plan.message}"
                result["nominal"] = nominal
                result["wall_time_s"] = {"plan": wall["plan"], "total": time.perf_counter() - start}
                _write_result(out, result, artifacts)
                print(f"{command} {scenario.name}: {result['message']}; wrote {out}")
                return result
            q_start, duration = np.asarray(scenario.q_start, dtype=float), float(plan.duration)
            nominal_command = plan.omega_trajectory
        else:
            q_start, duration = np.asarray(scenario.q_start, dtype=float), float(scenario.duration)
            nominal_command = _omega_command(scenario)
            source = "omega_rel" if scenario.omega_rel is not None else "omega_rel_table"
            nominal = {"source": source}
        print(f"{command} {scenario.name}: nominal from {nominal['source']}", flush=True)

        plant = KinematicRollingPlant(pair, scenario.pair.friction_model)
        tick = time.perf_counter()
        nominal_trajectory = simulate_nominal(plant, q_start, nominal_command, duration)
        wall["nominal"] = time.perf_counter() - tick
        tick = time.perf_counter()
        from rolling_drake.control import piecewise_controllability_gramian

        gramian = piecewise_controllability_gramian(plant, nominal_trajectory).metrics()
        wall["gramian"] = time.perf_counter() - tick
        print(
            f"{command} {scenario.name}: Gramian rank {gramian['gramian_rank']} of {n}, "
            f"lambda_min {gramian['gramian_min_eigenvalue']:.3g} ({wall['gramian']:.2f} s)",
            flush=True,
        )
        tick = time.perf_counter()
        tvlqr = ComputeTvlqr(plant, nominal_trajectory, options)
        wall["tvlqr"] = time.perf_counter() - tick
        q_nominal_0 = nominal_trajectory.state.value(0.0).ravel()
        runs = {}
        for name, feedback in (("open_loop", False), ("closed_loop", True)):
            tick = time.perf_counter()
            diagram = MakeClosedLoopDiagram(
                KinematicRollingPlant(pair, scenario.pair.friction_model),
                nominal_trajectory,
                dc.replace(options, feedback=feedback),
                tvlqr=tvlqr,
            )
            runs[name] = simulate_closed_loop(diagram, q_nominal_0 + eps, duration)
            wall[name] = time.perf_counter() - tick
    except KeyboardInterrupt:
        result["status"] = "interrupted"
        result["message"] = "interrupted by the user"
        result["wall_time_s"] = wall | {"total": time.perf_counter() - start}
        _write_result(out, result, artifacts)
        print(f"{command} {scenario.name}: interrupted; wrote {out}", file=sys.stderr)
        return result

    opened, closed = runs["open_loop"], runs["closed_loop"]
    q_nominal_T = nominal_trajectory.state.value(duration).ravel()
    result |= {
        "nominal": nominal,
        "duration": duration,
        "q_nominal_start": _floats(q_nominal_0),
        "q_nominal_final": _floats(q_nominal_T),
        **gramian,
        "initial_error": closed.initial_error,
        "final_error_open_loop": opened.final_error,
        "final_error_closed_loop": closed.final_error,
        "final_error_per_coordinate_closed_loop": _floats(closed.error[-1]),
        "max_command_closed_loop": float(np.abs(closed.command).max()),
    }
    if q_goal is not None:

        def distance(q):
            return float(np.linalg.norm(pair.coordinate_error(q, q_goal)))

        result |= {
            "q_goal": _floats(q_goal),
            "distance_to_goal_nominal": distance(q_nominal_T),
            "distance_to_goal_open_loop": distance(opened.state[-1]),
            "distance_to_goal_closed_loop": distance(closed.state[-1]),
        }
    result["tvlqr"] = dc.asdict(options)
    if command == "demo":
        result["thesis"] = DEMO_THESIS

    np.savez(
        out / "trajectory.npz",
        t=closed.t,
        q_nominal=closed.nominal_state,
        q_closed_loop=closed.state,
        q_open_loop=opened.state,
        omega_closed_loop=closed.command,
        omega_nominal=closed.nominal_command,
        error_closed_loop=closed.error,
        error_open_loop=opened.error,
        t_open_loop=opened.t,
    )
    artifacts.append("trajectory.npz")
    SaveStabilizationFigure(
        out / "stabilization.png",
        (opened.t, opened.error),
        (closed.t, closed.error),
        title=f"{scenario.name}: TVLQR from |eps(0)| = {closed.initial_error:.3g} "
        f"(Gramian rank {gramian['gramian_rank']})",
    )
    artifacts.append("stabilization.png")
    tick = time.perf_counter()
    status = _animation(
        command,
        animation,
        lambda: ExportMeshcatAnimation(out / "animation.html", pair, closed.t, closed.state),
    )
    if status["written"]:
        artifacts.append("animation.html")
        wall["animation"] = time.perf_counter() - tick
    result["animation"] = status
    result["wall_time_s"] = wall | {"total": time.perf_counter() - start}
    _write_result(out, result, artifacts)
    print(
        f"{command} {scenario.name}: |eps(0)| = {closed.initial_error:.3g} -> open loop "
        f"{opened.final_error:.3g}, closed loop {closed.final_error:.3g} "
        f"({result['wall_time_s']['total']:.1f} s); wrote {', '.join(artifacts)} to {out}"
    )
    return result


def _stabilize_dynamic(scenario, args, out: Path) -> int:
    """Dynamic scenarios: the RD-5 stabilizer, when it is available in this build."""
    try:
        from rolling_drake.control.dynamic_tvlqr import stabilize_dynamic
    except ImportError as e:
        if "dynamic_tvlqr" not in str(e) and "stabilize_dynamic" not in str(e):
            raise
        raise _CommandError(
            f"stabilize: dynamic scenarios ({scenario.name}) are not yet supported "
            "(rolling_drake.control.dynamic_tvlqr has no stabilize_dynamic(scenario, plan, "
            "output_dir) in this build)"
        ) from e
    if args.plan is not None:
        raise _CommandError("--plan: not supported for dynamic scenarios (a fresh plan is made)")
    from rolling_drake.planning.dynamic_planner import plan_dynamic

    plan = plan_dynamic(scenario, progress=True, output_dir=out / "plan")
    plan.save(out / "plan")
    result = stabilize_dynamic(scenario, plan, out)
    ok = result.get("success", True) if isinstance(result, dict) else bool(result)
    return 0 if ok else EXIT_NOT_SUCCESSFUL


def _cmd_stabilize(args) -> int:
    from rolling_drake.scenarios import LoadScenario

    scenario = LoadScenario(args.scenario)
    out = (
        Path(args.output_dir)
        if args.output_dir
        else _default_output_dir("stabilize", scenario.name)
    )
    if scenario.is_dynamic:
        return _stabilize_dynamic(scenario, args, out)
    result = _stabilize_kinematic_and_write(
        scenario,
        out,
        command="stabilize",
        plan_dir=args.plan,
        perturbation=args.perturbation,
        animation=not args.no_animation,
    )
    return 0 if result["status"] == "stabilized" else EXIT_NOT_SUCCESSFUL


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
        "demo",
        help=f"plan the Sec 3.8.2 ellipsoid task ({DEMO_SCENARIO}), stabilize it from the "
        "Fig 3.9 perturbation, write the report",
        description="Plans the Sec 3.8.2 task (an ellipsoid (1, 1, 1.5) on an ellipsoid (3, 3, "
        "5)), stabilizes the plan by TVLQR (Table 3.2) from the Fig 3.9 perturbation and writes "
        "the report (default ./rolling_drake_out/demo/): the plan in plan/, result.json, "
        "stabilization.png, trajectory.npz, animation.html, scenario.yaml.",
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

    plan = commands.add_parser(
        "plan",
        help="plan the scenario's task (kinematic: q_start to q_goal; dynamic: initial to goal)",
        description="Plans SCENARIO: kinematic scenarios with the iDC planner (Ch. 3.6, the "
        "scenario's `planner` options), dynamic ones with `goal` with the dynamic planner (Ch. "
        "5.7, `dynamic_planner`). Writes result.json (status, final error, iterations), "
        "trajectory.npz, plan.png, scenario.yaml and animation.html; exits 1 when the plan "
        "did not converge (the status says why).",
    )
    plan.add_argument("scenario", metavar="SCENARIO")
    output_dir(plan)
    no_animation(plan)
    plan.set_defaults(run=_cmd_plan)

    stabilize = commands.add_parser(
        "stabilize",
        help="Gramian and TVLQR about a nominal; open and closed loop from a perturbed start",
        description="Stabilizes a kinematic nominal by TVLQR (Ch. 3.7.4): the saved plan "
        "--plan, else a fresh plan (written to DIR/plan/) when the scenario has a `planner` "
        "block or no omega_rel, else the scenario's omega_rel from q_start. Reports the "
        "Gramian metrics and the open- and closed-loop final errors |q(T) - q_nom(T)| from "
        "q_nom(0) + perturbation (Fig 3.9).",
    )
    stabilize.add_argument("scenario", metavar="SCENARIO")
    stabilize.add_argument(
        "--perturbation",
        type=float,
        nargs="+",
        metavar="E",
        help="the initial error, one value per state (default: the scenario's perturbation, "
        "else Fig 3.9's 0.1 0.05 -0.05 -0.1 0)",
    )
    stabilize.add_argument(
        "--plan", metavar="PLAN_DIR", help="a `plan` output directory to use as the nominal"
    )
    output_dir(stabilize)
    no_animation(stabilize)
    stabilize.set_defaults(run=_cmd_stabilize)

    kinematics = commands.add_parser(
        "kinematics", help="print q' and q'' (alpha_rel = 0) at the scenario's q_start as JSON"
    )
    kinematics.add_argument("scenario", metavar="SCENARIO")
    kinematics.set_defaults(run=_cmd_kinematics)

    scenarios = commands.add_parser("scenarios", help="list the built-in scenarios")
    scenarios.set_defaults(run=_cmd_scenarios)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the command line; returns the exit code (0 ok, 1 not successful, 2 bad input).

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
