"""The planar 3R arm that carries the plate hand (thesis Ch. 5.9, App. A): a MultibodyPlant built
from the SDFormat model shipped in `rolling_drake/models/planar_3r_arm.sdf`, and plain functions
for its hand kinematics, its dynamics terms and task-space inverse dynamics.

Conventions (the station's, RD-6):

- **Table frame T** = the plant's world frame: origin at the shoulder joint, x_T horizontal along
  the table, y_T up the slope, z_T out of the table. Gravity in the table plane is
  (0, -g sin(incline), 0) = (0, -9.81 sin 24 deg, 0) = (0, -3.99, 0) m/s^2.
- **Joints** shoulder, elbow, wrist: revolute about z_T, angles positive about z_T; all zero is
  the arm straight along +x_T. Links are uniform rods of lengths (0.40, 0.35, 0.15) m and masses
  (2.0, 1.5, 0.5) kg (inertia m L^2/12 about the rod's centre); each link frame has its origin
  at the link's joint and x along the link. Torque limits 20 N m, velocity limits 6 rad/s
  (SDFormat `<effort>` / `<velocity>`; the position limits are informative only: a continuous
  MultibodyPlant does not enforce them).
- **Plate and hand frame H.** The plate is mounted across the end of link 3 (a T). H is the
  centre of the plate's top surface, at the end of link 3 (0.15 m from the wrist joint); y_H,
  the plate's outward normal, points along link 3; z_H = z_T; x_H = y_H x z_H runs along the
  plate (0.375 m wide, contact allowed for |x_H| <= 0.1875 m, 0.01 m thick: its body occupies
  the last 0.01 m of link 3). The plate adds no mass: link 3's 0.5 kg uniform rod includes it.
  The hand's planar pose is (phi, x, y): phi the angle from x_T to x_H about z_T, (x, y) the
  position of H in T; phi = q1 + q2 + q3 - pi/2.
- **Home** joint angles (pi/3, -pi/3, pi/2) put the plate horizontal (phi = 0) with H at
  (L1 cos 60 deg + L2, L1 sin 60 deg + L3) = (0.55, 0.49641) m. The issue's (0.55, 0.50) m is
  3.59 mm higher than the link lengths give; we keep the link lengths and place the rolling
  model's frame {s} at the computed home (`home_hand_position`).
- **Rolling-model frames.** {s} has its origin at the home hand position and axes x_s = x_T,
  z_s = y_T, y_s = -z_T; the hand frame {h} of the planar rolling model has x_h = x_H,
  z_h = y_H, y_h = -z_H. So the planar model's rotation beta (about y_s) is -phi, and the
  planar hand pose in {s} is (beta_sh, x_sh, z_sh) = (-phi, x - x_home, y - y_home).
- **Hand twist and acceleration.** The planar body twist of the hand is (omega_y, v_x, v_z),
  components in {h}: omega_y = -phidot, (v_x, v_z) = R_TH^T (xdot, ydot). The planar model's
  input (alpha_y, a_x, a_z) is its component-wise time derivative; the world-frame (T)
  acceleration that task-space inverse dynamics needs is phiddot = -alpha_y and
  (xddot, yddot) = R_TH (a + omega x v), i.e. R_TH (a_x + omega_y v_z, a_z - omega_y v_x).
- **Task-space rows.** J and Jdot v are the rows (w_z, v_x, v_y) of Drake's
  CalcJacobianSpatialVelocity / CalcBiasSpatialAcceleration for H's origin, measured and
  expressed in T: (phidot, xdot, ydot) = J v and (phiddot, xddot, yddot) = J vdot + Jdot v.
- **Contact wrench** fed to the arm: (tau_z, f_x, f_y) in T, the wrench the object applies to
  the plate, torque about H's origin. The arm's equations of motion are
  M vdot + C(q, v) = tau_g(q) + tau + J^T w_obj, so the torque realizing vdot is
  tau = M vdot + (C - tau_g) - J^T w_obj.

Damped least squares: J^-1 r is computed as V diag(s_i / (s_i^2 + lambda^2)) U^T r from the SVD
J = U diag(s) V^T, with lambda^2 = (1 - (s_min / threshold)^2) max_damping^2 when the smallest
singular value s_min falls below `threshold` and 0 above it (Nakamura-Hanafusa / Maciejewski).
The solution is exact where s_min >= threshold. Along a singular direction the gain is
s / (s^2 + lambda^2); with max_damping >= threshold / sqrt(2) (the defaults are equal) it never
exceeds 1 / threshold, so |J^-1 r| <= |r| / threshold for every J, singular or not: never NaN.
"""

