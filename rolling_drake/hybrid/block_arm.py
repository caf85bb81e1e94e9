"""The block on the plate of RD-6's planar 3R arm, torque coupled (RD-8's experiment truth):
the arm's joints and the block through the block's contact modes, solved together exactly.

State z (12, `BLOCK_ARM_STATE_NAMES`): the joint angles q and rates v (shoulder, elbow, wrist;
`dynamics.planar_arm` conventions) and the block's pose q_o = (x_o, y_o, theta_o) in T and its
rates. Input: the joint torques tau [N m] (clipped at the arm's limits). The hand's pose and
rates follow from the joints (`block_state`: the block model's 12-state x, with
q_m = (x_m, y_m, theta_m) = (x, y, phi) of H and q_m' = J_m v).

Continuous modes. With the arm's closed-form terms (`closed_form_arm_terms`: M, bias = C v -
tau_g, J, Jdot v in the rows (w_z, v_x, v_y)) and J_m = P J, P the row order (x, y, theta), the
hand's acceleration is u = q_m'' = J_m v' + P Jdot v. The block's mode rows (`BlockModel.
constraint_terms`: C q_o'' + C_m u + b = 0, its forces on the block W lambda) put the force
W_m lambda on the hand's coordinates q_m, W_m's columns A_m^T (1 row) for a fixed row and
A_m^T (s mu, 1) for a sliding one: the plate's material point under the corner moves at
-A_m q_m' in the surface frame and feels the reaction -f, so its generalized force is
A_m^T f. The arm feels J^T w with w = P^T W_m lambda (tau_z about H, f_x, f_y in T). Together,
one linear solve (6 + rows unknowns):
  [[M_o, 0,          -W       ]   [q_o'']   [(0, -m g, 0)            ]
   [0,   M,          -J_m^T W_m] . [v'   ] = [tau - bias              ]
   [C,   C_m J_m,    0        ]]  [lambda]   [-(b + C_m P Jdot v)     ]
(symmetric when no row slides: the Lagrange multipliers of the joint system). Given the hand's
acceleration u of the solution, the block's own KKT (`BlockModel.solve(mode, x, u)`) returns
the same q_o'' and lambda (its system is the third block row with u known), so every domain
condition and guard of the block's map is evaluated at the realized u; a guard's target is
taken when its forces fit at the target's own coupled u. On the fixed ledge C_m = 0 and
W_m = 0: the arm moves alone (M v' + bias = tau), as in flight.

Impacts (a corner landing on the plate): the same system at the velocity level, plastic,
  [[M_o, 0, -W], [0, M, -J_m^T W_m], [C, C_m J_m, 0]] [q_o'^+; v^+; P] = [M_o q_o'^-; M v^-; 0],
so the hand's velocity jumps by J_m M^-1 J_m^T W_m P (the arm's inverse effective mass at the
contact); as the links grow heavy v^+ -> v^- and it is the block model's fixed-hand impact.
Its consistency rules are the block model's (`impact_fits`): the impulses in the target's cone
(F) or on its edge with the slip kept (L, R), other touching corners separate, a face landing
at most `capture_speed` fast is a catch.

Evaluation (RD-8's trial runs ~5 coupled solves per 1 ms tick): the corners' terms in scalar
arithmetic (`corner_rows`, `row_lists`, `state_witnesses`), the matrix assembled from float
lists and LU-factored once per (mode, z) (LAPACK getrf; a step's end state is the next step's
start under a new torque, so the factors are reused, getrs), the last MEMO_SIZE states,
matrices and solutions remembered, inputs checked once per new value. The same numbers as the
dense system above to ~1e-15 (tests/test_block_arm_fast.py).
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
from scipy.linalg.lapack import dgesv, dgetrf, dgetrs

from rolling_drake.config.station import PlanarArmParams
from rolling_drake.dynamics.planar_arm import (
    PlanarArm,
    closed_form_arm_terms,
    joint_positions_from_hand_pose,
)
from rolling_drake.hybrid.block import (
    SURFACES,
    BlockError,
    BlockModel,
    ContactMode,
    ContactSolution,
    parse_mode,
)
from rolling_drake.hybrid.framework import Guard, Mode, TransitionMap

BLOCK_ARM_STATE_NAMES = (
    "q_shoulder", "q_elbow", "q_wrist", "v_shoulder", "v_elbow", "v_wrist",
    "x_o", "y_o", "theta_o", "xdot_o", "ydot_o", "thetadot_o",
)  # fmt: skip
TO_HAND = [1, 2, 0]  # P: rows (w_z, v_x, v_y) of the arm's task space -> (x, y, theta) of q_m
MEMO_SIZE = 16  # coupled solutions remembered (a step's witnesses and stages repeat states)
SINGULAR_SIZE = 1e9  # a solution component this large: a (near-)singular KKT system


@dc.dataclass(frozen=True)
class CoupledSolution(ContactSolution):
    """A mode's coupled solution (a ContactSolution: the block's q_o'' and its row forces).

    Attributes:
        vdot: the joint accelerations [rad/s^2] (the joint velocities after an impact).
        hand_acceleration: u = (x_m'', y_m'', theta_m'') in T realized by the arm (the hand's
            velocity after an impact).
        torque: the joint torques applied (clipped at the limits) [N m].
        plate_wrench: (tau_z about H [N m], f_x, f_y [N]) in T that the block applies to the
            plate (an impulse [N m s, N s] after an impact).
    """

    vdot: np.ndarray = None
    hand_acceleration: np.ndarray = None
    torque: np.ndarray = None
    plate_wrench: np.ndarray = None


def corner_rows(block: BlockModel, surface: str, corner: int, x) -> tuple:
    """`BlockModel.corner_terms` (rho, rho', A_o, A_m, b) in scalar arithmetic, as 16 floats:
    rho_t, rho_n, rho_t', rho_n', A_o's rows (t then n, 3 each), A_m's rows, b_t, b_n (the same
    numbers, tested; several times faster than 2-vectors, for the coupled solve's inner loop).
    x: the block model's 12-state (a list or an array)."""
    if surface == "plate":
        px, py, th, vx, vy, w = x[0], x[1], x[2], x[6], x[7], x[8]
    else:
        ledge = block.params.ledge
        px, py, th, vx, vy, w = ledge.x_min, ledge.top, 0.0, 0.0, 0.0, 0.0
    cs, ss = math.cos(th), math.sin(th)
    co, so = math.cos(x[5]), math.sin(x[5])
    r0, r1 = block.corner_offsets[corner].tolist()
    rx, ry = co * r0 - so * r1, so * r0 + co * r1
    dx, dy = x[3] + rx - px, x[4] + ry - py
    rho_t, rho_n = cs * dx + ss * dy, -ss * dx + cs * dy
    # A_o = R_s^T [I, S r_T] with S r_T = (-r_y, r_x); A_m = [-R_s^T, -S rho].
    a02, a12 = -cs * ry + ss * rx, ss * ry + cs * rx
    if surface == "plate":
        A_m = (-cs, -ss, rho_n, ss, -cs, -rho_t)
    else:
        A_m = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    wo = x[11]
    vt = cs * x[9] + ss * x[10] + a02 * wo - cs * vx - ss * vy + rho_n * w
    vn = -ss * x[9] + cs * x[10] + a12 * wo + ss * vx - cs * vy - rho_t * w
    # b = -theta_o'^2 R_s^T r_T - 2 theta_s' S rho' + theta_s'^2 rho, S rho' = (-v_n, v_t).
    rs_t, rs_n = cs * rx + ss * ry, -ss * rx + cs * ry
    b_t = -wo * wo * rs_t + 2 * w * vn + w * w * rho_t
    b_n = -wo * wo * rs_n - 2 * w * vt + w * w * rho_n
    return (rho_t, rho_n, vt, vn, cs, ss, a02, -ss, cs, a12, *A_m, b_t, b_n)


def row_tuple(mode: ContactMode) -> tuple:
    """`ContactMode.rows`, remembered per mode name."""
    rows = _ROWS.get(mode.name)
    if rows is None:
        rows = _ROWS[mode.name] = mode.rows
    return rows


def row_layout(mode: ContactMode) -> tuple:
    """The mode's rows as (corner, axis index: 0 for t, 1 for n), remembered per mode name."""
    layout = _LAYOUTS.get(mode.name)
    if layout is None:
        layout = tuple((c, 0 if a == "t" else 1) for c, a in row_tuple(mode))
        _LAYOUTS[mode.name] = layout
    return layout


_LAYOUTS: dict = {}
_ROWS: dict = {}
_MODES: dict = {}


def as_mode(mode) -> ContactMode:
    """`parse_mode` remembered per name (a ContactMode passes through)."""
    if isinstance(mode, ContactMode):
        return mode
    if not isinstance(mode, str):
        raise BlockError(f"mode: expected a mode name or a ContactMode, got {mode!r}")
    parsed = _MODES.get(mode)
    if parsed is None:
        parsed = _MODES[mode] = parse_mode(mode)
    return parsed


def row_lists(block: BlockModel, mode: ContactMode, x) -> tuple:
    """The mode's rows at the block model's state x, as lists of floats (as
    `BlockModel.constraint_terms`, each corner's terms evaluated once): C's and C_m's rows, b,
    W's columns and W_m's, the generalized force on the hand's (x_m, y_m, theta_m) per unit row
    multiplier (module doc; zero on the ledge)."""
    xl = x.tolist() if isinstance(x, np.ndarray) else x
    terms = {c: corner_rows(block, mode.surface, c, xl) for c in mode.corners}
    C, Cm, bb, W, Wm = [], [], [], [], []
    fixed = mode.state == "F"
    smu = mode.slide_sign * block.mu(mode.surface) if mode.surface else 0.0
    for corner, j in row_layout(mode):
        r = terms[corner]
        a_o, a_m = r[4 + 3 * j : 7 + 3 * j], r[10 + 3 * j : 13 + 3 * j]
        C.append(a_o)
        Cm.append(a_m)
        bb.append(r[16 + j])
        if fixed:
            W.append(a_o)
            Wm.append(a_m)
        else:  # A^T (s mu, 1)
            W.append(tuple(r[4 + i] * smu + r[7 + i] for i in range(3)))
            Wm.append(tuple(r[10 + i] * smu + r[13 + i] for i in range(3)))
    return C, Cm, bb, W, Wm


def kkt_solve(mode: ContactMode, K, rhs) -> np.ndarray:
    """K^-1 rhs, or a BlockError naming the mode when K is (near-)singular."""
    try:
        y = np.linalg.solve(K, rhs)
    except np.linalg.LinAlgError:
        y = None
    # A NaN fails the comparison too.
    if y is None or not np.abs(y).max() <= SINGULAR_SIZE:
        raise singular_error(mode)
    return y


def singular_error(mode: ContactMode) -> BlockError:
    """The BlockError of a (near-)singular coupled system in `mode`."""
    return BlockError(
        f"mode {mode.name}: the coupled KKT system is singular (Painleve's paradox or "
        "dependent rows)"
    )


def plate_wrench(block: BlockModel, mode, x, u) -> np.ndarray:
    """The wrench (tau_z about H, f_x, f_y) in T the block applies to the plate in `mode` at
    the block model's state x with hand acceleration u (zero off the plate): the prediction
    a joint-level controller feeds forward. The block's mode KKT (`BlockModel.solve`, tested
    equal), solved here on `row_lists`."""
    mode = as_mode(mode)
    if mode.surface != "plate":
        return np.zeros(3)
    x, u = block.check_state(x), block.check_input(u)
    C, Cm, bb, W, Wm = row_lists(block, mode, x)
    k, R, ul = len(bb), range(3), u.tolist()
    M_o = block.M.tolist()
    K = [[*M_o[a], *(-w[a] for w in W)] for a in R] + [[*c, *([0.0] * k)] for c in C]
    rhs = [0.0, -block.mass * block.g, 0.0]
    rhs += [-(cm[0] * ul[0] + cm[1] * ul[1] + cm[2] * ul[2] + b)
            for cm, b in zip(Cm, bb, strict=True)]  # fmt: skip
    _, _, y, info = dgesv(np.array(K), np.array(rhs))
    lam = y.tolist()[3:]
    if info != 0 or not max(map(abs, y.tolist())) <= SINGULAR_SIZE:  # a NaN fails too
        raise singular_error(mode)
    F = [sum(wm[a] * v for wm, v in zip(Wm, lam, strict=True)) for a in R]
    return np.array([F[2], F[0], F[1]])


def wrench_in_hand_frame(phi: float, wrench_T) -> np.ndarray:
    """(tau_z, f_x, f_y) in T -> (tau_y, f_x, f_z) in {h} (the inverse of
    `planar_arm.table_wrench_from_body`: tau_y = -tau_z, f_h = R(phi)^T f_T)."""
    tau_z, fx, fy = wrench_T
    c, s = math.cos(phi), math.sin(phi)
    return np.array([-tau_z, c * fx + s * fy, -s * fx + c * fy])


def _float_array(a) -> bool:
    return type(a) is np.ndarray and a.dtype == np.float64


def state_witnesses(block: BlockModel, mode: ContactMode, x) -> dict:
    """`BlockModel.state_witnesses` (the same conditions, names and order; tested equal) on
    `corner_rows`: scalar arithmetic for the coupled step's inner loop."""
    xl = x.tolist() if isinstance(x, np.ndarray) else x
    half, length = block.half_plate, block.ledge_length

    def margin(surface, t):  # BlockModel.edge_margin
        return half - abs(t) if surface == "plate" else min(t, length - t)

    out = {}
    if mode.surface is None:
        for c in range(4):
            for surface in SURFACES:
                r = corner_rows(block, surface, c, xl)
                out[f"{surface}_touchdown_c{c}"] = r[1] + max(0.0, -margin(surface, r[0]))
        return out
    surface = mode.surface
    rows = {c: corner_rows(block, surface, c, xl) for c in mode.corners}
    for c in mode.corners:
        out[f"off_edge_c{c}"] = margin(surface, rows[c][0])
    if mode.feature == "corner":
        for n in ((mode.index + 1) % 4, (mode.index - 1) % 4):
            r = corner_rows(block, surface, n, xl)
            m = margin(surface, r[0])
            out[f"touchdown_c{n}"] = r[1] + max(0.0, -m)
            out[f"over_edge_c{n}"] = r[1] + max(0.0, m)
    if mode.state != "F":
        out["slip_stopped"] = -mode.slide_sign * rows[mode.corners[0]][2]
    return out


class BlockArmModel:
    """The block (its `BlockModel`: modes, guards, domains) on the torque-driven arm.

    Args:
        block: the block's model (the trial's truth).
        arm: the PlanarArm (its params give the closed-form terms and the limits).
        arm_terms: (q, v) -> ArmTerms or None, a faster evaluation of the same closed-form
            terms (e.g. `compiled.station.CompiledArmTerms(arm.params).terms`); None, or a
            None result: `closed_form_arm_terms`.
    """

    def __init__(self, block: BlockModel, arm: PlanarArm, arm_terms=None):
        if not isinstance(block, BlockModel):
            raise BlockError(f"block: expected a BlockModel, got {type(block).__name__}")
        if not isinstance(arm, PlanarArm):
            raise BlockError(f"arm: expected a PlanarArm, got {type(arm).__name__}")
        self.block = block
        self.arm = arm
        self.params: PlanarArmParams = arm.params
        self.torque_limits = np.asarray(self.params.torque_limits, dtype=float)
        self.velocity_limits = np.asarray(self.params.velocity_limits, dtype=float)
        self._fast_terms = arm_terms
        self._lower_torque = -self.torque_limits
        self._weight = -block.mass * block.g
        self._mo_rows = block.M.tolist()
        self._memo: dict = {}
        self._points: dict = {}
        self._systems: dict = {}
        self._state_memo = (None, None)

    # ---- states ------------------------------------------------------------------------------
    def check_state(self, z, name: str = "z") -> np.ndarray:
        if type(z) is not np.ndarray or z.dtype != np.float64:
            z = np.asarray(z, dtype=float)
        if z.shape != (12,):
            raise BlockError(f"{name}: expected 12 numbers {BLOCK_ARM_STATE_NAMES}, got {z.shape}")
        if not np.isfinite(z).all():
            raise BlockError(f"{name}: must be finite, got {list(z)}")
        return z

    def _point(self, z):
        """(ArmTerms, the block model's 12-state, the same as a list) at a checked z (the last
        MEMO_SIZE remembered: a step's stages and witnesses repeat states)."""
        key = z.tobytes()
        point = self._points.get(key)
        if point is None:
            terms = self._fast_terms(z[0:3], z[3:6]) if self._fast_terms is not None else None
            if terms is None:
                terms = closed_form_arm_terms(self.params, z[0:3].tolist(), z[3:6].tolist())
            (phi, px, py), (w, vx, vy) = terms.pose.tolist(), terms.velocity.tolist()
            zl = z.tolist()
            xl = [px, py, phi, *zl[6:9], vx, vy, w, *zl[9:12]]
            if len(self._points) >= MEMO_SIZE:
                self._points.clear()
            point = self._points[key] = (terms, np.array(xl), xl)
        return point

    def arm_terms(self, z):
        """The arm's ArmTerms at z's joints."""
        return self._point(self.check_state(z))[0]

    def block_state(self, z, terms=None) -> np.ndarray:
        """The block model's 12-state: the hand (x, y, phi) of H and its rates from the joints,
        then the block's pose and rates."""
        z = self.check_state(z)
        if terms is None:
            return self._point(z)[1].copy()
        return np.concatenate([terms.pose[TO_HAND], z[6:9], terms.velocity[TO_HAND], z[9:12]])

    def state_from_block(self, x, elbow_sign: float = -1.0) -> np.ndarray:
        """z from the block model's 12-state x: the joints by inverse kinematics (elbow
        `elbow_sign`, -1 at home), their rates from J_m v = q_m'."""
        x = self.block.check_state(x)
        q = joint_positions_from_hand_pose(self.arm, x[[2, 0, 1]], elbow_sign)
        J = closed_form_arm_terms(self.params, q.tolist(), [0.0, 0.0, 0.0]).J
        v = np.linalg.solve(J, x[[8, 6, 7]])
        return np.concatenate([q, v, x[3:6], x[9:12]])

    def saturate(self, tau) -> np.ndarray:
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (3,) or not np.isfinite(tau).all():
            raise BlockError(f"tau: expected 3 finite joint torques [N m], got {tau!r}")
        return np.minimum(np.maximum(tau, self._lower_torque), self.torque_limits)

    # ---- the coupled solve ---------------------------------------------------------------------
    def _system(self, mode: ContactMode, z):
        """The coupled matrix K (module doc) at a checked z, with its right-hand side's parts
        without tau (a list: tau is added to entries 3..5), J_m's and W_m's rows and P Jdot v
        (lists)."""
        terms, _, xl = self._point(z)
        J, jdv = terms.J.tolist(), terms.Jdot_v.tolist()
        Jm, jdv_m = [J[1], J[2], J[0]], [jdv[1], jdv[2], jdv[0]]
        j0, j1, j2 = Jm
        C, Cm, bb, W, Wm = row_lists(self.block, mode, xl)
        k = len(bb)
        M, bias = terms.M.tolist(), terms.bias.tolist()
        # Columns 6.. of the top rows: -W and -J_m^T W_m; C_m J_m in the bottom rows (unrolled:
        # list arithmetic on 3-vectors).
        nW = [(-w0, -w1, -w2) for w0, w1, w2 in W]
        G = [(-(j0[0] * v0 + j1[0] * v1 + j2[0] * v2), -(j0[1] * v0 + j1[1] * v1 + j2[1] * v2),
              -(j0[2] * v0 + j1[2] * v1 + j2[2] * v2)) for v0, v1, v2 in Wm]  # fmt: skip
        H = [[m0 * j0[0] + m1 * j1[0] + m2 * j2[0], m0 * j0[1] + m1 * j1[1] + m2 * j2[1],
              m0 * j0[2] + m1 * j1[2] + m2 * j2[2]] for m0, m1, m2 in Cm]  # fmt: skip
        empty = ((), (), ())
        nW_rows, G_rows = list(zip(*nW, strict=True)) or empty, list(zip(*G, strict=True)) or empty
        zero3, zeros = [0.0, 0.0, 0.0], [0.0] * k
        M_o = self._mo_rows
        K = [M_o[a] + zero3 + list(nW_rows[a]) for a in range(3)]
        K += [zero3 + M[a] + list(G_rows[a]) for a in range(3)]
        K += [list(c) + h + zeros for c, h in zip(C, H, strict=True)]
        rhs = [0.0, self._weight, 0.0, -bias[0], -bias[1], -bias[2]]
        rhs += [-(b + m0 * jdv_m[0] + m1 * jdv_m[1] + m2 * jdv_m[2])
                for b, (m0, m1, m2) in zip(bb, Cm, strict=True)]  # fmt: skip
        Wm_rows = list(zip(*Wm, strict=True)) or empty
        return np.array(K), rhs, Jm, jdv_m, Wm_rows

    def _factored(self, mode: ContactMode, z):
        """`_system` with K's LU factors (LAPACK getrf), the last MEMO_SIZE remembered (the
        torque changes at a step's end state, the matrix does not)."""
        key = (mode.name, z.tobytes())
        system = self._systems.get(key)
        if system is None:
            K, rhs, Jm, jdv_m, Wm_rows = self._system(mode, z)
            lu, piv, info = dgetrf(K)
            if info != 0:
                raise singular_error(mode)
            if len(self._systems) >= MEMO_SIZE:
                self._systems.clear()
            system = self._systems[key] = (lu, piv, rhs, Jm, jdv_m, Wm_rows)
        return system

    def solve(self, mode, z, tau) -> CoupledSolution:
        """The coupled accelerations and forces in `mode` at z under the torques tau."""
        mode = as_mode(mode)
        # Remembered by the raw inputs' bytes (float arrays only): a hit was checked before.
        key = None
        if _float_array(z) and _float_array(tau):
            key = (mode.name, z.tobytes(), tau.tobytes())
            memo = self._memo.get(key)
            if memo is not None:
                return memo
        z = self.check_state(z)
        raw, tau = tau, self.saturate(tau)
        if key is None:
            key = (mode.name, z.tobytes(), raw.tobytes() if _float_array(raw) else tau.tobytes())
        lu, piv, rhs, Jm, jdv_m, Wm_rows = self._factored(mode, z)
        rhs = rhs.copy()
        t0, t1, t2 = tau.tolist()
        rhs[3] += t0  # -bias + tau: tau - bias exactly
        rhs[4] += t1
        rhs[5] += t2
        y, info = dgetrs(lu, piv, np.array(rhs))
        yl = y.tolist()
        if info != 0 or not max(map(abs, yl)) <= SINGULAR_SIZE:  # a NaN fails too
            raise singular_error(mode)
        vd, lam = yl[3:6], yl[6:]
        u = [r[0] * vd[0] + r[1] * vd[1] + r[2] * vd[2] + j for r, j in zip(Jm, jdv_m, strict=True)]
        F = [sum(w * v for w, v in zip(row, lam, strict=True)) for row in Wm_rows]
        out = np.array([*u, F[2], F[0], F[1]])
        sol = CoupledSolution(y[0:3], row_tuple(mode), y[6:], y[3:6], out[0:3], tau, out[3:6])
        if len(self._memo) >= MEMO_SIZE:
            self._memo.clear()
        self._memo[key] = sol
        return sol

    def derivative(self, mode, z, tau) -> np.ndarray:
        """z' = (v, v', q_o', q_o'') in the mode (z on the mode's constraints)."""
        sol = self.solve(mode, z, tau)
        return np.concatenate([z[3:6], sol.vdot, z[9:12], sol.qdd_o])

    def hand_acceleration(self, mode, z, tau) -> np.ndarray:
        return self.solve(mode, z, tau).hand_acceleration

    # ---- domains (the block model's, at the realized hand acceleration) ------------------------
    def force_witnesses(self, mode, sol) -> dict:
        return self.block.force_witnesses(as_mode(mode), sol)

    def witnesses(self, mode, z, tau) -> dict:
        """The block's domain conditions (> 0 inside) at z under tau, by guard name (its state
        conditions, `state_witnesses`, remembered for the last (mode, z): a step's end is the
        next one's start)."""
        mode = as_mode(mode)
        z = self.check_state(z)
        key = (mode.name, z.tobytes())
        if key != self._state_memo[0]:
            self._state_memo = (key, state_witnesses(self.block, mode, self._point(z)[2]))
        out = dict(self._state_memo[1])
        if mode.surface is not None:
            out.update(self.force_witnesses(mode, self.solve(mode, z, tau)))
        return out

    def fits(self, mode, z, tau, tol: float = 1e-9) -> bool:
        """The block model's `fits` at the hand acceleration the arm realizes in `mode`."""
        mode = as_mode(mode)
        if mode.surface is None:
            return True
        try:
            u = self.hand_acceleration(mode, z, tau)
        except BlockError:
            return False
        return self.block.fits(mode, self.block_state(z), u, tol)

    # ---- impacts ------------------------------------------------------------------------------
    def impact(self, mode, z) -> CoupledSolution:
        """The plastic impact into `mode` through the arm (module doc): qdd_o holds the block's
        velocity after, vdot the joints', multipliers the impulses on the block."""
        mode = as_mode(mode)
        z = self.check_state(z)
        terms = self.arm_terms(z)
        if mode.surface is None:
            return CoupledSolution(z[9:12].copy(), (), np.zeros(0), z[3:6].copy(),
                                   terms.velocity[TO_HAND], np.zeros(3), np.zeros(3))  # fmt: skip
        K, _, Jm, _, Wm = self._system(mode, z)
        Jm, Wm = np.array(Jm), np.array(Wm)
        rhs = np.concatenate([self.block.M @ z[9:12], terms.M @ z[3:6], np.zeros(len(mode.rows))])
        y = kkt_solve(mode, K, rhs)
        P = y[6:]
        F = Wm @ P
        return CoupledSolution(y[0:3], mode.rows, P, y[3:6], Jm @ y[3:6], np.zeros(3), F[[2, 0, 1]])

    def impact_reset(self, mode, z) -> np.ndarray:
        sol = self.impact(mode, z)
        z_plus = np.array(z, dtype=float)
        z_plus[3:6], z_plus[9:12] = sol.vdot, sol.qdd_o
        return z_plus

    def impact_fits(self, mode, z, tol: float = 1e-9) -> bool:
        """`BlockModel.impact_fits`'s rules with the arm-coupled impact (module doc)."""
        mode = as_mode(mode)

        def impact():
            return self.impact(mode, z), self.block_state(self.impact_reset(mode, z))

        return self.block.impact_fits(mode, self.block_state(z), tol, impact=impact)

    # ---- the transition map -------------------------------------------------------------------
    def transition_map(self) -> TransitionMap:
        """The block's TransitionMap on the coupled state and the torque input: the same modes
        and guards, witnesses at the realized hand acceleration, a target's force condition at
        its own coupled solution, impacts through the arm."""
        nodes = []
        for node in self.block.transition_map().modes.values():
            if node.terminal:
                nodes.append(node)
                continue
            guards = [self._guard(g, node) for g in node.guards]
            dynamics = None
            if not node.instantaneous:
                dynamics = self._dynamics(parse_mode(node.name))
            nodes.append(Mode(node.name, dynamics, guards, node.instantaneous, node.description))
        return TransitionMap(nodes, initial=[m.name for m in self.block.modes()])

    def _dynamics(self, mode):
        return lambda z, tau: self.derivative(mode, z, tau)

    def _guard(self, g: Guard, node: Mode) -> Guard:
        if node.instantaneous:
            if g.name == "released":
                return g
            target = parse_mode(g.target)
            return dc.replace(
                g,
                reset=lambda z, tau, m=target: self.impact_reset(m, z),
                condition=lambda z, tau, m=target: self.impact_fits(m, z),
            )
        source = parse_mode(node.name)
        condition = None
        if g.condition is not None:
            target = parse_mode(g.target)
            condition = lambda z, tau, m=target: self.fits(m, z, tau)  # noqa: E731
        witness = lambda z, tau, n=g.name: self.witnesses(source, z, tau)[n]  # noqa: E731
        return dc.replace(g, witness=witness, condition=condition)
