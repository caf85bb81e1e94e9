"""`plan`: plan a scenario's task (kinematic Ch. 3.6 or dynamic Ch. 5.7) and report it."""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from rolling_drake.errors import RollingDrakeError, ScenarioError
from rolling_drake.workflows.common import (
    ExportAnimation,
    Progress,
    WorkflowResult,
    refuse_station,
)


class _PlanReportBase(WorkflowResult):
    """What both plan reports share: the planner's status and result.json's head."""

    kind = ""

    @property
    def status(self) -> str:
        return self.plan.status

    @property
    def success(self) -> bool:
        return bool(self.plan.success)

    def _head(self) -> dict:
        s = self.scenario
        return {
            "command": self.command,
            "kind": self.kind,
            "scenario": s.name,
            "description": s.description,
            **self.plan.to_json_dict(),
        }


@dc.dataclass
class KinematicPlanReport(_PlanReportBase):
    """A kinematic plan (rolling_drake.planning.PlanResult in `plan`) and its report.

    status: the planner's (converged, tolerance_not_met, solver_failed, solver_unavailable,
    invalid_problem, uncontrollable, interrupted).
    """

    scenario: object
    plan: object
    options: object
    command: str = "plan"
    kind = "kinematic"

    def to_json_dict(self) -> dict:
        return {**self._head(), "planner": dc.asdict(self.options)}

    def _write_files(self, writer, animation: bool) -> dict:
        from rolling_drake.scenarios import DumpScenario
        from rolling_drake.visualization import ExportMeshcatAnimation, SavePlanFigure

        plan, s = self.plan, self.scenario
        writer.add("trajectory.npz", plan.save_trajectory)
        if plan.initial_guess is not None or len(plan.t):
            writer.add("plan.png", lambda p: SavePlanFigure(plan, p))
        writer.add("scenario.yaml", lambda p: DumpScenario(s, p))
        if not len(plan.t):
            return {"animation": {"written": False, "reason": f"no trajectory ({plan.status})"}}
        pair = s.make_pair()
        status = ExportAnimation(
            writer, animation, lambda p: ExportMeshcatAnimation(p, pair, plan.t, plan.q)
        )
        return {"animation": status}

    def summary(self) -> str:
        plan = self.plan
        return (
            f"{self.command} {self.scenario.name}: {plan.status}: {plan.message}; final error "
            f"{plan.final_error:.3g}, {plan.solve_time_s:.2f} s"
        )


@dc.dataclass
class DynamicPlanReport(_PlanReportBase):
    """A dynamic plan (rolling_drake.planning.dynamic_planner.DynamicPlanResult) and its report,
    with the contact wrench margins along it (f_z and |f_t| / (mu_s f_z) at the knots)."""

    scenario: object
    plan: object
    margins: object = None  # (normal_force (K,), friction_ratio (K,), full states (K, 22)) or None
    model: object = None
    command: str = "plan"
    kind = "dynamic"

    def to_json_dict(self) -> dict:
        s = self.scenario
        return {
            **self._head(),
            "dynamic_planner": dc.asdict(s.dynamic_planner) if s.dynamic_planner else None,
        }

    def _write_files(self, writer, animation: bool) -> dict:
        from rolling_drake.scenarios import DumpScenario
        from rolling_drake.visualization import (
            ExportDynamicMeshcatAnimation,
            SaveDynamicPlanFigure,
        )

        plan, s = self.plan, self.scenario
        writer.add("trajectory.npz", plan.save_trajectory)
        writer.add("scenario.yaml", lambda p: DumpScenario(s, p))
        if not len(plan.t):
            return {"animation": {"written": False, "reason": f"no trajectory ({plan.status})"}}
        fz, ratio, states = self.margins if self.margins is not None else (None, None, None)
        writer.add(
            "plan.png",
            lambda p: SaveDynamicPlanFigure(
                p,
                plan.t,
                plan.s,
                plan.u,
                state_names=plan.state_names,
                input_names=plan.input_names,
                normal_force=fz,
                friction_ratio=ratio,
                title=f"{s.name}: {plan.status}, final error {plan.final_error:.3g}",
            ),
        )
        if states is None:
            return {"animation": {"written": False, "reason": "no full states along the plan"}}
        model = self.model

        def export(path):
            ExportDynamicMeshcatAnimation(
                path,
                model.pair,
                plan.t,
                states[:, 6:11],
                [model.object_pose(si) for si in states],
                [model.hand_pose(si) for si in states],
                contact_point_space=np.array([model.contact_point_space(si) for si in states]),
            )

        return {"animation": ExportAnimation(writer, animation, export)}

    def summary(self) -> str:
        plan = self.plan
        return (
            f"{self.command} {self.scenario.name}: {plan.status}: {plan.message}; final error "
            f"{plan.final_error:.3g}, {plan.solve_time_s:.1f} s"
        )


