"""`simulate`: run a kinematic or dynamic scenario and report it (result.json, plots, animation)."""

from __future__ import annotations

import dataclasses as dc

import numpy as np

from rolling_drake.errors import ScenarioError
from rolling_drake.workflows.common import (
    ExportAnimation,
    Progress,
    WorkflowResult,
    refuse_station,
)
from rolling_drake.workflows.output import floats

SIMULATION_STATUSES = ("completed", "stopped", "interrupted")


def _check_duration(duration) -> float | None:
    if duration is None:
        return None
    duration = float(duration)
    if not (np.isfinite(duration) and duration > 0):
        raise ScenarioError(f"--duration: must be positive and finite, got {duration}")
    return duration


def _run_status(events) -> str:
    if any(e["event"] == "interrupted" for e in events):
        return "interrupted"
    return "stopped" if events else "completed"


@dc.dataclass
class KinematicSimulationResult(WorkflowResult):
    """A kinematic scenario run (rolling_drake.diagrams.KinematicRun) and its report.

    status: `completed`, `stopped` (the contact reached a chart's singular point or bound:
    `events` says when) or `interrupted` (Ctrl-C; what was computed is kept).
    """

    scenario: object
    run: object
    command: str = "simulate"

    @property
    def status(self) -> str:
        return _run_status(self.run.events)

    @property
    def success(self) -> bool:
        # A stop at a chart boundary is a result of the simulation (as a dynamic stop is).
        return self.status != "interrupted"

    def to_json_dict(self) -> dict:
        s, run = self.scenario, self.run
        result = {
            "command": self.command,
            "kind": "kinematic",
            "scenario": s.name,
            "description": s.description,
            "status": self.status,
            "events": run.events,
            "friction_model": s.pair.friction_model,
            "duration": float(run.t[-1]) if run.t.size else 0.0,
            "num_samples": int(run.t.size),
            "q_start": floats(s.q_start),
            "q_final": floats(run.q_final),
            "q_final_wrapped": floats(run.pair.wrap(run.q_final)),
            "omega_rel_final": floats(run.omega[-1]),
            "max_rolling_constraint_residual": float(np.max(run.rolling_constraint_residual)),
            "integration_scheme": s.simulator.integration_scheme,
            "accuracy": float(s.simulator.accuracy),
            "wall_time_s": float(run.wall_time),
        }
        if s.q_goal is not None:
            result["q_goal"] = floats(s.q_goal)
            result["final_error_to_goal"] = floats(run.pair.coordinate_error(run.q_final, s.q_goal))
        return result

    def _write_files(self, writer, animation: bool) -> dict:
        from rolling_drake.scenarios import DumpScenario
        from rolling_drake.visualization import ExportMeshcatAnimation, SaveTrajectoryFigure

        s, run = self.scenario, self.run
        writer.add("scenario.yaml", lambda p: DumpScenario(s, p))
        writer.add(
            "trajectory.npz",
            lambda p: np.savez(p, t=run.t, q=run.q, omega=run.omega, qdot=run.qdot),
        )
        title = f"{s.name}: {s.description}" if s.description else None
        writer.add(
            "trajectory.png",
            lambda p: SaveTrajectoryFigure(p, run.pair, run.t, run.q, q_goal=s.q_goal, title=title),
        )
        status = ExportAnimation(
            writer,
            animation and run.t.size >= 2,
            lambda p: ExportMeshcatAnimation(p, run.pair, run.t, run.q),
        )
        return {"animation": status}

    def summary(self) -> str:
        run = self.run
        if run.events:
            ended = f"stopped at t = {run.t[-1]:.6g} s ({run.events[0]['message']})"
        else:
            ended = f"reached t = {run.t[-1]:.6g} s"
        residual = float(np.max(run.rolling_constraint_residual))
        return (
            f"{self.command} {self.scenario.name}: {ended}; max rolling-constraint residual "
            f"{residual:.2g} m/s, {run.wall_time:.2f} s"
        )


@dc.dataclass
class ScenarioRunResult(WorkflowResult):
    """What a dynamic and a hybrid run share: the scenario, the run (its `events`) and the
    status they give."""

    scenario: object
    run: object
    requested_duration: float
    command: str = "simulate"

    @property
    def status(self) -> str:
        return _run_status(self.run.events)

    @property
    def success(self) -> bool:
        # A named physical stop is a result of the simulation, not a failure of it.
        return self.status != "interrupted"


