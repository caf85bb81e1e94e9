"""Per-mode planning and stabilization of the block rolling about a corner of the plate
(thesis Ch. 2.4.4-2.4.5 and 2.5.5, RD-8 item 4): direct collocation on the rolling mode's
dynamics with its domain as constraints, TVLQR along the plan, LQR at the balance point, the
projection P_i applied to every feedback command, and the balance's region of attraction.

Coordinates (the thesis's): x_roll = (x_o, y_o, theta_o, theta_m, and their rates) (8) with
the corner's contact location w_c fixed; u_roll = (f_l, f_r, theta_m'') (3): the forces on the
friction cone's two edges and the plate's angular acceleration. The dynamics are Eq 2.3
(`BlockModel.rolling_object_acceleration`, written here scalar-generically for collocation and
linearization); the hand follows from Eq 2.1, its acceleration (x_m'', y_m'') from the
constraint's second derivative. In these coordinates the mode's domain is f_l, f_r >= 0 (the
cone) with the block tilted in (0, pi/2) about the corner (no other corner touching).

Projection P_i (Sec 2.5.5): negative cone forces are clipped to zero (so the command never asks
the contact to pull or to leave the cone) and an infeasible hand acceleration is saturated:
the command is pulled back towards the nominal until |x_m''|, |y_m''| <= accel_limit and
|theta_m''| <= thetaddot_limit.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pydrake.math as pm
from pydrake.solvers import MathematicalProgram, Solve
from pydrake.systems.controllers import LinearQuadraticRegulator

from rolling_drake.hybrid.block import BlockError, BlockModel

ROLL_STATE_NAMES = (
    "x_o", "y_o", "theta_o", "theta_m", "xdot_o", "ydot_o", "thetadot_o", "thetadot_m",
)  # fmt: skip
ROLL_INPUT_NAMES = ("f_l", "f_r", "thetaddot_m")


def _corner_geometry(model: BlockModel, corner: int):
    r = -model.corner_offsets[corner]
    return float(np.hypot(*r)), float(math.atan2(r[1], r[0]))


def rolling_dynamics(model: BlockModel, corner: int, x, u, m=pm):
    """x_roll' from Eq 2.3 (scalar-generic: m provides sin and cos)."""
    ell, theta_l = _corner_geometry(model, corner)
    th_c = math.atan2(1.0, model.params.block.mu)
    tm, psi = x[3], x[2] + theta_l
    f_l, f_r = u[0], u[1]
    mass, j = model.mass, model.inertia
    xdd = (-m.cos(th_c - tm) * f_l + m.cos(th_c + tm) * f_r) / mass
    ydd = (m.sin(th_c - tm) * f_l + m.sin(th_c + tm) * f_r) / mass - model.g
    tdd = ell * (m.sin(tm - psi - th_c) * f_l + m.sin(psi - tm - th_c) * f_r) / j
    return np.array([x[4], x[5], x[6], x[7], xdd, ydd, tdd, u[2]])


def rolling_hand_acceleration(model: BlockModel, corner: int, w_c: float, x, u, m=pm):
    """(x_m'', y_m'') from Eq 2.1 differentiated twice (h_m = 0), scalar-generic."""
    ell, theta_l = _corner_geometry(model, corner)
    xd = rolling_dynamics(model, corner, x, u, m)
    psi, psid, psidd = x[2] + theta_l, x[6], xd[6]
    tm, tmd, tmdd = x[3], x[7], u[2]
    ax = (
        xd[4]
        + ell * (m.sin(psi) * psidd + m.cos(psi) * psid**2)
        + w_c * (m.sin(tm) * tmdd + m.cos(tm) * tmd**2)
    )
    ay = (
        xd[5]
        - ell * (m.cos(psi) * psidd - m.sin(psi) * psid**2)
        - w_c * (m.cos(tm) * tmdd - m.sin(tm) * tmd**2)
    )
    return np.array([ax, ay])


def _hand_position(model, corner, w_c, x, m=pm):
    ell, theta_l = _corner_geometry(model, corner)
    psi, tm = x[2] + theta_l, x[3]
    return (x[0] - ell * m.cos(psi) - w_c * m.cos(tm), x[1] - ell * m.sin(psi) - w_c * m.sin(tm))