import contextlib
import dataclasses as dc
import math
import os
from importlib import resources

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from rolling_drake.config.station import PlanarArmParams, arm_vector
from rolling_drake.errors import ArmInputError

JOINT_NAMES: tuple[str, ...] = ("shoulder", "elbow", "wrist")
LINK_NAMES: tuple[str, ...] = ("link1", "link2", "link3")
HAND_FRAME_NAME = "hand"
MODEL_NAME = "planar_3r_arm"
SDF_FILENAME = "planar_3r_arm.sdf"
# Rows (w_z, v_x, v_y) of Drake's 6-row spatial quantities (w_x, w_y, w_z, v_x, v_y, v_z).
PLANAR_ROWS = (2, 3, 4)


def planar_arm_sdf(params: PlanarArmParams | None = None) -> str:
    """The arm's SDFormat text for `params`; the defaults give the shipped file exactly.

    Each link is a uniform rod along its x axis (inertia m L^2/12 about y and z at its centre,
    zero about its axis); joint poses are at the child link's origin. Visual geometry only: the
    rolling contact is modelled analytically, not by Drake's collision engine.
    """
    p = PlanarArmParams() if params is None else params
    p.validate()
    lengths, masses = p.link_lengths, p.link_masses
    links, joints = [], []
    colors = ("0.55 0.57 0.62 1", "0.45 0.47 0.52 1", "0.35 0.37 0.42 1")
    for i, (name, length, mass) in enumerate(zip(LINK_NAMES, lengths, masses, strict=True)):
        parent = "world" if i == 0 else LINK_NAMES[i - 1]
        # link1's origin is the model frame's (T); each later link starts at its parent's end.
        pose = "<pose>0 0 0 0 0 0</pose>"
        if i > 0:
            pose = f'<pose relative_to="{parent}">{float(lengths[i - 1])!r} 0 0 0 0 0</pose>'
        inertia = float(mass) * float(length) ** 2 / 12.0
        plate = ""
        if i == 2:
            plate = (
                '      <visual name="plate">\n'
                f"        <pose>{float(length) - p.plate_thickness / 2.0!r} 0 0 0 0 0</pose>\n"
                f"        <geometry><box><size>{float(p.plate_thickness)!r} "
                f"{float(p.plate_width)!r} 0.02</size></box></geometry>\n"
                "        <material><diffuse>0.8 0.6 0.3 1</diffuse></material>\n"
                "      </visual>\n"
            )
        links.append(
            f'    <link name="{name}">\n'
            f"      {pose}\n"
            "      <inertial>\n"
            f"        <pose>{float(length) / 2.0!r} 0 0 0 0 0</pose>\n"
            f"        <mass>{float(mass)!r}</mass>\n"
            "        <inertia>\n"
            f"          <ixx>0</ixx><iyy>{inertia!r}</iyy><izz>{inertia!r}</izz>\n"
            "          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz>\n"
            "        </inertia>\n"
            "      </inertial>\n"
            '      <visual name="rod">\n'
            f"        <pose>{float(length) / 2.0!r} 0 0 0 0 0</pose>\n"
            f"        <geometry><box><size>{float(length)!r} 0.03 0.02</size></box></geometry>\n"
            f"        <material><diffuse>{colors[i]}</diffuse></material>\n"
            "      </visual>\n"
            f"{plate}"
            "    </link>\n"
        )
        joints.append(
            f'    <joint name="{JOINT_NAMES[i]}" type="revolute">\n'
            f"      <parent>{parent}</parent>\n"
            f"      <child>{name}</child>\n"
            "      <axis>\n"
            "        <xyz>0 0 1</xyz>\n"
            "        <limit>\n"
            f"          <lower>{float(p.position_lower[i])!r}</lower>\n"
            f"          <upper>{float(p.position_upper[i])!r}</upper>\n"
            f"          <effort>{float(p.torque_limits[i])!r}</effort>\n"
            f"          <velocity>{float(p.velocity_limits[i])!r}</velocity>\n"
            "        </limit>\n"
            "        <dynamics><damping>0</damping></dynamics>\n"
            "      </axis>\n"
            "    </joint>\n"
        )
    hand = (
        f'    <frame name="{HAND_FRAME_NAME}" attached_to="link3">\n'
        f"      <pose>{float(lengths[2])!r} 0 0 0 0 {-math.pi / 2!r}</pose>\n"
        "    </frame>\n"
    )
    return (
        '<?xml version="1.0"?>\n'
        "<!-- Planar 3R arm carrying the plate hand (rolling_drake, RD-6). Generated by\n"
        "     rolling_drake.dynamics.planar_arm.planar_arm_sdf(PlanarArmParams()): keep equal.\n"
        "     Frames: the model frame is the table frame T (origin at the shoulder, z out of the\n"
        "     table); `hand` is H, the centre of the plate's top surface, y_H along link 3. -->\n"
        '<sdf version="1.9">\n'
        f'  <model name="{MODEL_NAME}">\n'
        + "".join(links)
        + "".join(joints)
        + hand
        + "  </model>\n</sdf>\n"
    )


