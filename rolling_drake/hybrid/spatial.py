"""Rolling, sliding, free flight and impact of a smooth object on a smooth hand in 3D.

The hybrid extension of dynamics.rolling_dynamics.RollingDynamics (same frames, pair, input and
hand kinematics; CONVENTIONS.md). {o}'s origin is the object's centre of mass.

State (38, SPATIAL_STATE_NAMES; the superset of the modes):
  [0:22] the RollingDynamics state: hand pose (Phi_sh, r_sh), contact coordinates q, hand body
      twist V_sh, contact velocities q'. The hand part is integrated from the input
      u = V_sh' (6) in every mode; q, q' are integrated in the contact modes and held in flight.
  [22:35] the free body: p_so (3), the unit quaternion of R_so (w, x, y, z; renormalized
      wherever it is read), the centre's velocity in {s} (3), the body angular velocity in {o}
      (3); integrated in flight, held in the contact modes.
  [35:38] the sliding mode's initial slip direction in {h} (held; set by the resets into it).
Every reset refreshes the held parts, so at a mode's entry they describe the same object.

First-order kinematics with slip (Montana's equations, in this package's conventions). With
z_o = R_psi sqrt(G_o) u_o' and z_h = sqrt(G_h) u_h' the contact point's velocities over the two
surfaces (in {c_h}), the relative angular velocity omega = (w_x, w_y, w_z) and the slip velocity
v = (v_x, v_y) (the velocity of o's material point at the contact relative to h, in {c_h}):
    v = z_h - z_o,    E1 (w_x, w_y) = R_psi H_o R_psi z_o + H_h z_h,
    w_z = sigma_o Gamma_o u_o' + sigma_h Gamma_h u_h' - psi'
(normals kept opposed; v = 0 is RollingPair.first_order). Inverse: z_o = H_rel^-1 (E1 w - H_h v),
z_h = z_o + v. The relative twist of o in {o} is V_r = Ad_{T_oc} (omega, v, 0) = M(q) q'.

Second-order kinematics with a_rel. V_r = M(q) q', so V_r' = M(q) q'' + (dM/dq . q') q' (the term
from one forward-mode AutoDiffXd pass of the first-order map along q'); V_r' = (R_oc alpha_rel,
p_oc x R_oc alpha_rel + R_oc a_rel - w_r x v_point) with a_rel the acceleration of o's material
point at the contact relative to h (in {c_h}; `sliding_terms` reports alpha_rel and a_rel). With
no slip this q'' is Ch. 4's second-order kinematics (RollingPair.second_order) at this a_rel
(tested), and with slip on a flat hand too; on a curved hand with slip the two differ (Eq 4.1-4.3
as implemented take no slip velocity), so q'' comes from the exact derivative above, which the
tests check against Newton-Euler in maximal coordinates.
The object's body acceleration is
    V_o' = Ad_{T_oh} u + ad_{Ad_{T_oh} V_sh} V_r + V_r'
(the rolling model's Eq 5.5 with V_r' in place of Ad_{T_oc} (alpha_rel, a_roll)), and
Newton-Euler G V_o' = ad_{V_o}^T G V_o + F_gravity + Ad_{T_co}^T F_c with Coulomb friction
F_c = (0, 0, 0, -mu_k f_z v/|v|, f_z) (the rolling model's spin torque, tau_z = 0) is six linear
equations in (q'' (5), f_z). When |v| is below SLIP_FLOOR the friction acts against the stored
initial slip direction.

Modes and guards (transition_map; witnesses > 0 inside the domain):
  rolling (RollingDynamics, "rolling" friction model): friction_cone_exceeded mu_s^2 f_z^2 -
      |f_t|^2 -> sliding (reset: slip direction against the required friction); contact_lost
      f_z -> flight; off_plate_edge -> edge; chart_boundary -> chart_boundary.
  sliding: slip_stopped v . d0 (d0 the stored initial slip direction, in {h}) -> rolling if
      |v| <= stick_speed there and the rolling wrench fits the mu_s cone (reset: v = 0 at the
      same omega_rel), else sliding again (d0 reset to the current slip direction, or against
      the required friction when v = 0); contact_lost, off_plate_edge, chart_boundary.
  flight (free body under gravity): touchdown (touchdown_witness: the signed distance to the
      hand surface over a plate's top or a sphere, past a plate's edge the height of the body's
      lower boundary above the edge) plus touchdown_margin -> impact.
  impact (instantaneous): edge_contact -> edge (the touch-down point is on the plate's edge);
      bounce (normal separation speed > capture_speed) -> flight; stick -> rolling; slip ->
      sliding (f_z > 0 at entry); released -> flight.
  edge, chart_boundary (terminal): the contact reached the plate's edge or a chart's bounded
      coordinate's margin.
Entering contact, q comes from estimation.contact_coordinates at the touch-down pose and q'
from the relative twist through the inverse first-order map (its normal component dropped).

Impact (infinitely heavy, acceleration-controlled hand: its velocity does not jump). With the
impulse P at the contact point c and r = c - G, the velocity of o's material point at c relative
to the hand jumps by K P, K = I/m - [r]x J_s^-1 [r]x (J_s the inertia in {s}).
  * plastic (default, impact_law "algebraic"): the no-slip impulse P* = -K^-1 v_c if it is in
    the mu_s cone (the object's angular momentum about c relative to the hand is conserved by
    every impulse at c), else the impulse on the mu_k cone's edge with v_n = 0 that dissipates
    the most (plastic_impulse_3d: never more kinetic energy than a frictionless plastic impact);
  * Poisson's restitution e (impact_law "routh"): the Darboux-Keller integration of the impact
    in the normal impulse p_n with Coulomb friction at every instant (routh_impulse_3d):
    compression until v_n = 0, restitution until p_n = (1 + e) p_n,compression.
Zeno policy (capture rule): an impact whose normal separation speed would be <= capture_speed is
taken as plastic and the object enters contact.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.math import RigidTransform, RotationMatrix
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from rolling_drake.dynamics.guards import (
    CHART_BOUNDARY,
    CONTACT_LOST,
    FRICTION_CONE_EXCEEDED,
    chart_boundary_witness,
    friction_cone_witness,
)
from rolling_drake.dynamics.lie import rpy_rates, rpy_rotation
from rolling_drake.dynamics.rolling_dynamics import STATE_NAMES as ROLLING_STATE_NAMES
from rolling_drake.errors import RollingDrakeError
from rolling_drake.estimation.contact import contact_coordinates
from rolling_drake.geometry.surface import math_namespace
from rolling_drake.hybrid.framework import Guard, HybridError, Mode, TransitionMap, impact_mode
from rolling_drake.hybrid.planar import PainleveError, resolve_impact_law
from rolling_drake.kinematics.rolling_pair import ContactEvaluation

SPATIAL_STATE_NAMES = (
    *ROLLING_STATE_NAMES,
    "x_o",
    "y_o",
    "z_o",
    "qw_o",
    "qx_o",
    "qy_o",
    "qz_o",
    "vx_o",
    "vy_o",
    "vz_o",
    "wx_o",
    "wy_o",
    "wz_o",
    "slip_dir_x",
    "slip_dir_y",
    "slip_dir_z",
)
NUM_STATES = 38
ROLL = slice(0, 22)
Q = slice(6, 11)
QD = slice(17, 22)
BODY = slice(22, 35)
SLIP_DIR = slice(35, 38)

ROLLING = "rolling"
SLIDING = "sliding"
FLIGHT = "flight"
IMPACT = "impact"
EDGE = "edge"
CHART_STOP = "chart_boundary"
CONTACT_MODES = (ROLLING, SLIDING)

SLIP_STOPPED = "slip_stopped"
OFF_PLATE_EDGE = "off_plate_edge"
TOUCHDOWN = "touchdown"
# Below this slip speed [m/s] friction opposes the stored slip direction (the slip's own is
# round-off at its start).
SLIP_FLOOR = 1e-7
# A bounded chart coordinate within this of its range's end ends the run [rad or m].
CHART_MARGIN = 1e-3
_E3 = np.eye(3)


class SpatialImpulse(NamedTuple):
    """An impact's result, in the contact basis (t1, t2, n) (n from the hand into the object).

    impulse: (P_t1, P_t2, P_n) [N s] on the object; v_before, v_after: the velocity of o's
    material point at the contact relative to the hand [m/s]; stuck: no slip at the end;
    point, normal: the contact point and normal in {s}; x: the state after it.
    """

    impulse: np.ndarray
    v_before: np.ndarray
    v_after: np.ndarray
    stuck: bool
    point: np.ndarray
    normal: np.ndarray
    x: np.ndarray


class HandContact(NamedTuple):
    """The free body's nearest approach to the hand surface, in {s}.

    distance [m] (< 0: penetrating); on_plate: the nearest point faces the hand's smooth
    surface (False: a plate's boundary edge); point: the object's nearest point; normal: the
    unit normal from the hand into the object.
    """

    distance: float
    on_plate: bool
    point: np.ndarray
    normal: np.ndarray


# ---- small numerics ----------------------------------------------------------------------------
def _cross(a, b):
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _skew(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def quaternion_matrix(quat) -> np.ndarray:
    """The rotation matrix of the quaternion (w, x, y, z), renormalized."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_quaternion(R) -> np.ndarray:
    """The unit quaternion (w, x, y, z), w >= 0, of a rotation matrix."""
    quat = RotationMatrix(np.asarray(R, dtype=float)).ToQuaternion().wxyz()
    return quat if quat[0] >= 0 else -quat


def _tangent_basis(n) -> np.ndarray:
    """Columns (t1, t2, n): a right-handed orthonormal basis with the unit normal n last."""
    a = _E3[int(np.argmin(np.abs(n)))]
    t1 = _cross(a, n)
    t1 = t1 / np.linalg.norm(t1)
    return np.column_stack([t1, _cross(n, t1), n])


# ---- shapes for the signed distance ------------------------------------------------------------
class BodyShape(NamedTuple):
    """A convex object's shape in {o} for distances: an ellipsoid of revolution with semi-axes
    (a, a, c) along the columns of `axes` (a sphere: a == c), centred on {o}'s origin."""

    a: float
    c: float
    axes: np.ndarray

    @property
    def is_sphere(self) -> bool:
        return self.a == self.c

    def support(self, d_o) -> np.ndarray:
        """The point of the body furthest along the direction d_o (in {o})."""
        d = self.axes.T @ d_o
        scaled = np.array([self.a**2 * d[0], self.a**2 * d[1], self.c**2 * d[2]])
        return self.axes @ (scaled / math.sqrt(d @ scaled))

    def signed_distance(self, p_o) -> float:
        """The signed distance [m] from the point p_o (in {o}) to the body (< 0 inside)."""
        if self.is_sphere:
            return float(np.linalg.norm(p_o) - self.a)
        local = self.axes.T @ np.asarray(p_o, dtype=float)
        return _ellipse_distance(self.a, self.c, math.hypot(local[0], local[1]), local[2])


class HandShape(NamedTuple):
    """The hand surface in {h}: kind "plate" (the plane through {h}'s origin with the unit
    normal `normal`, and, with `half_size`, the rectangle |x| <= half_size[0], |y| <=
    half_size[1] in the basis `axes` (columns x, y, normal)) or "sphere" (radius, inward: the
    object inside it)."""

    kind: str
    axes: np.ndarray
    half_size: tuple | None = None
    radius: float = 0.0
    inward: bool = False

    @property
    def normal(self) -> np.ndarray:
        return self.axes[:, 2]


def shapes_from_spec(object_spec, hand_spec, plate_size=None) -> tuple[BodyShape, HandShape]:
    """(BodyShape, HandShape) of a scenario's pair surfaces (SurfaceSpec: shape, radius, a, b,
    c, inward, rotation_rpy).

    Args:
        plate_size: (length along x_h, width along y_h) [m] of a plane hand's finite plate;
            None: an unbounded plane.

    Raises:
        HybridError: a pair without a signed distance here (supported: a sphere or an
            ellipsoid of revolution on a plane, a sphere on a sphere).
    """

    def rotation(spec):
        rpy = spec.rotation_rpy
        if rpy is None:
            return np.eye(3)
        from pydrake.math import RollPitchYaw

        return RollPitchYaw(*[float(v) for v in rpy]).ToRotationMatrix().matrix()

    if object_spec.shape == "sphere" and not object_spec.inward:
        radius = float(object_spec.radius)
        body = BodyShape(radius, radius, rotation(object_spec))
    elif object_spec.shape == "ellipsoid" and not object_spec.inward:
        if object_spec.a != object_spec.b:
            raise HybridError("hybrid: pair.object: the ellipsoid must have a == b")
        body = BodyShape(float(object_spec.a), float(object_spec.c), rotation(object_spec))
    else:
        raise HybridError(
            f"hybrid: pair.object: shape {object_spec.shape!r} (inward={object_spec.inward}) has "
            "no signed distance for flight (use an outward sphere or ellipsoid)"
        )
    R0 = rotation(hand_spec)
    if hand_spec.shape == "plane":
        axes = R0.copy()
        if hand_spec.inward:
            axes[:, 1:] = -axes[:, 1:]  # f(u, -v): the normal flips, the basis stays right-handed
        half = None
        if plate_size is not None:
            size = [float(v) for v in plate_size]
            if len(size) != 2 or not all(math.isfinite(v) and v > 0 for v in size):
                raise HybridError(f"hybrid: plate_size must be two positive lengths, got {size}")
            half = (0.5 * size[0], 0.5 * size[1])
        return body, HandShape("plate", axes, half)
    if hand_spec.shape == "sphere" and body.is_sphere:
        return body, HandShape(
            "sphere", R0, radius=float(hand_spec.radius), inward=bool(hand_spec.inward)
        )
    raise HybridError(
        f"hybrid: pair.hand: shape {hand_spec.shape!r} with object {object_spec.shape!r} has no "
        "signed distance for flight (supported: a sphere or ellipsoid on a plane, a sphere on "
        "a sphere)"
    )


# ---- first-order kinematics with slip (scalar-generic) -----------------------------------------
def slip_kinematics(ev: ContactEvaluation, qd):
    """(omega_rel (3), v (2)) in {c_h} from q' (Montana's equations with slip; module
    docstring): the relative angular velocity and the slip velocity."""
    to, th = ev.to, ev.th
    a, b, d, _ = ev.hrel
    h0, h1, h2 = ev.hh
    zo = ev.rpsi(to.sqrt_g11 * qd[0], to.sqrt_g22 * qd[1])
    zh = (th.sqrt_g11 * qd[2], th.sqrt_g22 * qd[3])
    r0 = (a - h0) * zo[0] + (b - h1) * zo[1] + h0 * zh[0] + h1 * zh[1]
    r1 = (b - h1) * zo[0] + (d - h2) * zo[1] + h1 * zh[0] + h2 * zh[1]
    wz = (
        to.sigma * (to.c2_11 * qd[0] + to.c2_12 * qd[1])
        + th.sigma * (th.c2_11 * qd[2] + th.c2_12 * qd[3])
        - qd[4]
    )
    return (r1, -r0, wz), (zh[0] - zo[0], zh[1] - zo[1])


def slip_first_order(ev: ContactEvaluation, omega, v):
    """q' from omega_rel (3) and the slip velocity v (2) in {c_h} (the inverse of
    slip_kinematics; v = 0 is RollingPair.first_order)."""
    to, th = ev.to, ev.th
    a, b, d, det = ev.hrel
    h0, h1, h2 = ev.hh
    e0 = -omega[1] - (h0 * v[0] + h1 * v[1])
    e1 = omega[0] - (h1 * v[0] + h2 * v[1])
    zo = ((d * e0 - b * e1) / det, (a * e1 - b * e0) / det)
    zh = (zo[0] + v[0], zo[1] + v[1])
    ro = ev.rpsi(*zo)
    duo, dvo = ro[0] / to.sqrt_g11, ro[1] / to.sqrt_g22
    duh, dvh = zh[0] / th.sqrt_g11, zh[1] / th.sqrt_g22
    dpsi = (
        to.sigma * (to.c2_11 * duo + to.c2_12 * dvo)
        + th.sigma * (th.c2_11 * duh + th.c2_12 * dvh)
        - omega[2]
    )
    return [duo, dvo, duh, dvh, dpsi]


def _contact_frames(ev: ContactEvaluation):
    """(R_ho, p_ho, R_hc, R_oc, p_oc) at the evaluation (scalar-generic arrays)."""
    R_ho, p_ho = ev.object_pose()
    (p_hc, R_hc), _ = ev.frames()
    R_oh = R_ho.T
    return R_ho, p_ho, R_hc, R_oh @ R_hc, R_oh @ (p_hc - p_ho)


def relative_twist(ev: ContactEvaluation, qd) -> np.ndarray:
    """V_r = Ad_{T_oc} (omega_rel, v, 0): the body twist of o relative to h, in {o} (6)."""
    _, _, _, R_oc, p_oc = _contact_frames(ev)
    return _twist_from(R_oc, p_oc, slip_kinematics(ev, qd))


def _twist_from(R_oc, p_oc, motion) -> np.ndarray:
    """Ad_{T_oc} (omega, v, 0) for motion = (omega (3), v (2)) in {c_h}."""
    omega, v = motion
    w = R_oc @ np.array(omega)
    return np.concatenate([w, _cross(p_oc, w) + R_oc @ np.array([v[0], v[1], 0.0 * v[0]])])


class SlidingTerms(NamedTuple):
    """The sliding dynamics' result: qdd (5), the contact wrench in {c_h} (6), omega_rel (3),
    the slip velocity v (2), alpha_rel (3: omega_rel's derivative in a frame fixed to h) and
    the relative acceleration a_rel (3) of o's material point at the contact, in {c_h}."""

    qdd: np.ndarray
    wrench: np.ndarray
    omega: np.ndarray
    slip: np.ndarray
    alpha_rel: np.ndarray
    a_rel: np.ndarray


class SpatialHybridModel:
    """A smooth object on a smooth hand in 3D, through rolling, sliding, flight and impacts.

    Args:
        dynamics: the RollingDynamics (pair, mass, inertia, gravity, mu_s), friction model
            "rolling" ({o}'s origin is the centre of mass).
        body: the object's BodyShape (shapes_from_spec) for distances in flight.
        hand: the hand's HandShape.
        mu_k: the kinetic friction coefficient (default dynamics.mu_s).
        restitution: Poisson's coefficient e in [0, 1] (default 0: plastic).
        capture_speed: normal separation speeds <= this after an impact become contact [m/s].
        stick_speed: at slip_stopped, a slip speed up to this is taken as stopped [m/s].
        slip_tolerance: a slip speed below this after an impact counts as none [m/s].
        touchdown_margin: the touchdown witness is the signed distance plus this [m].
        impact_law: "algebraic" (plastic only), "routh" or "auto" (default: "algebraic" when
            restitution is 0, else "routh").

    Raises:
        HybridError: a bad argument (named).
    """

    num_states = NUM_STATES
    num_inputs = 6
    state_names = SPATIAL_STATE_NAMES

    def __init__(
        self,
        dynamics,
        body: BodyShape,
        hand: HandShape,
        *,
        mu_k: float | None = None,
        restitution: float = 0.0,
        capture_speed: float = 0.05,
        stick_speed: float = 1e-4,
        slip_tolerance: float = 1e-9,
        touchdown_margin: float = 1e-9,
        impact_law: str = "auto",
    ):
        for attr in ("pair", "mass", "inertia", "gravity", "mu_s", "derivative_and_wrench"):
            if not hasattr(dynamics, attr):
                raise HybridError(
                    f"SpatialHybridModel: dynamics must be a RollingDynamics, got {dynamics!r}"
                )
        if getattr(dynamics, "friction_model", "rolling") != "rolling":
            raise HybridError(
                "SpatialHybridModel: the hybrid modes need the 'rolling' friction model (free "
                f"spin, tau_z = 0), got {dynamics.friction_model!r}"
            )
        if not isinstance(body, BodyShape) or not isinstance(hand, HandShape):
            raise HybridError("SpatialHybridModel: body and hand must come from shapes_from_spec")
        mu_k = dynamics.mu_s if mu_k is None else mu_k
        for label, value, ok in (
            ("mu_k", mu_k, lambda v: v >= 0),
            ("restitution", restitution, lambda v: 0 <= v <= 1),
            ("capture_speed", capture_speed, lambda v: v >= 0),
            ("stick_speed", stick_speed, lambda v: v > 0),
            ("slip_tolerance", slip_tolerance, lambda v: v > 0),
            ("touchdown_margin", touchdown_margin, lambda v: v > 0),
        ):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and ok(value)):
                raise HybridError(f"SpatialHybridModel: bad {label} {value!r}")
        self.dynamics = dynamics
        self.pair = dynamics.pair
        self.mass = float(dynamics.mass)
        self.inertia = np.asarray(dynamics.inertia, dtype=float)
        self.inertia_inv = np.linalg.inv(self.inertia)
        self.gravity = np.asarray(dynamics.gravity, dtype=float)
        self.mu_s, self.mu_k = float(dynamics.mu_s), float(mu_k)
        self.body, self.hand = body, hand
        self.restitution = float(restitution)
        self.capture_speed = float(capture_speed)
        self.stick_speed = float(stick_speed)
        self.slip_tolerance = float(slip_tolerance)
        self.touchdown_margin = float(touchdown_margin)
        self.impact_law = resolve_impact_law("SpatialHybridModel", impact_law, self.restitution)
        self._charts = []  # (state index, lo, hi, name): the bounded chart coordinates
        for k, (surface, which) in enumerate(
            [
                (self.pair.object, "u"),
                (self.pair.object, "v"),
                (self.pair.hand, "u"),
                (self.pair.hand, "v"),
            ]  # fmt: skip
        ):
            lo, hi = surface.u_range if which == "u" else surface.v_range
            periodic = surface.u_periodic if which == "u" else surface.v_periodic
            if not periodic and (math.isfinite(lo) or math.isfinite(hi)):
                self._charts.append((6 + k, lo, hi, ROLLING_STATE_NAMES[6 + k]))
        self._cache = {}
        self.transition_map = self._build_map()

    def __repr__(self) -> str:
        return (
            f"SpatialHybridModel({self.pair}, mu_k={self.mu_k:g}, e={self.restitution:g}, "
            f"capture_speed={self.capture_speed:g}, hand={self.hand.kind})"
        )

    # ---- state conversions ---------------------------------------------------------------------
    def check_state(self, x) -> np.ndarray:
        """x as a float array of 38 finite numbers (HybridError otherwise)."""
        try:
            x = np.asarray(x, dtype=float).ravel()
        except (TypeError, ValueError) as err:
            raise HybridError(f"hybrid state must be {NUM_STATES} numbers, got {x!r}") from err
        if x.size != NUM_STATES or not np.all(np.isfinite(x)):
            raise HybridError(f"hybrid state must be {NUM_STATES} finite numbers, got {x.tolist()}")
        return x

    def hand_pose(self, x):
        """(R_sh, p_sh) of the hand."""
        return rpy_rotation(x[0], x[1], x[2], math), np.asarray(x[3:6], dtype=float)

    def from_rolling_state(self, s22) -> np.ndarray:
        """The hybrid state of a RollingDynamics 22-state (rolling; the free body filled in)."""
        x = np.zeros(NUM_STATES)
        x[ROLL] = np.asarray(s22, dtype=float)
        return self.free_body_from_contact(x)

    def from_free_body(self, s22, pose: RigidTransform, velocity, angular_velocity) -> np.ndarray:
        """The hybrid state of a hand (its part of the 22-state s22; q, q' are held) and a free
        body: its pose X_SO, its centre's velocity in {s} and its angular velocity in {s}."""
        x = np.zeros(NUM_STATES)
        x[ROLL] = np.asarray(s22, dtype=float)
        R = pose.rotation().matrix()
        x[22:25] = pose.translation()
        x[25:29] = matrix_quaternion(R)
        x[29:32] = np.asarray(velocity, dtype=float)
        x[32:35] = R.T @ np.asarray(angular_velocity, dtype=float)
        return self.check_state(x)

    def body_pose(self, x):
        """(R_so, p_so) of the free body part."""
        return quaternion_matrix(x[25:29]), np.asarray(x[22:25], dtype=float)

    def evaluation(self, x) -> ContactEvaluation:
        return ContactEvaluation(self.pair, [float(v) for v in x[Q]], math, False, False)

    def contact_motion(self, x):
        """(omega_rel (3), v (2)) in {c_h} of the contact part (slip_kinematics)."""
        omega, v = slip_kinematics(self.evaluation(x), [float(c) for c in x[QD]])
        return np.array(omega), np.array(v)

    def slip_velocity_hand(self, x) -> np.ndarray:
        """The slip velocity (3) in {h} of the contact part."""
        ev = self.evaluation(x)
        _, v = slip_kinematics(ev, [float(c) for c in x[QD]])
        (_, R_hc), _ = ev.frames()
        return R_hc @ np.array([v[0], v[1], 0.0])

    def free_body_from_contact(self, x) -> np.ndarray:
        """x with its free-body part set from its contact part (pose and velocities in {s})."""
        x = np.array(x, dtype=float)
        R_sh, p_sh = self.hand_pose(x)
        ev = self.evaluation(x)
        R_ho, p_ho, _, _, _ = _contact_frames(ev)
        V_r = relative_twist(ev, [float(c) for c in x[QD]])
        R_oh = R_ho.T
        w_ho = R_oh @ x[11:14]
        v_ho = _cross(-(R_oh @ p_ho), w_ho) + R_oh @ x[14:17]
        w_o, v_o = w_ho + V_r[:3], v_ho + V_r[3:]
        R_so = R_sh @ R_ho
        x[22:25] = p_sh + R_sh @ p_ho
        x[25:29] = matrix_quaternion(R_so)
        x[29:32] = R_so @ v_o
        x[32:35] = w_o
        return x

    def hand_velocity_field(self, x):
        """(omega_h, v_h(p)) of the hand's rigid motion in {s}: its angular velocity and the
        velocity of the hand-fixed point at p."""
        R_sh, p_sh = self.hand_pose(x)
        w_h = R_sh @ x[11:14]
        v_0 = R_sh @ x[14:17]
        return w_h, lambda p: v_0 + _cross(w_h, np.asarray(p) - p_sh)

    def relative_motion(self, x):
        """(u_G, omega_rel) in {s}: the free body's centre velocity and angular velocity
        relative to the hand's rigid motion."""
        R_so, p = self.body_pose(x)
        w_h, v_h = self.hand_velocity_field(x)
        return x[29:32] - v_h(p), R_so @ x[32:35] - w_h

    def contact_from_free_body(self, x, *, gap_tolerance: float = 1e-3) -> np.ndarray:
        """x with its contact part from its free body touching the hand (contact_coordinates at
        the pose; q' from the relative twist, its normal component dropped), then the free body
        re-placed exactly in contact. A slip below slip_tolerance is zeroed."""
        key = ("contact", x.tobytes() if isinstance(x, np.ndarray) else tuple(x))
        if key in self._cache:
            return self._cache[key].copy()
        x = np.array(x, dtype=float)
        R_so, p_so = self.body_pose(x)
        R_sh, p_sh = self.hand_pose(x)
        X_SO = RigidTransform(RotationMatrix(R_so), p_so)
        X_SH = RigidTransform(RotationMatrix(R_sh), p_sh)
        try:
            q, _ = contact_coordinates(
                self.pair, X_SO, X_SH, x[Q], gap_tolerance=gap_tolerance
            )  # fmt: skip
        except RollingDrakeError:
            q, _ = contact_coordinates(self.pair, X_SO, X_SH, gap_tolerance=gap_tolerance)
        x[Q] = q
        ev = self.evaluation(x)
        (p_hc, R_hc), _ = ev.frames()
        u_G, w_rel = self.relative_motion(x)
        c = p_sh + R_sh @ p_hc
        R_sc = R_sh @ R_hc
        v_c = R_sc.T @ (u_G + _cross(w_rel, c - p_so))
        omega = R_sc.T @ w_rel
        slip = v_c[:2]
        if np.linalg.norm(slip) <= self.slip_tolerance:
            slip = np.zeros(2)
        x[QD] = slip_first_order(ev, list(omega), list(slip))
        out = self.free_body_from_contact(x)
        if len(self._cache) > 64:
            self._cache.clear()
        self._cache[key] = out.copy()
        return out

    # ---- continuous dynamics -------------------------------------------------------------------
    def hand_derivative(self, x, u) -> np.ndarray:
        """The derivative of the RollingDynamics state's hand part, with q, q' held (22)."""
        out = np.zeros(22)
        R_sh, _ = self.hand_pose(x)
        out[0:3] = rpy_rates(x[0], x[1], x[11:14], math)
        out[3:6] = R_sh @ x[14:17]
        out[11:17] = u
        return out

    def sliding_terms(self, x, u) -> SlidingTerms:
        """The sliding dynamics at the state (module docstring).

        Raises:
            PainleveError: the normal force's rate along the friction cone's edge is not
                positive (Painleve's paradox: no consistent sliding motion).
            HybridError: the sliding equations are singular at the state.
        """
        q, qd = [float(v) for v in x[Q]], [float(v) for v in x[QD]]
        # V_r = M(q) q': one forward-mode pass moving q along q' gives (dM/dq . q') q'; the
        # float evaluation gives M's columns (V_r is linear in q') and the frames.
        q_ad = [AutoDiffXd(q[i], [qd[i]]) for i in range(5)]
        ev_ad = ContactEvaluation(self.pair, q_ad, math_namespace(*q_ad), False, False)
        drift = np.array([e.derivatives()[0] for e in relative_twist(ev_ad, qd)])
        ev = ContactEvaluation(self.pair, q, math, False, False)
        R_ho, p_ho, R_hc, R_oc, p_oc = _contact_frames(ev)
        omega, v = slip_kinematics(ev, qd)
        omega, v = np.array(omega, dtype=float), np.array(v, dtype=float)
        M = np.column_stack([_twist_from(R_oc, p_oc, slip_kinematics(ev, e)) for e in np.eye(5)])
        V_r = M @ np.array(qd)
        R_sh, _ = self.hand_pose(x)
        R_oh = R_ho.T
        p_oh = -(R_oh @ p_ho)
        w_ho = R_oh @ x[11:14]
        v_ho = _cross(p_oh, w_ho) + R_oh @ x[14:17]
        w_o, v_o = w_ho + V_r[:3], v_ho + V_r[3:]
        alpha_h = R_oh @ np.asarray(u[0:3], dtype=float)
        k4_w = _cross(w_ho, V_r[:3])
        k4_v = _cross(v_ho, V_r[:3]) + _cross(w_ho, V_r[3:])
        a0_w = alpha_h + k4_w + drift[:3]
        a0_v = _cross(p_oh, alpha_h) + R_oh @ np.asarray(u[3:6], dtype=float) + k4_v + drift[3:]
        speed = float(np.hypot(v[0], v[1]))
        if speed > SLIP_FLOOR:
            s_hat = v / speed
        else:
            d0 = R_hc.T @ x[SLIP_DIR]
            n0 = math.hypot(d0[0], d0[1])
            s_hat = d0[:2] / n0 if n0 > 0 else np.zeros(2)
        fdir = np.array([-self.mu_k * s_hat[0], -self.mu_k * s_hat[1], 1.0])
        # Painleve: the contact point's normal acceleration must grow with f_z along fdir.
        K_o = np.eye(3) / self.mass - _skew(p_oc) @ self.inertia_inv @ _skew(p_oc)
        rate = R_oc[:, 2] @ K_o @ (R_oc @ fdir)
        if rate <= 1e-12 * np.trace(K_o):
            raise PainleveError(
                f"sliding: n . K (n - mu_k s) = {rate:.4g} <= 0 at q = {q} (Painleve's paradox: "
                f"mu_k = {self.mu_k:g} too large for this contact)"
            )
        g_o = (R_sh @ R_ho).T @ self.gravity
        J, m = self.inertia, self.mass
        rhs_w = -_cross(w_o, J @ w_o) - J @ a0_w
        rhs_v = -m * _cross(w_o, v_o) + m * g_o - m * a0_v
        f_col = R_oc @ fdir
        A = np.zeros((6, 6))
        A[:3, :5] = J @ M[:3]
        A[3:, :5] = m * M[3:]
        A[:3, 5] = -_cross(p_oc, f_col)
        A[3:, 5] = -f_col
        try:
            sol = np.linalg.solve(A, np.concatenate([rhs_w, rhs_v]))
        except np.linalg.LinAlgError as err:
            raise HybridError(
                f"sliding: the equations are singular at q = {q} (Painleve's paradox?)"
            ) from err
        qdd, fz = sol[:5], sol[5]
        wrench = np.array([0.0, 0.0, 0.0, fdir[0] * fz, fdir[1] * fz, fz])
        dV = M @ qdd + drift
        # a_rel of the material point at the contact: V_r' plus w x (its velocity), in {c_h}.
        v_point = R_oc @ np.array([v[0], v[1], 0.0])
        a_point = dV[3:] + _cross(dV[:3], p_oc) + _cross(V_r[:3], v_point)
        return SlidingTerms(qdd, wrench, omega, v, R_oc.T @ dV[:3], R_oc.T @ a_point)

    def contact_derivative_and_wrench(self, mode: str, x, u):
        """(x' (38), contact wrench in {c_h} (6)) in a contact mode; the held parts' x' zero."""
        xdot = np.zeros(NUM_STATES)
        if mode == ROLLING:
            sdot, wrench = self.dynamics.derivative_and_wrench(x[ROLL], u, False)
            xdot[ROLL] = np.asarray(sdot, dtype=float)
            return xdot, np.asarray(wrench, dtype=float)
        if mode == SLIDING:
            terms = self.sliding_terms(x, u)
            xdot[ROLL] = self.hand_derivative(x, u)
            xdot[Q] = x[QD]
            xdot[QD] = terms.qdd
            return xdot, terms.wrench
        raise HybridError(f"contact_derivative_and_wrench: {mode!r} is not a contact mode")

    def contact_wrench(self, mode: str, x, u) -> np.ndarray:
        key = (mode, np.asarray(x, dtype=float).tobytes(), np.asarray(u, dtype=float).tobytes())
        if key not in self._cache:
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = self.contact_derivative_and_wrench(mode, x, u)[1]
        return self._cache[key]

    def flight_derivative(self, x, u) -> np.ndarray:
        """x' in flight: the hand integrated, the free body under gravity, the contact held."""
        xdot = np.zeros(NUM_STATES)
        xdot[ROLL] = self.hand_derivative(x, u)
        quat = x[25:29] / np.linalg.norm(x[25:29])
        qw, qx, qy, qz = quat
        wx, wy, wz = w = x[32:35]
        xdot[22:25] = x[29:32]
        xdot[25:29] = 0.5 * np.array(
            [
                -qx * wx - qy * wy - qz * wz,
                qw * wx + qy * wz - qz * wy,
                qw * wy + qz * wx - qx * wz,
                qw * wz + qx * wy - qy * wx,
            ]
        )
        xdot[29:32] = self.gravity
        xdot[32:35] = self.inertia_inv @ (-_cross(w, self.inertia @ w))
        return xdot

    def derivative(self, mode: str, x, u) -> np.ndarray:
        """x' (38) in the continuous mode `mode`."""
        if mode == FLIGHT:
            return self.flight_derivative(x, u)
        return self.contact_derivative_and_wrench(mode, x, u)[0]

    # ---- poses and energy -----------------------------------------------------------------------
    def object_state(self, mode: str, x) -> np.ndarray:
        """The free body (13: p, quaternion, velocity in {s}, body angular velocity) from the
        part `mode` integrates."""
        if mode in CONTACT_MODES:
            return self.free_body_from_contact(x)[BODY]
        return np.asarray(x, dtype=float)[BODY]

    def object_pose(self, mode: str, x) -> RigidTransform:
        """X_SO."""
        b = self.object_state(mode, x)
        return RigidTransform(RotationMatrix(quaternion_matrix(b[3:7])), b[0:3])

    def energy(self, mode: str, x) -> float:
        """The object's kinetic plus gravitational potential energy [J]."""
        b = self.object_state(mode, x)
        w = b[10:13]
        kinetic = 0.5 * self.mass * (b[7:10] @ b[7:10]) + 0.5 * w @ self.inertia @ w
        return float(kinetic - self.mass * (self.gravity @ b[0:3]))

    def relative_kinetic_energy(self, x) -> float:
        """The free body's kinetic energy relative to the hand's rigid motion [J]."""
        R_so, _ = self.body_pose(x)
        u_G, w_rel = self.relative_motion(x)
        J_s = R_so @ self.inertia @ R_so.T
        return float(0.5 * self.mass * (u_G @ u_G) + 0.5 * w_rel @ J_s @ w_rel)

    def angular_momentum_about(self, x, point) -> np.ndarray:
        """The free body's angular momentum about `point` in {s}, with its velocities relative
        to the hand's rigid motion [kg m^2/s]."""
        R_so, p = self.body_pose(x)
        u_G, w_rel = self.relative_motion(x)
        J_s = R_so @ self.inertia @ R_so.T
        return J_s @ w_rel + self.mass * _cross(p - np.asarray(point), u_G)

    # ---- the hand surface and impacts -----------------------------------------------------------
    def hand_contact(self, x) -> HandContact:
        """The free body's nearest approach to the hand surface (a plate's edges included)."""
        x = np.asarray(x, dtype=float)
        R_so, p_so = self.body_pose(x)
        R_sh, p_sh = self.hand_pose(x)
        hand, body = self.hand, self.body
        if hand.kind == "sphere":
            d = p_so - p_sh
            dist = float(np.linalg.norm(d))
            radial = d / dist if dist > 0 else R_sh @ _E3[2]
            normal = -radial if hand.inward else radial
            distance = (hand.radius - dist if hand.inward else dist - hand.radius) - body.a
            return HandContact(distance, True, p_so - body.a * normal, normal)
        axes = R_sh @ hand.axes
        normal = axes[:, 2]
        lowest = p_so + R_so @ body.support(R_so.T @ -normal)
        local = axes.T @ (lowest - p_sh)
        half = hand.half_size
        if half is None or (abs(local[0]) <= half[0] and abs(local[1]) <= half[1]):
            return HandContact(float(local[2]), True, lowest, normal)
        # Past the plate: the distance to its boundary (the convex distance along each edge).
        best = None
        for start, step, length in self._edges(axes, p_sh, p_so):

            def sd(t, start=start, step=step):
                return body.signed_distance(R_so.T @ (start + t * step - p_so))

            res = minimize_scalar(sd, bounds=(0.0, length), method="bounded",
                                  options={"xatol": 1e-12})  # fmt: skip
            if best is None or res.fun < best[0]:
                best = (float(res.fun), start + res.x * step)
        distance, edge_point = best
        gap = edge_point - p_so
        # The body's point nearest the edge point, and the normal from the edge into the body.
        point = p_so + R_so @ body.support(R_so.T @ gap / max(np.linalg.norm(gap), 1e-300))
        n = point - edge_point
        norm = np.linalg.norm(n)
        n = n / norm if norm > 1e-12 else normal
        if distance < 0:
            n = -n
        return HandContact(distance, False, point, n)

    def signed_distance(self, x) -> float:
        """The free body's signed distance to the hand surface [m]."""
        return self.hand_contact(x).distance

    def touchdown_witness(self, x) -> float:
        """The flight mode's touchdown witness [m] (plus touchdown_margin), zero exactly where
        the body touches the hand surface or a plate's edge, negative past it.

        Over the plate (or on a sphere hand) it is the signed distance. Past a plate's edge it
        is, over the edge's points P, the least height of the body's lower boundary above P
        along the plate's normal where P's normal line meets the body (negative once P is
        inside or above the body, so an integration step that carries the body past the edge
        still sees the crossing, as the Euclidean distance, positive again after, would not),
        and the Euclidean distance where the line misses the body.
        """
        x = np.asarray(x, dtype=float)
        contact = self.hand_contact(x)
        if contact.on_plate:
            return contact.distance + self.touchdown_margin
        R_so, p_so = self.body_pose(x)
        R_sh, p_sh = self.hand_pose(x)
        axes = R_sh @ self.hand.axes
        normal = axes[:, 2]
        body = self.body
        scale = np.array([1 / body.a**2, 1 / body.a**2, 1 / body.c**2])

        def height(point):
            q0 = body.axes.T @ (R_so.T @ (point - p_so))
            d = body.axes.T @ (R_so.T @ normal)
            qa, qb = d @ (scale * d), 2.0 * q0 @ (scale * d)
            qc = q0 @ (scale * q0) - 1.0
            disc = qb * qb - 4.0 * qa * qc
            if disc < 0.0:
                return body.signed_distance(R_so.T @ (point - p_so))
            return (-qb - math.sqrt(disc)) / (2.0 * qa)

        best = math.inf
        for start, step, length in self._edges(axes, p_sh, p_so):
            ts = np.linspace(0.0, length, 9)
            values = [height(start + t * step) for t in ts]
            k = int(np.argmin(values))
            lo, hi = ts[max(k - 1, 0)], ts[min(k + 1, len(ts) - 1)]
            res = minimize_scalar(lambda t, start=start, step=step: height(start + t * step),
                                  bounds=(lo, hi), method="bounded",
                                  options={"xatol": 1e-12})  # fmt: skip
            best = min(best, values[k], float(res.fun))
        return best + self.touchdown_margin

    def _edges(self, axes, p_sh, center=None):
        """The plate's four edges: (start point, unit direction, length) in {s}; with the
        body's centre, only those that its bounding sphere's distance does not rule out."""
        half = self.hand.half_size
        edges = []
        for corner, direction, length in (
            ((-half[0], -half[1]), (1.0, 0.0), 2 * half[0]),
            ((-half[0], half[1]), (1.0, 0.0), 2 * half[0]),
            ((-half[0], -half[1]), (0.0, 1.0), 2 * half[1]),
            ((half[0], -half[1]), (0.0, 1.0), 2 * half[1]),
        ):
            start = p_sh + axes @ np.array([corner[0], corner[1], 0.0])
            edges.append((start, axes @ np.array([direction[0], direction[1], 0.0]), length))
        if center is None:
            return edges
        radius = max(self.body.a, self.body.c)

        def gap(edge):
            start, step, length = edge
            t = min(max((center - start) @ step, 0.0), length)
            return float(np.linalg.norm(center - start - t * step))

        gaps = [gap(e) for e in edges]
        near = min(gaps)
        return [e for e, g in zip(edges, gaps, strict=True) if g - radius <= near + radius]

    def impact(self, x) -> SpatialImpulse:
        """The impact of the free body at its nearest point to the hand (module docstring),
        then the capture rule. Returns the free body's velocities after it (contact part
        untouched)."""
        x = np.array(x, dtype=float)
        contact = self.hand_contact(x)
        n = contact.normal
        x[22:25] -= contact.distance * n  # back to distance 0 along the normal
        c = contact.point - contact.distance * n
        R_so, p = self.body_pose(x)
        J_s_inv = R_so @ self.inertia_inv @ R_so.T
        r = c - p
        K = np.eye(3) / self.mass - _skew(r) @ J_s_inv @ _skew(r)
        u_G, w_rel = self.relative_motion(x)
        basis = _tangent_basis(n)
        v0 = basis.T @ (u_G + _cross(w_rel, r))
        K_local = basis.T @ K @ basis
        P, v1, stuck = self.impulse(K_local, v0, self.restitution)
        if 0.0 < v1[2] <= self.capture_speed:
            P, v1, stuck = self.impulse(K_local, v0, 0.0)
        P_s = basis @ P
        u_G = u_G + P_s / self.mass
        w_rel = w_rel + J_s_inv @ _cross(r, P_s)
        w_h, v_h = self.hand_velocity_field(x)
        x[29:32] = u_G + v_h(p)
        x[32:35] = R_so.T @ (w_rel + w_h)
        stuck = bool(stuck and np.linalg.norm(v1[:2]) <= self.slip_tolerance)
        return SpatialImpulse(P, v0, v1, stuck, c, n, x)

    def impulse(self, K, v0, restitution: float):
        """(P, v after, stuck) by the model's impact law, in the contact basis (t1, t2, n)."""
        if self.impact_law == "routh":
            return routh_impulse_3d(K, v0, self.mu_s, self.mu_k, restitution)
        return plastic_impulse_3d(K, v0, self.mu_s, self.mu_k)

    # ---- the transition map --------------------------------------------------------------------
    def _rolling_fits(self, x, u) -> bool:
        w = self.contact_wrench(ROLLING, x, u)
        return w[5] > 0.0 and math.hypot(w[3], w[4]) <= self.mu_s * w[5]

    def _edge_witness(self, x, u) -> float:
        half = self.hand.half_size
        return min(half[0] - abs(x[8]), half[1] - abs(x[9]))

    def _chart_witness(self, x, u) -> float:
        return min(
            float(chart_boundary_witness(x[i], lo, hi, CHART_MARGIN, name).value)
            for i, lo, hi, name in self._charts
        )

    def _witness_fz(self, mode):
        return lambda x, u: float(self.contact_wrench(mode, x, u)[5])

    def _witness_cone(self, x, u) -> float:
        return float(friction_cone_witness(self.contact_wrench(ROLLING, x, u), self.mu_s).value)

    def _against_friction(self, x, u) -> np.ndarray:
        """The direction in {h} against the rolling wrench's tangential force."""
        w = self.contact_wrench(ROLLING, x, u)
        (_, R_hc), _ = self.evaluation(x).frames()
        f = R_hc @ np.array([w[3], w[4], 0.0])
        norm = np.linalg.norm(f)
        return -f / norm if norm > 0 else R_hc[:, 0]

    def _to_sliding_from_roll(self, x, u):
        x = self.free_body_from_contact(x)
        x[SLIP_DIR] = self._against_friction(x, u)
        return x

    def _to_flight(self, x, u):
        return self.free_body_from_contact(x)

    def _stick(self, x, u):
        x = np.array(x, dtype=float)
        ev = self.evaluation(x)
        omega, _ = slip_kinematics(ev, [float(c) for c in x[QD]])
        x[QD] = slip_first_order(ev, list(omega), [0.0, 0.0])
        return self.free_body_from_contact(x)

    def _slip_stopped_rolls(self, x, u) -> bool:
        if np.linalg.norm(self.slip_velocity_hand(x)) > self.stick_speed:
            return False
        return self._rolling_fits(self._stick(x, u), u)

    def _redirect(self, x, u):
        """Sliding again: d0 the current slip direction, or, stopped, against the friction."""
        v = self.slip_velocity_hand(x)
        if np.linalg.norm(v) > self.stick_speed:
            x = self.free_body_from_contact(x)
            x[SLIP_DIR] = v / np.linalg.norm(v)
            return x
        x = self._stick(x, u)
        x[SLIP_DIR] = self._against_friction(x, u)
        return x

    def _slip_witness(self, x, u) -> float:
        return float(self.slip_velocity_hand(x) @ x[SLIP_DIR])

    def _to_contact(self, x, u):
        return self.contact_from_free_body(x)

    def _to_sliding_from_impact(self, x, u):
        x = self.contact_from_free_body(x)
        v = self.slip_velocity_hand(x)
        if np.linalg.norm(v) > 0.0:
            x[SLIP_DIR] = v / np.linalg.norm(v)
        else:
            x[SLIP_DIR] = self._against_friction(x, u)
        return x

    def _impact_reset(self, x, u):
        return self.impact(x).x

    def _normal_speed(self, x) -> float:
        contact = self.hand_contact(x)
        _, p = self.body_pose(x)
        u_G, w_rel = self.relative_motion(x)
        return float(contact.normal @ (u_G + _cross(w_rel, contact.point - p)))

    def _captured(self, x) -> bool:
        return self.hand_contact(x).on_plate and self._normal_speed(x) <= self.capture_speed

    def _impact_stick(self, x, u) -> bool:
        if not self._captured(x):
            return False
        xc = self.contact_from_free_body(x)
        if np.linalg.norm(self.slip_velocity_hand(xc)) > self.slip_tolerance:
            return False
        return self._rolling_fits(xc, u)

    def _impact_slip(self, x, u) -> bool:
        if not self._captured(x):
            return False
        try:
            xs = self._to_sliding_from_impact(x, u)
            return self.contact_wrench(SLIDING, xs, u)[5] > 0.0
        except HybridError:
            return False

    def _build_map(self) -> TransitionMap:
        common = []
        if self.hand.kind == "plate" and self.hand.half_size is not None:
            common.append(Guard(OFF_PLATE_EDGE, self._edge_witness, EDGE, self._to_flight))
        if self._charts:
            common.append(Guard(CHART_BOUNDARY, self._chart_witness, CHART_STOP, self._to_flight))
        roll_guards = (
            Guard(
                FRICTION_CONE_EXCEEDED,
                self._witness_cone,
                SLIDING,
                self._to_sliding_from_roll,
                kind="partially_controlled",
            ),
            Guard(CONTACT_LOST, self._witness_fz(ROLLING), FLIGHT, self._to_flight, "controlled"),
            *common,
        )
        slide_guards = (
            Guard(
                SLIP_STOPPED,
                self._slip_witness,
                ROLLING,
                self._stick,
                condition=self._slip_stopped_rolls,
            ),
            Guard(SLIP_STOPPED, self._slip_witness, SLIDING, self._redirect),
            Guard(CONTACT_LOST, self._witness_fz(SLIDING), FLIGHT, self._to_flight, "controlled"),
            *common,
        )
        modes = [
            Mode(
                ROLLING,
                lambda x, u: self.derivative(ROLLING, x, u),
                roll_guards,
                description="rolling without slip (RollingDynamics)",
            ),
            Mode(
                SLIDING,
                lambda x, u: self.derivative(SLIDING, x, u),
                slide_guards,
                description="Coulomb sliding (Montana's kinematics with slip)",
            ),
            Mode(
                FLIGHT,
                self.flight_derivative,
                (
                    Guard(
                        TOUCHDOWN,
                        lambda x, u: self.touchdown_witness(x),
                        IMPACT,
                        self._impact_reset,
                        transition="impact",
                    ),
                ),
                description="free rigid body under gravity",
            ),
            impact_mode(
                IMPACT,
                off_plate=lambda x, u: not self.hand_contact(x).on_plate,
                edge=EDGE,
                bounces=lambda x, u: self._normal_speed(x) > self.capture_speed,
                flight=FLIGHT,
                to_contact=self._to_contact,
                stick=self._impact_stick,
                rolling=ROLLING,
                slips=(("slip", SLIDING, self._to_sliding_from_impact, self._impact_slip),),
                description="impulse at the touch-down point (plastic or Routh, capture rule)",
            ),
            Mode(EDGE, None, description="the contact reached the plate's edge"),
            Mode(CHART_STOP, None, description="the contact reached a chart's bounded coordinate"),
        ]
        return TransitionMap(modes, initial=(ROLLING, SLIDING, FLIGHT))


