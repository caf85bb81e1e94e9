"""Direct collocation of the first-order rolling kinematics (thesis Eq 3.5-3.7).

Trapezoidal collocation is written directly on a MathematicalProgram. The defects
    q_{k+1} - q_k - dt/2 (F(q_{k+1}) Omega_{k+1} + F(q_k) Omega_k) = 0        (Eq 3.6)
are added as a few vectorized Python constraints, each covering a block of consecutive
segments: one evaluation computes q' and its exact Jacobian at all of the block's knots with
numpy (forward-mode duals through the library's own kinematics), so the solver's inner loop runs
a handful of numpy passes instead of one Python call per knot, and the declared gradient
sparsity (block bidiagonal) keeps IPOPT's KKT system sparse. The Eq 3.5 cost is quadratic and
added as Drake quadratic costs (evaluated in C++).

Hermite-Simpson collocation (`hermite_simpson`) is the same scheme as Drake's DirectCollocation
(cubic states, first-order-hold controls, the defect at the midpoint; Drake's
DirectCollocationConstraint f_c = 3/(2h)(x_1 - x_0) - (f_0 + f_1)/4 is ours times 3/(2h)), in the
same vectorized blocks. `direct_collocation` builds the problem with Drake's DirectCollocation on
the KinematicRollingPlant itself: the same transcription, but Drake evaluates the plant in Python
with AutoDiffXd once per knot and collocation point (3.8.1's plan: N = 25 in 3.0 s against
0.12 s, N = 50 in 5.9 s against 0.26 s), so it serves as a cross-check
(tests/test_direct_collocation.py) and for users who want Drake's own transcription.
"""

from __future__ import annotations

import dataclasses as dc
import functools
import time

import numpy as np
from pydrake.planning import DirectCollocation
from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver, SolverOptions

from rolling_drake.compiled.kinematics import compiled_first_order
from rolling_drake.errors import RollingDrakeError
from rolling_drake.kinematics import RollingPair
from rolling_drake.planning.controllability_cost import add_controllability_cost
from rolling_drake.planning.forward_mode import (
    first_order_jacobian_batch,
    first_order_values_batch,
)
from rolling_drake.planning.trapezoid import trapezoidal_defects

# Segments per defect constraint at most (blocks split N evenly): large enough to amortize the
# per-call overhead, small enough that Drake's AutoDiff conversions (O(variables^2) per call:
# the identity it seeds and the dense gradient it reads back) stay cheap. Measured per segment
# and Jacobian evaluation: 25 segments 33 us, 15 22 us, 10 23-30 us, 5 28 us.
BLOCK_SEGMENTS = 15


@dc.dataclass
class CollocationProblem:
    """The data of one collocation solve (all arrays in the planning chart)."""

    pair: RollingPair
    q_start: np.ndarray
    q_goal: np.ndarray  # the goal's nearest representative (periodic coordinates unwrapped)
    duration: float
    segments: int
    P1: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    control_limit: float
    q_lower: np.ndarray  # (5,) bounds of the interior knots (chart range minus margin)
    q_upper: np.ndarray
    hard_goal: bool
    controllability_weight: float = 0.0  # of tr(W^-1), see controllability_cost
    # Fixed first/last knot controls (None: free): a leg joining a pole approach continuously.
    omega_start: np.ndarray | None = None
    omega_end: np.ndarray | None = None


@dc.dataclass
class CollocationSolution:
    t: np.ndarray
    q: np.ndarray
    omega: np.ndarray
    success: bool
    solver_status: str
    cost: float
    solve_time_s: float


def collocation_cost(problem: CollocationProblem, q: np.ndarray, omega: np.ndarray) -> float:
    """The Eq 3.7 cost of knots (q, omega) as solve_collocation states it: sum_k h/2 (|q_k -
    q_des,k|_Q^2 + |Omega_k|_R^2) + 1/2 |q_N - q_goal|_P1^2 (q_des the straight line)."""
    p = problem
    N = len(q) - 1
    h = p.duration / N
    q_des = np.linspace(0.0, 1.0, N + 1)[:, None] * (p.q_goal - p.q_start) + p.q_start
    running = np.sum((q - q_des) ** 2 * p.Q) + np.sum(omega**2 * p.R)
    terminal = np.sum(p.pair.coordinate_error(q[-1], p.q_goal) ** 2 * p.P1)
    return float(0.5 * h * running + 0.5 * terminal)


def make_solver(name: str):
    return IpoptSolver() if name == "ipopt" else SnoptSolver()


