"""PlanResult (what a plan returns); PlannerOptions (the scenario's `planner:` block) is
defined in rolling_drake.config and re-exported here.
"""

import dataclasses as dc
import json
import math
from pathlib import Path

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from rolling_drake.config.planner import (  # noqa: F401 (re-exported)
    COLLOCATIONS,
    GOAL_CONSTRAINTS,
    INITIAL_GUESSES,
    SOLVERS,
    PlannerOptions,
)
from rolling_drake.errors import RollingDrakeError

STATUSES = (
    "converged",
    "tolerance_not_met",
    "solver_failed",
    "solver_unavailable",
    "invalid_problem",
    "uncontrollable",
    "interrupted",
)


def json_number(x) -> float | None:
    """x as a float for JSON, None when not finite."""
    x = float(x)
    return x if math.isfinite(x) else None


def plan_summary_json(result) -> dict:
    """The fields every plan result shares, JSON-ready (kinematic and dynamic planners)."""
    return {
        "success": bool(result.success),
        "status": result.status,
        "message": result.message,
        "final_error": json_number(result.final_error),
        "cost": json_number(result.cost),
        "solve_time_s": json_number(result.solve_time_s),
        "iterations": [
            {k: (json_number(v) if isinstance(v, float) else v) for k, v in it.items()}
            for it in result.iterations
        ],
    }


class PlanFileError(RollingDrakeError, ValueError):
    """A saved plan directory cannot be read as a plan."""


@dc.dataclass
class TrajectoryArrays:
    """Knot times t (K,), contact coordinates q (K, 5) and controls omega (K, 2)."""

    t: np.ndarray
    q: np.ndarray
    omega: np.ndarray


