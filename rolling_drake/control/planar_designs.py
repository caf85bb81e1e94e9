"""The planar station's two controller designs (RD-6 item 7, thesis Ch. 5.9.3-5.9.4) on the native
planar model (rolling_drake.dynamics.planar_curve) with an ideal hand: the hand's body
acceleration (alpha_y, a_x, a_z) is the input.

Minimal coordinates. Planar rolling is holonomic (u_h - S(s_o) is constant, S the ellipse's arc
length), so the 10-state linearization has an uncontrollable constraint direction. Every LQR here
is designed in the 8 minimal coordinates z = (beta_sh, x_sh, z_sh, s_o, w_sh_y, v_sh_x, v_sh_z,
ds_o) (u_h and du_h dropped; s_o is the object's coordinate): a perturbation dz of the minimal
state is embedded as dx = E dz with du_h = g(s_o) ds_o and d(du_h) = g d(ds_o) + g' ds_o d(s_o)
(the constraint's first variation), and z' reads the rows of x' that z keeps, so
A_z = P A E, B_z = P B (P selects z from x). The gains returned are 3x10 with zero columns on
u_h and du_h: the law never reads them (they follow from s_o along a rolling motion).

World angle. The object's angle about y_s is theta = beta_sh + phi(s_o), phi(s) = s +
atan((c - a) sin s cos s / (a cos^2 s + c sin^2 s)) the object's angle relative to the plate when
s touches it (EllipseCurve.relative_angle): at rest theta = phi(pi/2) = pi/2; upright on the end
of the major axis theta = phi(pi) = pi.

Public: design_damping and design_flip_up (the designs, PlanarControllerDesign, on the
scenario's ideal-hand planar model, scenarios.builders.make_planar_model),
PlanarPlanningModel (the native model as a view the dynamic planner plans over), and the
pieces they use (minimal_linearization, equilibrium_lqr, tvlqr_gains, nominal_trajectory,
flip_up_states, rest_state_at_angle, world_angle).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.controllers import (
    FiniteHorizonLinearQuadraticRegulator,
    FiniteHorizonLinearQuadraticRegulatorOptions,
    LinearQuadraticRegulator,
)
from pydrake.systems.primitives import TrajectoryAffineSystem
from pydrake.trajectories import PiecewisePolynomial
from scipy.integrate import solve_ivp

from rolling_drake.control.planar_design import PlanarControllerDesign
from rolling_drake.dynamics.planar_curve import EllipseCurve, PlanarRollingModel
from rolling_drake.errors import RollingDrakeError
from rolling_drake.planning.dynamic_planner import DynamicPlannerOptions, plan_dynamic_problem
from rolling_drake.scenarios.builders import make_planar_model

# The minimal coordinates' indices into the 10-state (u_h = 4 and du_h = 9 dropped).
MINIMAL_STATE_INDICES = (0, 1, 2, 3, 5, 6, 7, 8)
REST_STATE = (0.0, 0.0, 0.0, math.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
# Damping LQR weights on the minimal coordinates (beta, x, z, s_o, w, v_x, v_z, ds_o) and on
# (alpha_y, a_x, a_z).
DAMPING_Q = (1.0, 100.0, 100.0, 10.0, 0.01, 1.0, 1.0, 1.0)
DAMPING_R = (0.01, 1.0, 1.0)


class PlanarDesignError(RollingDrakeError, ValueError):
    """A planar design's argument is invalid or its computation failed (names which)."""


def world_angle(model: PlanarRollingModel, x: Sequence[float]) -> float:
    """theta = beta_sh + phi(s_o): the object's angle about y_s [rad] (floats)."""
    return float(x[0]) + float(model.curve.relative_angle(float(x[3])))