# The kinematic planner's IPOPT settings (a user's planner.solver_options override each one):
#  * SPRAL with a METIS ordering and no scaling: SPRAL's defaults (matching-based ordering and
#    scaling) redo a value-dependent analysis at every factorization, which costs more than
#    factoring these small banded KKT systems: the linear algebra takes about half the time, with
#    the same iterations on the worked examples and the demo.
#    SPRAL's nemin 8 (its default 32): smaller supernodes factor these banded systems with less
#    dense work (callgrind, three Table 3.3 sphere goals, instructions inside IpoptSolver:
#    nemin 32 8.97e9, 16 7.24e9, 8 6.09e9, 4 6.28e9, same iterates; process time of 30 sphere
#    goals, median per goal 0.81 s -> 0.60 s). The roundoff changes which of 3.8.2's nearby
#    optima IPOPT finds: the ellipsoid_on_ellipsoid scenario pins nemin 32 for its documented
#    plan (TVLQR recovers Fig 3.9 to 2.5e-5 from it, 3.8e-4 from nemin 8's).
#  * tol 1e-5 (IPOPT: 1e-8) with constr_viol_tol 1e-8 (IPOPT: 1e-4): what the planner accepts is
#    the fine re-simulated goal error against eta (1e-2 by default), which depends on the defects
#    (kept within 1e-8), not on the Eq 3.5 cost's last digits (now within ~1e-5 relative); the
#    tighter tol spent ~20 % more iterations on those digits.
#  * bound_push and bound_frac 1e-6 (IPOPT: 1e-2): IPOPT moves the initial point this far into
#    its bounds; every iDC solve after the first starts from the previous solution, and the
#    default push moves it off (100 Table 3.3 sphere goals: 32 % fewer Jacobian evaluations,
#    mean plan time 0.67-0.91 s -> 0.50-0.61 s, mean cost 15.07 -> 14.78; ellipsoids 5 % fewer).
KINEMATIC_IPOPT_DEFAULTS = {
    "tol": 1e-5,
    "constr_viol_tol": 1e-8,
    "bound_push": 1e-6,
    "bound_frac": 1e-6,
}
IPOPT_SPRAL_DEFAULTS = {"spral_order": "metis", "spral_scaling": "none", "spral_nemin": 8}


@functools.cache
def _ipopt_has_spral() -> bool:
    """Whether this Drake build's IPOPT accepts the SPRAL options (a tiny test solve)."""
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(1, "x")
    prog.AddQuadraticCost([[2.0]], [-2.0], x)
    opts = SolverOptions()
    for key, value in (IPOPT_SPRAL_DEFAULTS | {"print_level": 0}).items():
        opts.SetOption(IpoptSolver.id(), key, value)
    try:
        return IpoptSolver().Solve(prog, None, opts).is_success()
    except RuntimeError:
        return False


def kinematic_ipopt_defaults(user: dict) -> dict:
    """KINEMATIC_IPOPT_DEFAULTS, with IPOPT_SPRAL_DEFAULTS when IPOPT factors with SPRAL."""
    defaults = dict(KINEMATIC_IPOPT_DEFAULTS)
    if user.get("linear_solver", "spral") == "spral" and _ipopt_has_spral():
        defaults |= IPOPT_SPRAL_DEFAULTS
    return defaults


def rejected_solver_options(name: str, user: dict) -> str | None:
    """Why the solver rejects the user's options (a tiny test solve), or None when it takes them:
    a misspelled or invalid option then fails once, up front, instead of in every solve."""
    if not user:
        return None
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(1, "x")
    prog.AddQuadraticCost([[2.0]], [-2.0], x)
    try:
        make_solver(name).Solve(prog, None, solver_options(name, user))
    except (RuntimeError, ValueError, TypeError) as err:
        return str(err)
    return None


def solver_options(name: str, user: dict, defaults: dict | None = None) -> SolverOptions:
    """The SolverOptions of a solve: the user's options over `defaults` (e.g.
    kinematic_ipopt_defaults) over print_level 0 for IPOPT."""
    opts = SolverOptions()
    solver_id = IpoptSolver.id() if name == "ipopt" else SnoptSolver.id()
    defaults = ({"print_level": 0} if name == "ipopt" else {}) | (defaults or {})
    for key, value in (defaults | dict(user)).items():
        if isinstance(value, bool):
            value = int(value)
        opts.SetOption(solver_id, key, value)
    return opts


def _defect_constraint(pair: RollingPair, n_knots: int, h: float, hermite: bool = False):
    """(f, sparsity pattern) of the defects of n_knots - 1 segments, x = (q_a..q_b,
    Omega_a..Omega_b), with q' and its exact Jacobian from the compiled kinematics
    (rolling_drake.compiled.kinematics), else the forward-mode batch kinematics."""
    compiled = compiled_first_order(pair)

    def evaluate(Q, W, jacobians):
        if compiled is not None:
            return compiled.jacobian_batch(Q, W) if jacobians else compiled.values_batch(Q, W)
        if jacobians:
            return first_order_jacobian_batch(pair, Q, W)
        return first_order_values_batch(pair, Q, W)

    return trapezoidal_defects(evaluate, 5, 2, n_knots, h, hermite)