def plastic_impulse_3d(K, v0, mu_s: float, mu_k: float, samples: int = 720):
    """The algebraic plastic impulse P = (P_t1, P_t2, P_n) ending the approach (v_n = 0) for the
    contact compliance K (3x3, in (t1, t2, n)) and the approach velocity v0 (v0_n < 0): the
    no-slip impulse P* = -K^-1 v0 if it is in the mu_s cone, else, on the mu_k cone's edge
    P = p_n (mu_k cos phi, mu_k sin phi, 1) with p_n from v_n = 0, the phi that leaves the least
    kinetic energy (P . v0 + P . K P / 2 least: at most a frictionless plastic impact's).

    Returns:
        (P, v after, stuck).

    Raises:
        HybridError: no impulse on the cone's edge stops the approach.
    """
    K, v0 = np.asarray(K, dtype=float), np.asarray(v0, dtype=float)
    if v0[2] >= 0.0:
        return np.zeros(3), v0.copy(), bool(v0[0] == 0.0 and v0[1] == 0.0)
    P = -np.linalg.solve(K, v0)
    if P[2] >= 0.0 and math.hypot(P[0], P[1]) <= mu_s * P[2]:
        return P, np.zeros(3), True

    def impulse(phi):
        d = np.array([mu_k * math.cos(phi), mu_k * math.sin(phi), 1.0])
        rate = K[2] @ d
        return None if rate <= 0.0 else d * (-v0[2] / rate)

    def cost(phi):
        P = impulse(phi)
        return math.inf if P is None else float(P @ v0 + 0.5 * P @ K @ P)

    phis = np.linspace(-math.pi, math.pi, samples, endpoint=False)
    costs = np.array([cost(p) for p in phis])
    k = int(np.argmin(costs))
    if not math.isfinite(costs[k]):
        raise HybridError("impact: no impulse on the friction cone's edge stops the approach")
    h = 2.0 * math.pi / samples
    res = minimize_scalar(cost, bounds=(phis[k] - h, phis[k] + h), method="bounded",
                          options={"xatol": 1e-12})  # fmt: skip
    phi = res.x if res.fun <= costs[k] else phis[k]
    P = impulse(phi)
    v = v0 + K @ P
    v[2] = 0.0
    return P, v, False