@dc.dataclass
class DynamicSimulationResult(ScenarioRunResult):
    """A dynamic scenario run (rolling_drake.diagrams.DynamicRun) and its report.

    status: `completed`, `stopped` (a named event ended it: contact lost, friction exceeded,
    chart boundary; see `events`) or `interrupted` (Ctrl-C; what was computed is kept).
    """

    def _hand_at_rest(self) -> bool:
        """Only a hand at rest does no work on the object: then energy must be conserved."""
        spec = self.scenario.hand_acceleration
        zero_input = (
            spec is None or not np.any(spec.constant or []) and not np.any(spec.values or [])
        )
        return bool(zero_input and not np.any(self.run.s[0, 11:17]))

    def _backend(self) -> str:
        """The dynamics that ran: `compiled` or `python` (dynamics_backend auto picks one)."""
        from rolling_drake.compiled import CompiledRollingDynamics

        return "compiled" if isinstance(self.run.model, CompiledRollingDynamics) else "python"

    def to_json_dict(self) -> dict:
        s, run = self.scenario, self.run
        names = list(run.state_names)
        return {
            "command": self.command,
            "kind": "dynamic",
            "scenario": s.name,
            "description": s.description,
            "friction_model": s.pair.friction_model,
            "dynamics_backend": self._backend(),
            "duration": float(self.requested_duration),
            "simulated_duration": float(run.t[-1]),
            "stopped_early": run.stopped_early,
            "events": run.events,
            "status": self.status,
            "simulator_status": run.status,
            "num_samples": int(run.t.size),
            "state_names": names,
            "initial_state": dict(zip(names, floats(run.s[0]), strict=True)),
            "final_state": dict(zip(names, floats(run.final_state), strict=True)),
            "final_contact_point_space": floats(run.contact_point_space[-1]),
            "final_contact_wrench": floats(run.contact_wrench[-1]),
            "energy_initial": float(run.energy[0]),
            "energy_final": float(run.energy[-1]),
            "energy_drift": run.energy_drift,
            "energy_conserved_expected": self._hand_at_rest(),
            "max_constraint_residual": run.max_constraint_residual,
            "integration_scheme": s.simulator.integration_scheme,
            "accuracy": float(s.simulator.accuracy),
            "wall_time_s": float(run.wall_time),
            "real_time_factor": run.real_time_factor,
        }

    def _write_files(self, writer, animation: bool) -> dict:
        run, model = self.run, self.run.model
        return write_dynamic_run(
            writer,
            self.scenario,
            model.pair,
            run,
            arrays={"s": run.s, "state_names": np.array(run.state_names)},
            q=run.s[:, 6:11],
            poses=lambda: (
                [model.object_pose(si) for si in run.s],
                [model.hand_pose(si) for si in run.s],
            ),
            animation=animation,
        )

    def summary(self) -> str:
        run = self.run
        if run.stopped_early:
            ended = (
                f"stopped at t = {run.t[-1]:.6g} s ({', '.join(e['event'] for e in run.events)})"
            )
        else:
            ended = f"reached t = {run.t[-1]:.6g} s"
        # A moving hand does work: the relative energy change is then not a conservation check.
        energy = "energy drift" if self._hand_at_rest() else "energy change (the hand does work)"
        return (
            f"{self.command} {self.scenario.name}: {ended}; {energy} {run.energy_drift:.3g}, "
            f"max constraint residual {run.max_constraint_residual:.2g}, "
            f"{run.wall_time:.2f} s ({run.real_time_factor:.3g}x real time)"
        )


def write_dynamic_run(
    writer, scenario, pair, run, *, arrays: dict, q, poses, modes=None, animation: bool
) -> dict:
    """The files of a dynamic or hybrid run: scenario.yaml, trajectory.npz (t, `arrays`, the
    contact point, wrench and energy), trajectory.png (shaded by `modes` when given) and the
    Meshcat animation from `poses()` -> (object poses, hand poses)."""
    from rolling_drake.scenarios import DumpScenario
    from rolling_drake.visualization import (
        ExportDynamicMeshcatAnimation,
        SaveDynamicTrajectoryFigure,
    )

    writer.add("scenario.yaml", lambda p: DumpScenario(scenario, p))
    writer.add(
        "trajectory.npz",
        lambda p: np.savez(
            p,
            t=run.t,
            **arrays,
            contact_point_space=run.contact_point_space,
            contact_wrench=run.contact_wrench,
            energy=run.energy,
        ),
    )
    title = f"{scenario.name}: {scenario.description}" if scenario.description else None
    writer.add(
        "trajectory.png",
        lambda p: SaveDynamicTrajectoryFigure(
            p,
            pair,
            run.t,
            q,
            run.contact_point_space,
            run.contact_wrench,
            modes=modes,
            title=title,
        ),  # fmt: skip
    )

    def export(path):
        object_poses, hand_poses = poses()
        ExportDynamicMeshcatAnimation(
            path, pair, run.t, q, object_poses, hand_poses,
            contact_point_space=run.contact_point_space,
        )  # fmt: skip

    return {"animation": ExportAnimation(writer, animation and run.t.size >= 2, export)}


def mode_history_json(model, history) -> list[dict]:
    """The mode history as result.json records: mode, entry time [s], guard, entry state."""
    names = list(model.state_names)
    return [
        {
            "mode": record.mode,
            "time": float(record.time),
            "guard": record.guard,
            "state": dict(zip(names, floats(record.state), strict=True)),
        }
        for record in history
    ]


