"""A block on the manipulator's plate and a ledge (thesis Ch. 2.5, RD-8): contact modes,
their constraints, dynamics, domains, guards and resets, on the `framework` data types.

State and input (15 dimensions, as the thesis counts them):
  x = (x_m, y_m, theta_m, x_o, y_o, theta_o, and their rates) in the table frame T: q_m the pose
  of RD-6's hand frame H (the centre of the plate's top surface, so h_m = 0 in Eq 2.1), q_o the
  block's centre and angle; u = (x_m'', y_m'', theta_m'') in T: the hand is acceleration
  controlled (`station_hand_input` maps u to RD-6's body-twist derivative in {h}).

Contacts. A surface is a line with a frame (origin p_s, angle theta_s): the plate (H, theta_m,
moving) or the ledge's top ((x_min, top), 0, fixed). For corner r (in B) the relative position
in the surface frame is rho = R(theta_s)^T (p_o + R(theta_o) r - p_s): rho_t the contact
location along the surface (the thesis's w_c), rho_n the gap. Differentiating twice,
  rho'' = A_o q_o'' + A_m q_s'' + b,  A_o = R_s^T [I, S R_o r],  A_m = [-R_s^T, -S rho],
  b = -theta_o'^2 R_s^T R_o r - 2 theta_s' S rho' + theta_s'^2 rho,   S = [[0, -1], [1, 0]],
and rho' = A_o q_o' + A_m q_s' (the Pfaffian rows A(q) q' = 0; Eq 2.2 is A for a fixed corner).
A contact force (f_t, f_n) in the surface frame acts on the block as the generalized force
A_o^T (f_t, f_n) = (f_T, r x f_T).

Modes: a feature of the block (corner k or face k, joining corners k and k+1) on a surface,
fixed (F: rho_t, rho_n rows) or sliding left (L: rho_t' < 0, the friction on the block +mu f_n
along the surface) or right (R); plus free flight. Face k lies on a surface at
theta_o - theta_s = -k pi/2, its corner k on the left. With the KKT system of the mode's rows
  [[M, -W], [C, 0]] [q_o''; lambda] = [(0, -m g, 0); -(C_m u + b)]
(W = C^T for fixed rows; a sliding row's column is A_o^T (s mu, 1), s = +1 for L, -1 for R),
a mode's dynamics are q_o'' and its domain is lambda in the friction cone. The plastic impact
into a mode is the same system at the velocity level:
  [[M, -W], [C, 0]] [q_o'^+; P] = [M q_o'^-; -C_m q_s'],
taken when the impulses fit the target's cone (or slide its way) and any other touching corner
separates (a rocking block's pivot switch); a face landing at most `capture_speed` fast is a
catch (the block sticks flat: the limit of the Zeno sequence of rocking impacts).

Fig 2.3's names (two corners of face 0): NN flight, FF face0.F, FN corner0.F, NF corner1.F,
LN/RN corner0.L/R, NL/NR corner1.L/R, LL/RR face0.L/R (`FIG_2_3`).

Eq 2.3 (rolling about a fixed corner, derived in `rolling_object_acceleration`): with the
contact force on the two edges of the friction cone, f = f_l e_l + f_r e_r, e_l (e_r) at the
angle theta_c = arctan(1/mu) from the surface's -x (+x) direction,
  x_o''     = (-cos(theta_c - theta_m) f_l + cos(theta_c + theta_m) f_r) / m_o
  y_o''     = ( sin(theta_c - theta_m) f_l + sin(theta_c + theta_m) f_r) / m_o - g
  theta_o'' = l_o (sin(theta_m - psi - theta_c) f_l + sin(psi - theta_m - theta_c) f_r) / j_o
with psi = theta_o + theta_lo the angle of the corner-to-centre line. This is the OCR's matrix
with its theta_mu read as the cone edge's angle from the surface, arctan(1/mu) (the OCR's text
says arctan(mu) from the normal: the same edges only if the angle is measured from the
surface), and gravity along -y_T (g > 0). f_l, f_r >= 0 is the cone.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from rolling_drake.dynamics.planar_arm import (
    body_acceleration_from_table,
    body_twist_from_table_velocity,
)
from rolling_drake.hybrid.block_params import BlockTaskParams
from rolling_drake.hybrid.framework import Guard, HybridError, Mode, TransitionMap

STATE_NAMES = (
    "x_m", "y_m", "theta_m", "x_o", "y_o", "theta_o",
    "xdot_m", "ydot_m", "thetadot_m", "xdot_o", "ydot_o", "thetadot_o",
)  # fmt: skip
INPUT_NAMES = ("xddot_m", "yddot_m", "thetaddot_m")
STATE_CONTROL_DIMENSION = 15
SURFACES = ("plate", "ledge")
FEATURES = ("corner", "face")
CONTACT_STATES = ("F", "L", "R")
FLIGHT = "flight"
S = np.array([[0.0, -1.0], [1.0, 0.0]])

# Fig 2.3: the 10 modes of two corners (face 0's) on the plate's top edge.
FIG_2_3 = {
    "NN": "flight",
    "FF": "plate.face0.F",
    "FN": "plate.corner0.F",
    "NF": "plate.corner1.F",
    "LN": "plate.corner0.L",
    "NL": "plate.corner1.L",
    "RN": "plate.corner0.R",
    "NR": "plate.corner1.R",
    "LL": "plate.face0.L",
    "RR": "plate.face0.R",
}


class BlockError(HybridError):
    """A bad argument of the block model (the message names it)."""


def _rot(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s], [s, c]])


@dc.dataclass(frozen=True)
class ContactMode:
    """A contact mode of the block: `feature` (corner or face) `index` on `surface`, in state F,
    L or R; surface None is free flight.

    Attributes:
        corners: the block corners in contact (1 for a corner, 2 for a face, 0 in flight).
        rows: the constrained (corner, axis) pairs, axis "t" (along the surface) or "n" (gap).
    """

    surface: str | None
    feature: str | None = None
    index: int = 0
    state: str = "F"

    @property
    def name(self) -> str:
        if self.surface is None:
            return FLIGHT
        return f"{self.surface}.{self.feature}{self.index}.{self.state}"

    @property
    def corners(self) -> tuple:
        if self.surface is None:
            return ()
        if self.feature == "corner":
            return (self.index,)
        return (self.index, (self.index + 1) % 4)

    @property
    def rows(self) -> tuple:
        c = self.corners
        if not c:
            return ()
        if self.state == "F":
            return ((c[0], "t"), (c[0], "n"), *[(k, "n") for k in c[1:]])
        return tuple((k, "n") for k in c)

    @property
    def slide_sign(self) -> float:
        """+1 for L (friction on the block along +t), -1 for R, 0 for F or flight."""
        return {"L": 1.0, "R": -1.0}.get(self.state, 0.0) if self.surface else 0.0

    @property
    def constraints(self) -> int:
        """m_i: the holonomic rows phi(q) = 0 plus the Pfaffian rows A(q) q' = 0."""
        return 2 * len(self.rows)

    @property
    def free_dimensions(self) -> int:
        """d_i = 15 - m_i (the rows are independent: checked by rank in the tests)."""
        return STATE_CONTROL_DIMENSION - self.constraints

    def orientation(self) -> float:
        """The block's angle relative to the surface in quarter turns, -theta_rel / (pi/2):
        k on face k, k - 1/2 on corner k (between faces k - 1 and k); None in flight."""
        if self.surface is None:
            return None
        return float(self.index) if self.feature == "face" else self.index - 0.5


