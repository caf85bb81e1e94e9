"""Dynamic rolling trajectory optimization (thesis Ch. 5.7, App. 5.13): iterative direct
collocation on the dynamic rolling model with contact-wrench constraints.

Each iDC iteration solves a trapezoidal collocation problem (Eq 5.48/5.49) with the cost of
Eq 5.47 on a MathematicalProgram: the defects and the friction constraints (f_z >= 0,
f_x^2 + f_y^2 <= mu_s^2 f_z^2, tau_z^2 <= mu_spin^2 f_z^2 for pure rolling) are vectorized
evaluators over blocks of knots whose values and exact Jacobians come from the compiled model in
one call per block (BatchDynamics), with declared sparsity; costs are Drake quadratic costs. The
solved piecewise-linear controls are then re-simulated with DOP853 at tight tolerances; the
segments double until the fine final error meets the tolerance. App. C's aids are options: no
friction constraints in the first iteration(s), zero Q after the first iteration.

DynamicPlannerOptions (the scenario's `dynamic_planner:` block) is defined in
rolling_drake.config and re-exported here.
"""

import dataclasses as dc
import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydrake.solvers import MathematicalProgram
from pydrake.trajectories import PiecewisePolynomial
from scipy.integrate import solve_ivp

from rolling_drake.compiled.batch import BatchDynamics
from rolling_drake.config.dynamic_planner import (  # noqa: F401 (re-exported)
    CONTROL_SETS,
    DYNAMIC_GUESSES,
    GOAL_TYPES,
    MODEL_VIEWS,
    DynamicPlannerOptions,
)
from rolling_drake.errors import OptionsError, RollingDrakeError
from rolling_drake.geometry.surface import wrap_angle
from rolling_drake.planning.collocation import (
    make_solver,
    rejected_solver_options,
    solve_interruptibly,
    solver_options,
)
from rolling_drake.planning.options import json_number, plan_summary_json
from rolling_drake.planning.trapezoid import knot_constraints, trapezoidal_defects

DYNAMIC_STATUSES = (
    "converged",
    "tolerance_not_met",
    "infeasible",
    "solver_failed",
    "solver_unavailable",
    "invalid_problem",
    "interrupted",
)
# Knots per vectorized evaluator: amortizes Python overhead, keeps Drake's dense AutoDiff seed
# (O(variables^2) per block) small.
BLOCK_KNOTS = 26
# Names of periodic angle states, whose errors are wrapped to (-pi, pi].
_ANGLE_STATES = ("theta_sh", "beta_sh", "gamma_sh", "psi")


