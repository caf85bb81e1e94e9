"""PlannerOptions: the kinematic planner's settings (the scenario's `planner:` block).

This module must not use `from __future__ import annotations`: the scenario loader's
`yaml_load_typed` reads the dataclass field types, which would then be strings.
"""

import dataclasses as dc

import numpy as np

from rolling_drake.config.checks import (
    check_choice,
    check_flag,
    check_integer,
    check_number,
    check_solver_options,
)
from rolling_drake.errors import OptionsError

INITIAL_GUESSES = ("tsc_hand", "tsc_object", "linear", "stationary")
COLLOCATIONS = ("trapezoidal", "hermite_simpson", "direct_collocation")
SOLVERS = ("ipopt", "snopt")
GOAL_CONSTRAINTS = ("hard", "soft")


@dc.dataclass
class PlannerOptions:
    """Kinematic motion planner settings; the defaults are the thesis's Table 3.1.

    Attributes:
        initial_guess: tsc_hand (two-state control on the hand's coordinates, Eq 3.4, the
            thesis's default) | tsc_object | linear (q = q_des, Omega = 0) | stationary.
        collocation: trapezoidal (Eq 3.6, written on MathematicalProgram) | hermite_simpson
            (the scheme of Drake's DirectCollocation, in the same vectorized constraints) |
            direct_collocation (Drake's DirectCollocation on the KinematicRollingPlant: the
            same optimum as hermite_simpson, ~20x slower; see planning/collocation.py).
        segments: N of the first iDC iteration; doubled at every iteration.
        max_iterations: iDC iterations at most.
        goal_tolerance: eta, on the fine re-simulated Euclidean goal error (wrapped angles).
        control_limit: |w_x|, |w_y| <= control_limit [rad/s].
        P1, Q, R: diagonals of the terminal, tracking and control weights of Eq 3.5.
        solver: ipopt | snopt.
        goal_constraint: hard (q(T) = q_goal, Eq 3.7) | soft (only through P1).
        solver_options: passed to the solver unchanged (e.g. {max_iter: 3000, tol: 1e-8}), over
            the planner's IPOPT settings (collocation.KINEMATIC_IPOPT_DEFAULTS: tol 1e-5,
            constr_viol_tol 1e-8, bound_push/bound_frac 1e-6; and SPRAL's ordering, scaling and
            nemin, IPOPT_SPRAL_DEFAULTS); give
            {tol: 1e-8, constr_viol_tol: 1e-4} for IPOPT's own termination test.
        chart_margin: bounded chart coordinates are kept this far inside their open range
            (a sphere's or ellipsoid's colatitude u stays in [margin, pi - margin]) [rad or m].
        second_chart: plan tasks whose start or goal lies within `pole_distance` of a sphere's
            pole in a second chart of the same sphere (the chart turned so that its poles lie
            away from the motion) and map the result back.
        pole_approach: plan tasks whose start or goal contact lies near a pole of a chart that
            has no second chart (an ellipsoid of revolution) with meridian legs at those ends
            (beyond the thesis, see planning/pole_approach.py): at once within
            pole_approach.POLE_APPROACH_DIRECT of the pole, as a retry within `pole_distance`.
        pole_distance: see second_chart and pole_approach [rad].
        fine_rtol: relative tolerance of the DOP853 re-simulation (absolute: fine_rtol / 100).
        retry: when the iDC does not meet the tolerance, plan again with these settings in turn
            (`collocation/initial_guess` pairs, e.g. "hermite_simpson/tsc_hand") and keep the
            first that converges (else the best); empty: no retries.
        controllability_weight: c >= 0 of an added objective term c tr(W^-1), W the Gramian of
            the plan's linearization at the knots (beyond the thesis: 3.7.3 suggests steering
            plans away from weakly controllable ones; see planning/controllability_cost.py);
            0 (the default) leaves Eq 3.5 unchanged.
        shooting_correction: after each iDC solve whose fine goal error exceeds eta, correct
            its knot controls by Gauss-Newton steps on the fine re-simulated goal error (beyond
            the thesis, see planning/shooting_correction.py; from the second iteration on,
            within 10 eta; the goal is its constraint in either goal_constraint mode; not with
            a controllability_weight, which its cost model lacks); a correction that meets eta
            ends the iDC, and the plan's cost is Eq 3.7 at the corrected knots. False: the
            thesis's iDC, which doubles N until the collocation solution itself meets eta.
    """

    initial_guess: str = "tsc_hand"
    collocation: str = "trapezoidal"
    segments: int = 25
    max_iterations: int = 4
    goal_tolerance: float = 0.01
    control_limit: float = 30.0
    P1: list[float] = dc.field(default_factory=lambda: [100.0] * 5)
    Q: list[float] = dc.field(default_factory=lambda: [1.0] * 5)
    R: list[float] = dc.field(default_factory=lambda: [0.1, 0.1])
    solver: str = "ipopt"
    goal_constraint: str = "hard"
    solver_options: dict[str, float | int | str] = dc.field(default_factory=dict)
    chart_margin: float = 0.2
    second_chart: bool = True
    pole_approach: bool = True
    pole_distance: float = 0.3
    fine_rtol: float = 1e-10
    retry: list[str] = dc.field(
        default_factory=lambda: ["hermite_simpson/tsc_hand", "trapezoidal/tsc_object"]
    )
    controllability_weight: float = 0.0
    shooting_correction: bool = True

    def validate(self, path: str = "planner") -> None:
        """Checks every field; the one validation the loader and the planner both run.

        Args:
            path: the options' field path in messages (the scenario's block).

        Raises:
            OptionsError: the first bad field, named (e.g. "planner.segments: ...").
        """
        for name, allowed in (
            ("initial_guess", INITIAL_GUESSES),
            ("collocation", COLLOCATIONS),
            ("solver", SOLVERS),
            ("goal_constraint", GOAL_CONSTRAINTS),
        ):
            check_choice(f"{path}.{name}", getattr(self, name), allowed)
        for name in ("segments", "max_iterations"):
            check_integer(f"{path}.{name}", getattr(self, name), 1)
        for name, positive in (
            ("goal_tolerance", True),
            ("control_limit", True),
            ("chart_margin", False),
            ("pole_distance", False),
            ("fine_rtol", True),
            ("controllability_weight", False),
        ):
            check_number(f"{path}.{name}", getattr(self, name), positive=positive)
        for name in ("second_chart", "pole_approach", "shooting_correction"):
            check_flag(f"{path}.{name}", getattr(self, name))
        for name, n in (("P1", 5), ("Q", 5), ("R", 2)):
            try:
                value = np.asarray(getattr(self, name), dtype=float)
            except (TypeError, ValueError):
                value = np.full(0, np.nan)
            if value.shape != (n,) or not np.all(np.isfinite(value)) or np.any(value < 0):
                raise OptionsError(f"{path}.{name}", f"needs {n} non-negative finite weights")
        if np.any(np.asarray(self.R, dtype=float) <= 0):
            raise OptionsError(f"{path}.R", "control weights must be positive")
        check_solver_options(f"{path}.solver_options", self.solver_options)
        for entry in self.retry:
            scheme, _, guess = str(entry).partition("/")
            if scheme not in COLLOCATIONS or guess not in INITIAL_GUESSES:
                raise OptionsError(
                    f"{path}.retry",
                    f"{entry!r} is not 'collocation/initial_guess' with collocation in "
                    f"{COLLOCATIONS} and initial_guess in {INITIAL_GUESSES}",
                )
