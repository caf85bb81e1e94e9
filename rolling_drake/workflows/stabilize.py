"""`stabilize` and `demo`: controllability Gramian and TVLQR about a nominal (Ch. 3.7-3.8 for
kinematic scenarios, Ch. 5.8 for dynamic ones), open- and closed-loop runs from a perturbed
start (Fig 3.9 / Fig 5.9), and the report.

Statuses: `stabilized` (full-rank Gramian and the closed loop ends within STABILIZED_RATIO of
the initial error), `rank_deficient` (the Gramian is rank deficient: the closed loop cannot
remove the error along the uncontrollable directions; the message says how much it removed),
`not_stabilized` (the closed loop did not get within STABILIZED_RATIO, or left the chart),
`plan_failed` (no nominal), `interrupted` (Ctrl-C: what was computed is kept and written).
"""

from __future__ import annotations

import dataclasses as dc
import math
import time
from pathlib import Path

import numpy as np

from rolling_drake.errors import RollingDrakeError, ScenarioError
from rolling_drake.workflows.common import (
    ExportAnimation,
    Progress,
    WorkflowResult,
    refuse_station,
)
from rolling_drake.workflows.output import OutputDirectory, floats
from rolling_drake.workflows.plan import DynamicPlanReport, KinematicPlanReport, plan

STABILIZATION_STATUSES = (
    "stabilized",
    "rank_deficient",
    "not_stabilized",
    "plan_failed",
    "interrupted",
)
# The closed loop "stabilizes" when its final error is at most this fraction of the initial one.
STABILIZED_RATIO = 0.1
DEMO_SCENARIO = "ellipsoid_on_ellipsoid"
# Thesis numbers for the demo task (Sec 3.8.2 and Fig 3.9(b)), reported beside ours.
DEMO_THESIS = {
    "plan_final_error": 0.003,
    "plan_cost": 12.8,
    "plan_time_s": 61.0,
    "final_error_closed_loop": 0.0004,
}
# Samples of the gains K(t) written to trajectory.npz.
GAIN_SAMPLES = 201


def _judge(rank: int | None, n: int, initial: float, closed: float | None) -> tuple[str, str]:
    """(status, message) of a finished stabilization."""
    if closed is None or not math.isfinite(closed):
        return "not_stabilized", "the closed loop did not finish"
    ratio = closed / initial if initial > 0 else 0.0
    removed = f"the closed loop takes the error from {initial:.3g} to {closed:.3g} (x{ratio:.2g})"
    deficient = rank is not None and rank < n
    if ratio <= STABILIZED_RATIO or closed <= 1e-9:
        note = f" (the Gramian has rank {rank} of {n})" if deficient else ""
        return "stabilized", removed + note
    if deficient:
        return (
            "rank_deficient",
            f"Gramian rank {rank} of {n}: {removed}; the error along the uncontrollable "
            "direction(s) stays",
        )
    return "not_stabilized", f"{removed}, more than {STABILIZED_RATIO:g} of the initial error"