@dc.dataclass
class PlanResult:
    """What the kinematic planner returns (also written as result.json + trajectory.npz).

    Attributes:
        success: the fine re-simulated goal error is within goal_tolerance.
        status: one of STATUSES.
        message: a human-readable explanation (includes the solver's own message).
        final_error: |q_fine(T) - q_goal| (Euclidean, wrapped angles) of the returned
            controls re-simulated with DOP853; inf when there is no trajectory.
        cost: the collocation cost of Eq 3.7 at the returned iteration (terminal term included).
        solve_time_s: total wall time of the plan [s].
        iterations: per iDC iteration {segments, solve_time_s, solver_status,
            collocation_final_error, fine_final_error}.
        path_length_hand, path_length_object: metric lengths of the contact paths on each
            surface (of the re-simulated trajectory) [m].
        t, q, omega: the returned collocation trajectory at its knots.
        q_fine: the re-simulated q at the knot times.
        q_trajectory, omega_trajectory: PiecewisePolynomial (cubic Hermite q, first-order-hold
            omega), or None.
        initial_guess, first_iteration: the iDC's initial trajectory and its first solution (for
            Fig 3.8-style plots).
        chart: "original", or a description of the second chart the plan was made in.
        q_start, q_goal, duration: the problem.
    """

    success: bool = False
    status: str = "invalid_problem"
    message: str = ""
    final_error: float = math.inf
    cost: float = math.nan
    solve_time_s: float = 0.0
    iterations: list[dict] = dc.field(default_factory=list)
    path_length_hand: float = math.nan
    path_length_object: float = math.nan
    t: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    q: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 5)))
    omega: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 2)))
    q_fine: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 5)))
    q_trajectory: PiecewisePolynomial | None = None
    omega_trajectory: PiecewisePolynomial | None = None
    initial_guess: TrajectoryArrays | None = None
    first_iteration: TrajectoryArrays | None = None
    chart: str = "original"
    attempts: list[str] = dc.field(default_factory=list)
    q_start: list[float] = dc.field(default_factory=list)
    q_goal: list[float] = dc.field(default_factory=list)
    duration: float = math.nan

    def to_json_dict(self) -> dict:
        """The scalar results and iteration log as JSON-ready values (no arrays)."""
        num = json_number
        return {
            **plan_summary_json(self),
            "path_length_hand": num(self.path_length_hand),
            "path_length_object": num(self.path_length_object),
            "chart": self.chart,
            "attempts": list(self.attempts),
            "q_start": [num(x) for x in self.q_start],
            "q_goal": [num(x) for x in self.q_goal],
            "duration": num(self.duration),
            "knots": int(len(self.t)),
        }

    def save(self, output_dir) -> tuple[Path, Path]:
        """Writes output_dir/result.json and output_dir/trajectory.npz (t, q, omega, q_fine, and
        the initial guess and first iteration as guess_* / first_*). Returns the two paths."""
        out = Path(output_dir)
        out.mkdir(parents=True, exist_ok=True)
        json_path, npz_path = out / "result.json", out / "trajectory.npz"
        self.save_trajectory(npz_path)
        json_path.write_text(json.dumps(self.to_json_dict(), indent=2, allow_nan=False) + "\n")
        return json_path, npz_path

    def save_trajectory(self, path) -> Path:
        """Writes the arrays (t, q, omega, q_fine, guess_*, first_*) as one .npz file."""
        arrays = {"t": self.t, "q": self.q, "omega": self.omega, "q_fine": self.q_fine}
        for prefix, stage in (("guess", self.initial_guess), ("first", self.first_iteration)):
            if stage is not None:
                arrays |= {f"{prefix}_t": stage.t, f"{prefix}_q": stage.q}
                arrays[f"{prefix}_omega"] = stage.omega
        np.savez(path, **{k: np.asarray(v, dtype=float) for k, v in arrays.items()})
        return Path(path)

    @classmethod
    def load(cls, plan_dir) -> "PlanResult":
        """Reads a plan written by `save` (or by `rolling-drake plan`): trajectory.npz and, if
        present, result.json. omega_trajectory is the first-order hold through the knots.

        Raises:
            PlanFileError: the directory holds no kinematic plan, or an unusable one.
        """
        path = Path(plan_dir) / "trajectory.npz"
        if not path.is_file():
            raise PlanFileError(f"{path}: no such file (a `rolling-drake plan` directory)")
        try:
            with np.load(path) as data:
                arrays = {k: np.asarray(data[k], dtype=float) for k in data.files}
        except (OSError, ValueError, EOFError) as e:
            raise PlanFileError(f"{path}: not a readable .npz file: {e}") from e
        missing = [k for k in ("t", "q", "omega") if k not in arrays]
        if missing:
            raise PlanFileError(f"{path}: not a kinematic plan (no {', '.join(missing)})")
        t, q, omega = arrays["t"], arrays["q"], arrays["omega"]
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
            raise PlanFileError(f"{path}: t must hold >= 2 increasing times (no trajectory)")
        if q.shape != (t.size, 5) or omega.ndim != 2 or omega.shape[0] != t.size:
            raise PlanFileError(
                f"{path}: q must be ({t.size}, 5) and omega ({t.size}, m), got {q.shape} and "
                f"{omega.shape}"
            )
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(omega))):
            raise PlanFileError(f"{path}: q or omega is not finite")
        saved = {}
        json_path = Path(plan_dir) / "result.json"
        if json_path.is_file():
            try:
                saved = json.loads(json_path.read_text())
            except (ValueError, UnicodeDecodeError) as e:
                raise PlanFileError(f"{json_path}: not valid JSON: {e}") from e
            if not isinstance(saved, dict):
                raise PlanFileError(f"{json_path}: not a plan's result.json")

        def number(key, default):
            value = saved.get(key)
            return float(value) if isinstance(value, int | float) else default

        def stage(prefix):
            keys = [f"{prefix}_{k}" for k in ("t", "q", "omega")]
            if all(k in arrays for k in keys):
                return TrajectoryArrays(*(arrays[k] for k in keys))
            return None

        return cls(
            success=bool(saved.get("success", False)),
            status=str(saved.get("status", "unknown")),
            message=str(saved.get("message", "")),
            final_error=number("final_error", math.inf),
            cost=number("cost", math.nan),
            solve_time_s=number("solve_time_s", 0.0),
            iterations=list(saved.get("iterations", [])),
            path_length_hand=number("path_length_hand", math.nan),
            path_length_object=number("path_length_object", math.nan),
            t=t - t[0],
            q=q,
            omega=omega,
            q_fine=arrays.get("q_fine", np.zeros((0, 5))),
            omega_trajectory=PiecewisePolynomial.FirstOrderHold(t - t[0], omega.T),
            initial_guess=stage("guess"),
            first_iteration=stage("first"),
            chart=str(saved.get("chart", "original")),
            attempts=list(saved.get("attempts", [])),
            q_start=[float(x) for x in (saved.get("q_start") or q[0])],
            q_goal=[float(x) for x in (saved.get("q_goal") or [])],
            duration=number("duration", float(t[-1] - t[0])),
        )