def rest_state_at_angle(model: PlanarRollingModel, theta: float, x_rest=REST_STATE) -> np.ndarray:
    """The state at rest with the hand at x_rest's pose and the object tilted to world angle
    theta, rolled (without slip) from x_rest's contact: s_o from phi^-1(theta - beta_sh),
    u_h = u_h,rest + S(s_o) - S(s_o,rest)."""
    x_rest = np.asarray(x_rest, dtype=float)
    s = model.curve.parameter_from_angle(theta - x_rest[0])
    u_h = x_rest[4] + float(model.curve.arc_length(s) - model.curve.arc_length(x_rest[3]))
    return model.consistent_state(x_rest[0:3], s, u_h)


def linearization(model: PlanarRollingModel, x, u) -> tuple[np.ndarray, np.ndarray]:
    """(A, B): d x'/dx (10x10) and d x'/du (10x3) at (x, u), exact (AutoDiffXd)."""
    values = np.concatenate([np.asarray(x, float), np.asarray(u, float)])
    eye = np.eye(13)
    ad = [AutoDiffXd(v, eye[i]) for i, v in enumerate(values)]
    xdot = model.state_derivative(ad[:10], ad[10:])
    J = np.array([np.asarray(v.derivatives()).reshape(-1) for v in xdot])
    J = np.array([row if row.size == 13 else np.zeros(13) for row in J])
    return J[:, :10], J[:, 10:]


def constraint_embedding(model: PlanarRollingModel, x) -> np.ndarray:
    """E (10x8): the 10-state perturbation of a minimal-coordinate perturbation at x, along the
    rolling constraint (du_h = g ds_o and its variation)."""
    x = np.asarray(x, dtype=float)
    terms = model.curve.terms(float(x[3]), math)
    E = np.zeros((10, 8))
    for j, i in enumerate(MINIMAL_STATE_INDICES):
        E[i, j] = 1.0
    E[4, 3] = terms.speed
    E[9, 7] = terms.speed
    E[9, 3] = terms.dspeed * x[8]
    return E


def minimal_linearization(model: PlanarRollingModel, x, u) -> tuple[np.ndarray, np.ndarray]:
    """(A_z 8x8, B_z 8x3): the linearization in the minimal coordinates, A_z = P A E, B_z = P B."""
    A, B = linearization(model, x, u)
    rows = list(MINIMAL_STATE_INDICES)
    return A[rows] @ constraint_embedding(model, x), B[rows]


def full_gain(K_minimal: np.ndarray) -> np.ndarray:
    """The 3x10 gain of a 3x8 minimal-coordinate gain (zero columns on u_h and du_h)."""
    K = np.zeros((3, 10))
    K[:, list(MINIMAL_STATE_INDICES)] = K_minimal
    return K


def _weights(values, n: int, label: str, positive: bool = False) -> np.ndarray:
    """n diagonal weights (one value broadcasts); non-negative, or positive when asked."""
    try:
        w = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        w = np.zeros(0)
    if w.size == 1:
        w = np.full(n, w[0])
    low_ok = np.all(w > 0) if positive else np.all(w >= 0)
    if w.shape != (n,) or not np.all(np.isfinite(w)) or not low_ok:
        kind = "positive" if positive else "non-negative"
        raise PlanarDesignError(f"{label}: needs {n} finite {kind} weights, got {values!r}")
    return w


def equilibrium_lqr(model: PlanarRollingModel, x_eq, u_eq, Q, R) -> dict:
    """The infinite-horizon LQR about an equilibrium (x_eq, u_eq) in the minimal coordinates.

    Returns a dict: K (3x10, zero columns on u_h, du_h), K_minimal (3x8), S (8x8 cost-to-go),
    open_loop_eigenvalues and closed_loop_eigenvalues (8 each, of A_z and A_z - B_z K).
    """
    Qd, Rd = np.diag(_weights(Q, 8, "Q")), np.diag(_weights(R, 3, "R", positive=True))
    A, B = minimal_linearization(model, x_eq, u_eq)
    xdot = np.asarray(model.state_derivative(x_eq, u_eq), dtype=float)
    if np.max(np.abs(xdot)) > 1e-9:
        worst = float(np.max(np.abs(xdot)))
        raise PlanarDesignError(f"x_eq, u_eq: not an equilibrium (|x'| = {worst:.3g})")
    try:
        K, S = LinearQuadraticRegulator(A, B, Qd, Rd)
    except RuntimeError as err:
        raise PlanarDesignError(f"LQR about {list(x_eq)}: {err}") from err
    return {
        "K": full_gain(K),
        "K_minimal": K,
        "S": S,
        "open_loop_eigenvalues": np.linalg.eigvals(A),
        "closed_loop_eigenvalues": np.linalg.eigvals(A - B @ K),
    }