@dc.dataclass
class KinematicStabilizationResult(WorkflowResult):
    """TVLQR about a kinematic nominal (Ch. 3.7.4): the nominal, the Gramian metrics, the gains
    and the open- and closed-loop runs (diagrams.ClosedLoopLog) from q_nom(0) + perturbation."""

    scenario: object
    command: str
    status: str
    message: str
    perturbation: np.ndarray
    options: object
    nominal_info: dict = dc.field(default_factory=dict)
    plan_report: KinematicPlanReport | None = None
    plan_dir: Path | None = None
    nominal: object = None  # control.NominalTrajectory
    gramian: dict | None = None
    tvlqr: object = None  # Drake's FiniteHorizonLinearQuadraticRegulatorResult
    runs: dict = dc.field(default_factory=dict)  # "open_loop" / "closed_loop" -> ClosedLoopLog
    run_failures: dict = dc.field(default_factory=dict)
    wall_time_s: dict = dc.field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status == "stabilized"

    def protected_paths(self) -> list[Path]:
        return [self.plan_dir] if self.plan_dir is not None else []

    @property
    def final_error_closed_loop(self) -> float | None:
        run = self.runs.get("closed_loop")
        return run.final_error if run is not None else None

    def to_json_dict(self) -> dict:
        s = self.scenario
        result = {
            "command": self.command,
            "kind": "kinematic",
            "scenario": s.name,
            "description": s.description,
            "status": self.status,
            "message": self.message,
            "perturbation": floats(self.perturbation),
            "nominal": self.nominal_info,
        }
        if self.nominal is not None:
            t0, t1 = self.nominal.start_time, self.nominal.end_time
            result |= {
                "duration": t1 - t0,
                "q_nominal_start": floats(self.nominal.state.value(t0)),
                "q_nominal_final": floats(self.nominal.state.value(t1)),
            }
        if self.gramian is not None:
            result |= self.gramian
        opened, closed = self.runs.get("open_loop"), self.runs.get("closed_loop")
        if closed is not None:
            result |= {
                "initial_error": closed.initial_error,
                "final_error_closed_loop": closed.final_error,
                "final_error_per_coordinate_closed_loop": floats(closed.error[-1]),
                "max_command_closed_loop": float(np.abs(closed.command).max()),
            }
        if opened is not None:
            result["final_error_open_loop"] = opened.final_error
        for name, message in self.run_failures.items():
            result[f"{name}_termination"] = message
        q_goal = s.q_goal
        if q_goal is not None and self.nominal is not None:
            pair = s.make_pair()

            def distance(q):
                return float(np.linalg.norm(pair.coordinate_error(q, q_goal)))

            result["q_goal"] = floats(q_goal)
            result["distance_to_goal_nominal"] = distance(
                self.nominal.state.value(self.nominal.end_time).ravel()
            )
            for name, run in self.runs.items():
                result[f"distance_to_goal_{name}"] = distance(run.state[-1])
        result["tvlqr"] = dc.asdict(self.options)
        if self.command == "demo":
            result["thesis"] = DEMO_THESIS
        result["wall_time_s"] = dict(self.wall_time_s)
        return result

    def _write_files(self, writer, animation: bool) -> dict:
        from rolling_drake.scenarios import DumpScenario
        from rolling_drake.visualization import ExportMeshcatAnimation, SaveStabilizationFigure

        s = self.scenario
        writer.add("scenario.yaml", lambda p: DumpScenario(s, p))
        if self.plan_report is not None and not writer.interrupted:
            with OutputDirectory(writer.path / "plan") as sub:
                written = self.plan_report.write(sub, animation=animation)
            writer.add_existing(f"plan/{name}" for name in written["artifacts"])
        arrays = {}
        opened, closed = self.runs.get("open_loop"), self.runs.get("closed_loop")
        if closed is not None:
            arrays |= {
                "t": closed.t,
                "q_nominal": closed.nominal_state,
                "q_closed_loop": closed.state,
                "omega_closed_loop": closed.command,
                "omega_nominal": closed.nominal_command,
                "error_closed_loop": closed.error,
            }
        if opened is not None:
            arrays |= {"t_open_loop": opened.t, "q_open_loop": opened.state}
            arrays["error_open_loop"] = opened.error
        if self.tvlqr is not None:
            t_gains = np.linspace(self.nominal.start_time, self.nominal.end_time, GAIN_SAMPLES)
            arrays["t_gains"] = t_gains
            arrays["K"] = np.array([self.tvlqr.K.value(t) for t in t_gains])
        if arrays:
            writer.add("trajectory.npz", lambda p: np.savez(p, **arrays))
        if opened is not None and closed is not None:
            title = (
                f"{s.name}: TVLQR from |eps(0)| = {closed.initial_error:.3g} "
                f"(Gramian rank {self.gramian['gramian_rank']})"
            )
            writer.add(
                "stabilization.png",
                lambda p: SaveStabilizationFigure(
                    p, (opened.t, opened.error), (closed.t, closed.error), title=title
                ),
            )
        if closed is None:
            return {"animation": {"written": False, "reason": f"no closed loop ({self.status})"}}
        pair = s.make_pair()
        status = ExportAnimation(
            writer,
            animation,
            lambda p: ExportMeshcatAnimation(p, pair, closed.t, closed.state),
        )
        return {"animation": status}

    def summary(self) -> str:
        head = f"{self.command} {self.scenario.name}: {self.status}"
        opened, closed = self.runs.get("open_loop"), self.runs.get("closed_loop")
        total = self.wall_time_s.get("total", 0.0)
        if opened is None or closed is None:
            return f"{head}: {self.message} ({total:.1f} s)"
        return (
            f"{head}: |eps(0)| = {closed.initial_error:.3g} -> open loop "
            f"{opened.final_error:.3g}, closed loop {closed.final_error:.3g} ({total:.1f} s); "
            f"{self.message}"
        )