def shipped_sdf_path() -> str:
    """The path of the shipped SDFormat model (the default parameters)."""
    return str(resources.files("rolling_drake.models").joinpath(SDF_FILENAME))


@dc.dataclass(frozen=True)
class PlanarArm:
    """The finalized arm plant with its frames looked up once.

    State and actuation are ordered (shoulder, elbow, wrist): q, v and tau alike.

    Attributes:
        plant: the continuous (time_step 0), torque-actuated, finalized MultibodyPlant.
        scene_graph: the SceneGraph when built into a DiagramBuilder, else None.
        model_instance: the arm's model instance.
        hand_frame: the frame H. world_frame: the table frame T.
        params: the parameters it was built from.
        torque_limits, velocity_limits: per joint (from the plant's actuators and joints).
        home_positions: the home joint angles [rad].
        home_hand_position: (x, y) of H in T at home [m], the origin of {s}.
    """

    plant: MultibodyPlant
    scene_graph: object
    model_instance: object
    hand_frame: object
    world_frame: object
    params: PlanarArmParams
    torque_limits: np.ndarray
    velocity_limits: np.ndarray
    home_positions: np.ndarray
    home_hand_position: np.ndarray


@contextlib.contextmanager
def _parser_package_map_allowed():
    """Lets Parser() register Drake's remote `drake_models` package under a DRAKE_ALLOW_NETWORK
    that names other services only (e.g. lcm:meshcat in the tests): the constructor refuses
    otherwise, though the arm's model uses no package:// URI and nothing is downloaded."""
    allowed = os.environ.get("DRAKE_ALLOW_NETWORK")
    if allowed is None or "package_map" in allowed.split(":"):
        yield
        return
    others = [name for name in allowed.split(":") if name and name != "none"]
    os.environ["DRAKE_ALLOW_NETWORK"] = ":".join([*others, "package_map"])
    try:
        yield
    finally:
        os.environ["DRAKE_ALLOW_NETWORK"] = allowed


def build_planar_arm(params: PlanarArmParams | None = None, builder=None) -> PlanarArm:
    """Builds the arm's MultibodyPlant from the SDFormat model and finalizes it.

    The default parameters load the shipped file; other parameters load `planar_arm_sdf`'s text.

    Args:
        params: the arm's parameters (defaults: PlanarArmParams()).
        builder: a DiagramBuilder to add the plant and a SceneGraph to (for visualization);
            None makes a standalone plant.
    Returns:
        the PlanarArm (plant finalized, in-plane gravity set).
    """
    p = PlanarArmParams() if params is None else params
    p.validate()
    if builder is None:
        plant, scene_graph = MultibodyPlant(time_step=0.0), None
    else:
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    with _parser_package_map_allowed():
        parser = Parser(plant)
    if p == PlanarArmParams():
        (model_instance,) = parser.AddModels(shipped_sdf_path())
    else:
        (model_instance,) = parser.AddModels(file_contents=planar_arm_sdf(p), file_type="sdf")
    plant.mutable_gravity_field().set_gravity_vector(p.gravity_vector())
    plant.Finalize()
    torque_limits = np.array(
        [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()]
    )
    velocity_limits = np.array(
        [plant.GetJointByName(name).velocity_upper_limits()[0] for name in JOINT_NAMES]
    )
    arm = PlanarArm(
        plant=plant,
        scene_graph=scene_graph,
        model_instance=model_instance,
        hand_frame=plant.GetFrameByName(HAND_FRAME_NAME),
        world_frame=plant.world_frame(),
        params=p,
        torque_limits=torque_limits,
        velocity_limits=velocity_limits,
        home_positions=np.array(p.home_positions, dtype=float),
        home_hand_position=np.full(2, np.nan),
    )
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, arm.home_positions)
    return dc.replace(arm, home_hand_position=hand_pose(arm, context)[1:])