def _eigen_info(values) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in sorted(values, key=lambda v: (v.real, v.imag))]


def design_damping(
    scenario, *, Q: Sequence[float] = DAMPING_Q, R: Sequence[float] = DAMPING_R
) -> PlanarControllerDesign:
    """The damping LQR about rest (thesis 5.9.3, Eq 5.18-5.19 with a constant nominal).

    Rest: x_rest = (0, 0, 0, pi/2, 0, 0, 0, 0, 0, 0) (hand at home, the ellipse lying on its
    side, the end of its minor axis on the plate centre), u = 0. Designed in the minimal
    coordinates (see the module docstring) as an infinite-horizon LQR (Eq 5.18's Riccati
    equation about a constant nominal converges backwards to the algebraic one, whose gain
    Eq 5.19 applies at every time); the rest state is a stable but undamped equilibrium
    (a lossless rocker: the open-loop eigenvalues of the object's mode are +-i w, w ~ 10 rad/s,
    and the hand's are zero) and the LQR damps it.

    Args:
        scenario: a station scenario (LoadScenario("planar_station")).
        Q: diagonal weights of the minimal coordinates (beta_sh, x_sh, z_sh, s_o, w_sh_y,
            v_sh_x, v_sh_z, ds_o) [per unit^2] (default DAMPING_Q).
        R: diagonal weights of (alpha_y, a_x, a_z) (default DAMPING_R).

    Returns:
        PlanarControllerDesign "damping": one knot at t = 0 (the rest state and its gain, also
        the final LQR); info holds the weights, the gain's norm and the eigenvalues.
    """
    start = time.perf_counter()
    model = make_planar_model(scenario)
    x_rest, u_rest = np.array(REST_STATE), np.zeros(3)
    lqr = equilibrium_lqr(model, x_rest, u_rest, Q, R)
    K = lqr["K"]
    info = {
        "method": "infinite-horizon LQR in minimal coordinates (u_h, du_h dropped)",
        "Q": [float(v) for v in _weights(Q, 8, "Q")],
        "R": [float(v) for v in _weights(R, 3, "R", positive=True)],
        "gain_norm": float(np.linalg.norm(K, 2)),
        "gain_max": float(np.max(np.abs(K))),
        "open_loop_eigenvalues": _eigen_info(lqr["open_loop_eigenvalues"]),
        "closed_loop_eigenvalues": _eigen_info(lqr["closed_loop_eigenvalues"]),
        "design_time_s": time.perf_counter() - start,
    }
    return PlanarControllerDesign(
        name="damping",
        t=[0.0],
        x_nominal=x_rest[None, :],
        u_nominal=u_rest[None, :],
        gains=K[None, :, :],
        x_final=x_rest,
        u_final=u_rest,
        gain_final=K,
        info=info,
    )


# ---- planning on the native model --------------------------------------------------------------
class _PlanarSurfaceChart:
    """One contact coordinate of the planar model, as the dynamic planner reads a surface's
    chart: its range (u; v is absent: a point range), periodicity and points."""

    def __init__(self, u_range, u_periodic: bool, points: Callable):
        self.u_range, self.v_range = tuple(u_range), (0.0, 0.0)
        self.u_periodic, self.v_periodic = u_periodic, True
        self._points = points

    def position(self, u, v):
        return self._points(np.asarray(u, dtype=float))