def check_saved_plan(scenario, plan_dir) -> None:
    """Refuses a saved plan made for another task: its scenario.yaml must have this scenario's
    pair, q_start, q_goal and duration.

    Raises:
        ScenarioError: naming --plan and what differs.
    """
    from rolling_drake.scenarios import LoadScenario

    path = Path(plan_dir) / "scenario.yaml"
    if not path.is_file():
        raise ScenarioError(
            f"--plan: {plan_dir}: no scenario.yaml beside the plan, so it cannot be checked "
            f"against {scenario.name!r}"
        )
    try:
        saved = LoadScenario(path)
    except ScenarioError as e:
        raise ScenarioError(f"--plan: {plan_dir}: its scenario.yaml: {e}") from e
    differences = []
    if dc.asdict(saved.pair) != dc.asdict(scenario.pair):
        differences.append("pair")
    for field in ("q_start", "q_goal"):
        a, b = getattr(saved, field), getattr(scenario, field)
        if (a is None) != (b is None) or (a is not None and not np.allclose(a, b, atol=1e-12)):
            differences.append(field)
    if not math.isclose(saved.duration, scenario.duration, rel_tol=1e-12):
        differences.append("duration")
    if differences:
        raise ScenarioError(
            f"--plan: {plan_dir}: planned for scenario {saved.name!r}, whose "
            f"{', '.join(differences)} differ from {scenario.name!r}'s"
        )


def _omega_command(scenario):
    """The scenario's omega_rel over [0, duration] as a Drake trajectory (constant, or the table
    as a first-order hold, held constant outside its times)."""
    from pydrake.trajectories import PiecewisePolynomial

    from rolling_drake.control import ConstantCommandTrajectory

    T = float(scenario.duration)
    if scenario.omega_rel is not None:
        return ConstantCommandTrajectory(scenario.omega_rel, 0.0, T)
    times = [0.0, *(x for x in scenario.omega_rel_table.t if 0.0 < x < T), T]
    values = np.column_stack([scenario.omega_at(x) for x in times])
    return PiecewisePolynomial.FirstOrderHold(times, values)


def _check_perturbation(scenario, perturbation, n: int) -> np.ndarray:
    eps = scenario.perturbation_vector() if perturbation is None else np.asarray(perturbation)
    eps = np.asarray(eps, dtype=float).ravel()
    if eps.shape != (n,):
        raise ScenarioError(f"--perturbation: needs one value per state ({n}), got {eps.size}")
    if not np.all(np.isfinite(eps)):
        raise ScenarioError(f"--perturbation: not finite: {eps.tolist()}")
    return eps


