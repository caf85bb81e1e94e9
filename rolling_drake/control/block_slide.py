"""The sliding regrasp (face k sliding on the plate, Fig 2.3's LL / RR; thesis Ch. 2.4.4, RD-8
items 3-5) as a per-mode plan: direct collocation on the sliding mode's dynamics with its domain
as constraints, ending with the slip stopped (the block in FF again), TVLQR along it and the
projection P_i.

Coordinates: z = (x_m, y_m, theta_m, s, and their rates) (8), s the contact location of the
face's first corner along the plate (rho_t, the thesis's w_c); u = (x_m'', y_m'', theta_m'')
in T, the hand's input. The block is flat on face k, so theta_o = theta_m - k pi/2 and its
centre is d = (s + d_0x, d_y) in the plate frame (d_y the centre's height h_c above the face).

Dynamics (plate frame; a = R_m^T p_m''; the block's acceleration differentiated from
p_o = p_m + R_m d with d_x' = s'): with the friction on the cone's edge, F_t = sigma mu F_n
(sigma = +1 for L: slip s' < 0, friction along +t on the block; -1 for R),
  F_n = m (a_y + 2 theta_m' s' + theta_m'' d_x - theta_m'^2 d_y + g cos theta_m),
  s'' = sigma mu F_n / m - a_x + theta_m'' d_y + theta_m'^2 d_x - g sin theta_m,
and the moment about the centre, j theta_m'' = (xi_a - d_x) n_a + (xi_b - d_x) n_b + d_y F_t
(the corners at xi_a = s, xi_b = s + w_f), splits F_n into the corners' normal forces
  n_a = (j theta_m'' - d_y F_t - (xi_b - d_x) F_n) / (xi_a - xi_b),  n_b = F_n - n_a
(the same numbers as `BlockModel.solve`'s KKT in plate.face{k}.{L,R}: tested).

The admissible theta_m'' (`admissible_thetaddot`): both n >= epsilon iff
  j theta_m'' in [N (sigma mu h_c - w_f/2) + epsilon w_f, N (sigma mu h_c + w_f/2) - epsilon w_f]
with N = n_a + n_b. For a plate that does not rotate (theta_m'' = 0) this holds only while
mu h_c < w_f / 2 (0.5 for face 3 of the 0.06 x 0.03 block: it tips while sliding for mu >= 0.5);
with the plate turning the friction's way the interval is never empty (its width is N w_f / j)
and for a range [mu_lo, mu_hi] the intervals of both ends intersect while
(mu_hi - mu_lo) h_c < w_f - 2 epsilon w_f / N.

The plan (`plan_slide`): trapezoidal collocation on these dynamics with mu = the planner's mu
(the lowest drawn: the truth's slip stops no later than the plan's) from the FF state at rest
to the slip stopped `distance` on, with, at every knot, for the truth at either end of the mu
range (sliding with F_t = mu N, or stuck with F_t the friction FF would need):
both normal forces >= force_margin; the slip's sign kept at the interior knots (|s'| >=
slip_min); at the start the slip accelerates its way for mu_hi too (it starts sliding for any
drawn mu); at the end the friction FF needs inside mu_lo's cone (it sticks: the `slip_stopped`
guard into FF); the hand's accelerations within the other primitives' limits; |theta_m| <= 1.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pydrake.math as pm
from pydrake.solvers import MathematicalProgram, Solve

from rolling_drake.hybrid.block import BlockError, BlockModel, parse_mode
from rolling_drake.planning.block_grasp import face_geometry

SLIDE_STATE_NAMES = (
    "x_m", "y_m", "theta_m", "s", "xdot_m", "ydot_m", "thetadot_m", "sdot",
)  # fmt: skip
MU_SPREAD = 0.2  # the drawn mu's range above the planner's (the station's mu_s = 0.1 either side)
SLIP_MIN = 2e-3  # [m/s] the least slip speed at the interior knots (the slip keeps its sign)
START_SLIP_ACCEL = 0.5  # [m/s^2] the least slip acceleration (its way) at the start, for mu_hi
ACCEL_FRACTION = 0.3  # the fraction of the slide's knots over which the slip accelerates
SLIDE_DISTANCE = 0.02  # [m] the regrasp's slide (the transition state's slip stopping 2 cm on)
SLIDE_DURATIONS = (0.2, 0.15, 0.25, 0.3)  # [s] tried in turn
SLIDE_KNOT_STEP = 0.005  # [s]
SLIDE_Q = np.diag([400.0, 400.0, 40.0, 40.0, 4.0, 4.0, 0.4, 0.4])
SLIDE_R = np.diag([1e-2, 1e-2, 1e-2])


def slide_geometry(model: BlockModel, face: int):
    """(d_0x, d_y, w_f): the centre's offset along the plate from the first corner's contact
    location, its height above the plate (h_c) and the face's length."""
    d, xa, xb = face_geometry(model, face, 0.0)
    return float(d[0]), float(d[1]), float(xb - xa)