def _hand_velocity(model, corner, w_c, x, m=pm):
    ell, theta_l = _corner_geometry(model, corner)
    psi, tm = x[2] + theta_l, x[3]
    return (x[4] + ell * m.sin(psi) * x[6] + w_c * m.sin(tm) * x[7],
            x[5] - ell * m.cos(psi) * x[6] - w_c * m.cos(tm) * x[7])  # fmt: skip


def full_state(model: BlockModel, corner: int, w_c: float, x_roll) -> np.ndarray:
    """The 12-state of BlockModel (hand from Eq 2.1 and its derivative) from x_roll."""
    ell, theta_l = _corner_geometry(model, corner)
    xo, yo, to, tm, xod, yod, tod, tmd = (float(v) for v in x_roll)
    psi = to + theta_l
    xm = xo - ell * math.cos(psi) - w_c * math.cos(tm)
    ym = yo - ell * math.sin(psi) - w_c * math.sin(tm)
    xmd = xod + ell * math.sin(psi) * tod + w_c * math.sin(tm) * tmd
    ymd = yod - ell * math.cos(psi) * tod - w_c * math.cos(tm) * tmd
    return np.array([xm, ym, tm, xo, yo, to, xmd, ymd, tmd, xod, yod, tod])


def tilt(model: BlockModel, corner: int, x_roll) -> float:
    """The block's tilt about the corner from its face `corner`: theta_o - theta_m + corner pi/2
    (0: face `corner` flat, pi/2: face `corner - 1` flat)."""
    return float(x_roll[2] - x_roll[3] + corner * math.pi / 2)


def balance_equilibrium(model: BlockModel, corner: int = 0, x_o: float = 0.55, theta_m=0.0):
    """(x_roll, u_roll) of the block balanced on the corner, centre above it, all at rest; the
    centre at x_o and 0.5 m + l_o high (the hand then follows from Eq 2.1)."""
    ell, theta_l = _corner_geometry(model, corner)
    x = np.array([x_o, 0.5 + ell, math.pi / 2 - theta_l, theta_m, 0.0, 0.0, 0.0, 0.0])
    f = model.mass * model.g / (2 * math.cos(math.atan(model.params.block.mu)))
    # f_l = f_r gives a vertical force for theta_m = 0 (and no torque: it passes the centre).
    if abs(theta_m) > 1e-12:
        raise BlockError("theta_m: the balance equilibrium is computed for a level plate (0)")
    return x, np.array([f, f, 0.0])


@dc.dataclass(frozen=True)
class RollingPlan:
    """A collocation plan in the rolling mode: knot times, states (N x 8), inputs (N x 3)."""

    corner: int
    w_c: float
    times: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    success: bool
    solver: str
    defect: float  # max |trapezoid defect| over the knots

    def input_at(self, t: float) -> np.ndarray:
        return np.array([np.interp(t, self.times, self.inputs[:, i]) for i in range(3)])

    def state_at(self, t: float) -> np.ndarray:
        return np.array([np.interp(t, self.times, self.states[:, i]) for i in range(8)])


