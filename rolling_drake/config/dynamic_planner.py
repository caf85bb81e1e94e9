"""DynamicPlannerOptions: the dynamic planner's settings (the scenario's `dynamic_planner:`
block, thesis Ch. 5.7).

This module must not use `from __future__ import annotations`: DynamicPlannerOptions is part of
the scenario schema read by yaml_load_typed.
"""

import dataclasses as dc

import numpy as np

from rolling_drake.config.checks import (
    check_choice,
    check_flag,
    check_integer,
    check_number,
    check_solver_options,
    check_values,
)
from rolling_drake.errors import OptionsError

GOAL_TYPES = ("stationary", "rolling", "free_flight")
MODEL_VIEWS = ("full", "ball_on_plate", "planar")
CONTROL_SETS = {"full": (0, 1, 2, 3, 4, 5), "rotational": (0, 1, 2), "linear": (3, 4, 5),
                "subset": None}  # fmt: skip
DYNAMIC_GUESSES = ("stationary", "linear")
DYNAMIC_COLLOCATIONS = ("trapezoidal", "hermite_simpson")
DYNAMIC_SOLVERS = ("ipopt", "snopt")
NUM_HAND_INPUTS = 6  # the hand's body acceleration (alpha, a)


@dc.dataclass
class DynamicPlannerOptions:
    """Dynamic iDC settings (the scenario's `dynamic_planner:` block); defaults are Table 5.2's
    where it gives them.

    Attributes:
        model: full (22 states) | ball_on_plate (BallOnPlateView, 16 states, controls
            (alpha_hx, alpha_hy)) | planar (PlanarView, 10 states, (alpha_y, a_x, a_z)).
        collocation: trapezoidal (Eq 5.48, the thesis's) | hermite_simpson (compressed:
            cubic states, first-order-hold controls, midpoint defects).
        controls: for model full: full (6) | rotational (alpha) | linear (a) | subset
            (control_indices).
        control_indices: the hand-acceleration indices 0..5 for controls: subset.
        segments: N of the first iDC iteration; doubled at every iteration.
        max_iterations: iDC iterations at most.
        goal_tolerance: eta, on the fine re-simulated Euclidean state error (wrapped angles).
        control_limit: |u_i| <= limit, one value for all controls or one per control.
        P1, Q, R: diagonals of the terminal, tracking and control weights of Eq 5.47 (one per
            state / control); empty means 1000 I, 10 I and 0.001 I.
        goal_constraint: soft (the goal only through P1, as the thesis's 5.7.1) | hard
            (x(t_f) = x_goal, App. C's option).
        goal_type: stationary (the goal state as given) | rolling (the same) | free_flight
            (additionally f_z = 0 at t_f: the object is released at the end).
        initial_guess: stationary (Table 5.2) | linear (straight line in the state, zero input).
        friction_constraints: enforce the contact-wrench limits (Eq 5.10).
        friction_free_iterations: iterations without them first (App. C's aid).
        zero_Q_after_first: set Q = 0 after the first iteration (as in 5.7.1).
        chart_margin: bounded chart coordinates stay this far inside their range.
        solver: snopt (default: its SQP converges in a few hundred major iterations here,
            where IPOPT with a limited-memory Hessian takes thousands) | ipopt.
            solver_options: passed to the solver unchanged.
        fine_rtol: relative tolerance of the DOP853 re-simulation.
    """

    model: str = "full"
    collocation: str = "trapezoidal"
    controls: str = "full"
    control_indices: list[int] | None = None
    segments: int = 50
    max_iterations: int = 4
    goal_tolerance: float = 0.1
    control_limit: list[float] = dc.field(default_factory=lambda: [50.0])
    P1: list[float] = dc.field(default_factory=list)
    Q: list[float] = dc.field(default_factory=list)
    R: list[float] = dc.field(default_factory=list)
    goal_constraint: str = "soft"
    goal_type: str = "stationary"
    initial_guess: str = "stationary"
    friction_constraints: bool = True
    friction_free_iterations: int = 0
    zero_Q_after_first: bool = True
    chart_margin: float = 0.05
    solver: str = "snopt"
    solver_options: dict[str, float | int | str] = dc.field(default_factory=dict)
    fine_rtol: float = 1e-9

    def num_controls(self) -> int | None:
        """The number of hand-acceleration inputs of model full (None for the other models,
        whose views fix their inputs)."""
        if self.model != "full":
            return None
        if self.controls == "subset":
            return len(self.control_indices or ())
        return len(CONTROL_SETS.get(self.controls) or ())

    def validate(self, n: int | None = None, m: int | None = None, path="dynamic_planner"):
        """Checks every field, and the weights' lengths against n states and m controls when
        given; the one validation the loader and the planner both run.

        Raises:
            OptionsError: the first bad field, named (e.g. "dynamic_planner.segments: ...").
        """
        for name, allowed in (
            ("model", MODEL_VIEWS),
            ("collocation", DYNAMIC_COLLOCATIONS),
            ("controls", CONTROL_SETS),
            ("goal_constraint", ("hard", "soft")),
            ("goal_type", GOAL_TYPES),
            ("initial_guess", DYNAMIC_GUESSES),
            ("solver", DYNAMIC_SOLVERS),
        ):
            check_choice(f"{path}.{name}", getattr(self, name), allowed)
        if self.controls == "subset":
            indices = self.control_indices
            ok = isinstance(indices, list | tuple) and len(indices) > 0
            ok = ok and all(
                isinstance(i, int) and not isinstance(i, bool) and 0 <= i < NUM_HAND_INPUTS
                for i in indices
            )
            if not ok or len(set(indices)) != len(indices):
                raise OptionsError(
                    f"{path}.control_indices",
                    f"controls: subset needs distinct indices in 0..{NUM_HAND_INPUTS - 1}, "
                    f"got {indices!r}",
                )
        for name in ("segments", "max_iterations"):
            check_integer(f"{path}.{name}", getattr(self, name), 1)
        check_integer(f"{path}.friction_free_iterations", self.friction_free_iterations, 0)
        check_number(f"{path}.goal_tolerance", self.goal_tolerance, positive=True)
        check_number(f"{path}.chart_margin", self.chart_margin, positive=False)
        check_number(f"{path}.fine_rtol", self.fine_rtol, positive=True)
        for name in ("friction_constraints", "zero_Q_after_first"):
            check_flag(f"{path}.{name}", getattr(self, name))
        check_solver_options(f"{path}.solver_options", self.solver_options)
        for name, size, what in (("P1", n, "state"), ("Q", n, "state"), ("R", m, "control")):
            value = getattr(self, name)
            if value:  # empty: the default weights
                sizes = None if size is None else (size,)
                needs = f"one weight per {what} ({size})"
                check_values(f"{path}.{name}", value, sizes, needs, positive=name == "R")
        check_values(
            f"{path}.control_limit",
            self.control_limit,
            None if m is None else (1, m),
            f"1 value or one per control ({m})",
            positive=True,
        )

    def weights(self, n: int, m: int):
        P1 = np.asarray(self.P1 or [1000.0] * n, dtype=float)
        Q = np.asarray(self.Q or [10.0] * n, dtype=float)
        R = np.asarray(self.R or [1e-3] * m, dtype=float)
        limit = np.broadcast_to(np.asarray(self.control_limit, dtype=float), (m,)).copy()
        return P1, Q, R, limit