def _stabilize_kinematic(
    scenario, nominal, perturbation, command: str, progress: Progress
) -> KinematicStabilizationResult:
    from rolling_drake.control import (
        ComputeTvlqr,
        piecewise_controllability_gramian,
        simulate_nominal,
    )
    from rolling_drake.diagrams import MakeClosedLoopDiagram, simulate_closed_loop
    from rolling_drake.planning import PlanResult
    from rolling_drake.systems import KinematicRollingPlant

    start = time.perf_counter()
    say = progress or (lambda line: None)
    pair = scenario.make_pair()
    n, _ = scenario.state_and_input_sizes()
    eps = _check_perturbation(scenario, perturbation, n)
    result = KinematicStabilizationResult(
        scenario=scenario,
        command=command,
        status="interrupted",
        message="interrupted by the user",
        perturbation=eps,
        options=scenario.stabilize_options(),
    )
    wall = result.wall_time_s
    try:
        tick = time.perf_counter()
        if nominal is not None:
            plan_dir = Path(nominal) if isinstance(nominal, str | Path) else None
            if plan_dir is not None:
                check_saved_plan(scenario, plan_dir)
                try:
                    nominal = PlanResult.load(plan_dir)
                except RollingDrakeError as e:
                    raise ScenarioError(f"--plan: {e}") from e
                result.plan_dir = plan_dir
            q_start, duration = nominal.q[0], float(nominal.t[-1])
            command_trajectory = nominal.omega_trajectory
            source = "saved_plan" if plan_dir is not None else "plan"
            result.nominal_info = {"source": source, "status": nominal.status}
            result.nominal_info |= {"final_error": nominal.final_error, "cost": nominal.cost}
            if plan_dir is not None:
                result.nominal_info["plan_dir"] = str(plan_dir)
        elif scenario.planner is not None or not scenario.has_omega():
            report = plan(scenario, progress=progress)
            report.command = f"{command} (plan)"
            result.plan_report = report
            wall["plan"] = time.perf_counter() - tick
            fresh = report.plan
            result.nominal_info = {
                "source": "plan",
                "plan_dir": "plan",
                "status": fresh.status,
                "message": fresh.message,
                "final_error": fresh.final_error,
                "cost": fresh.cost,
                "iterations": len(fresh.iterations),
                "segments": int(len(fresh.t) - 1) if len(fresh.t) else 0,
            }
            if not len(fresh.t):
                result.status = "plan_failed"
                result.message = f"the plan failed ({fresh.status}): {fresh.message}"
                wall["total"] = time.perf_counter() - start
                return result
            q_start, duration = np.asarray(scenario.q_start, float), float(fresh.duration)
            command_trajectory = fresh.omega_trajectory
        else:
            q_start, duration = np.asarray(scenario.q_start, float), float(scenario.duration)
            command_trajectory = _omega_command(scenario)
            source = "omega_rel" if scenario.omega_rel is not None else "omega_rel_table"
            result.nominal_info = {"source": source}
        say(f"{command} {scenario.name}: nominal from {result.nominal_info['source']}")

        plant = KinematicRollingPlant(pair, scenario.pair.friction_model)
        tick = time.perf_counter()
        try:
            result.nominal = simulate_nominal(plant, q_start, command_trajectory, duration)
        except RollingDrakeError as e:
            raise ScenarioError(
                f"the nominal from {result.nominal_info['source']} leaves the chart: "
                f"{' '.join(str(e).split())}"
            ) from e
        wall["nominal"] = time.perf_counter() - tick
        tick = time.perf_counter()
        result.gramian = piecewise_controllability_gramian(plant, result.nominal).metrics()
        wall["gramian"] = time.perf_counter() - tick
        say(
            f"{command} {scenario.name}: Gramian rank {result.gramian['gramian_rank']} of {n}, "
            f"lambda_min {result.gramian['gramian_min_eigenvalue']:.3g} ({wall['gramian']:.2f} s)"
        )
        tick = time.perf_counter()
        result.tvlqr = ComputeTvlqr(plant, result.nominal, result.options)
        wall["tvlqr"] = time.perf_counter() - tick
        q0 = result.nominal.state.value(0.0).ravel() + eps
        try:
            pair.check_state(q0)
        except RollingDrakeError as e:
            raise ScenarioError(
                f"--perturbation: q_nom(0) + perturbation = {np.round(q0, 6).tolist()} is "
                f"outside the charts: {' '.join(str(e).split())}"
            ) from e
        for name, feedback in (("open_loop", False), ("closed_loop", True)):
            tick = time.perf_counter()
            diagram = MakeClosedLoopDiagram(
                KinematicRollingPlant(pair, scenario.pair.friction_model),
                result.nominal,
                dc.replace(result.options, feedback=feedback),
                tvlqr=result.tvlqr,
            )
            try:
                result.runs[name] = simulate_closed_loop(diagram, q0, duration)
            except RollingDrakeError as e:
                result.run_failures[name] = (
                    f"left the charts from the perturbed start: {' '.join(str(e).split())}"
                )
            wall[name] = time.perf_counter() - tick
    except KeyboardInterrupt:
        wall["total"] = time.perf_counter() - start
        return result
    closed = result.runs.get("closed_loop")
    initial = float(np.linalg.norm(eps))
    result.status, result.message = _judge(
        result.gramian["gramian_rank"], n, initial, None if closed is None else closed.final_error
    )
    if closed is None:
        result.message = f"closed loop: {result.run_failures['closed_loop']}"
    wall["total"] = time.perf_counter() - start
    return result