def plan_rolling(
    model: BlockModel,
    x_start,
    x_goal,
    *,
    corner: int = 0,
    w_c: float = 0.0,
    duration: float = 0.8,
    knots: int = 41,
    force_min: float | tuple = 0.01,
    accel_limit: float = 20.0,
    thetaddot_limit: float = 60.0,
    tilt_margin: float = 0.05,
    theta_m_limit: float | None = None,
    thetadot_m_limit: float | None = None,
    hand_speed_limit: float | None = None,
    free_start: bool = False,
    hand_box: float | None = None,
    wrist_reach: tuple | None = None,
    normal_min: float = 0.0,
) -> RollingPlan:
    """Trapezoidal direct collocation in the rolling mode from x_start to x_goal (x_roll) in
    `duration` s: the domain as constraints (f_l, f_r >= force_min [N], one number or (f_l, f_r)
    bounds; the tilt inside
    [0, pi/2 - tilt_margin] at the interior knots), the hand's acceleration and the
    plate's angular acceleration bounded; cost: the integral of |u - u_balance|^2 (scaled).

    Optional bounds at every knot: |theta_m| <= theta_m_limit [rad], |theta_m'| <=
    thetadot_m_limit [rad/s], |(x_m', y_m')| per axis <= hand_speed_limit [m/s]. free_start:
    the start is only a lift from the face (tilt = x_start's, tilt rate and acceleration 0:
    the block rigid on the plate, which may move; x_start is then the initial guess's start).
    hand_box: the hand stays within this distance [m] (per axis) of x_start's hand at every
    knot. wrist_reach
    (L3, r): the arm's wrist, L3 behind the hand along -y_H, within r of the shoulder (the T
    origin) at every knot (RD-6's 3R arm reaches its wrist to L1 + L2). normal_min: the
    contact's normal force (f_l + f_r) sin(arctan(1/mu)) >= normal_min [N] at every knot."""
    x_start, x_goal = np.asarray(x_start, float), np.asarray(x_goal, float)
    for name, v in (("x_start", x_start), ("x_goal", x_goal)):
        if v.shape != (8,) or not np.all(np.isfinite(v)):
            raise BlockError(f"{name}: expected 8 finite numbers {ROLL_STATE_NAMES}")
    if not isinstance(knots, int) or knots < 3:
        raise BlockError(f"knots: must be an integer >= 3, got {knots!r}")
    if not duration > 0:
        raise BlockError(f"duration: must be > 0, got {duration!r}")
    fmin = np.broadcast_to(np.asarray(force_min, float), (2,)).copy()
    prog = MathematicalProgram()
    X = prog.NewContinuousVariables(knots, 8, "x")
    U = prog.NewContinuousVariables(knots, 3, "u")
    h = duration / (knots - 1)
    _, u_bal = balance_equilibrium(model, corner)
    scale = np.array([1 / 0.1**2, 1 / 0.1**2, 1 / 20.0**2])
    fs = [rolling_dynamics(model, corner, X[k], U[k]) for k in range(knots)]
    for k in range(knots - 1):
        for i in range(8):
            prog.AddConstraint(X[k + 1, i] - X[k, i] - 0.5 * h * (fs[k][i] + fs[k + 1][i]) == 0)
    for k in range(knots):
        prog.AddBoundingBoxConstraint(fmin, np.full(2, np.inf), U[k, :2])
        prog.AddBoundingBoxConstraint(-thetaddot_limit, thetaddot_limit, U[k, 2])
        acc = rolling_hand_acceleration(model, corner, w_c, X[k], U[k])
        for a in acc:
            prog.AddConstraint(a <= accel_limit)
            prog.AddConstraint(a >= -accel_limit)
        if 0 < k < knots - 1:
            t = X[k, 2] - X[k, 3] + corner * math.pi / 2
            prog.AddConstraint(t >= 0.0)
            prog.AddConstraint(t <= math.pi / 2 - tilt_margin)
        prog.AddQuadraticCost(
            h * sum(scale[i] * (U[k, i] - u_bal[i]) ** 2 for i in range(3)), is_convex=True
        )
    for k in range(knots):
        if theta_m_limit is not None:
            prog.AddBoundingBoxConstraint(-theta_m_limit, theta_m_limit, X[k, 3])
        if thetadot_m_limit is not None:
            prog.AddBoundingBoxConstraint(-thetadot_m_limit, thetadot_m_limit, X[k, 7])
        if hand_speed_limit is not None:
            for v in _hand_velocity(model, corner, w_c, X[k]):
                prog.AddConstraint(v <= hand_speed_limit)
                prog.AddConstraint(v >= -hand_speed_limit)
    if hand_box is not None:
        hand0 = _hand_position(model, corner, w_c, x_start, math)
        for k in range(knots):
            for a, b in zip(_hand_position(model, corner, w_c, X[k]), hand0, strict=True):
                prog.AddConstraint(a - b <= hand_box)
                prog.AddConstraint(a - b >= -hand_box)
    if normal_min > 0:
        s_c = math.sin(math.atan2(1.0, model.params.block.mu))
        for k in range(knots):
            prog.AddLinearConstraint((U[k, 0] + U[k, 1]) * s_c >= normal_min)
    if wrist_reach is not None:
        l3, r_max = wrist_reach
        for k in range(knots):
            hx, hy = _hand_position(model, corner, w_c, X[k])
            wx, wy = hx + l3 * pm.sin(X[k, 3]), hy - l3 * pm.cos(X[k, 3])
            prog.AddConstraint(wx * wx + wy * wy <= r_max**2)
    if free_start:
        t0 = x_start[2] - x_start[3]
        prog.AddConstraint(X[0, 2] - X[0, 3] == t0)
        prog.AddConstraint(X[0, 6] - X[0, 7] == 0.0)
        # The block's angular acceleration is the plate's at the lift: the input there is
        # one the face mode also admits (its second corner's force just zero), so the
        # grasp before ends on it continuously.
        prog.AddConstraint(fs[0][6] - U[0, 2] == 0.0)
    else:
        prog.AddBoundingBoxConstraint(x_start, x_start, X[0])
    prog.AddBoundingBoxConstraint(x_goal, x_goal, X[-1])
    # Initial guess: a straight line in the state, the balance forces.
    s = np.linspace(0, 1, knots)[:, None]
    prog.SetInitialGuess(X, (1 - s) * x_start + s * x_goal)
    prog.SetInitialGuess(U, np.tile(u_bal, (knots, 1)))
    result = Solve(prog)
    Xs, Us = result.GetSolution(X), result.GetSolution(U)
    defect = 0.0
    for k in range(knots - 1):
        f0 = rolling_dynamics(model, corner, Xs[k], Us[k], math)
        f1 = rolling_dynamics(model, corner, Xs[k + 1], Us[k + 1], math)
        defect = max(defect, float(np.max(np.abs(Xs[k + 1] - Xs[k] - 0.5 * h * (f0 + f1)))))
    times = np.linspace(0, duration, knots)
    solver = result.get_solver_id().name()
    return RollingPlan(corner, w_c, times, Xs, Us, bool(result.is_success()), solver, defect)