def plate_modes() -> list[ContactMode]:
    """The 25 modes of the block with the plate's top edge: 4 corners x {F, L, R},
    4 faces x {F, L, R} and free flight."""
    return surface_modes("plate") + [ContactMode(None)]


def surface_modes(surface: str) -> list[ContactMode]:
    """The 24 contact modes with one surface (4 corners and 4 faces, each F, L or R)."""
    if surface not in SURFACES:
        raise BlockError(f"surface: must be one of {SURFACES}, got {surface!r}")
    return [
        ContactMode(surface, feature, k, state)
        for feature in FEATURES
        for k in range(4)
        for state in CONTACT_STATES
    ]


def parse_mode(name: str) -> ContactMode:
    """The ContactMode named `name` (e.g. "plate.corner0.F", "flight", or Fig 2.3's "FN")."""
    name = FIG_2_3.get(name, name)
    if name == FLIGHT:
        return ContactMode(None)
    try:
        surface, feature_index, state = name.split(".")
        feature, index = feature_index[:-1], int(feature_index[-1])
    except ValueError:
        raise BlockError(f"mode: cannot parse {name!r} (e.g. 'plate.corner0.F')") from None
    if surface not in SURFACES or feature not in FEATURES or state not in CONTACT_STATES:
        raise BlockError(f"mode: unknown mode {name!r}")
    if not 0 <= index < 4:
        raise BlockError(f"mode: {name!r}: index must be 0..3")
    return ContactMode(surface, feature, index, state)