@dc.dataclass
class DynamicPlanResult:
    """What plan_dynamic returns (also written as result.json + trajectory.npz).

    Attributes:
        success, status (DYNAMIC_STATUSES), message: as the kinematic PlanResult; `infeasible`
            names the violated constraint family in `violated_constraint`.
        final_error: |s_fine(t_f) - s_goal| (Euclidean, wrapped angles) of the returned controls
            re-simulated with DOP853.
        cost: the collocation cost of Eq 5.47 at the returned iteration.
        solve_time_s: total planning wall time [s]; iterations: per-iteration records.
        path_length_hand, path_length_object: contact path lengths on each surface [m];
            bounding_box_hand: area of the contact path's axis-aligned bounding box in the hand's
            chart coordinates [m^2 for a plane].
        min_normal_force: min f_z [N] and max_friction_ratio: max |f_t| / (mu_s f_z) along the
            fine trajectory.
        t, s, u: the collocation knots; s_fine: re-simulated states at the knots.
        state_names, input_names: the columns of s and u.
    """

    success: bool = False
    status: str = "invalid_problem"
    message: str = ""
    violated_constraint: str = ""
    final_error: float = math.inf
    cost: float = math.nan
    solve_time_s: float = 0.0
    iterations: list[dict] = dc.field(default_factory=list)
    path_length_hand: float = math.nan
    path_length_object: float = math.nan
    bounding_box_hand: float = math.nan
    min_normal_force: float = math.nan
    max_friction_ratio: float = math.nan
    t: np.ndarray = dc.field(default_factory=lambda: np.zeros(0))
    s: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 0)))
    u: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 0)))
    s_fine: np.ndarray = dc.field(default_factory=lambda: np.zeros((0, 0)))
    s_trajectory: PiecewisePolynomial | None = None
    u_trajectory: PiecewisePolynomial | None = None
    state_names: tuple = ()
    input_names: tuple = ()
    s_start: list[float] = dc.field(default_factory=list)
    s_goal: list[float] = dc.field(default_factory=list)
    duration: float = math.nan

    def to_json_dict(self) -> dict:
        num = json_number
        return {
            **plan_summary_json(self),
            "violated_constraint": self.violated_constraint,
            "path_length_hand": num(self.path_length_hand),
            "path_length_object": num(self.path_length_object),
            "bounding_box_hand": num(self.bounding_box_hand),
            "min_normal_force": num(self.min_normal_force),
            "max_friction_ratio": num(self.max_friction_ratio),
            "state_names": list(self.state_names),
            "input_names": list(self.input_names),
            "s_start": [num(x) for x in self.s_start],
            "s_goal": [num(x) for x in self.s_goal],
            "duration": num(self.duration),
            "knots": int(len(self.t)),
        }

    def save(self, output_dir) -> tuple[Path, Path]:
        """Writes output_dir/result.json and trajectory.npz (t, s, u, s_fine, state_names,
        input_names). Returns the two paths."""
        out = Path(output_dir)
        out.mkdir(parents=True, exist_ok=True)
        json_path, npz_path = out / "result.json", out / "trajectory.npz"
        self.save_trajectory(npz_path)
        json_path.write_text(json.dumps(self.to_json_dict(), indent=2, allow_nan=False) + "\n")
        return json_path, npz_path

    def save_trajectory(self, path) -> Path:
        """Writes t, s, u, s_fine, state_names and input_names as one .npz file."""
        np.savez(
            path,
            t=np.asarray(self.t, float),
            s=np.asarray(self.s, float),
            u=np.asarray(self.u, float),
            s_fine=np.asarray(self.s_fine, float),
            state_names=np.array(self.state_names),
            input_names=np.array(self.input_names),
        )
        return Path(path)