def _jacobians(model, corner, x, u, eps=1e-6):
    f0 = rolling_dynamics(model, corner, x, u, math)
    A, B = np.zeros((8, 8)), np.zeros((8, 3))
    for i in range(8):
        d = np.zeros(8)
        d[i] = eps
        A[:, i] = (rolling_dynamics(model, corner, x + d, u, math) -
                   rolling_dynamics(model, corner, x - d, u, math)) / (2 * eps)  # fmt: skip
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        B[:, i] = (rolling_dynamics(model, corner, x, u + d, math) -
                   rolling_dynamics(model, corner, x, u - d, math)) / (2 * eps)  # fmt: skip
    return A, B, f0


DEFAULT_Q = np.diag([10.0, 10.0, 100.0, 10.0, 1.0, 1.0, 10.0, 1.0])
DEFAULT_R = np.diag([100.0, 100.0, 1e-3])


def balance_lqr(model: BlockModel, corner: int = 0, Q=DEFAULT_Q, R=DEFAULT_R):
    """The balance controller: LQR about `balance_equilibrium` (K, S, x_eq, u_eq)."""
    x_eq, u_eq = balance_equilibrium(model, corner)
    A, B, _ = _jacobians(model, corner, x_eq, u_eq)
    K, S = LinearQuadraticRegulator(A, B, Q, R)
    return K, S, x_eq, u_eq