class PlanarContactChart:
    """The native planar model's contact coordinates as the dynamic planner's `pair`: the object
    chart is s_o (periodic, unbounded), the hand chart u_h bounded by the plate's edges.

    Args:
        curve: the object's EllipseCurve. half_width: the plate's half-width [m].
    """

    def __init__(self, curve: EllipseCurve, half_width: float):
        def object_points(s):
            x, z = curve.point(s, np)
            return np.column_stack([x, np.zeros_like(x), z])

        def hand_points(u):
            return np.column_stack([u, np.zeros_like(u), np.zeros_like(u)])

        self.object = _PlanarSurfaceChart((-math.inf, math.inf), True, object_points)
        self.hand = _PlanarSurfaceChart((-half_width, half_width), False, hand_points)
        self.periodic = (True, True, False, True, True)

    def check_state(self, q) -> None:
        """Raises PlanarDesignError unless the contact coordinates (s_o, -, u_h, -, -) are finite
        and u_h is on the plate."""
        q = np.asarray(q, dtype=float)
        if not np.all(np.isfinite(q)):
            raise PlanarDesignError(f"contact coordinates not finite: {q.tolist()}")
        lo, hi = self.hand.u_range
        if not lo <= q[2] <= hi:
            raise PlanarDesignError(f"u_h = {q[2]:.4g} m: off the plate [{lo:g}, {hi:g}]")


class PlanarPlanningModel:
    """The native planar model as a view the dynamic planner (plan_dynamic_problem) plans over:
    10 states, the hand-acceleration inputs `controls` (the others held at zero), and a batch
    evaluator of x' and the contact wrench with exact Jacobians (complex-step derivatives of the
    vectorized float model: one pass per state and input over all knots, exact to round-off).

    The planner's layout: the wrench is the 6-vector (0, tau_y, 0, f_x, 0, f_z); full_states
    puts the contact coordinates where the 22-state layout has (u_o, v_o, u_h, v_h, psi)
    (columns 6..10: s_o, 0, u_h, 0, 0) for its range checks and path lengths; the plate's edges
    bound u_h (less the planner's chart_margin).

    Args:
        model: the PlanarRollingModel. half_width: the plate's half-width [m].
        controls: indices into (alpha_y, a_x, a_z) that are planned (default all three).
    """

    mu_spin = 0.0
    friction_model = "rolling"

    def __init__(
        self, model: PlanarRollingModel, half_width: float, controls: Sequence[int] = (0, 1, 2)
    ):
        controls = tuple(int(i) for i in controls)
        if (
            not controls
            or len(set(controls)) != len(controls)
            or any(not 0 <= i < 3 for i in controls)
        ):
            raise PlanarDesignError(f"controls: distinct indices in 0..2, got {list(controls)}")
        self.planar_model = model
        self.controls = controls
        self.pair = PlanarContactChart(model.curve, half_width)
        self.mu_s = model.mu_s
        self.full_model = self
        self.state_names = model.state_names
        self.input_names = tuple(model.input_names[i] for i in controls)
        self.num_states, self.num_inputs = 10, len(controls)
        self._G = np.eye(3)[:, list(controls)]

    def batch_dynamics(self):
        return self

    def full_inputs(self, U) -> np.ndarray:
        """(N, 3) hand accelerations of the planned inputs U (N, m)."""
        return np.asarray(U, dtype=float) @ self._G.T

    def full_states(self, X) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        S = np.zeros((len(X), 11))
        S[:, 6], S[:, 8] = X[:, 3], X[:, 4]
        return S

    def _raw(self, X, U3):
        xdot, wrench = self.planar_model.derivative_and_wrench(list(X.T), list(U3.T))
        n = X.shape[0]
        dtype = np.result_type(X, U3)
        F = np.array([np.broadcast_to(v, (n,)) for v in xdot], dtype=dtype).T
        W3 = np.array([np.broadcast_to(v, (n,)) for v in wrench], dtype=dtype).T
        return F, W3

    def evaluate(self, X, U, jacobians: bool = False):
        """(F (N, 10), W (N, 6)) and with jacobians (dF/d(x, u) (N, 10, 10 + m),
        dW/d(x, u) (N, 6, 10 + m))."""
        X = np.asarray(X, dtype=float)
        U3 = self.full_inputs(U)
        F, W3 = self._raw(X, U3)
        W = _spatial(W3)
        if not jacobians:
            return F, W
        h = 1e-30
        n, m = self.num_states, self.num_inputs
        dF = np.empty((len(X), n, n + m))
        dW3 = np.empty((len(X), 3, n + m))
        Xc, Uc = X.astype(complex), U3.astype(complex)
        for j in range(n + m):
            Xj, Uj = Xc.copy(), Uc.copy()
            if j < n:
                Xj[:, j] += 1j * h
            else:
                Uj[:, self.controls[j - n]] += 1j * h
            Fj, Wj = self._raw(Xj, Uj)
            dF[:, :, j], dW3[:, :, j] = Fj.imag / h, Wj.imag / h
        dW = np.zeros((len(X), 6, n + m))
        dW[:, 1], dW[:, 3], dW[:, 5] = dW3[:, 0], dW3[:, 1], dW3[:, 2]
        return F, W, dF, dW