def _face_terms(model: BlockModel, face: int, z, u, m):
    """The terms both the sliding and the stuck forces need: the centre's offset (d_x, d_y)
    from the face's first corner, the face width w_f, the plate's rate and acceleration, the
    normal force F_n and the tangential balance F_t / m + s'' without friction, in {h}."""
    d0x, d_y, w_f = slide_geometry(model, face)
    s, sd = z[3], z[7]
    tm, tmd, tmdd = z[2], z[6], u[2]
    d_x = s + d0x
    c, sn = m.cos(tm), m.sin(tm)
    a_x, a_y = c * u[0] + sn * u[1], -sn * u[0] + c * u[1]
    F_n = model.mass * (a_y + 2 * tmd * sd + tmdd * d_x - tmd**2 * d_y + model.g * c)
    tangential = a_x - tmdd * d_y - tmd**2 * d_x + model.g * sn
    return s, d_x, d_y, w_f, tmdd, F_n, tangential


def _corner_split(model: BlockModel, s, d_x, d_y, w_f, tmdd, F_t, F_n):
    """(n_a, n_b): the normal force split between the face's corners by the moment balance."""
    n_a = (model.inertia * tmdd - d_y * F_t - (s + w_f - d_x) * F_n) / (-w_f)
    return n_a, F_n - n_a


def slide_forces(model: BlockModel, face: int, sign: float, mu: float, z, u, m=pm):
    """(n_a, n_b, F_t, F_n, s'') of face `face` sliding (sign +1: L, -1: R) with friction mu at
    the state z and hand input u (module doc; scalar-generic)."""
    s, d_x, d_y, w_f, tmdd, F_n, tangential = _face_terms(model, face, z, u, m)
    F_t = sign * mu * F_n
    sdd = F_t / model.mass - tangential
    return (*_corner_split(model, s, d_x, d_y, w_f, tmdd, F_t, F_n), F_t, F_n, sdd)


def stuck_forces(model: BlockModel, face: int, z, u, m=pm):
    """(n_a, n_b, F_t, F_n) the block would need were it stuck (FF) at z with the slip's
    rate (the friction F_t the plate's motion requires, module doc with s'' = 0)."""
    s, d_x, d_y, w_f, tmdd, F_n, tangential = _face_terms(model, face, z, u, m)
    F_t = model.mass * tangential
    return (*_corner_split(model, s, d_x, d_y, w_f, tmdd, F_t, F_n), F_t, F_n)


def slide_dynamics(model: BlockModel, face: int, sign: float, mu: float, z, u, m=pm):
    """z' of the sliding mode (scalar-generic)."""
    sdd = slide_forces(model, face, sign, mu, z, u, m)[4]
    return np.array([z[4], z[5], z[6], z[7], u[0], u[1], u[2], sdd])


def admissible_thetaddot(model: BlockModel, face: int, sign: float, mu: float,
                         normal_force: float, margin: float = 0.0) -> tuple:  # fmt: skip
    """(lo, hi): the plate's angular accelerations theta_m'' [rad/s^2] for which both corners'
    normal forces are >= margin while face `face` slides (sign +1 L, -1 R) with friction mu
    under the total normal force N (module doc); lo > hi if none."""
    _, h_c, w_f = slide_geometry(model, face)
    j, N = model.inertia, float(normal_force)
    lo = (N * (sign * mu * h_c - w_f / 2) + margin * w_f) / j
    hi = (N * (sign * mu * h_c + w_f / 2) - margin * w_f) / j
    return lo, hi