@dc.dataclass
class DynamicStabilizationResult(WorkflowResult):
    """TVLQR about a dynamic plan (Ch. 5.8): the plan, the tangent-space Gramian metrics and the
    open- and closed-loop runs. Errors are Euclidean over the plan's states with wrapped angles:
    `final_error_*` from the nominal s_nom(t_f) (Fig 5.9), `final_goal_error_*` from the goal."""

    scenario: object
    command: str
    status: str
    message: str
    plan_report: DynamicPlanReport | None = None
    metrics: dict = dc.field(default_factory=dict)
    runs: dict = dc.field(default_factory=dict)
    wall_time_s: dict = dc.field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status == "stabilized"

    def to_json_dict(self) -> dict:
        s = self.scenario
        result = {
            "command": self.command,
            "kind": "dynamic",
            "scenario": s.name,
            "description": s.description,
            "status": self.status,
            "message": self.message,
            **self.metrics,
            "wall_time_s": dict(self.wall_time_s),
        }
        if self.plan_report is not None:
            plan_ = self.plan_report.plan
            result |= {"plan_status": plan_.status, "plan_final_error": plan_.final_error}
        return result

    def _write_files(self, writer, animation: bool) -> dict:
        from rolling_drake.scenarios import DumpScenario
        from rolling_drake.visualization import SaveStabilizationFigure

        writer.add("scenario.yaml", lambda p: DumpScenario(self.scenario, p))
        if self.plan_report is not None and not writer.interrupted:
            with OutputDirectory(writer.path / "plan") as sub:
                written = self.plan_report.write(sub, animation=animation)
            writer.add_existing(f"plan/{name}" for name in written["artifacts"])
        opened, closed = self.runs.get("open_loop"), self.runs.get("closed_loop")
        if opened is None or closed is None:
            return {}
        names = list(self.plan_report.plan.state_names)
        writer.add(
            "trajectory.npz",
            lambda p: np.savez(
                p,
                t_open=opened.t,
                s_open=opened.state,
                t_closed=closed.t,
                s_closed=closed.state,
                error_open=opened.error,
                error_closed=closed.error,
                state_names=np.array(names),
            ),
        )
        writer.add(
            "stabilization.png",
            lambda p: SaveStabilizationFigure(
                p,
                (opened.t, opened.error),
                (closed.t, closed.error),
                labels=names,
                title=f"{self.scenario.name}: TVLQR about the plan (Fig 5.9)",
            ),
        )
        return {}

    def summary(self) -> str:
        head = f"{self.command} {self.scenario.name}: {self.status}"
        if "final_error_closed_loop" not in self.metrics:
            return f"{head}: {self.message}"
        m = self.metrics
        return (
            f"{head}: deviation from the nominal at t_f: open loop "
            f"{m['final_error_open_loop']:.3g}, closed loop {m['final_error_closed_loop']:.3g} "
            f"(Gramian rank {m['gramian_rank']} of {m['tangent_space_dimension']}); "
            f"{self.message}"
        )