class _Problem:
    """The fixed data of one planning task (model view, boundary states, bounds, weights)."""

    def __init__(self, model, x_start, x_goal, duration, options: DynamicPlannerOptions):
        # A model outside RollingDynamics (e.g. the native planar model's planning adapter)
        # brings its own batch evaluator with BatchDynamics's interface.
        make_batch = getattr(model, "batch_dynamics", None)
        self.batch = make_batch() if make_batch is not None else BatchDynamics(model)
        self.model = model
        self.n, self.m = self.batch.num_states, self.batch.num_inputs
        self.names = tuple(getattr(model, "state_names", ()))
        self.input_names = tuple(getattr(model, "input_names", ()))
        self.x_start = np.asarray(x_start, dtype=float)
        goal = np.asarray(x_goal, dtype=float)
        if self.x_start.shape != (self.n,) or goal.shape != (self.n,):
            raise ValueError(
                f"start and goal need {self.n} states, got {self.x_start.shape}, {goal.shape}"
            )
        self.angles = np.array([name in _ANGLE_STATES for name in self.names])
        self._mark_periodic_contact_coordinates()
        # The goal's representative nearest the start, so straight lines do not wind around.
        self.x_goal = self.x_start + self.error(goal, self.x_start)
        self.duration = float(duration)
        self.options = options
        self.P1, self.Q, self.R, self.limit = options.weights(self.n, self.m)
        full = self.batch.full_model
        self.mu_s, self.mu_spin = full.mu_s, full.mu_spin
        self.pure_rolling = full.friction_model == "pure_rolling"
        self.lower, self.upper = self._chart_bounds(options.chart_margin)

    def _mark_periodic_contact_coordinates(self):
        pair = self.batch.full_model.pair
        periodic = dict(zip(("u_o", "v_o", "u_h", "v_h"), pair.periodic[:4], strict=True), psi=True)
        for i, name in enumerate(self.names):
            if periodic.get(name, False):
                self.angles[i] = True

    def error(self, x, x_ref):
        d = np.asarray(x, dtype=float) - np.asarray(x_ref, dtype=float)
        d[..., self.angles] = wrap_angle(d[..., self.angles])
        return d

    def _chart_bounds(self, margin):
        pair = self.batch.full_model.pair
        lower, upper = np.full(self.n, -np.inf), np.full(self.n, np.inf)
        surfaces = {"u_o": (pair.object, 0), "v_o": (pair.object, 1), "u_h": (pair.hand, 0),
                    "v_h": (pair.hand, 1)}  # fmt: skip
        for i, name in enumerate(self.names):
            if name not in surfaces:
                continue
            surface, which = surfaces[name]
            periodic = (surface.u_periodic, surface.v_periodic)[which]
            lo, hi = (surface.u_range, surface.v_range)[which]
            if not periodic:
                lower[i], upper[i] = lo + margin, hi - margin
        # Rotations stay away from the roll-pitch-yaw singularity beta = +-pi/2.
        if "beta_sh" in self.names:
            i = self.names.index("beta_sh")
            lower[i], upper[i] = -1.4, 1.4
        return lower, upper

    # ---- evaluators for the constraints ----------------------------------------------------
    def dynamics(self, X, U, jacobians):
        out = self.batch.evaluate(X, U, jacobians)
        return (out[0], out[2]) if jacobians else out[0]

    def friction(self, X, U, jacobians):
        """g >= 0: (f_z, mu_s^2 f_z^2 - f_x^2 - f_y^2 [, mu_spin^2 f_z^2 - tau_z^2])."""
        out = self.batch.evaluate(X, U, jacobians)
        W = out[1]
        fz, fx, fy, tz = W[:, 5], W[:, 3], W[:, 4], W[:, 2]
        cols = [fz, self.mu_s**2 * fz**2 - fx**2 - fy**2]
        if self.pure_rolling:
            cols.append(self.mu_spin**2 * fz**2 - tz**2)
        g = np.column_stack(cols)
        if not jacobians:
            return g
        JW = out[3]
        dg = [JW[:, 5], 2 * self.mu_s**2 * fz[:, None] * JW[:, 5]
              - 2 * fx[:, None] * JW[:, 3] - 2 * fy[:, None] * JW[:, 4]]  # fmt: skip
        if self.pure_rolling:
            dg.append(2 * self.mu_spin**2 * fz[:, None] * JW[:, 5] - 2 * tz[:, None] * JW[:, 2])
        return g, np.stack(dg, axis=1)

    def normal_force(self, X, U, jacobians):
        out = self.batch.evaluate(X, U, jacobians)
        g = out[1][:, 5:6]
        return (g, out[3][:, 5:6]) if jacobians else g


def _guess(problem: _Problem, t: np.ndarray, kind: str):
    n_knots = len(t)
    if kind == "linear":
        s = t[:, None] / problem.duration
        X = problem.x_start + s * (problem.x_goal - problem.x_start)
    else:
        X = np.tile(problem.x_start, (n_knots, 1))
    return X, np.zeros((n_knots, problem.m))