def _spatial(W3: np.ndarray) -> np.ndarray:
    W = np.zeros((len(W3), 6), dtype=W3.dtype)
    W[:, 1], W[:, 3], W[:, 5] = W3[:, 0], W3[:, 1], W3[:, 2]
    return W


# ---- flip-up to balance ------------------------------------------------------------------------
FLIP_UP_DURATION = 2.0
# TVLQR and balancing-LQR weights on the minimal coordinates and on (alpha_y, a_x, a_z).
FLIP_UP_Q = (1.0, 100.0, 100.0, 10.0, 0.01, 1.0, 1.0, 1.0)
FLIP_UP_R = (0.01, 1.0, 1.0)


def flip_up_options() -> DynamicPlannerOptions:
    """The flip-up plan's dynamic iDC settings: Hermite-Simpson collocation (the thesis's
    trapezoidal rule re-simulates too inaccurately near the unstable goal: with it the fine
    goal error was still 0.32 at N = 320), 40 segments doubling, goal tolerance 0.02 on the
    fine re-simulated state, friction constraints on, the other settings Table 5.2's defaults
    (P1 = 1000, Q = 10, R = 1e-3, |u| <= 50, chart margin 0.05 m inside the plate's edges)."""
    return DynamicPlannerOptions(
        collocation="hermite_simpson",
        segments=40,
        max_iterations=4,
        goal_tolerance=0.02,
        friction_constraints=True,
        chart_margin=0.05,
    )


def flip_up_states(model: PlanarRollingModel) -> tuple[np.ndarray, np.ndarray]:
    """(x_start, x_goal) of the flip-up (thesis 5.9.4): at rest lying on the side (s_o = pi/2)
    at u_h = -(S(pi) - S(pi/2)) = -c_ellipse / 4 (a quarter of the circumference, by the
    ellipse's symmetry), so rolling a quarter turn brings the contact to the plate centre; the
    goal all zero but s_o = pi (balanced on the end of the major axis, upright: theta = pi)."""
    quarter = float(model.curve.arc_length(math.pi) - model.curve.arc_length(math.pi / 2))
    x_start = model.consistent_state((0.0, 0.0, 0.0), math.pi / 2, -quarter)
    x_goal = np.zeros(10)
    x_goal[3] = math.pi
    return x_start, x_goal


