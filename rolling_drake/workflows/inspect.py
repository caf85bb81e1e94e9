"""`kinematics` and `scenarios`: quick looks that write no files."""

from __future__ import annotations

import dataclasses as dc
import json

import numpy as np

from rolling_drake.workflows.output import floats, jsonable


@dc.dataclass
class KinematicsReport:
    """q' = K1(q) omega_rel and q'' (alpha_rel = 0, a_rel = a_roll) at a scenario's q_start."""

    scenario: object
    q: np.ndarray
    omega_rel: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray
    rolling_constraint_residual: np.ndarray
    status: str = "computed"
    success: bool = True

    def to_json_dict(self) -> dict:
        return {
            "scenario": self.scenario.name,
            "friction_model": self.scenario.pair.friction_model,
            "q": floats(self.q),
            "omega_rel": floats(self.omega_rel),
            "alpha_rel": [0.0, 0.0, 0.0],
            "qdot": floats(self.qdot),
            "qddot": floats(self.qddot),
            "rolling_constraint_residual": floats(self.rolling_constraint_residual),
        }

    def summary(self) -> str:
        """The report as strict JSON (what `rolling-drake kinematics` prints)."""
        return json.dumps(jsonable(self.to_json_dict()), indent=2, allow_nan=False)


def kinematics(scenario) -> KinematicsReport:
    """q' and q'' at the scenario's q_start for its omega_rel at t = 0 (a dynamic scenario:
    its initial omega_rel), with alpha_rel = 0 and the rolling constraint a_rel = a_roll."""
    pair = scenario.make_pair()
    q = np.asarray(scenario.q_start, dtype=float)
    if scenario.is_dynamic and not scenario.has_omega():
        w = list(scenario.initial_spec().omega_rel)
        omega = np.array(w + [0.0] * (3 - len(w)))
    else:
        omega = scenario.omega_rel3_at(0.0)
    qdot = pair.first_order(q, omega)
    qddot = pair.second_order(q, omega, np.zeros(3), a_rel=None)
    residual = pair.rolling_constraint_residual(q, qdot)
    return KinematicsReport(scenario, q, omega, qdot, qddot, np.asarray(residual, dtype=float))


@dc.dataclass
class ScenarioListing:
    """The built-in scenarios: name, kind (kinematic / dynamic), task and description."""

    rows: list[tuple[str, str, str, str]]
    status: str = "listed"
    success: bool = True

    def summary(self) -> str:
        width = max(len(r[0]) for r in self.rows) + 2
        lines = [f"{'name':<{width}}{'kind':<11}{'task':<7}description"]
        lines += [f"{n:<{width}}{k:<11}{t:<7}{d}" for n, k, t, d in self.rows]
        lines.append(
            "(kind: kinematic (omega_rel / q_goal), dynamic (object_inertia) or station (the "
            "planar arm station, run by `experiment`); task: `goal` when `plan` and `stabilize` "
            "have a goal to reach)"
        )
        return "\n".join(lines)


def list_scenarios() -> ScenarioListing:
    """The built-in scenarios, marked dynamic or kinematic and whether they carry a goal."""
    from rolling_drake.scenarios import BuiltinScenarioNames, LoadScenario

    rows = []
    for name in BuiltinScenarioNames():
        s = LoadScenario(name)
        has_goal = s.goal is not None if s.is_dynamic else s.q_goal is not None
        kind = "station" if s.is_station else "dynamic" if s.is_dynamic else "kinematic"
        rows.append((name, kind, "goal" if has_goal else "-", s.description or ""))
    return ScenarioListing(rows)