def _solve(problem: _Problem, N: int, X0, U0, Q, with_friction, solver, opts, report, t0):
    p = problem
    n, m = p.n, p.m
    h = p.duration / N
    prog = MathematicalProgram()
    X = prog.NewContinuousVariables(N + 1, n, "x")
    U = prog.NewContinuousVariables(N + 1, m, "u")
    lower, upper = np.tile(p.lower, (N + 1, 1)), np.tile(p.upper, (N + 1, 1))
    # Interior chart bounds widen to include the guess (a start or goal inside the margin band);
    # the boundary equalities stay exact.
    lower, upper = np.minimum(lower, X0), np.maximum(upper, X0)
    lower[0] = upper[0] = p.x_start
    if p.options.goal_constraint == "hard":
        lower[N] = upper[N] = p.x_goal
    prog.AddBoundingBoxConstraint(lower.ravel(), upper.ravel(), X.ravel())
    prog.AddBoundingBoxConstraint(np.tile(-p.limit, N + 1), np.tile(p.limit, N + 1), U.ravel())
    families = []
    for a in range(0, N, BLOCK_KNOTS - 1):
        b = min(a + BLOCK_KNOTS - 1, N)
        fn, pattern = trapezoidal_defects(
            p.dynamics, n, m, b - a + 1, h, p.options.collocation == "hermite_simpson"
        )
        zeros = np.zeros(n * (b - a))
        variables = np.concatenate([X[a : b + 1].ravel(), U[a : b + 1].ravel()])
        binding = prog.AddConstraint(fn, zeros, zeros, variables, description=f"dynamics_{a}")
        binding.evaluator().SetGradientSparsityPattern(pattern)
        families.append(("dynamics", binding))
    if with_friction:
        n_g = 3 if p.pure_rolling else 2
        for a in range(0, N + 1, BLOCK_KNOTS):
            b = min(a + BLOCK_KNOTS, N + 1)
            fn, pattern = knot_constraints(p.friction, n, m, b - a, n_g)
            lb, ub = np.zeros(n_g * (b - a)), np.full(n_g * (b - a), np.inf)
            variables = np.concatenate([X[a:b].ravel(), U[a:b].ravel()])
            binding = prog.AddConstraint(fn, lb, ub, variables, description=f"friction_{a}")
            binding.evaluator().SetGradientSparsityPattern(pattern)
            families.append(("friction", binding))
    if p.options.goal_type == "free_flight":
        fn, pattern = knot_constraints(p.normal_force, n, m, 1, 1)
        binding = prog.AddConstraint(fn, [0.0], [0.0], np.concatenate([X[N], U[N]]),
                                     description="release")  # fmt: skip
        binding.evaluator().SetGradientSparsityPattern(pattern)
        families.append(("release (f_z = 0 at t_f)", binding))
    # Eq 5.47: sum_k (l(x_k, u_k) dt) + 1/2 (x_N - x_goal)^T P1 (x_N - x_goal).
    t = np.linspace(0.0, p.duration, N + 1)
    x_des = p.x_start + (t[:, None] / p.duration) * (p.x_goal - p.x_start)
    Qd, Rd = np.diag(0.5 * h * Q), np.diag(0.5 * h * p.R)
    for k in range(N + 1):
        if np.any(Q):
            prog.AddQuadraticErrorCost(Qd, x_des[k], X[k])
        prog.AddQuadraticErrorCost(Rd, np.zeros(m), U[k])
    prog.AddQuadraticErrorCost(np.diag(0.5 * p.P1), p.x_goal, X[N])
    prog.SetInitialGuess(X, X0)
    prog.SetInitialGuess(U, U0)
    last, count = [time.perf_counter()], [0]

    def progress(values):  # counts the solver's evaluations; reports every 2 s
        count[0] += 1
        now = time.perf_counter()
        if report is not None and now - last[0] >= 2.0:
            last[0] = now
            report({"event": "solving", "segments": N, "evaluations": count[0],
                    "elapsed_s": now - t0})  # fmt: skip

    prog.AddVisualizationCallback(progress, np.concatenate([X.ravel(), U.ravel()]))
    start = time.perf_counter()
    result = solve_interruptibly(solver, prog, opts)
    details = result.get_solver_details()
    status = str(result.get_solution_result()).replace("SolutionResult.", "")
    if hasattr(details, "ConvertStatusToString"):
        status = f"{status} ({details.ConvertStatusToString()})"
    # (N + 1, n) and (N + 1, m) even for one input (GetSolution drops a unit dimension).
    Xs = np.reshape(result.GetSolution(X), (N + 1, n))
    Us = np.reshape(result.GetSolution(U), (N + 1, m))
    violations = {}
    for family, binding in families:
        vals = result.EvalBinding(binding)
        lb, ub = binding.evaluator().lower_bound(), binding.evaluator().upper_bound()
        worst = float(np.max(np.maximum(lb - vals, vals - ub), initial=0.0))
        violations[family] = max(violations.get(family, 0.0), worst)
    return dict(
        t=t, X=Xs, U=Us, success=result.is_success(), status=status,
        cost=float(result.get_optimal_cost()), solve_time_s=time.perf_counter() - start,
        violations=violations, evaluations=count[0],
    )  # fmt: skip