@dc.dataclass
class HybridSimulationResult(ScenarioRunResult):
    """A dynamic scenario run through contact transitions (diagrams.hybrid_rolling.HybridRun)
    and its report.

    status: `completed`, `stopped` (a terminal mode ended it: the plate's edge, a chart
    boundary; see `events`) or `interrupted`.
    """

    def to_json_dict(self) -> dict:
        s, run, model = self.scenario, self.run, self.run.model
        names = list(model.state_names)
        return {
            "command": self.command,
            "kind": "dynamic",
            "scenario": s.name,
            "description": s.description,
            "friction_model": s.pair.friction_model,
            "hybrid": {
                "enabled": True,
                "mu_s": model.mu_s,
                "mu_k": model.mu_k,
                "restitution": model.restitution,
                "capture_speed": model.capture_speed,
                "impact_law": model.impact_law,
            },
            "duration": float(self.requested_duration),
            "simulated_duration": float(run.t[-1]),
            "stopped_early": run.stopped_early,
            "events": run.events,
            "status": self.status,
            "simulator_status": run.status,
            "num_samples": int(run.t.size),
            "mode_history": mode_history_json(model, run.mode_history),
            "final_mode": run.mode_history[-1].mode if run.mode_history else run.modes[-1],
            "state_names": names,
            "initial_state": dict(zip(names, floats(run.x[0]), strict=True)),
            "final_state": dict(zip(names, floats(run.x[-1]), strict=True)),
            "final_contact_wrench": floats(run.contact_wrench[-1]),
            "energy_initial": float(run.energy[0]),
            "energy_final": float(run.energy[-1]),
            "integration_scheme": s.simulator.integration_scheme,
            "accuracy": float(s.simulator.accuracy),
            "wall_time_s": float(run.wall_time),
            "real_time_factor": run.real_time_factor,
        }

    def _write_files(self, writer, animation: bool) -> dict:
        run, model = self.run, self.run.model

        def poses():
            from pydrake.math import RigidTransform, RotationMatrix

            hand = [RigidTransform(RotationMatrix(R), p) for R, p in map(model.hand_pose, run.x)]
            obj = [model.object_pose(m, xi) for m, xi in zip(run.modes, run.x, strict=True)]
            return obj, hand

        return write_dynamic_run(
            writer,
            self.scenario,
            model.pair,
            run,
            arrays={
                "x": run.x,
                "state_names": np.array(model.state_names),
                "mode": np.array(run.modes),
            },
            q=run.x[:, 6:11],
            poses=poses,
            modes=run.modes,
            animation=animation,
        )

    def summary(self) -> str:
        run = self.run
        path = " -> ".join(
            f"{r.mode}" + (f" ({r.guard}, {r.time:.4g} s)" if r.guard else "")
            for r in run.mode_history
        )
        if run.stopped_early:
            ended = (
                f"stopped at t = {run.t[-1]:.6g} s ({', '.join(e['event'] for e in run.events)})"
            )
        else:
            ended = f"reached t = {run.t[-1]:.6g} s"
        return (
            f"{self.command} {self.scenario.name} (hybrid): {path}; {ended}; energy "
            f"{run.energy[0]:.6g} -> {run.energy[-1]:.6g} J, {run.wall_time:.2f} s"
        )


def simulate(
    scenario, duration: float | None = None, *, progress: Progress = None
) -> KinematicSimulationResult | DynamicSimulationResult | HybridSimulationResult:
    """Simulates a scenario: kinematic ones integrate the prescribed omega_rel (Ch. 3), dynamic
    ones (with object_inertia) the rolling dynamics (Ch. 5.5-5.6), which stop at a named event
    (contact lost, friction exceeded, chart boundary), or, with `hybrid.enabled`, go on through
    sliding, flight and impacts (SpatialHybridPlant) and report the mode history.

    Args:
        scenario: a Scenario (rolling_drake.scenarios.LoadScenario).
        duration: overrides the scenario's duration [s].
        progress: receives progress lines on long runs.

    Returns:
        The result; `.write(dir)` writes result.json, scenario.yaml, trajectory.npz,
        trajectory.png and animation.html, `.summary()` is one line.
    """
    from rolling_drake.diagrams import SimulateDynamicScenario, SimulateKinematicScenario

    refuse_station(scenario, "simulate")
    duration = _check_duration(duration)
    if scenario.is_dynamic:
        requested = scenario.duration if duration is None else duration
        if scenario.hybrid is not None and scenario.hybrid.enabled:
            from rolling_drake.diagrams.hybrid_rolling import SimulateHybridScenario

            run = SimulateHybridScenario(scenario, duration=duration, progress=progress)
            return HybridSimulationResult(scenario, run, requested)
        run = SimulateDynamicScenario(scenario, duration=duration, progress=progress)
        return DynamicSimulationResult(scenario, run, requested)
    return KinematicSimulationResult(
        scenario, SimulateKinematicScenario(scenario, duration=duration, progress=progress)
    )