def routh_impulse_3d(K, v0, mu_s: float, mu_k: float, restitution: float):
    """Poisson's impact with Coulomb friction in 3D (Routh's method generalized: the
    Darboux-Keller integration in the normal impulse p_n). While slipping, dv/dp_n =
    K (-mu_k v_t/|v_t|, 1) (integrated by scipy's RK45 with events); when the slip stops it
    sticks if the sticking ratio -K_tt^-1 K_tn fits in mu_s (then v is linear in p_n), else
    slips again where dv_t/dp_n is along the slip; compression ends at v_n = 0 and restitution
    adds e times the compression's normal impulse. The impulse is K^-1 (v - v0) (the velocity
    change is linear in the impulse).

    Returns:
        (P, v after, stuck).

    Raises:
        HybridError: the normal impulse does not stop the approach.
    """
    K = np.asarray(K, dtype=float)
    v0 = np.asarray(v0, dtype=float)
    v = v0.copy()
    if v[2] >= 0.0:
        return np.zeros(3), v, bool(v[0] == 0.0 and v[1] == 0.0)
    scale = -v[2] / K[2, 2]  # the frictionless compression impulse
    speed = max(float(np.linalg.norm(v0)), 1e-12)
    tiny = 1e-9 * speed
    stick_ratio = -np.linalg.solve(K[:2, :2], K[:2, 2])
    can_stick = float(np.linalg.norm(stick_ratio)) <= mu_s
    stick_rate = K @ np.array([stick_ratio[0], stick_ratio[1], 1.0])
    p, compression_end, target, stuck = 0.0, None, None, False

    def slide_rate(_, vel):
        t = vel[:2] / max(math.hypot(vel[0], vel[1]), 1e-300)
        return K @ np.array([-mu_k * t[0], -mu_k * t[1], 1.0])

    def normal_zero(_, vel):
        return vel[2]

    normal_zero.terminal, normal_zero.direction = True, 1.0

    def slip_small(_, vel):
        return math.hypot(vel[0], vel[1]) - tiny

    slip_small.terminal, slip_small.direction = True, -1.0
    for _ in range(64):
        end = target if target is not None else p + 100.0 * scale
        if end - p <= 1e-14 * scale:
            break
        if not stuck and math.hypot(v[0], v[1]) <= tiny:
            v[:2] = 0.0
            if can_stick:
                stuck = True
            else:  # slip again, along the direction its rate keeps
                t = _reslip_direction(K, mu_k)
                rate = K @ np.array([-mu_k * t[0], -mu_k * t[1], 1.0])
                dp = min(100.0 * tiny / max(abs(rate[:2] @ t), 1e-300), 1e-6 * scale)
                v, p = v + dp * rate, p + dp
                continue
        if stuck:  # v is linear in p_n
            if compression_end is None:
                if stick_rate[2] <= 0.0:
                    raise HybridError("impact: the normal impulse does not stop the approach")
                dp = -v[2] / stick_rate[2]
                v, p = v + dp * stick_rate, p + dp
                v[2], compression_end = 0.0, p
                if restitution == 0.0:
                    break
                target = (1.0 + restitution) * compression_end
                continue
            v, p = v + (target - p) * stick_rate, target
            break
        events = [slip_small] if compression_end is not None else [normal_zero, slip_small]
        sol = solve_ivp(slide_rate, (p, end), v, method="RK45", events=events,
                        rtol=1e-11, atol=1e-13 * speed)  # fmt: skip
        v, p = sol.y[:, -1].copy(), float(sol.t[-1])
        hit = [len(e) > 0 for e in sol.t_events]
        if compression_end is None and hit[0]:
            v[2], compression_end = 0.0, p
            if restitution == 0.0:
                break
            target = (1.0 + restitution) * compression_end
        elif hit[-1]:
            v[:2] = 0.0  # the slip stopped: stick or slip again
            continue
        elif compression_end is None:
            raise HybridError("impact: the normal impulse does not stop the approach")
        else:
            break
    else:
        raise HybridError("impact: Routh's integration did not end")
    P = np.linalg.solve(K, v - v0)
    return P, v, bool(stuck or math.hypot(v[0], v[1]) <= tiny)