def dynamic_plan_margins(scenario, plan):
    """(f_z (K,), |f_t| / (mu_s f_z) (K,), full states (K, 22)) at the plan's knots, and the
    scenario's Python model; (None, model) when there is no trajectory or a knot is rejected."""
    from rolling_drake.planning.dynamic_planner import DynamicPlannerOptions, planning_model

    full = scenario.make_dynamics()
    full = getattr(full, "model", full)
    if not len(plan.t):
        return None, full
    view = planning_model(full, scenario.dynamic_planner or DynamicPlannerOptions())
    fz, ratio, states = [], [], []
    try:
        for x, u in zip(plan.s, plan.u, strict=True):
            if hasattr(view, "full_state"):
                s, u6 = view.full_state(x), view.full_input(x, u)
            else:
                s, u6 = list(x), list(u)
            m = full.friction_margins(s, u6)
            fz.append(m.normal_force)
            ratio.append(m.friction_ratio)
            states.append(np.asarray(s, dtype=float))
    except (RollingDrakeError, ValueError):
        return None, full
    return (np.array(fz), np.array(ratio), np.array(states)), full


def plan(scenario, *, progress: Progress = None) -> KinematicPlanReport | DynamicPlanReport:
    """Plans a scenario's task: a kinematic scenario (q_start -> q_goal) with the iDC planner
    (Ch. 3.6, its `planner` options), a dynamic one with `goal` with the dynamic planner
    (Ch. 5.7, `dynamic_planner`). Ctrl-C during the plan returns status `interrupted` with the
    best finished iteration.

    Args:
        scenario: a Scenario.
        progress: receives one line per iteration (and notes); None: silent.

    Returns:
        The report; `.plan` is the planner's result, `.write(dir)` writes result.json,
        trajectory.npz, plan.png, scenario.yaml and animation.html.

    Raises:
        ScenarioError: the scenario has no task to plan, or a chart cannot hold it.
    """
    refuse_station(scenario, "plan")
    if scenario.is_dynamic:
        return _plan_dynamic(scenario, progress)
    return _plan_kinematic(scenario, progress)


def _plan_kinematic(scenario, progress: Progress) -> KinematicPlanReport:
    from rolling_drake.planning import PlannerOptions, PlanResult, plan_kinematic

    if scenario.q_goal is None:
        raise ScenarioError(f"q_goal: scenario {scenario.name!r} has no goal to plan to")
    scenario.make_pair()  # a chart error is bad input, not a plan status
    options = scenario.planner or PlannerOptions()
    if progress is not None:
        progress(
            f"plan {scenario.name}: planning (N = {options.segments}, up to "
            f"{options.max_iterations} iDC iterations, eta = {options.goal_tolerance:g}, "
            f"{options.solver})"
        )
    try:
        result = plan_kinematic(scenario, progress=progress)
    except KeyboardInterrupt:  # the planner keeps its own iterations; this covers its set-up
        result = PlanResult(
            status="interrupted",
            message="interrupted by the user",
            q_start=list(scenario.q_start),
            q_goal=list(scenario.q_goal),
            duration=float(scenario.duration),
        )
    return KinematicPlanReport(scenario, result, options)


def _plan_dynamic(scenario, progress: Progress) -> DynamicPlanReport:
    from rolling_drake.planning.dynamic_planner import DynamicPlanResult, plan_dynamic

    if scenario.goal is None:
        raise ScenarioError(
            f"goal: dynamic scenario {scenario.name!r} has no goal to plan to (add a `goal` "
            "block with the goal state)"
        )
    if progress is not None:
        progress(f"plan {scenario.name}: dynamic planning")
    try:
        result = plan_dynamic(scenario, progress=progress)
    except KeyboardInterrupt:
        result = DynamicPlanResult(status="interrupted", message="interrupted by the user")
    margins, model = dynamic_plan_margins(scenario, result)
    return DynamicPlanReport(scenario, result, margins, model)