def set_arm_state(arm: PlanarArm, context, q, v=None) -> None:
    """Writes joint angles q [rad] (and velocities v [rad/s]) into the plant context."""
    arm.plant.SetPositions(context, arm_vector(q, 3, "q"))
    if v is not None:
        arm.plant.SetVelocities(context, arm_vector(v, 3, "v"))


def hand_pose(arm: PlanarArm, context) -> np.ndarray:
    """The hand's planar pose (phi [rad], x [m], y [m]) in T (phi in (-pi, pi])."""
    X_TH = arm.hand_frame.CalcPoseInWorld(context)
    R = X_TH.rotation().matrix()
    p = X_TH.translation()
    return np.array([math.atan2(R[1, 0], R[0, 0]), p[0], p[1]])


def joint_positions_from_hand_pose(arm: PlanarArm, pose_T, elbow_sign: float = -1.0):
    """Inverse kinematics: joint angles [rad] putting H at the planar pose (phi, x, y) in T.

    The wrist joint sits L3 behind H along -y_H; the shoulder-elbow-wrist triangle then gives
    q2 = elbow_sign * acos((|p_W|^2 - L1^2 - L2^2) / (2 L1 L2)) (home has elbow_sign = -1),
    q1 from the wrist's direction, and q3 = phi + pi/2 - q1 - q2 (wrapped).

    Raises:
        ArmInputError: the pose is out of reach (or elbow_sign is not +-1).
    """
    phi, x, y = arm_vector(pose_T, 3, "pose_T")
    if elbow_sign not in (-1.0, 1.0):
        raise ArmInputError(f"elbow_sign: must be +1 or -1, got {elbow_sign!r}")
    L1, L2, L3 = arm.params.link_lengths
    w_x, w_y = x + L3 * math.sin(phi), y - L3 * math.cos(phi)
    c2 = (w_x * w_x + w_y * w_y - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)
    if not -1.0 <= c2 <= 1.0:
        raise ArmInputError(f"pose_T: the wrist point ({w_x:.4g}, {w_y:.4g}) m is out of reach")
    q2 = elbow_sign * math.acos(c2)
    q1 = math.atan2(w_y, w_x) - math.atan2(L2 * math.sin(q2), L1 + L2 * math.cos(q2))
    q3 = wrap_angle(phi + math.pi / 2 - q1 - q2)
    return np.array([wrap_angle(q1), q2, q3])


def hand_jacobian(arm: PlanarArm, context) -> np.ndarray:
    """J (3x3): rows (w_z, v_x, v_y) of H's spatial velocity Jacobian in T, w.r.t. v."""
    J = arm.plant.CalcJacobianSpatialVelocity(
        context,
        JacobianWrtVariable.kV,
        arm.hand_frame,
        np.zeros(3),
        arm.world_frame,
        arm.world_frame,
    )
    return J[PLANAR_ROWS, :]


def hand_bias_acceleration(arm: PlanarArm, context) -> np.ndarray:
    """Jdot v (3): rows (w_z, v_x, v_y) of H's bias spatial acceleration in T."""
    bias = arm.plant.CalcBiasSpatialAcceleration(
        context,
        JacobianWrtVariable.kV,
        arm.hand_frame,
        np.zeros(3),
        arm.world_frame,
        arm.world_frame,
    ).get_coeffs()
    return bias[list(PLANAR_ROWS)]


@dc.dataclass(frozen=True)
class ArmTerms:
    """The arm's dynamics at one state: M vdot + bias = tau + J^T w_obj.

    Attributes:
        M: mass matrix (3x3) [kg m^2].
        bias: C(q, v) v - tau_g(q) (3) [N m] (Coriolis/centrifugal minus gravity).
        J: hand Jacobian (3x3), rows (w_z, v_x, v_y) in T.
        Jdot_v: hand bias acceleration (3), rows (w_z, v_x, v_y) in T.
        pose: the hand's planar pose (phi, x, y) in T.
        velocity: the hand's (phidot, xdot, ydot) = J v in T.
    """

    M: np.ndarray
    bias: np.ndarray
    J: np.ndarray
    Jdot_v: np.ndarray
    pose: np.ndarray
    velocity: np.ndarray