def _resimulate(problem: _Problem, t, X0, U, rtol):
    """The fine trajectory of the first-order-hold controls (DOP853 per segment)."""
    x = np.array(X0, dtype=float)
    out, dense, dense_t = [x.copy()], [], []
    for k in range(len(t) - 1):
        t0, t1, u0, u1 = t[k], t[k + 1], U[k], U[k + 1]

        def rhs(tt, xx, t0=t0, t1=t1, u0=u0, u1=u1):
            s = (tt - t0) / (t1 - t0)
            return problem.batch.evaluate(xx[None, :], ((1 - s) * u0 + s * u1)[None, :])[0][0]

        sol = solve_ivp(rhs, (t0, t1), x, method="DOP853", rtol=rtol, atol=rtol * 1e-2,
                        t_eval=np.linspace(t0, t1, 5))  # fmt: skip
        if sol.status != 0:
            raise RollingDrakeError(f"re-simulation failed on segment {k}: {sol.message}")
        x = sol.y[:, -1].copy()
        out.append(x.copy())
        dense.append(sol.y.T)
        dense_t.append(sol.t)
    return np.array(out), (np.concatenate(dense_t), np.concatenate(dense))


def _refine(t_old, X, U, t_new):
    Xn = np.column_stack([np.interp(t_new, t_old, X[:, i]) for i in range(X.shape[1])])
    Un = np.column_stack([np.interp(t_new, t_old, U[:, i]) for i in range(U.shape[1])])
    return Xn, Un


def format_progress(record: dict) -> str:
    """One progress line for a dynamic iDC record (an iteration's, or a periodic "solving"
    record while the solver runs)."""
    if record.get("event") == "solving":
        return (f"  ... N = {record['segments']}: {record['evaluations']} solver evaluations, "
                f"{record['elapsed_s']:.1f} s")  # fmt: skip
    return (
        f"iDC iteration {record['iteration']}: N = {record['segments']:4d}, "
        f"{record['solver_status']}, max constraint violation "
        f"{record['max_constraint_violation']:.2g}, fine error {record['fine_final_error']:.3g}, "
        f"{record['solve_time_s']:.1f} s (elapsed {record['elapsed_s']:.1f} s)"
    )