def _add_defects(prog, p: CollocationProblem, q, w, hermite: bool) -> None:
    """The collocation defects, in blocks of at most BLOCK_SEGMENTS consecutive segments."""
    N = p.segments
    h = p.duration / N
    block_ends = np.linspace(0, N, -(-N // BLOCK_SEGMENTS) + 1).round().astype(int)
    for a, b in zip(block_ends[:-1], block_ends[1:], strict=True):
        fn, pattern = _defect_constraint(p.pair, b - a + 1, h, hermite)
        zeros = np.zeros(5 * (b - a))
        variables = np.concatenate([q[a : b + 1].ravel(), w[a : b + 1].ravel()])
        binding = prog.AddConstraint(fn, zeros, zeros, variables, description=f"defects_{a}_{b}")
        binding.evaluator().SetGradientSparsityPattern(pattern)


def direct_collocation_program(p: CollocationProblem):
    """(prog, q (N + 1, 5), w (N + 1, 2), the DirectCollocation owning prog) for Drake's
    transcription on the KinematicRollingPlant, with equal fixed time steps T / N."""
    from rolling_drake.systems import KinematicRollingPlant

    N = p.segments
    h = p.duration / N
    plant = KinematicRollingPlant(p.pair, out_of_chart="nan")
    context = plant.CreateDefaultContext()
    port = plant.get_input_port(0).get_index()
    dircol = DirectCollocation(plant, context, N + 1, h, h, input_port_index=port)
    prog = dircol.prog()
    for k in range(N):
        prog.SetInitialGuess(dircol.time_step(k), [h])
    q = np.array([dircol.state(k) for k in range(N + 1)])
    w = np.array([dircol.input(k) for k in range(N + 1)])
    return prog, q, w, (dircol, plant, context)


def solve_interruptibly(solver, prog, options):
    """solver.Solve, with a Ctrl-C inside the solver's Python callbacks raised again as
    KeyboardInterrupt (Drake reports it as a RuntimeError) and other callback failures as
    RollingDrakeError naming the solver."""
    try:
        return solver.Solve(prog, None, options)
    except RuntimeError as err:
        if "KeyboardInterrupt" in str(err):
            raise KeyboardInterrupt from err
        raise RollingDrakeError(f"{solver.solver_id().name()} failed: {err}") from err


def solve_collocation(
    problem: CollocationProblem,
    guess_q: np.ndarray,
    guess_omega: np.ndarray,
    solver,
    options,
    scheme: str = "trapezoidal",
) -> CollocationSolution:
    """One collocation solve of Eq 3.7 (scheme trapezoidal, Eq 3.6, or hermite_simpson),
    warm-started from (guess_q, guess_omega)."""
    p = problem
    N = p.segments
    h = p.duration / N
    t = np.linspace(0.0, p.duration, N + 1)
    if scheme == "direct_collocation":
        prog, q, w, keep_alive = direct_collocation_program(p)
    else:
        prog, keep_alive = MathematicalProgram(), None
        q = prog.NewContinuousVariables(N + 1, 5, "q")
        w = prog.NewContinuousVariables(N + 1, 2, "w")
        _add_defects(prog, p, q, w, scheme == "hermite_simpson")
    # Boundary conditions and chart/control bounds as bounding boxes.
    lower = np.tile(p.q_lower, (N + 1, 1))
    upper = np.tile(p.q_upper, (N + 1, 1))
    lower[0] = upper[0] = p.q_start
    if p.hard_goal:
        lower[N] = upper[N] = p.q_goal
    prog.AddBoundingBoxConstraint(lower.ravel(), upper.ravel(), q.ravel())
    w_lower = np.full((N + 1, 2), -p.control_limit)
    w_upper = -w_lower
    for k, fixed in ((0, p.omega_start), (N, p.omega_end)):
        if fixed is not None:
            w_lower[k] = w_upper[k] = fixed
    prog.AddBoundingBoxConstraint(w_lower.ravel(), w_upper.ravel(), w.ravel())
    # Eq 3.5/3.7: sum_k l(q_k, Omega_k) dt + terminal cost.
    q_des = np.linspace(0.0, 1.0, N + 1)[:, None] * (p.q_goal - p.q_start) + p.q_start
    Qd, Rd = np.diag(0.5 * h * p.Q), np.diag(0.5 * h * p.R)
    for k in range(N + 1):
        prog.AddQuadraticErrorCost(Qd, q_des[k], q[k])
        prog.AddQuadraticErrorCost(Rd, np.zeros(2), w[k])
    prog.AddQuadraticErrorCost(np.diag(0.5 * p.P1), p.q_goal, q[N])
    if p.controllability_weight > 0:
        add_controllability_cost(prog, p.pair, q, w, h, p.controllability_weight)
    prog.SetInitialGuess(q, guess_q)
    prog.SetInitialGuess(w, guess_omega)
    start = time.perf_counter()
    result = solve_interruptibly(solver, prog, options)
    del keep_alive  # DirectCollocation owns prog: alive until here
    details = result.get_solver_details()
    status = str(result.get_solution_result()).replace("SolutionResult.", "")
    if hasattr(details, "ConvertStatusToString"):
        status = f"{status} ({details.ConvertStatusToString()})"
    elif hasattr(details, "info"):
        status = f"{status} (info {details.info})"
    return CollocationSolution(
        t=t,
        q=result.GetSolution(q),
        omega=result.GetSolution(w),
        success=result.is_success(),
        solver_status=status,
        cost=float(result.get_optimal_cost()),
        solve_time_s=time.perf_counter() - start,
    )