def nominal_trajectory(model: PlanarRollingModel, t, U, x0, substeps: int = 5):
    """The plan's first-order-hold hand accelerations U (K, 3) at knots t re-simulated on the
    model from x0 (DOP853, rtol 1e-10), sampled `substeps` times per segment: (times, states,
    inputs), an exact solution of the model (the TVLQR's nominal)."""
    times, states, inputs = [float(t[0])], [np.asarray(x0, float)], [np.asarray(U[0], float)]
    x = np.asarray(x0, dtype=float)
    for k in range(len(t) - 1):
        t0, t1, u0, u1 = float(t[k]), float(t[k + 1]), U[k], U[k + 1]

        def rhs(tt, xx, t0=t0, t1=t1, u0=u0, u1=u1):
            w = (tt - t0) / (t1 - t0)
            return model.state_derivative(xx, (1 - w) * u0 + w * u1)

        sub = np.linspace(t0, t1, substeps + 1)
        sol = solve_ivp(rhs, (t0, t1), x, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=sub)
        if sol.status != 0:
            raise PlanarDesignError(f"nominal re-simulation failed on segment {k}: {sol.message}")
        for j in range(1, substeps + 1):
            w = j / substeps
            times.append(float(sub[j]))
            states.append(sol.y[:, j].copy())
            inputs.append((1 - w) * u0 + w * u1)
        x = sol.y[:, -1].copy()
    return np.array(times), np.array(states), np.array(inputs)


def tvlqr_gains(model, times, X, U, Q, R, Qf) -> np.ndarray:
    """(K, 3, 10) TVLQR gains along the nominal (times, X, U) in the minimal coordinates:
    Drake's FiniteHorizonLinearQuadraticRegulator on the deviation system
    dz' = A_z(t) dz + B_z(t) du (a TrajectoryAffineSystem, A_z and B_z sampled at the knots and
    interpolated linearly), final cost Qf (8x8, the balancing LQR's cost-to-go)."""
    lin = [minimal_linearization(model, x, u) for x, u in zip(X, U, strict=True)]
    A = PiecewisePolynomial.FirstOrderHold(times, [a for a, _ in lin])
    B = PiecewisePolynomial.FirstOrderHold(times, [b for _, b in lin])
    system = TrajectoryAffineSystem(
        A,
        B,
        PiecewisePolynomial(np.zeros((8, 1))),
        PiecewisePolynomial(np.eye(8)),
        PiecewisePolynomial(np.zeros((8, 3))),
        PiecewisePolynomial(np.zeros((8, 1))),
    )
    options = FiniteHorizonLinearQuadraticRegulatorOptions()
    options.Qf = Qf
    options.x0 = PiecewisePolynomial(np.zeros((8, 1)))
    options.u0 = PiecewisePolynomial(np.zeros((3, 1)))
    options.simulator_config = SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-8)
    result = FiniteHorizonLinearQuadraticRegulator(
        system,
        system.CreateDefaultContext(),
        float(times[0]),
        float(times[-1]),
        np.diag(_weights(Q, 8, "Q")),
        np.diag(_weights(R, 3, "R", positive=True)),
        options,
    )
    return np.array([full_gain(result.K.value(t)) for t in times])