@dc.dataclass(frozen=True)
class ContactSolution:
    """A mode's KKT solution at (x, u) (or at the velocity level for an impact).

    Attributes:
        qdd_o: the block's acceleration (x_o'', y_o'', theta_o'') (or its velocity after impact).
        rows: the mode's (corner, axis) rows.
        multipliers: one per row: a force (or impulse) component in the surface frame, on the
            block; a sliding row's is f_n (its f_t = s mu f_n).
    """

    qdd_o: np.ndarray
    rows: tuple
    multipliers: np.ndarray

    def normal(self, corner: int) -> float:
        return float(self.multipliers[self.rows.index((corner, "n"))])

    def tangential(self, corner: int) -> float:
        """The fixed row's f_t at the corner (all of a fixed face's friction sits at its first
        corner: only the sum is determined)."""
        return float(self.multipliers[self.rows.index((corner, "t"))])


class BlockModel:
    """The block-on-manipulator hybrid system: modes, dynamics, domains, guards and impacts.

    Args:
        params: BlockTaskParams (validated here).
    """

    def __init__(self, params: BlockTaskParams | None = None):
        self.params = params if params is not None else BlockTaskParams()
        self.params.validate()
        b = self.params.block
        self.mass = b.mass
        self.inertia = b.rotational_inertia
        self.M = np.diag([b.mass, b.mass, self.inertia])
        self.g = self.params.gravity
        self.corner_offsets = b.corners()
        self.half_plate = self.params.arm.plate_width / 2
        ledge = self.params.ledge
        self.ledge_length = ledge.x_max - ledge.x_min

    # ---- state helpers ------------------------------------------------------------------
    def check_state(self, x, name: str = "x") -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (12,):
            raise BlockError(f"{name}: expected 12 numbers {STATE_NAMES}, got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise BlockError(f"{name}: must be finite, got {list(x)}")
        return x

    def check_input(self, u, name: str = "u") -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if u.shape != (3,):
            raise BlockError(f"{name}: expected 3 numbers {INPUT_NAMES}, got shape {u.shape}")
        if not np.all(np.isfinite(u)):
            raise BlockError(f"{name}: must be finite, got {list(u)}")
        return u

    def mu(self, surface: str) -> float:
        return self.params.block.mu if surface == "plate" else self.params.block.mu_ledge

    def surface_state(self, surface: str, x):
        """(p_s, theta_s, v_s, omega_s): the surface frame's origin, angle and rates in T."""
        if surface == "plate":
            return x[0:2], x[2], x[6:8], x[8]
        if surface == "ledge":
            ledge = self.params.ledge
            return np.array([ledge.x_min, ledge.top]), 0.0, np.zeros(2), 0.0
        raise BlockError(f"surface: must be one of {SURFACES}, got {surface!r}")

    def corner_terms(self, surface: str, corner: int, x):
        """rho, rho', A_o (2x3), A_m (2x3), b (2) of the corner on the surface (module doc)."""
        p_s, th_s, v_s, w_s = self.surface_state(surface, x)
        R_s, R_o = _rot(th_s), _rot(x[5])
        r_T = R_o @ self.corner_offsets[corner]
        rho = R_s.T @ (x[3:5] + r_T - p_s)
        A_o = R_s.T @ np.column_stack([np.eye(2), S @ r_T])
        if surface == "plate":
            A_m = np.column_stack([-R_s.T, -S @ rho])
        else:
            A_m = np.zeros((2, 3))
        rho_dot = A_o @ x[9:12] + A_m @ x[6:9]
        b = -(x[11] ** 2) * (R_s.T @ r_T) - 2 * w_s * (S @ rho_dot) + w_s**2 * rho
        return rho, rho_dot, A_o, A_m, b

    def gap(self, surface: str, corner: int, x) -> float:
        return float(self.corner_terms(surface, corner, x)[0][1])

    def edge_margin(self, surface: str, corner: int, x) -> float:
        """> 0 while the corner's contact location lies on the surface's extent."""
        t = float(self.corner_terms(surface, corner, x)[0][0])
        if surface == "plate":
            return self.half_plate - abs(t)
        return min(t, self.ledge_length - t)

    def energy(self, x) -> float:
        """The block's kinetic plus potential energy in T [J]."""
        x = self.check_state(x)
        v = x[9:12]
        return float(0.5 * v @ self.M @ v + self.mass * self.g * x[4])

    def relative_kinetic_energy(self, surface: str, x) -> float:
        """The block's kinetic energy relative to a surface translating with the surface
        origin's velocity (Galilean: the energy a plastic impact must not raise)."""
        v = x[9:12].copy()
        v[:2] -= self.surface_state(surface, x)[2]
        return float(0.5 * v @ self.M @ v)

    # ---- constraints, KKT ---------------------------------------------------------------
    def constraint_terms(self, mode: ContactMode, x):
        """C (k x 3), C_m (k x 3), b (k), W (3 x k) of the mode's rows at x."""
        rows = mode.rows
        k = len(rows)
        C, Cm, bb, W = np.zeros((k, 3)), np.zeros((k, 3)), np.zeros(k), np.zeros((3, k))
        mu = self.mu(mode.surface) if mode.surface else 0.0
        for i, (corner, axis) in enumerate(rows):
            _, _, A_o, A_m, b = self.corner_terms(mode.surface, corner, x)
            j = 0 if axis == "t" else 1
            C[i], Cm[i], bb[i] = A_o[j], A_m[j], b[j]
            W[:, i] = A_o[j] if mode.state == "F" else A_o.T @ np.array([mode.slide_sign * mu, 1.0])
        return C, Cm, bb, W

    def _kkt(self, C, W, top, bottom) -> np.ndarray:
        k = C.shape[0]
        K = np.block([[self.M, -W], [C, np.zeros((k, k))]])
        if np.linalg.cond(K) > 1e12:
            raise BlockError(
                "the mode's KKT system is singular (Painleve's paradox or dependent rows)"
            )
        return np.linalg.solve(K, np.concatenate([top, bottom]))

    def solve(self, mode, x, u) -> ContactSolution:
        """The mode's accelerations and contact forces at (x, u) (forces on the block)."""
        mode = parse_mode(mode) if isinstance(mode, str) else mode
        x, u = self.check_state(x), self.check_input(u)
        gravity = np.array([0.0, -self.mass * self.g, 0.0])
        if mode.surface is None:
            return ContactSolution(gravity / np.diag(self.M), (), np.zeros(0))
        C, Cm, bb, W = self.constraint_terms(mode, x)
        u_s = u if mode.surface == "plate" else np.zeros(3)
        sol = self._kkt(C, W, gravity, -(Cm @ u_s + bb))
        return ContactSolution(sol[:3], mode.rows, sol[3:])

    def derivative(self, mode, x, u) -> np.ndarray:
        """x' = (q_m', q_o', u, q_o'') in the mode (the state must satisfy its constraints)."""
        sol = self.solve(mode, x, u)
        return np.concatenate([x[6:12], u, sol.qdd_o])

    def impact(self, mode, x) -> ContactSolution:
        """The plastic impact into `mode`: the block's velocity after (in `qdd_o`) and the
        impulses (surfaces infinitely heavy; their velocities do not change)."""
        mode = parse_mode(mode) if isinstance(mode, str) else mode
        x = self.check_state(x)
        if mode.surface is None:
            return ContactSolution(x[9:12].copy(), (), np.zeros(0))
        C, Cm, _, W = self.constraint_terms(mode, x)
        v_s = x[6:9] if mode.surface == "plate" else np.zeros(3)
        sol = self._kkt(C, W, self.M @ x[9:12], -(Cm @ v_s))
        return ContactSolution(sol[:3], mode.rows, sol[3:])

    def impact_reset(self, mode, x) -> np.ndarray:
        x_plus = np.array(x, dtype=float)
        x_plus[9:12] = self.impact(mode, x).qdd_o
        return x_plus

    # ---- domains --------------------------------------------------------------------------
    def cone_edge_forces(self, surface: str, f_t: float, f_n: float) -> tuple[float, float]:
        """(f_l, f_r): the force (f_t, f_n) on the cone's left and right edges (Eq 2.3's
        inputs): f_l = (mu f_n - f_t) sqrt(1 + mu^2) / (2 mu), f_r = (mu f_n + f_t) ..."""
        mu = self.mu(surface)
        k = math.sqrt(1 + mu * mu) / (2 * mu)
        return (mu * f_n - f_t) * k, (mu * f_n + f_t) * k

    def force_witnesses(self, mode: ContactMode, sol: ContactSolution) -> dict:
        """The domain's force conditions (> 0 inside), by guard name."""
        if mode.surface is None:
            return {}
        mu = self.mu(mode.surface)
        a = mode.corners[0]
        if mode.feature == "corner" and mode.state == "F":
            f_l, f_r = self.cone_edge_forces(mode.surface, sol.tangential(a), sol.normal(a))
            return {"cone_left_edge": f_l, "cone_right_edge": f_r}
        if mode.feature == "corner":
            return {"contact_lost": sol.normal(a)}
        b = mode.corners[1]
        out = {f"corner_lifts_c{a}": sol.normal(a), f"corner_lifts_c{b}": sol.normal(b)}
        if mode.state == "F":
            n, t = sol.normal(a) + sol.normal(b), sol.tangential(a)
            out["cone_left_edge"] = mu * n - t
            out["cone_right_edge"] = mu * n + t
        return out

    def state_witnesses(self, mode: ContactMode, x) -> dict:
        """The domain's state conditions (> 0 inside), by guard name: the neighbouring
        corners' gaps, the contact locations on the surface, the slip's sign; in flight the
        corners' heights above the plate and the ledge within their extents."""
        out = {}
        if mode.surface is None:
            for c in range(4):
                for surface in SURFACES:
                    out[f"{surface}_touchdown_c{c}"] = self.touchdown_witness(surface, c, x)
            return out
        for c in mode.corners:
            out[f"off_edge_c{c}"] = self.edge_margin(mode.surface, c, x)
        if mode.feature == "corner":
            for n in ((mode.index + 1) % 4, (mode.index - 1) % 4):
                # A neighbour lands on the surface, or passes below its line past its end (the
                # block's face would meet the surface's end corner: not modelled, terminal).
                out[f"touchdown_c{n}"] = self.touchdown_witness(mode.surface, n, x)
                out[f"over_edge_c{n}"] = self.gap(mode.surface, n, x) + max(
                    0.0, self.edge_margin(mode.surface, n, x)
                )
        if mode.state != "F":
            slip = float(self.corner_terms(mode.surface, mode.corners[0], x)[1][0])
            out["slip_stopped"] = -mode.slide_sign * slip
        return out

    def touchdown_witness(self, surface: str, corner: int, x) -> float:
        """The corner's gap to the surface's line, plus how far past the surface's extent its
        contact location lies (so it vanishes only on the surface itself)."""
        rho = self.corner_terms(surface, corner, x)[0]
        return float(rho[1] + max(0.0, -self.edge_margin(surface, corner, x)))

    def witnesses(self, mode, x, u) -> dict:
        """All the domain's conditions at (x, u) (> 0 inside D_i), by guard name."""
        mode = parse_mode(mode) if isinstance(mode, str) else mode
        out = self.state_witnesses(mode, x)
        if mode.surface is not None:
            out.update(self.force_witnesses(mode, self.solve(mode, x, u)))
        return out

    def fits(self, mode, x, u, tol: float = 1e-9) -> bool:
        """Whether the mode's forces at (x, u) lie in its domain (unilateral, in the cone)."""
        mode = parse_mode(mode) if isinstance(mode, str) else mode
        if mode.surface is None:
            return True
        try:
            sol = self.solve(mode, x, u)
        except BlockError:
            return False
        if not all(v >= -tol for v in self.force_witnesses(mode, sol).values()):
            return False
        if mode.state == "F":
            return True
        # Sliding from rest relative to the surface: the slip must start in the mode's direction.
        _, rho_dot, A_o, A_m, b = self.corner_terms(mode.surface, mode.corners[0], x)
        if abs(rho_dot[0]) > tol:
            return -mode.slide_sign * rho_dot[0] > 0
        u_s = u if mode.surface == "plate" else np.zeros(3)
        slip_acceleration = A_o[0] @ sol.qdd_o + A_m[0] @ u_s + b[0]
        return -mode.slide_sign * slip_acceleration >= -tol

    def touching(self, surface: str, x) -> tuple:
        """The corners whose gap to the surface is within contact_tolerance, on its extent."""
        tol = self.params.contact_tolerance
        return tuple(
            c
            for c in range(4)
            if abs(self.gap(surface, c, x)) <= tol and self.edge_margin(surface, c, x) >= -tol
        )

    def approach_speed(self, mode: ContactMode, x) -> float:
        """The fastest approach -rho_n' of the mode's corners towards its surface at x."""
        return max(-float(self.corner_terms(mode.surface, c, x)[1][1]) for c in mode.corners)

    def impact_fits(self, mode: ContactMode, x, tol: float = 1e-9, *, impact=None) -> bool:
        """Whether the plastic impact into `mode` is consistent at x: the mode's corners are
        touching, and any other touching corner separates after it (a rocking block's pivot
        switch); the impulses are unilateral and in the cone (F), or the slip after it keeps
        the mode's direction with the impulse on the cone's edge (L, R). A face landing at
        most `capture_speed` fast is a catch (F) whatever the impulses.

        Args:
            impact: () -> (ContactSolution, block state after) of another impact model (the
                arm-coupled one); default this model's `impact` and `impact_reset` at x.
        """
        touching = set(self.touching(mode.surface, x))
        if not set(mode.corners) <= touching:
            return False
        if (
            mode.feature == "face"
            and mode.state == "F"
            and self.approach_speed(mode, x) <= self.params.capture_speed
        ):
            return True
        try:
            sol, x_plus = (
                (self.impact(mode, x), self.impact_reset(mode, x)) if impact is None else impact()
            )
        except BlockError:
            return False
        if not all(v >= -tol for v in self.force_witnesses(mode, sol).values()):
            return False
        for c in touching - set(mode.corners):
            if self.corner_terms(mode.surface, c, x_plus)[1][1] < -tol:
                return False
        if mode.state == "F":
            return True
        slip = float(self.corner_terms(mode.surface, mode.corners[0], x_plus)[1][0])
        return -mode.slide_sign * slip > tol

    def estimate_mode(self, x, *, gap_tolerance: float = 1e-3, slip_tolerance: float = 0.02):
        """The contact mode a measured state is in (a mode estimator for the camera's block pose
        and the hand's state): the corners within gap_tolerance [m] of the plate or the ledge,
        on its extent, touch (two adjacent: a face; one: a corner; none: flight); the contact
        is fixed if the first corner's slip |rho_t'| <= slip_tolerance [m/s], else sliding
        left or right. Ties between surfaces go to the plate."""
        x = self.check_state(x)
        for surface in SURFACES:
            touching = [
                c
                for c in range(4)
                if abs(self.gap(surface, c, x)) <= gap_tolerance
                and self.edge_margin(surface, c, x) >= -gap_tolerance
            ]
            if not touching:
                continue
            if len(touching) >= 2:
                a, b = touching[0], touching[1]
                k = a if (a + 1) % 4 == b else b
                feature, first = "face", k
            else:
                feature, first = "corner", touching[0]
            slip = float(self.corner_terms(surface, first, x)[1][0])
            state = "F" if abs(slip) <= slip_tolerance else ("L" if slip < 0 else "R")
            return ContactMode(surface, feature, first, state).name
        return FLIGHT

    # ---- consistent states ------------------------------------------------------------------
    def place(self, mode, hand_pose, hand_velocity=(0.0, 0.0, 0.0), *, s=0.0, s_dot=0.0,
              tilt=0.0, tilt_rate=0.0) -> np.ndarray:  # fmt: skip
        """A state on the mode's constraints: the hand at `hand_pose` (x_m, y_m, theta_m) with
        `hand_velocity`; the mode's first corner at contact location s along the surface,
        moving at s_dot (ignored for F). On a corner the block is tilted by `tilt` in (0, pi/2)
        from face k towards face k - 1, turning at `tilt_rate`; on a face both are ignored.
        In flight the block is placed as on corner 0 of the plate, with the given rates."""
        mode = parse_mode(mode) if isinstance(mode, str) else mode
        x = np.zeros(12)
        x[0:3], x[6:9] = hand_pose, hand_velocity
        surface = mode.surface or "plate"
        p_s, th_s, v_s, w_s = self.surface_state(surface, x)
        corner = mode.corners[0] if mode.corners else 0
        k = mode.index if mode.surface else 0
        if mode.feature == "face":
            tilt, tilt_rate = 0.0, 0.0
        if mode.state == "F" and mode.surface is not None:
            s_dot = 0.0
        theta_o = th_s - k * math.pi / 2 + tilt
        omega_o = w_s + tilt_rate
        R_s = _rot(th_s)
        p_c = p_s + R_s @ np.array([s, 0.0])
        v_c = v_s + w_s * (S @ (R_s @ np.array([s, 0.0]))) + R_s @ np.array([s_dot, 0.0])
        r_T = _rot(theta_o) @ self.corner_offsets[corner]
        x[3:5], x[5] = p_c - r_T, theta_o
        x[9:11], x[11] = v_c - omega_o * (S @ r_T), omega_o
        return x

    def pfaffian(self, mode, x) -> np.ndarray:
        """A_i(q) (rows x 6, columns (q_m, q_o)): the mode's Pfaffian rows, A_i(q) q' = 0 (for
        a fixed corner on the plate, -R(theta_m) A_i is Eq 2.2 with h_m = 0)."""
        mode = parse_mode(mode) if isinstance(mode, str) else mode
        C, Cm, _, _ = self.constraint_terms(mode, self.check_state(x))
        return np.hstack([Cm, C])

    def constraint_residual(self, mode, x) -> np.ndarray:
        """phi(q) and A(q) q' of the mode's rows (gap rows and, for F, the slip rows' rates;
        the location rows' phi is the free parameter w_c, so only their rates are constrained).
        A face's relative angle is constrained through its second corner's gap."""
        mode = parse_mode(mode) if isinstance(mode, str) else mode
        out = []
        for corner, axis in mode.rows:
            rho, rho_dot, *_ = self.corner_terms(mode.surface, corner, x)
            j = 0 if axis == "t" else 1
            if axis == "n":
                out.append(rho[j])
            out.append(rho_dot[j])
        return np.array(out)

    # ---- the transition map -----------------------------------------------------------------
    def modes(self) -> list[ContactMode]:
        """Every continuous mode: the plate's 24, the ledge's 24 and free flight."""
        return surface_modes("plate") + surface_modes("ledge") + [ContactMode(None)]

    def transition_map(self) -> TransitionMap:
        """The TransitionMap: the 49 continuous modes, the instantaneous `plate.impact` and
        `ledge.impact`, and the terminal `plate.off_edge` and `ledge.off_edge`."""
        nodes = [self._mode_node(m) for m in self.modes()]
        for surface in SURFACES:
            nodes.append(self._impact_node(surface))
            nodes.append(Mode(f"{surface}.off_edge", None, description="left the surface"))
        return TransitionMap(nodes, initial=[m.name for m in self.modes()])

    def _kind(self, mode: ContactMode, kind: str) -> str:
        # On the fixed ledge no force depends on the hand's input: every guard is state determined.
        return kind if mode.surface == "plate" else "state_determined"

    def _witness(self, mode: ContactMode, name: str):
        return lambda x, u: self.witnesses(mode, x, u)[name]

    def _fits_condition(self, mode: ContactMode):
        return lambda x, u: self.fits(mode, x, u)

    def _mode_node(self, mode: ContactMode) -> Mode:
        guards = []

        def add(name, target, kind, transition="smooth", condition=None):
            guards.append(
                Guard(
                    name,
                    self._witness(mode, name),
                    target,
                    kind=self._kind(mode, kind) if mode.surface else kind,
                    transition=transition,
                    condition=condition,
                )
            )

        if mode.surface is None:
            for c in range(4):
                for surface in SURFACES:
                    add(f"{surface}_touchdown_c{c}", f"{surface}.impact", "state_determined",
                        "impact")  # fmt: skip
            return Mode(FLIGHT, self._dynamics(mode), guards, description="free flight")
        surf, k, st = mode.surface, mode.index, mode.state
        if mode.feature == "corner":
            if st == "F":
                # f_l -> 0: the force is on the right edge (friction along +t): it slides left.
                for name, slide in (("cone_left_edge", "L"), ("cone_right_edge", "R")):
                    target = ContactMode(surf, "corner", k, slide)
                    add(name, target.name, "partially_controlled",
                        condition=self._fits_condition(target))  # fmt: skip
                    add(name, FLIGHT, "controlled")
            else:
                add("contact_lost", FLIGHT, "controlled")
                for target in (
                    ContactMode(surf, "corner", k, "F"),
                    ContactMode(surf, "corner", k, "R" if st == "L" else "L"),
                ):
                    add("slip_stopped", target.name, "state_determined",
                        condition=self._fits_condition(target))  # fmt: skip
                add("slip_stopped", FLIGHT, "state_determined")
            for n in ((k + 1) % 4, (k - 1) % 4):
                add(f"touchdown_c{n}", f"{surf}.impact", "state_determined", "impact")
                add(f"over_edge_c{n}", f"{surf}.off_edge", "state_determined")
        else:
            a, b = mode.corners
            # The corner that lifts leaves the other one: rolling about it or sliding on it.
            for lifting, staying in ((a, b), (b, a)):
                name = f"corner_lifts_c{lifting}"
                states = ("F", "L", "R") if st == "F" else (st,)
                for s2 in states:
                    target = ContactMode(surf, "corner", staying, s2)
                    add(name, target.name, "controlled", condition=self._fits_condition(target))
                add(name, FLIGHT, "controlled")
            if st == "F":
                for name, slide in (("cone_left_edge", "L"), ("cone_right_edge", "R")):
                    target = ContactMode(surf, "face", k, slide)
                    add(name, target.name, "partially_controlled",
                        condition=self._fits_condition(target))  # fmt: skip
            else:
                for target in (
                    ContactMode(surf, "face", k, "F"),
                    ContactMode(surf, "face", k, "R" if st == "L" else "L"),
                ):
                    add("slip_stopped", target.name, "state_determined",
                        condition=self._fits_condition(target))  # fmt: skip
        for c in mode.corners:
            add(f"off_edge_c{c}", f"{surf}.off_edge", "state_determined")
        return Mode(mode.name, self._dynamics(mode), guards, description=self.describe(mode))

    def _dynamics(self, mode: ContactMode):
        return lambda x, u: self.derivative(mode, x, u)

    def _impact_node(self, surface: str) -> Mode:
        guards = []
        # Sticking first (a catch: a face before a corner, then the pivot switch of a rocking
        # block), then sliding; if nothing is consistent the block is released into flight.
        order = sorted(
            surface_modes(surface), key=lambda m: ("FLR".index(m.state), m.feature != "face")
        )
        for mode in order:
            guards.append(
                Guard(
                    f"impact_{mode.name}",
                    None,
                    mode.name,
                    reset=lambda x, u, m=mode: self.impact_reset(m, x),
                    transition="impact",
                    condition=lambda x, u, m=mode: self.impact_fits(m, x),
                )
            )
        guards.append(Guard("released", None, FLIGHT, transition="impact"))
        return Mode(f"{surface}.impact", None, guards, instantaneous=True,
                    description=f"plastic impact on the {surface}")  # fmt: skip

    def impact_targets(self, source, guard_name: str) -> list[str]:
        """The contact modes an impact reached through `guard_name` of `source` can enter: the
        modes whose corners are the ones touching afterwards (the source's plus the landing
        corner; in flight the landing corner, or two adjacent corners for a flat landing)."""
        source = parse_mode(source) if isinstance(source, str) else source
        if "touchdown_c" not in guard_name:
            raise BlockError(f"guard_name: {guard_name!r} is not a touchdown guard")
        new = int(guard_name[-1])
        if source.surface is None:
            surface = guard_name.split("_")[0]
            touching = [{new}, {new, (new + 1) % 4}, {new, (new - 1) % 4}]
        else:
            surface = source.surface
            touching = [set(source.corners) | {new}]
        # Every mode whose corners touch afterwards and include the landing corner.
        return [
            m.name
            for m in surface_modes(surface)
            if new in m.corners and any(set(m.corners) <= t for t in touching)
        ]

    @staticmethod
    def describe(mode: ContactMode) -> str:
        what = {"F": "fixed", "L": "sliding left", "R": "sliding right"}[mode.state]
        if mode.feature == "corner":
            return f"corner {mode.index} on the {mode.surface}, {what} (rolling if fixed)"
        return f"face {mode.index} flat on the {mode.surface}, {what}"

    # ---- rolling about a corner: Eq 2.1-2.3 ---------------------------------------------------
    def centerline_angle(self, corner: int, theta_o: float) -> float:
        """psi = theta_o + theta_lo: the angle in T of the line from the corner to the centre."""
        r = -self.corner_offsets[corner]
        return float(theta_o + math.atan2(r[1], r[0]))

    def rolling_object_acceleration(self, theta_m, psi, f_l, f_r) -> np.ndarray:
        """Eq 2.3: q_o'' from the cone-edge forces (f_l, f_r) of a corner on the plate.

        The edges are the plate normal (-sin theta_m, cos theta_m) turned by +-arctan(mu):
        e_l = (-cos(theta_c - theta_m), sin(theta_c - theta_m)), e_r = (cos(theta_c +
        theta_m), sin(theta_c + theta_m)) with theta_c = arctan(1/mu); the corner is
        -l_o (cos psi, sin psi) from the centre, so the torque of e is l_o sin(angle(e) - psi
        - pi)."""
        th_c = math.atan2(1.0, self.params.block.mu)
        ell = float(np.linalg.norm(self.corner_offsets[0]))
        m, j = self.mass, self.inertia
        B = np.array([
            [-math.cos(th_c - theta_m) / m, math.cos(th_c + theta_m) / m],
            [math.sin(th_c - theta_m) / m, math.sin(th_c + theta_m) / m],
            [ell * math.sin(theta_m - psi - th_c) / j, ell * math.sin(psi - theta_m - th_c) / j],
        ])  # fmt: skip
        return B @ np.array([f_l, f_r]) + np.array([0.0, -self.g, 0.0])

    def rolling_cone_forces(self, corner: int, x, u) -> tuple[float, float]:
        """(f_l, f_r) = (g_l, g_r)(x, u): the cone-edge forces of the fixed corner on the plate."""
        sol = self.solve(ContactMode("plate", "corner", corner, "F"), x, u)
        return self.cone_edge_forces("plate", sol.tangential(corner), sol.normal(corner))

    def hand_acceleration_from_rolling(self, corner: int, x, f_l, f_r, thetaddot_m) -> np.ndarray:
        """The hand input u that realizes the rolling input u_roll = (f_l, f_r, theta_m''):
        q_o'' by Eq 2.3, then (x_m'', y_m'') from rho'' = 0 at the fixed corner."""
        x = self.check_state(x)
        qdd_o = self.rolling_object_acceleration(
            x[2], self.centerline_angle(corner, x[5]), f_l, f_r
        )
        rho, _, A_o, _, b = self.corner_terms("plate", corner, x)
        # rho'' = A_o q_o'' - R_m^T p_m'' - S rho theta_m'' + b = 0
        p_dd = _rot(x[2]) @ (A_o @ qdd_o - S @ rho * thetaddot_m + b)
        return np.array([p_dd[0], p_dd[1], thetaddot_m])


def station_hand_input(x, u) -> np.ndarray:
    """u = (x_m'', y_m'', theta_m'') in T -> RD-6's hand input, the body-twist derivative
    (alpha_y, a_x, a_z) in {h} (phi = theta_m; `dynamics.planar_arm` conventions)."""
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    phi = x[2]
    twist = body_twist_from_table_velocity(phi, (x[8], x[6], x[7]))
    return body_acceleration_from_table(phi, twist, (u[2], u[0], u[1]))