def plan_dynamic_problem(
    model,
    x_start,
    x_goal,
    duration: float,
    options: DynamicPlannerOptions | None = None,
    progress: Callable[[str], object] | None = None,
) -> DynamicPlanResult:
    """Plans hand accelerations taking the dynamic model from x_start to x_goal in `duration`.

    Never raises for bad input: the result's status says what went wrong. On Ctrl-C the best
    finished iterate is returned (status `interrupted`). Writes no files and prints nothing:
    the caller writes the result (DynamicPlanResult.save) and shows the progress lines.

    Args:
        model: RollingDynamics (22 states, 6 controls) or a view (BallOnPlateView, PlanarView,
            ControlSubsetView); its state ordering is the plan's. Or any model with a
            batch_dynamics() method returning an evaluator with BatchDynamics's interface
            (num_states, num_inputs, evaluate, full_states, full_model with pair, mu_s,
            mu_spin, friction_model), e.g. control.planar_designs.PlanarPlanningModel.
        x_start, x_goal: states in the model's ordering (x_start consistent with the rolling
            constraints).
        duration: t_f [s].
        options: DynamicPlannerOptions (defaults when None).
        progress: called with one line of text per iteration and, while a solve runs, every
            2 s (e.g. `print`); None: silent. The records are in the result's `iterations`.

    Returns:
        DynamicPlanResult.
    """
    wall = time.perf_counter()
    options = DynamicPlannerOptions() if options is None else options
    report = None if progress is None else (lambda record: progress(format_progress(record)))
    result = DynamicPlanResult(duration=float(duration) if np.isscalar(duration) else math.nan)
    try:
        problem = _Problem(model, x_start, x_goal, duration, options)
    except (RollingDrakeError, ValueError, TypeError) as err:
        result.message = f"invalid problem: {err}"
        return result
    result.state_names, result.input_names = problem.names, problem.input_names
    result.s_start, result.s_goal = problem.x_start.tolist(), np.asarray(x_goal, float).tolist()
    try:
        options.validate(problem.n, problem.m)
        errors = []
    except OptionsError as err:
        errors = [str(err)]
    if not (np.all(np.isfinite(problem.x_start)) and np.all(np.isfinite(problem.x_goal))):
        errors.append("start or goal is not finite")
    if not (math.isfinite(problem.duration) and problem.duration > 0):
        errors.append(f"duration must be positive, got {duration}")
    if errors:
        result.message = "; ".join(errors)
        return result
    try:
        for x in (problem.x_start, np.asarray(x_goal, dtype=float)):
            problem.batch.full_model.pair.check_state(
                problem.batch.full_states(x[None, :])[0, 6:11]
            )
            problem.batch.evaluate(x[None, :], np.zeros((1, problem.m)))
    except RollingDrakeError as err:
        result.message = f"start or goal is not a valid rolling state: {err}"
        return result
    solver = make_solver(options.solver)
    if not (solver.available() and solver.enabled()):
        result.status = "solver_unavailable"
        result.message = f"solver {options.solver!r} is not available in this Drake build"
        return result
    rejected = rejected_solver_options(options.solver, options.solver_options)
    if rejected is not None:
        result.message = f"dynamic_planner.solver_options: {options.solver} rejects: {rejected}"
        return result
    opts = solver_options(options.solver, options.solver_options)
    N = options.segments
    t = np.linspace(0.0, problem.duration, N + 1)
    X0, U0 = _guess(problem, t, options.initial_guess)
    Q = problem.Q
    best, best_iteration = None, 0
    result.status, message = "tolerance_not_met", ""
    try:
        for it in range(options.max_iterations):
            with_friction = options.friction_constraints and it >= options.friction_free_iterations
            try:
                sol = _solve(problem, N, X0, U0, Q, with_friction, solver, opts, report, wall)
            except RollingDrakeError as err:
                result.status, message = "solver_failed", f"iteration {it + 1} (N = {N}): {err}"
                break
            try:
                x_fine, dense = _resimulate(problem, sol["t"], problem.x_start, sol["U"],
                                            options.fine_rtol)  # fmt: skip
                fine_err = float(np.linalg.norm(problem.error(x_fine[-1], problem.x_goal)))
            except RollingDrakeError:
                x_fine, dense, fine_err = None, None, math.inf
            worst = max(sol["violations"].values(), default=0.0)
            record = {
                "iteration": it + 1,
                "segments": N,
                "solve_time_s": sol["solve_time_s"],
                "solver_status": sol["status"],
                "solver_success": bool(sol["success"]),
                "solver_evaluations": sol["evaluations"],
                "friction_constraints": bool(with_friction),
                "cost": sol["cost"],
                "max_constraint_violation": worst,
                "collocation_final_error": float(
                    np.linalg.norm(problem.error(sol["X"][-1], problem.x_goal))
                ),
                "fine_final_error": fine_err,
                "elapsed_s": time.perf_counter() - wall,
            }
            result.iterations.append(record)
            if best is None or fine_err <= best[1]:
                best = (sol, fine_err, x_fine, dense)
                best_iteration = it + 1
            if report is not None:
                report(record)
            if fine_err <= options.goal_tolerance and sol["success"]:
                result.status = "converged"
                message = (f"converged after {it + 1} iDC iteration(s): fine goal error "
                           f"{fine_err:.3g} <= {options.goal_tolerance:g}")  # fmt: skip
                best = (sol, fine_err, x_fine, dense)
                break
            if not sol["success"] and worst > 1e-4:
                family = max(sol["violations"], key=sol["violations"].get)
                result.status = "infeasible"
                result.violated_constraint = family
                message = (f"iteration {it + 1} (N = {N}): the solver found no feasible plan "
                           f"({sol['status']}); most violated: {family} constraints "
                           f"(violation {sol['violations'][family]:.3g})")  # fmt: skip
                break
            if it + 1 < options.max_iterations:
                t_new = np.linspace(0.0, problem.duration, 2 * N + 1)
                X0, U0 = _refine(sol["t"], sol["X"], sol["U"], t_new)
                N *= 2
                if options.zero_Q_after_first:
                    Q = np.zeros_like(Q)
        else:
            message = (f"goal tolerance {options.goal_tolerance:g} not met after "
                       f"{options.max_iterations} iDC iterations (best fine error "
                       f"{best[1]:.3g})")  # fmt: skip
    except KeyboardInterrupt:
        result.status = "interrupted"
        done = len(result.iterations)
        message = (
            f"interrupted by the user during iteration {done + 1}"
            if best is None
            else f"interrupted by the user after {done} iDC iteration(s); kept iteration "
            f"{best_iteration} (fine goal error {best[1]:.3g})"
        )
    result.message = message
    if best is not None:
        _fill(result, problem, *best)
    result.success = result.status == "converged"
    result.solve_time_s = time.perf_counter() - wall
    return result