def stabilize_dynamic_plan(view, plan_, options=None, perturbation=None, accuracy: float = 1e-9):
    """Stabilizes a DynamicPlanResult with TVLQR (Ch. 5.8) and runs open and closed loop.

    Args:
        view: the plan's model view (e.g. BallOnPlateView) over the compiled or Python model.
        plan_: DynamicPlanResult (t, s, u, s_goal, state_names).
        options: TvlqrOptions (None: Table 3.2's).
        perturbation: initial state error (n,) (default zero: the error comes from the coarse
            collocation, as in 5.8.1).
        accuracy: RK5 accuracy of the fine simulations.

    Returns:
        (metrics dict for result.json, {"open_loop": log, "closed_loop": log}).
    """
    from pydrake.systems.analysis import SimulatorConfig
    from pydrake.trajectories import PiecewisePolynomial

    from rolling_drake.control import (
        ComputeTvlqr,
        MakeTvlqrController,
        NominalTrajectory,
        TvlqrOptions,
        piecewise_controllability_gramian,
    )
    from rolling_drake.control.dynamic_tvlqr import ANGLE_STATES, tangent_space_gramian_metrics
    from rolling_drake.diagrams import MakeClosedLoopDiagram, simulate_closed_loop
    from rolling_drake.systems import DynamicRollingPlant

    options = options or TvlqrOptions()
    t, S, U = np.asarray(plan_.t), np.asarray(plan_.s), np.asarray(plan_.u)
    nominal = NominalTrajectory(
        state=PiecewisePolynomial.FirstOrderHold(t, S.T),
        command=PiecewisePolynomial.FirstOrderHold(t, U.T),
    )
    angles = [i for i, name in enumerate(plan_.state_names) if name in ANGLE_STATES]
    start = time.perf_counter()
    plant = DynamicRollingPlant(view)
    tvlqr = ComputeTvlqr(plant, nominal, options)
    tvlqr_time = time.perf_counter() - start
    start = time.perf_counter()
    gramian = piecewise_controllability_gramian(plant, nominal, rtol=1e-8)
    metrics = tangent_space_gramian_metrics(view, gramian, S[-1], plan_.state_names)
    gramian_time = time.perf_counter() - start
    x0 = S[0] + (np.zeros(S.shape[1]) if perturbation is None else np.asarray(perturbation))
    config = SimulatorConfig(integration_scheme="runge_kutta5", accuracy=accuracy)
    logs = {}
    for name, feedback in (("open_loop", False), ("closed_loop", True)):
        run_options = dc.replace(options, feedback=feedback)
        controller = MakeTvlqrController(
            plant, nominal, run_options, tvlqr=tvlqr, periodic_indices=angles
        )
        diagram = MakeClosedLoopDiagram(
            DynamicRollingPlant(view), nominal, run_options, controller=controller
        )
        logs[name] = simulate_closed_loop(diagram, x0, t[-1] - t[0], simulator_config=config)
    goal = np.asarray(plan_.s_goal, dtype=float)

    def wrapped_norm(d):
        d = np.array(d, dtype=float)
        d[angles] = (d[angles] + np.pi) % (2 * np.pi) - np.pi
        return float(np.linalg.norm(d))

    metrics |= {
        "weights": {
            "Q": list(options.Q),
            "R": list(options.R),
            "Qf": list(options.Qf),
            "command_limits": options.command_limits,
        },
        "initial_error": wrapped_norm(x0 - S[0]),
        "tvlqr_time_s": tvlqr_time,
        "gramian_time_s": gramian_time,
    }
    for name, log in logs.items():
        metrics[f"final_error_{name}"] = wrapped_norm(log.state[-1] - S[-1])
        metrics[f"final_goal_error_{name}"] = wrapped_norm(log.state[-1] - goal)
        metrics[f"termination_{name}"] = log.termination
    metrics["max_command_closed_loop"] = float(np.max(np.abs(logs["closed_loop"].command)))
    return metrics, logs