def tvlqr_gains(model: BlockModel, plan: RollingPlan, Q=DEFAULT_Q, R=DEFAULT_R, Qf=None):
    """Discrete-time TVLQR along the plan (x_{k+1} = x_k + h f linearized at the knots), the
    final cost Qf (default the balance LQR's S times h). Returns the gains (N x 3 x 8)."""
    h = float(plan.times[1] - plan.times[0])
    N = len(plan.times)
    if Qf is None:
        Qf = balance_lqr(model, plan.corner, Q, R)[1]
    S = np.asarray(Qf, float)
    K = np.zeros((N, 3, 8))
    Qd, Rd = Q * h, R * h
    for k in range(N - 1, -1, -1):
        A, B, _ = _jacobians(model, plan.corner, plan.states[k], plan.inputs[k])
        Ad, Bd = np.eye(8) + h * A, h * B
        K[k] = np.linalg.solve(Rd + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
        S = Qd + Ad.T @ S @ (Ad - Bd @ K[k])
    return K


def project(model: BlockModel, corner: int, w_c: float, x, u_des, u_ref, *,
            accel_limit: float = 20.0, thetaddot_limit: float = 60.0) -> np.ndarray:  # fmt: skip
    """P_i: clip negative cone forces to zero, then saturate an infeasible hand acceleration by
    moving the command back along the segment to u_ref (a feasible nominal) (module doc)."""
    u = np.array(u_des, dtype=float)
    u[:2] = np.maximum(u[:2], 0.0)
    u[2] = min(max(u[2], -thetaddot_limit), thetaddot_limit)

    def feasible(v):
        a = rolling_hand_acceleration(model, corner, w_c, x, v, math)
        return bool(np.all(np.abs(a) <= accel_limit))

    if feasible(u):
        return u
    lo, hi = 0.0, 1.0  # fraction of the way from u_ref to u
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if feasible(u_ref + mid * (u - u_ref)):
            lo = mid
        else:
            hi = mid
    return u_ref + lo * (u - u_ref)


@dc.dataclass(frozen=True)
class BalanceOutcome:
    """A closed-loop run: whether it stayed in the rolling mode and reached the goal."""

    success: bool
    left_mode: str  # "" or why the rolling mode ended: "negative_force", "fell", "accel"
    final_state: np.ndarray


def simulate_rolling(model: BlockModel, x0, controller, duration: float, *, corner: int = 0,
                     w_c: float = 0.0, dt: float = 1e-3, projection: bool = True,
                     accel_limit: float = 20.0, thetaddot_limit: float = 60.0,
                     goal=None, tolerance=(0.02, 0.05)) -> BalanceOutcome:  # fmt: skip
    """Run the rolling mode at the controller's rate (RK4, zero-order hold over dt) under
    u = controller(t, x) -> (u_des, u_ref). Without the projection a command with a negative
    cone force or an infeasible hand acceleration ends the run (the contact would break or slip,
    or the arm cannot follow); with it the command is projected. The block falling (tilt leaving
    [0, pi/2)) ends the run. Success: at the end |tilt - goal tilt| <= tolerance[0] rad and
    |tilt rate| <= tolerance[1] rad/s (goal: the balance equilibrium by default)."""
    goal = balance_equilibrium(model, corner)[0] if goal is None else np.asarray(goal, float)
    x = np.array(x0, dtype=float)
    steps = int(round(duration / dt))
    for k in range(steps):
        t = k * dt
        u_des, u_ref = controller(t, x)
        if projection:
            u = project(model, corner, w_c, x, u_des, u_ref, accel_limit=accel_limit,
                        thetaddot_limit=thetaddot_limit)  # fmt: skip
        else:
            u = np.asarray(u_des, float)
            if np.any(u[:2] < 0):
                return BalanceOutcome(False, "negative_force", x)
            a = rolling_hand_acceleration(model, corner, w_c, x, u, math)
            if np.any(np.abs(a) > accel_limit) or abs(u[2]) > thetaddot_limit:
                return BalanceOutcome(False, "accel", x)

        def f(y, u=u):
            return rolling_dynamics(model, corner, y, u, math)

        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not -1e-9 <= tilt(model, corner, x) < math.pi / 2:
            return BalanceOutcome(False, "fell", x)
    err = abs(tilt(model, corner, x) - tilt(model, corner, goal))
    rate = abs(x[6] - x[7])
    return BalanceOutcome(err <= tolerance[0] and rate <= tolerance[1], "", x)


def balance_region_of_attraction(model: BlockModel, *, samples: int = 200, seed: int = 0,
                                 tilt_range: float = 0.3, rate_range: float = 1.5,
                                 duration: float = 1.5, projection: bool = True,
                                 corner: int = 0) -> dict:  # fmt: skip
    """Sample initial tilt errors in +-tilt_range [rad] and tilt-rate errors in +-rate_range
    [rad/s] about the balance point and run the balance LQR for `duration` s (with or without
    the projection): the fraction that balances, and the largest tilt error balanced."""
    rng = np.random.default_rng(seed)
    K, _, x_eq, u_eq = balance_lqr(model, corner)
    ell, theta_l = _corner_geometry(model, corner)

    def controller(t, x):
        return u_eq - K @ (x - x_eq), u_eq

    ok, results = 0, []
    for _ in range(samples):
        d_tilt, d_rate = rng.uniform(-tilt_range, tilt_range), rng.uniform(-rate_range, rate_range)
        x0 = x_eq.copy()
        # Perturb the block's angle about the fixed corner (the corner stays put).
        corner_pos = x_eq[:2] - ell * np.array([math.cos(x_eq[2] + theta_l),
                                                math.sin(x_eq[2] + theta_l)])  # fmt: skip
        x0[2] += d_tilt
        psi = x0[2] + theta_l
        x0[:2] = corner_pos + ell * np.array([math.cos(psi), math.sin(psi)])
        x0[6] = d_rate
        x0[4:6] = d_rate * ell * np.array([-math.sin(psi), math.cos(psi)])
        out = simulate_rolling(model, x0, controller, duration, corner=corner,
                               projection=projection)  # fmt: skip
        ok += out.success
        results.append((d_tilt, d_rate, out.success, out.left_mode))
    return {"fraction": ok / samples, "samples": results}