def slide_coordinates(model: BlockModel, face: int, x) -> np.ndarray:
    """z from the block model's 12-state (face `face` on the plate)."""
    x = model.check_state(x)
    _, rho_dot, *_ = model.corner_terms("plate", face, x)
    s = float(model.corner_terms("plate", face, x)[0][0])
    return np.array([x[0], x[1], x[2], s, x[6], x[7], x[8], float(rho_dot[0])])


def slide_state(model: BlockModel, face: int, state: str, z) -> np.ndarray:
    """The 12-state of face `face` in contact state F, L or R at z (F: the slip's rate
    ignored)."""
    z = np.asarray(z, dtype=float)
    return model.place(f"plate.face{face}.{state}", z[0:3], z[4:7], s=z[3], s_dot=z[7])


@dc.dataclass(frozen=True)
class SlidePlan:
    """A sliding-regrasp plan: knot times, states z (N x 8), hand inputs (N x 3), and checks.

    Attributes:
        face, sign, mu: the sliding face, +1 (L) or -1 (R), the plan's friction.
        mu_range: the friction range the domain constraints hold for.
        defect: the largest trapezoid defect.
        force_margin: the least normal force over the knots, for both ends of mu_range, sliding
            and stuck [N].
    """

    face: int
    sign: float
    mu: float
    mu_range: tuple
    times: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    success: bool
    solver: str
    defect: float
    force_margin: float

    @property
    def mode(self) -> str:
        return f"plate.face{self.face}.{'L' if self.sign > 0 else 'R'}"


def domain_margins(model: BlockModel, face: int, sign: float, mu_range, z, u, m=math,
                   stuck: bool = True):  # fmt: skip
    """The slide's domain conditions at a knot (module doc; each >= 0 inside): both normal
    forces sliding at mu_lo and mu_hi, and (`stuck`) stuck. Stuck, the friction is the one FF
    needs; the normal forces are linear in the friction, so the three cover every friction
    between them (the truth's, sliding or stuck, wherever the plan's slip decelerates)."""
    out = []
    for mu in mu_range:
        out += list(slide_forces(model, face, sign, mu, z, u, m)[:2])
    if stuck:
        out += list(stuck_forces(model, face, z, u, m)[:2])
    return out