def arm_terms(arm: PlanarArm, context) -> ArmTerms:
    """Everything task-space control or an arm-object coupling needs at the context's state."""
    plant = arm.plant
    J = hand_jacobian(arm, context)
    return ArmTerms(
        M=plant.CalcMassMatrix(context),
        bias=plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context),
        J=J,
        Jdot_v=hand_bias_acceleration(arm, context),
        pose=hand_pose(arm, context),
        velocity=J @ plant.GetVelocities(context),
    )


@dc.dataclass
class DampingRule:
    """Damped least squares for J^-1: lambda^2 = (1 - (s_min/threshold)^2) max_damping^2 when
    the smallest singular value s_min < threshold, else 0. With max_damping = threshold the
    gain along the weakest direction rises linearly from 0 (s_min = 0) to 1/threshold.

    Attributes:
        threshold: s_min below which damping starts (J's mixed units: the w_z row is
            dimensionless, the v rows are in m). For the default links s_min is 0.152 at home
            and about 0.15 |sin q2| near the straight elbow (q2 = 0), so the default 0.03
            damps only within ~0.2 rad of it.
        max_damping: lambda at s_min = 0 (keep it >= threshold / sqrt(2) for the gain bound
            1 / threshold).
    """

    threshold: float = 0.03
    max_damping: float = 0.03

    def validate(self, path: str = "damping") -> None:
        for name in ("threshold", "max_damping"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0.0:
                raise ArmInputError(f"{path}.{name}: must be a finite number > 0, got {value!r}")


def damped_solve(J: np.ndarray, r: np.ndarray, rule: DampingRule | None = None):
    """x = J^-1 r by damped least squares (see DampingRule); exact when s_min >= threshold.

    Returns:
        (x, s_min or a lower bound of it when that clears the threshold, lambda^2).
    """
    rule = DampingRule() if rule is None else rule
    r = np.asarray(r, dtype=float)
    # Cheap certificate s_min >= 2 |det J| / |J|_F^2 (from s1 s2 <= |J|_F^2 / 2): when it
    # clears the threshold the undamped solve is exact and the SVD is skipped.
    (a, b, c), (d, e, f), (g, h, i) = J.tolist()
    co = (e * i - f * h, f * g - d * i, d * h - e * g)  # cofactors of the first row
    det = a * co[0] + b * co[1] + c * co[2]
    fro2 = a * a + b * b + c * c + d * d + e * e + f * f + g * g + h * h + i * i
    bound = 2.0 * abs(det) / fro2 if fro2 > 0.0 else 0.0
    if bound >= rule.threshold:
        # Cramer's rule through the adjugate (rows of J^-1 = columns of cofactors / det).
        r0, r1, r2 = r.tolist()
        x0 = (co[0] * r0 + (c * h - b * i) * r1 + (b * f - c * e) * r2) / det
        x1 = (co[1] * r0 + (a * i - c * g) * r1 + (c * d - a * f) * r2) / det
        x2 = (co[2] * r0 + (b * g - a * h) * r1 + (a * e - b * d) * r2) / det
        return np.array([x0, x1, x2]), bound, 0.0
    U, s, Vt = np.linalg.svd(J)
    s_min = s[-1]
    lam2 = 0.0
    if s_min < rule.threshold:
        lam2 = (1.0 - (s_min / rule.threshold) ** 2) * rule.max_damping**2
    return Vt.T @ ((s / (s * s + lam2)) * (U.T @ r)), s_min, lam2


def inverse_dynamics_torque(
    terms: ArmTerms, a_des, wrench=None, rule: DampingRule | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Task-space inverse dynamics for a desired hand acceleration in T.

    vdot = J^-1 (a_des - Jdot v) (damped least squares), tau = M vdot + (C - tau_g) - J^T w_obj.

    Args:
        terms: arm_terms at the current state.
        a_des: desired (phiddot, xddot, yddot) of H in T [rad/s^2, m/s^2].
        wrench: (tau_z, f_x, f_y) in T [N m, N] that the object applies to the plate, torque
            about H's origin (None: no contact).
        rule: the damping rule.
    Returns:
        (tau [N m], vdot [rad/s^2]), unsaturated.
    """
    vdot, _, _ = damped_solve(terms.J, np.asarray(a_des, dtype=float) - terms.Jdot_v, rule)
    tau = terms.M @ vdot + terms.bias
    if wrench is not None:
        tau = tau - terms.J.T @ np.asarray(wrench, dtype=float)
    return tau, vdot


def saturate(tau: np.ndarray, limits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint clipping to +-limits: (clipped torque, 1.0 where clipped else 0.0)."""
    clipped = np.clip(tau, -limits, limits)
    return clipped, (clipped != tau).astype(float)


# --- Frame and twist conversions ------------------------------------------------------------
# Scalar math: these run in the 1 kHz loop on 3-vectors, where numpy's per-call cost dominates.


def _rotate(phi: float, x: float, y: float) -> tuple[float, float]:
    """R(phi) (x, y): a vector in H's axes -> the same vector in T's."""
    c, s = math.cos(phi), math.sin(phi)
    return c * x - s * y, s * x + c * y


def table_pose_from_s(pose_s, home_hand_position) -> np.ndarray:
    """Planar hand pose (beta_sh, x_sh, z_sh) in {s} -> (phi, x, y) of H in T."""
    beta, x_s, z_s = arm_vector(pose_s, 3, "pose_s")
    return np.array([-beta, home_hand_position[0] + x_s, home_hand_position[1] + z_s])


def s_pose_from_table(pose_T, home_hand_position) -> np.ndarray:
    """(phi, x, y) of H in T -> the planar hand pose (beta_sh, x_sh, z_sh) in {s}."""
    phi, x, y = arm_vector(pose_T, 3, "pose_T")
    return np.array([-phi, x - home_hand_position[0], y - home_hand_position[1]])


def table_velocity_from_body_twist(phi: float, twist_h) -> np.ndarray:
    """Hand body twist (omega_y, v_x, v_z) in {h} -> (phidot, xdot, ydot) in T."""
    omega_y, v_x, v_z = twist_h
    return np.array([-omega_y, *_rotate(phi, v_x, v_z)])


def body_twist_from_table_velocity(phi: float, velocity_T) -> np.ndarray:
    """(phidot, xdot, ydot) in T -> the hand body twist (omega_y, v_x, v_z) in {h}."""
    phidot, xdot, ydot = velocity_T
    return np.array([-phidot, *_rotate(-phi, xdot, ydot)])


def table_acceleration_from_body(phi: float, twist_h, accel_h) -> np.ndarray:
    """Body-twist derivative (alpha_y, a_x, a_z) in {h} -> (phiddot, xddot, yddot) in T.

    a_W = R_TH (a + omega x v): with omega = (0, omega_y, 0), v = (v_x, 0, v_z) in {h},
    omega x v = (omega_y v_z, 0, -omega_y v_x).
    """
    omega_y, v_x, v_z = twist_h
    alpha_y, a_x, a_z = accel_h
    return np.array([-alpha_y, *_rotate(phi, a_x + omega_y * v_z, a_z - omega_y * v_x)])


def body_acceleration_from_table(phi: float, twist_h, accel_T) -> np.ndarray:
    """(phiddot, xddot, yddot) in T -> the body-twist derivative (alpha_y, a_x, a_z) in {h}."""
    omega_y, v_x, v_z = twist_h
    phiddot, xddot, yddot = accel_T
    a_x, a_z = _rotate(-phi, xddot, yddot)
    return np.array([-phiddot, a_x - omega_y * v_z, a_z + omega_y * v_x])


def hand_body_twist(arm: PlanarArm, context) -> np.ndarray:
    """The hand body twist (omega_y, v_x, v_z) in {h} at the context's joint state."""
    J = hand_jacobian(arm, context)
    return body_twist_from_table_velocity(
        hand_pose(arm, context)[0], J @ arm.plant.GetVelocities(context)
    )


def joint_velocities_from_body_twist(arm: PlanarArm, context, twist_h) -> np.ndarray:
    """Joint velocities v [rad/s] giving the hand body twist (omega_y, v_x, v_z) in {h} at the
    context's joint angles (exact away from singularities, damped least squares near them)."""
    twist = arm_vector(twist_h, 3, "twist_h")
    velocity_T = table_velocity_from_body_twist(hand_pose(arm, context)[0], twist)
    return damped_solve(hand_jacobian(arm, context), velocity_T)[0]


def plate_wrench_from_contact_wrench(contact_wrench, u_h: float) -> np.ndarray:
    """Planar contact wrench -> the wrench the object applies to the plate about H, in {h}.

    Args:
        contact_wrench: (tau_y, f_x, f_z), the wrench the hand applies to the object, in the
            contact frame {c_h} (axes those of {h} for the plate's chart (u, v, 0)), torque
            about the contact point (the rolling model's convention).
        u_h: the contact's position along x_h [m].
    Returns:
        (tau_y, f_x, f_z) in {h}, by the object on the plate, torque about H's origin:
        the negated wrench shifted by p_HC = (u_h, 0, 0): tau_y = -tau_y_c + u_h f_z.
    """
    tau_y, f_x, f_z = arm_vector(contact_wrench, 3, "contact_wrench")
    return np.array([-tau_y + u_h * f_z, -f_x, -f_z])


def table_wrench_from_body(phi: float, wrench_h) -> np.ndarray:
    """Planar wrench (tau_y, f_x, f_z) in {h} -> (tau_z, f_x, f_y) in T (same point)."""
    tau_y, f_x, f_z = wrench_h
    return np.array([-tau_y, *_rotate(phi, f_x, f_z)])


def wrap_angle(angle: float) -> float:
    """The angle wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def integrate_hand_reference(pose_T, twist_h, accel_h, dt: float):
    """Advances a hand reference by dt under a held body-twist derivative (alpha_y, a_x, a_z).

    The twist (omega_y, v_x, v_z) in {h} integrates exactly (twist + accel dt); the pose moves
    by the SE(2) exponential of the mean twist over the step (second order; exact for a
    constant twist).

    Args:
        pose_T: (phi, x, y) of H in T. twist_h: (omega_y, v_x, v_z) in {h}.
        accel_h: (alpha_y, a_x, a_z) in {h}. dt: step [s].
    Returns:
        (pose_T, twist_h) at t + dt.
    """
    twist_next = np.asarray(twist_h, dtype=float) + dt * np.asarray(accel_h, dtype=float)
    omega_y, v_x, v_z = (0.5 * (np.asarray(twist_h, dtype=float) + twist_next)).tolist()
    dphi = -omega_y * dt
    # Displacement in H's starting frame: integral of Rot(phidot t) v over the step.
    if abs(dphi) < 1e-6:
        a_sin, b_cos = 1.0 - dphi * dphi / 6.0, 0.5 * dphi
    else:
        a_sin, b_cos = math.sin(dphi) / dphi, (1.0 - math.cos(dphi)) / dphi
    phi, x, y = pose_T
    dx, dy = _rotate(phi, dt * (a_sin * v_x - b_cos * v_z), dt * (b_cos * v_x + a_sin * v_z))
    return np.array([phi + dphi, x + dx, y + dy]), twist_next


def kinetic_energy(arm: PlanarArm, context) -> float:
    """The arm's kinetic energy [J]."""
    return float(arm.plant.CalcKineticEnergy(context))


# --- Closed-form dynamics (scalar-generic) ---------------------------------------------------
# The same terms as arm_terms, written out for three uniform rods (the SDFormat model's links)
# so that they can be evaluated without a MultibodyPlant and traced with pydrake.symbolic (the
# compiled station, rolling_drake.compiled.station). With theta_k = q_1 + ... + q_k the link
# angles, w_k their rates, e_k = (cos theta_k, sin theta_k), joint k at p_k (p_1 = 0,
# p_{k+1} = p_k + L_k e_k), link k's centre of mass at c_k = p_k + (L_k / 2) e_k:
#   Jv_k[:, j] = z x (c_k - p_j) for j <= k (0 otherwise), Jw_k = (1 for j <= k),
#   M = sum_k m_k Jv_k^T Jv_k + (m_k L_k^2 / 12) Jw_k^T Jw_k,
#   C v = sum_k Jv_k^T m_k a_k, a_k = -sum_{i<k} w_i^2 L_i e_i - w_k^2 (L_k / 2) e_k (the centre
#   of mass's acceleration at vdot = 0; planar rotation adds no gyroscopic term),
#   tau_g = sum_k Jv_k^T m_k g, and for H = p_3 + L_3 e_3: J = rows (1, 1, 1) and
#   z x (H - p_j), Jdot v = (0, -sum_k w_k^2 L_k e_k), phi = theta_3 - pi/2.


def stack_arm_terms(terms, shape: tuple, K: int) -> np.ndarray:
    """One array of `closed_form_arm_terms` evaluated on K samples at once (its entries
    per-sample arrays or constants) as a float array (K, *shape)."""
    terms = np.asarray(terms, dtype=object)
    out = np.empty((K, *shape))
    for idx in np.ndindex(*shape):
        out[(slice(None), *idx)] = np.asarray(terms[idx], dtype=float)
    return out


def closed_form_arm_terms(params: PlanarArmParams, q, v, m=math) -> ArmTerms:
    """arm_terms (M, bias, J, Jdot_v, pose, velocity) in closed form (comment above).

    Args:
        params: the arm's parameters (validated by the caller: build_planar_arm).
        q, v: joint angles [rad] and velocities [rad/s] (3 each): floats, or AutoDiffXd /
            symbolic scalars with m the matching math namespace (pydrake.math for those).
        m: the math namespace (math for floats).
    Returns:
        ArmTerms; for floats the arrays are float and phi is wrapped to (-pi, pi] as
        hand_pose's; for other scalars the arrays hold objects and phi = theta_3 - pi/2.
    """
    lengths = [float(x) for x in params.link_lengths]
    masses = [float(x) for x in params.link_masses]
    g_x, g_y = (float(x) for x in params.gravity_vector()[:2])
    q0, q1, q2 = q
    v0, v1, v2 = v
    theta = (q0, q0 + q1, q0 + q1 + q2)
    w = (v0, v0 + v1, v0 + v1 + v2)
    e = [(m.cos(t), m.sin(t)) for t in theta]
    joints = [(0.0, 0.0)]
    for k in range(2):
        joints.append((joints[k][0] + lengths[k] * e[k][0], joints[k][1] + lengths[k] * e[k][1]))
    hand = (joints[2][0] + lengths[2] * e[2][0], joints[2][1] + lengths[2] * e[2][1])
    M = [[0.0] * 3 for _ in range(3)]
    bias = [0.0] * 3
    # The centripetal acceleration of joint k (at vdot = 0), accumulated along the chain.
    acc = (0.0, 0.0)
    for k in range(3):
        half = 0.5 * lengths[k]
        com = (joints[k][0] + half * e[k][0], joints[k][1] + half * e[k][1])
        w2 = w[k] * w[k]
        a_com = (acc[0] - w2 * half * e[k][0], acc[1] - w2 * half * e[k][1])
        acc = (acc[0] - w2 * lengths[k] * e[k][0], acc[1] - w2 * lengths[k] * e[k][1])
        # Columns j <= k of Jv_k: z x (c_k - p_j) = (-(c_y - p_y), c_x - p_x).
        cols = [(joints[j][1] - com[1], com[0] - joints[j][0]) for j in range(k + 1)]
        inertia = masses[k] * lengths[k] ** 2 / 12.0
        force = (masses[k] * (a_com[0] - g_x), masses[k] * (a_com[1] - g_y))
        for i in range(k + 1):
            bias[i] = bias[i] + cols[i][0] * force[0] + cols[i][1] * force[1]
            for j in range(k + 1):
                dot = cols[i][0] * cols[j][0] + cols[i][1] * cols[j][1]
                M[i][j] = M[i][j] + masses[k] * dot + inertia
    J = [[1.0, 1.0, 1.0], [0.0] * 3, [0.0] * 3]
    for j in range(3):
        J[1][j] = joints[j][1] - hand[1]
        J[2][j] = hand[0] - joints[j][0]
    velocity = [sum(J[r][j] * v[j] for j in range(3)) for r in range(3)]
    jdot_v = [0.0 * acc[0], acc[0], acc[1]]
    phi = theta[2] - math.pi / 2
    scalars = [*q, *v]
    if all(isinstance(s, float | int | np.floating) for s in scalars):
        phi = math.atan2(math.sin(phi), math.cos(phi))
        dtype = float
    else:
        dtype = object
    return ArmTerms(
        M=np.array(M, dtype=dtype),
        bias=np.array(bias, dtype=dtype),
        J=np.array(J, dtype=dtype),
        Jdot_v=np.array(jdot_v, dtype=dtype),
        pose=np.array([phi, hand[0], hand[1]], dtype=dtype),
        velocity=np.array(velocity, dtype=dtype),
    )