def _stabilize_dynamic(scenario, nominal, command: str, progress: Progress):
    from rolling_drake.compiled import fast_dynamics
    from rolling_drake.control.dynamic_tvlqr import default_dynamic_tvlqr_options
    from rolling_drake.planning.dynamic_planner import DynamicPlannerOptions, planning_model

    if nominal is not None:
        raise ScenarioError("--plan: not supported for dynamic scenarios (a fresh plan is made)")
    start = time.perf_counter()
    result = DynamicStabilizationResult(scenario, command, "interrupted", "interrupted by the user")
    try:
        report = plan(scenario, progress=progress)
        result.plan_report = report
        result.wall_time_s["plan"] = time.perf_counter() - start
        plan_ = report.plan
        if not len(plan_.t):
            result.status = "plan_failed"
            result.message = f"the plan failed ({plan_.status}): {plan_.message}"
            return result
        planner = scenario.dynamic_planner or DynamicPlannerOptions()
        model = scenario.make_dynamics()
        model = getattr(model, "model", model)
        view = planning_model(fast_dynamics(model), planner)
        options = scenario.stabilize or default_dynamic_tvlqr_options(planner)
        perturbation = scenario.perturbation
        if perturbation is not None and len(perturbation) != len(plan_.s[0]):
            perturbation = None  # a kinematic-length perturbation does not apply here
        tick = time.perf_counter()
        result.metrics, result.runs = stabilize_dynamic_plan(
            view, plan_, options, perturbation=perturbation
        )
        result.wall_time_s["stabilize"] = time.perf_counter() - tick
    except KeyboardInterrupt:
        return result
    finally:
        result.wall_time_s["total"] = time.perf_counter() - start
    m = result.metrics
    initial = m["initial_error"] or plan_.final_error
    result.status, result.message = _judge(
        m["gramian_rank"],
        m["tangent_space_dimension"],
        max(initial, m["final_error_open_loop"]),
        m["final_error_closed_loop"],
    )
    return result


def stabilize(
    scenario, nominal=None, *, perturbation=None, command: str = "stabilize", progress=None
):
    """Stabilizes a scenario's nominal by TVLQR and runs it open and closed loop.

    Kinematic scenarios (Ch. 3.7.4): the nominal is `nominal` (a PlanResult, or the directory
    of a saved plan, checked against the scenario); else a fresh plan when the scenario has a
    `planner` block or no omega_rel; else the scenario's omega_rel (constant or tabulated)
    from q_start. Then the Gramian metrics, the TVLQR gains once (the scenario's `stabilize`
    options, else Table 3.2's), and the runs from q_nom(0) + perturbation (default: the
    scenario's `perturbation`, else Fig 3.9's). Dynamic scenarios (Ch. 5.8): a fresh plan to
    the scenario's `goal`, then TVLQR about it.

    Args:
        scenario: a Scenario.
        nominal: a kinematic PlanResult or a saved plan's directory (kinematic only).
        perturbation: the initial error, one value per state (kinematic).
        command: the name reported in result.json (`stabilize` or `demo`).
        progress: receives progress lines; None: silent.

    Returns:
        A KinematicStabilizationResult or DynamicStabilizationResult (`.status`, `.write(dir)`,
        `.summary()`).

    Raises:
        ScenarioError: bad input found before any work (a perturbation of the wrong size, a
            saved plan of another task, a dynamic scenario without a goal, ...).
    """
    refuse_station(scenario, command)
    if scenario.is_dynamic:
        if scenario.goal is None:
            raise ScenarioError(
                f"goal: dynamic scenario {scenario.name!r} has no goal; `stabilize` plans to the "
                "goal and stabilizes that plan (add a `goal` block)"
            )
        return _stabilize_dynamic(scenario, nominal, command, progress)
    return _stabilize_kinematic(scenario, nominal, perturbation, command, progress)


def demo(*, progress: Progress = None) -> KinematicStabilizationResult:
    """The README's main job: plan the Sec 3.8.2 task (an ellipsoid (1, 1, 1.5) on an ellipsoid
    (3, 3, 5)), stabilize the plan by TVLQR (Table 3.2) from the Fig 3.9 perturbation; the
    result carries the thesis's numbers beside ours (`thesis` in result.json)."""
    from rolling_drake.scenarios import LoadScenario

    return stabilize(LoadScenario(DEMO_SCENARIO), command="demo", progress=progress)