def _reslip_direction(K, mu_k: float) -> np.ndarray:
    """The unit slip direction t with dv_t/dp_n = -mu_k K_tt t + K_tn along +t (sticking
    impossible)."""
    phis = np.linspace(-math.pi, math.pi, 721)
    best, best_phi = -math.inf, 0.0
    for phi in phis:
        t = np.array([math.cos(phi), math.sin(phi)])
        g = -mu_k * K[:2, :2] @ t + K[:2, 2]
        norm = np.linalg.norm(g)
        align = (g @ t) / norm if norm > 0 else -1.0
        if align > best:
            best, best_phi = align, phi
    return np.array([math.cos(best_phi), math.sin(best_phi)])


def _ellipse_distance(a: float, c: float, rho: float, z: float) -> float:
    """The signed distance from (rho, z) to the ellipse (a sin s, c cos s) (negative inside):
    a coarse scan of s, then Newton on (p(s) - q) . p'(s) = 0."""
    s = np.linspace(-math.pi, math.pi, 73)
    gaps = (a * np.sin(s) - rho) ** 2 + (c * np.cos(s) - z) ** 2
    sk = float(s[int(np.argmin(gaps))])
    for _ in range(40):
        sn, cs = math.sin(sk), math.cos(sk)
        ex, ez = a * sn - rho, c * cs - z
        f = ex * a * cs - ez * c * sn
        df = (a * cs) ** 2 + (c * sn) ** 2 - ex * a * sn - ez * c * cs
        if df <= 0.0:
            break
        step = f / df
        sk -= step
        if abs(step) < 1e-15:
            break
    distance = math.hypot(a * math.sin(sk) - rho, c * math.cos(sk) - z)
    inside = (rho / a) ** 2 + (z / c) ** 2 < 1.0
    return -distance if inside else distance


__all__ = [
    "CHART_STOP",
    "CONTACT_MODES",
    "EDGE",
    "FLIGHT",
    "IMPACT",
    "NUM_STATES",
    "OFF_PLATE_EDGE",
    "ROLLING",
    "SLIDING",
    "SLIP_STOPPED",
    "SPATIAL_STATE_NAMES",
    "TOUCHDOWN",
    "BodyShape",
    "HandContact",
    "HandShape",
    "SlidingTerms",
    "SpatialHybridModel",
    "SpatialImpulse",
    "matrix_quaternion",
    "plastic_impulse_3d",
    "quaternion_matrix",
    "relative_twist",
    "routh_impulse_3d",
    "shapes_from_spec",
    "slip_first_order",
    "slip_kinematics",
]