def design_flip_up(
    scenario,
    progress: Callable[[str], object] | None = None,
    *,
    duration: float = FLIP_UP_DURATION,
    controls: Sequence[int] = (0,),
    options: DynamicPlannerOptions | None = None,
    Q: Sequence[float] = FLIP_UP_Q,
    R: Sequence[float] = FLIP_UP_R,
    Q_final: Sequence[float] = FLIP_UP_Q,
    R_final: Sequence[float] = FLIP_UP_R,
) -> PlanarControllerDesign:
    """The flip-up-to-balance design (thesis 5.9.4): plan, TVLQR along it, balancing LQR.

    1. Plan with the dynamic iDC (plan_dynamic_problem) on the native planar model
       (PlanarPlanningModel) from flip_up_states' start to its goal in `duration`, with the
       friction constraints on and the plate's edges bounding u_h; as in the thesis the planned
       input is the plate's rotation alone (controls (0,): alpha_y, a_x = a_z = 0, so the
       plate turns about its fixed centre).
    2. Re-simulate the planned controls finely (nominal_trajectory): the nominal.
    3. The infinite-horizon LQR about the goal (s_o = pi, all else zero, u = 0), an unstable
       equilibrium (the ellipse balanced on the end of its major axis: a real eigenvalue
       lambda^2 = m g (c - a^2/c) / (I + m c^2)), and the TVLQR along the nominal with all
       three inputs, ending in the LQR's cost-to-go; both in minimal coordinates (module
       docstring).
    No chart switch is needed: the native model's s_o has no pole at pi (the thesis's 3D
    spheroid chart has one at u_o = pi, where it switched charts to design the balancing LQR).

    Args:
        scenario: a station scenario (LoadScenario("planar_station")).
        progress: called with one line of text per planner iteration (None: silent).
        duration: the plan's duration [s].
        controls: the planned inputs (indices into (alpha_y, a_x, a_z)).
        options: the planner's settings (default flip_up_options()).
        Q, R: TVLQR weights (minimal coordinates; inputs). Q_final, R_final: the balancing
            LQR's.

    Returns:
        PlanarControllerDesign "flip_up"; info has the plan's status, iterations, error and
        time, the gains' sizes, the LQR's eigenvalues and the design's wall time.

    Raises:
        PlanarDesignError: the plan did not converge, or bad weights.
    """
    start = time.perf_counter()
    weights = {
        "Q": _weights(Q, 8, "Q"),
        "R": _weights(R, 3, "R", positive=True),
        "Q_final": _weights(Q_final, 8, "Q_final"),
        "R_final": _weights(R_final, 3, "R_final", positive=True),
    }
    if not (isinstance(duration, int | float) and math.isfinite(duration) and duration > 0):
        raise PlanarDesignError(f"duration: must be a positive number of seconds, got {duration!r}")
    model = make_planar_model(scenario)
    half_width = scenario.station.arm.plate_width / 2
    planning = PlanarPlanningModel(model, half_width, controls)
    x_start, x_goal = flip_up_states(model)
    options = options or flip_up_options()
    plan = plan_dynamic_problem(planning, x_start, x_goal, duration, options, progress)
    if plan.status != "converged":
        raise PlanarDesignError(f"flip-up plan: {plan.status}: {plan.message}")
    plan_time = time.perf_counter() - start
    U3 = planning.full_inputs(plan.u)
    times, X, U = nominal_trajectory(model, plan.t, U3, x_start)
    lqr = equilibrium_lqr(model, x_goal, np.zeros(3), Q_final, R_final)
    gains = tvlqr_gains(model, times, X, U, Q, R, lqr["S"])
    if progress is not None:
        progress(f"flip-up TVLQR: {len(times)} knots, max |K| {np.max(np.abs(gains)):.3g}")
    info = {
        "method": "dynamic iDC plan, TVLQR and balancing LQR in minimal coordinates",
        "plan_status": plan.status,
        "plan_message": plan.message,
        "plan_iterations": len(plan.iterations),
        "plan_segments": int(len(plan.t) - 1),
        "plan_final_error": float(plan.final_error),
        "plan_time_s": plan_time,
        "plan_min_normal_force": float(plan.min_normal_force),
        "plan_max_friction_ratio": float(plan.max_friction_ratio),
        "planned_inputs": list(planning.input_names),
        "nominal_final_error": float(np.linalg.norm(X[-1] - x_goal)),
        **{name: [float(v) for v in w] for name, w in weights.items()},
        "tvlqr_gain_max": float(np.max(np.abs(gains))),
        "final_gain_norm": float(np.linalg.norm(lqr["K"], 2)),
        "final_gain_max": float(np.max(np.abs(lqr["K"]))),
        "open_loop_eigenvalues": _eigen_info(lqr["open_loop_eigenvalues"]),
        "closed_loop_eigenvalues": _eigen_info(lqr["closed_loop_eigenvalues"]),
        "design_time_s": time.perf_counter() - start,
    }
    return PlanarControllerDesign(
        name="flip_up",
        t=times,
        x_nominal=X,
        u_nominal=U,
        gains=gains,
        x_final=x_goal,
        u_final=np.zeros(3),
        gain_final=lqr["K"],
        info=info,
    )