def plan_slide(
    model: BlockModel,
    x_start,
    *,
    face: int,
    sign: float,
    distance: float = 0.02,
    duration: float = 0.2,
    knots: int = 41,
    mu_range=None,
    force_margin: float | None = None,
    accel_limit: float = 30.0,
    thetaddot_limit: float = 100.0,
    plate_angle_limit: float = 1.0,
) -> SlidePlan:
    """Collocate the slide of face `face` (sign +1 L, -1 R) from x_start (the 12-state, the
    face fixed on the plate, the hand at rest relative to the block) to the slip stopped
    `distance` [m] on, in `duration` [s] (module doc). mu_range: the truth's friction range
    (default (mu, mu + MU_SPREAD), mu the model's); force_margin default 0.1 m g / 4."""
    if face not in range(4):
        raise BlockError(f"face: must be 0..3, got {face!r}")
    if sign not in (1.0, -1.0):
        raise BlockError(f"sign: must be +1 (L) or -1 (R), got {sign!r}")
    if not distance > 0:
        raise BlockError(f"distance: must be > 0, got {distance!r}")
    if not duration > 0:
        raise BlockError(f"duration: must be > 0, got {duration!r}")
    if not isinstance(knots, int) or knots < 3:
        raise BlockError(f"knots: must be an integer >= 3, got {knots!r}")
    mu = model.params.block.mu
    mu_range = (mu, mu + MU_SPREAD) if mu_range is None else tuple(float(v) for v in mu_range)
    if len(mu_range) != 2 or not 0 < mu_range[0] <= mu_range[1]:
        raise BlockError(f"mu_range: must be (lo, hi) with 0 < lo <= hi, got {mu_range!r}")
    if force_margin is None:
        force_margin = 0.025 * model.mass * model.g
    z0 = slide_coordinates(model, face, model.check_state(x_start, "x_start"))
    z0[7] = 0.0
    prog = MathematicalProgram()
    Z = prog.NewContinuousVariables(knots, 8, "z")
    U = prog.NewContinuousVariables(knots, 3, "u")
    h = duration / (knots - 1)
    accelerating = max(1, int(round(ACCEL_FRACTION * (knots - 1))))
    fs = [slide_dynamics(model, face, sign, mu, Z[k], U[k]) for k in range(knots)]
    for k in range(knots - 1):
        for i in range(8):
            prog.AddConstraint(Z[k + 1, i] - Z[k, i] - 0.5 * h * (fs[k][i] + fs[k + 1][i]) == 0)
    prog.AddBoundingBoxConstraint(z0, z0, Z[0])
    s_end = z0[3] - sign * distance
    prog.AddBoundingBoxConstraint([s_end, 0.0], [s_end, 0.0], Z[-1, [3, 7]])
    for k in range(knots):
        prog.AddBoundingBoxConstraint(-accel_limit, accel_limit, U[k, :2])
        prog.AddBoundingBoxConstraint(-thetaddot_limit, thetaddot_limit, U[k, 2])
        prog.AddBoundingBoxConstraint(-plate_angle_limit, plate_angle_limit, Z[k, 2])
        # The slip accelerates (its way) over the first knots, then decelerates: where it
        # decelerates at mu_lo, a truth with more friction may stick (the stuck forces apply).
        decelerating = k >= accelerating
        for expr in domain_margins(model, face, sign, mu_range, Z[k], U[k], pm, decelerating):
            prog.AddConstraint(expr >= force_margin)
        prog.AddConstraint((1 if decelerating else -1) * sign * fs[k][7] >= 0)
        if 0 < k < knots - 1:
            prog.AddConstraint(-sign * Z[k, 7] >= SLIP_MIN)
        prog.AddQuadraticCost(h * (U[k, 0] ** 2 + U[k, 1] ** 2 + 0.01 * U[k, 2] ** 2))
    # It starts sliding its way for every drawn mu (the slip accelerates against the friction).
    sdd_hi = slide_forces(model, face, sign, mu_range[1], Z[0], U[0])[4]
    prog.AddConstraint(-sign * sdd_hi >= START_SLIP_ACCEL)
    # It sticks at the end: the friction FF needs inside the lowest mu's cone.
    _, _, F_t, F_n = stuck_forces(model, face, Z[-1], U[-1])
    prog.AddConstraint(mu_range[0] * F_n - F_t >= force_margin)
    prog.AddConstraint(mu_range[0] * F_n + F_t >= force_margin)
    # Initial guess: the slip a triangle in speed, the hand still, theta_m'' inside the
    # admissible interval of the mu range at the resting normal force.
    tau = np.linspace(0, 1, knots)
    guess = np.tile(z0, (knots, 1))
    guess[:, 3] = z0[3] - sign * distance * (3 * tau**2 - 2 * tau**3)
    guess[:, 7] = -sign * distance * 6 * (tau - tau**2) / duration
    prog.SetInitialGuess(Z, guess)
    N0 = model.mass * model.g * math.cos(z0[2])
    lo = admissible_thetaddot(model, face, sign, mu_range[1], N0)[0]
    hi = admissible_thetaddot(model, face, sign, mu_range[0], N0)[1]
    prog.SetInitialGuess(U, np.tile([0.0, 0.0, 0.5 * (lo + hi)], (knots, 1)))
    result = Solve(prog)
    Zs, Us = result.GetSolution(Z), result.GetSolution(U)
    defect = 0.0
    for k in range(knots - 1):
        f0 = slide_dynamics(model, face, sign, mu, Zs[k], Us[k], math)
        f1 = slide_dynamics(model, face, sign, mu, Zs[k + 1], Us[k + 1], math)
        defect = max(defect, float(np.max(np.abs(Zs[k + 1] - Zs[k] - 0.5 * h * (f0 + f1)))))
    margin = min(min(domain_margins(model, face, sign, mu_range, Zs[k], Us[k], math,
                                    k >= accelerating)) for k in range(knots))  # fmt: skip
    return SlidePlan(face, float(sign), mu, mu_range, np.linspace(0, duration, knots), Zs, Us,
                     bool(result.is_success()), result.get_solver_id().name(), defect,
                     float(margin))  # fmt: skip