def _fill(result: DynamicPlanResult, problem: _Problem, sol, fine_err, x_fine, dense):
    result.final_error, result.cost = fine_err, sol["cost"]
    result.t, result.s, result.u = sol["t"], sol["X"], sol["U"]
    result.s_trajectory = PiecewisePolynomial.FirstOrderHold(sol["t"], sol["X"].T)
    result.u_trajectory = PiecewisePolynomial.FirstOrderHold(sol["t"], sol["U"].T)
    if x_fine is None:
        return
    result.s_fine = x_fine
    pair = problem.batch.full_model.pair
    dense_t, dense = dense
    S = problem.batch.full_states(dense)
    p_h = np.asarray(pair.hand.position(S[:, 8], S[:, 9]))
    p_o = np.asarray(pair.object.position(S[:, 6], S[:, 7]))
    result.path_length_hand = float(np.sum(np.linalg.norm(np.diff(p_h, axis=0), axis=1)))
    result.path_length_object = float(np.sum(np.linalg.norm(np.diff(p_o, axis=0), axis=1)))
    span = np.ptp(S[:, 8:10], axis=0)
    result.bounding_box_hand = float(span[0] * span[1])
    U = np.column_stack([np.interp(dense_t, sol["t"], sol["U"][:, i]) for i in range(problem.m)])
    _, W = problem.batch.evaluate(dense, U)
    fz = W[:, 5]
    result.min_normal_force = float(np.min(fz))
    ft = np.hypot(W[:, 3], W[:, 4])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(fz > 0, ft / (problem.mu_s * fz), np.inf)
    result.max_friction_ratio = float(np.max(ratio))


def planning_model(model, options: DynamicPlannerOptions):
    """The view of a RollingDynamics model the options plan over (see `model`, `controls`)."""
    from rolling_drake.dynamics.reduced import BallOnPlateView, ControlSubsetView, PlanarView

    if options.model == "ball_on_plate":
        return BallOnPlateView(model)
    if options.model == "planar":
        return PlanarView(model)
    indices = CONTROL_SETS.get(options.controls)
    if options.controls == "subset":
        indices = tuple(options.control_indices or ())
    if indices == CONTROL_SETS["full"]:
        return model
    return ControlSubsetView(model, indices, name=f"controls_{options.controls}")


def plan_dynamic(scenario, progress: Callable[[str], object] | None = None) -> DynamicPlanResult:
    """Plans a dynamic scenario: from its `initial` state to its `goal` state in `duration`
    with its `dynamic_planner` options (duck-typed: make_dynamics(), initial_state(),
    goal_state(), duration, dynamic_planner).

    Args:
        scenario: the scenario (see above).
        progress: as plan_dynamic_problem's (one line of text at a time, or None).

    Returns:
        DynamicPlanResult (write it with its save(dir)).
    """
    result = DynamicPlanResult()
    try:
        options = getattr(scenario, "dynamic_planner", None) or DynamicPlannerOptions()
        full = scenario.make_dynamics()
        full = getattr(full, "model", full)  # the Python model (the planner compiles its own)
        view = planning_model(full, options)
        s0, s_goal = scenario.initial_state(full), scenario.goal_state(full)
    except (RollingDrakeError, ValueError, TypeError, AttributeError) as err:
        result.message = f"invalid problem: {err}"
        return result
    reduce = getattr(view, "reduce_state", lambda s: np.asarray(s))
    return plan_dynamic_problem(
        view, reduce(s0), reduce(s_goal), scenario.duration, options, progress
    )