def plan_regrasp(model: BlockModel, x_start, mode: str, *, distance: float = SLIDE_DISTANCE,
                 **kwargs) -> SlidePlan:  # fmt: skip
    """The sliding regrasp in `mode` (plate.face{k}.L or .R) from x_start: `plan_slide` over
    `distance`, the durations SLIDE_DURATIONS tried until one succeeds (else the last)."""
    cm = parse_mode(mode)
    if cm.surface != "plate" or cm.feature != "face" or cm.state not in "LR":
        raise BlockError(f"mode: a sliding face on the plate (plate.face<k>.L/R), got {mode!r}")
    plan = None
    for duration in SLIDE_DURATIONS:
        plan = plan_slide(model, x_start, face=cm.index, sign=cm.slide_sign,
                          distance=distance, duration=duration,
                          knots=int(round(duration / SLIDE_KNOT_STEP)) + 1, **kwargs)  # fmt: skip
        if plan.success and plan.defect < 1e-6:
            break
    return plan


def _jacobians(model, plan: SlidePlan, z, u, eps=1e-6):
    f = lambda zz, uu: slide_dynamics(model, plan.face, plan.sign, plan.mu, zz, uu, math)  # noqa: E731
    A, B = np.zeros((8, 8)), np.zeros((8, 3))
    for i in range(8):
        d = np.zeros(8)
        d[i] = eps
        A[:, i] = (f(z + d, u) - f(z - d, u)) / (2 * eps)
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        B[:, i] = (f(z, u + d) - f(z, u - d)) / (2 * eps)
    return A, B


def slide_tvlqr(model: BlockModel, plan: SlidePlan, Q=SLIDE_Q, R=SLIDE_R, Qf=None):
    """Discrete TVLQR along the slide (z_{k+1} = z_k + h f linearized at the knots; final cost
    Qf, default 10 Q). Returns the gains (N x 3 x 8)."""
    N = len(plan.times)
    h = float(plan.times[1] - plan.times[0])
    S = np.asarray(Qf if Qf is not None else 10 * Q, float)
    K = np.zeros((N, 3, 8))
    for k in range(N - 1, -1, -1):
        A, B = _jacobians(model, plan, plan.states[k], plan.inputs[k])
        Ad, Bd = np.eye(8) + h * A, h * B
        K[k] = np.linalg.solve(R * h + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
        S = Q * h + Ad.T @ S @ (Ad - Bd @ K[k])
    return K


def slide_estimate(model: BlockModel, face: int, x_hand, frames, t: float):
    """z from the hand's encoders and the camera's frames [(capture time, block pose)]: the
    pose fitted (least squares, a line) to the frames and extrapolated to t, s and s' from the
    face's first corner on the plate; None with fewer than 3 frames."""
    if len(frames) < 3:
        return None
    times = np.array([f[0] for f in frames])
    poses = np.array([f[1] for f in frames])
    slope = np.polyfit(times - times[-1], poses, 1)
    x = np.array(x_hand, dtype=float)
    x[3:6] = slope[1] + slope[0] * (t - times[-1])
    x[9:12] = slope[0]
    return slide_coordinates(model, face, x)


def slide_command(z_ref, u_ref, gain, z_est, *, accel_limit: float = 30.0,
                  thetaddot_limit: float = 100.0) -> np.ndarray:  # fmt: skip
    """TVLQR in the slide's coordinates: u_ref - K (z_est - z_ref), the hand's accelerations
    saturated (the projection's contact part, a command tipping the block pulled back towards
    u_ref, is `block_plan.project_grasp` in the sliding mode)."""
    u = np.asarray(u_ref, float) - np.asarray(gain) @ (np.asarray(z_est, float) - z_ref)
    u[:2] = np.clip(u[:2], -accel_limit, accel_limit)
    u[2] = float(np.clip(u[2], -thetaddot_limit, thetaddot_limit))
    return u


__all__ = [
    "MU_SPREAD",
    "SLIDE_STATE_NAMES",
    "SlidePlan",
    "admissible_thetaddot",
    "domain_margins",
    "plan_regrasp",
    "plan_slide",
    "slide_command",
    "slide_coordinates",
    "slide_dynamics",
    "slide_estimate",
    "slide_forces",
    "slide_geometry",
    "slide_state",
    "slide_tvlqr",
    "stuck_forces",
]
