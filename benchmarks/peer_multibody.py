"""Peer benchmark: ball on a rotating plate simulated by Drake's MultibodyPlant.

The thesis validation case (5.6.3): a solid homogeneous ball (radius 2 m, mass 1 kg, inertia
2/5 m rho^2) rolls without slipping on a horizontal plate that spins about the world z axis at a
constant 7 rad/s. The ball starts with its contact point at the plate's axis (the origin), its
centre at p_WBo = (0, 0, 2) m, centre velocity v_WBo = (0, -2, 0) m/s and the angular velocity
that makes the contact velocity equal to the plate's (zero at the axis):

    v_WBo + w_WB x p_BoC = 0,  p_BoC = (0, 0, -rho)  =>  v_WBo = rho (w_y, -w_x, 0),

so w_WB = (1, 0, w_z) rad/s. The vertical spin w_z is free and conserved (the contact force
passes below the centre, so it exerts no torque about the vertical); the thesis's relative spin
of -7 rad/s with respect to the plate means w_z = 0 in the world. The analytic solution: the
contact point moves counter-clockwise on the circle of radius 1 m about (1, 0) in the world at
omega_c = 2/7 * 7 = 2 rad/s (period pi s), p_xy(t) = (1 - cos 2t, -sin 2t); normal force m g =
9.81 N, friction force m omega_c^2 rho_c = 4 N.

Here a general contact engine (a discrete MultibodyPlant with compliant point or hydroelastic
contact and regularized Coulomb friction) simulates the same case, so that our exact rolling
model can be compared with it. The plate is a thick box on a revolute joint about world z; its
speed is held by a stiff velocity feedback (PidController with only a D gain) on a massive plate,
and the plate speed actually achieved is logged and reported.

Run ``python benchmarks/peer_multibody.py`` to print a table for 10 s and 120 s. The function
:func:`simulate_ball_on_rotating_plate_multibody` is importable without side effects.

What to expect (pydrake 1.51, point contact, mu = 1, 2-core machine): the orbit radius grows
steadily, like exp(omega_c^2 h t / 2) - 1 (about 2e-3 per second at h = 1e-3 s): drift 2.0e-2
at 10 s and 0.28 at 120 s for h = 1e-3 s (13 s of wall time), 2.2e-3 and 2.7e-2 for h = 1e-4 s
(about 140 s of wall time). The drift scales with the time step and barely depends on the
discrete contact approximation (lagged, sap, similar, tamsi), the contact stiffness or mu, so
it comes from the first-order time stepping, not from friction regularization. The plate's
speed stays within 1e-4 rad/s of 7 rad/s. Hydroelastic contact (a tessellated ball, a contact
patch with spin friction against the -7 rad/s relative spin) departs from the rolling solution
by order one within 10 s and is offered only for exploration.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    ProximityProperties,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import RevoluteJoint, SpatialInertia, UnitInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

# Thesis case 5.6.3 (SI units).
BALL_RADIUS = 2.0  # rho_o [m]
BALL_MASS = 1.0  # [kg]
PLATE_RATE = 7.0  # plate angular velocity about world z [rad/s]
GRAVITY = 9.81  # [m/s^2], along -z
V0_WBo = np.array([0.0, -2.0, 0.0])  # initial ball centre velocity [m/s]
CIRCLE_CENTER = np.array([1.0, 0.0])  # analytic contact-point circle, world xy [m]
CIRCLE_RADIUS = 1.0  # [m]
CIRCLE_RATE = 2.0 / 7.0 * PLATE_RATE  # [rad/s], = 2

# Plate model: a thick square box whose top face is the plane z = 0 of the plate frame.
PLATE_HALF_WIDTH = 5.0  # [m]
PLATE_THICKNESS = 0.2  # [m]
PLATE_MASS = 100.0  # [kg]; Izz = m (2 w)^2 / 6 ~ 1.7e3 kg m^2 makes the ball's torque negligible

LOST_Z_TOLERANCE = 0.01  # the ball is lost if its centre height leaves 2 m +- 1 cm


def analytic_contact_xy(times: np.ndarray) -> np.ndarray:
    """Analytic contact point (= ball centre projected on the plate) in world xy.

    Args:
        times: sample times [s], shape (N,).

    Returns:
        (N, 2) positions [m] on the circle of radius 1 m about (1, 0), counter-clockwise at 2 rad/s.
    """
    phase = CIRCLE_RATE * np.asarray(times)
    return np.column_stack(
        [CIRCLE_CENTER[0] - CIRCLE_RADIUS * np.cos(phase), -CIRCLE_RADIUS * np.sin(phase)]
    )


def _ball_properties(
    contact_model: str,
    mu: float,
    point_stiffness: float,
    dissipation: float,
    hydroelastic_modulus: float,
    resolution_hint: float,
) -> ProximityProperties:
    props = ProximityProperties()
    AddContactMaterial(
        dissipation=dissipation,
        point_stiffness=point_stiffness,
        friction=CoulombFriction(mu, mu),
        properties=props,
    )
    if contact_model == "hydroelastic":
        AddCompliantHydroelasticProperties(
            resolution_hint=resolution_hint,
            hydroelastic_modulus=hydroelastic_modulus,
            properties=props,
        )
    return props


def _plate_properties(
    contact_model: str, mu: float, point_stiffness: float, dissipation: float
) -> ProximityProperties:
    props = ProximityProperties()
    AddContactMaterial(
        dissipation=dissipation,
        point_stiffness=point_stiffness,
        friction=CoulombFriction(mu, mu),
        properties=props,
    )
    if contact_model == "hydroelastic":
        AddRigidHydroelasticProperties(properties=props)
    return props


def simulate_ball_on_rotating_plate_multibody(
    duration: float = 120.0,
    time_step: float = 1e-3,
    contact_model: str = "point",
    mu: float = 1.0,
    discrete_contact_approximation: str = "lagged",
    point_stiffness: float = 1e5,
    dissipation: float = 10.0,
    hydroelastic_modulus: float = 1e7,
    resolution_hint: float = 0.1,
    plate_damping_gain: float = 1e5,
    ball_spin: float = 0.0,
    log_period: float = 0.01,
    check_period: float = 0.5,
) -> dict:
    """Simulates the thesis's ball-on-rotating-plate case with a discrete MultibodyPlant.

    The ball is a free body with a sphere collision geometry; the plate is a box on a revolute
    joint about world z, driven by u = kd (7 - w_plate) on a massive plate. Both geometries get
    the same point stiffness, so the combined stiffness is point_stiffness / 2 and the ball
    starts at its static equilibrium height 2 m - m g / (point_stiffness / 2) (point contact),
    with the no-slip angular velocity about the actual contact point (mid-penetration).

    Args:
        duration: simulated time [s].
        time_step: MultibodyPlant discrete time step [s].
        contact_model: "point" (sphere/box point contact), "hydroelastic" (compliant ball on
            a rigid plate; a contact patch) or "hydroelastic_with_fallback" (Drake's default;
            without hydroelastic properties it falls back to point contact, same as "point").
        mu: static and dynamic Coulomb friction coefficient of both geometries.
        discrete_contact_approximation: "lagged" (Drake 1.51's default), "sap", "similar" or
            "tamsi".
        point_stiffness: point-contact stiffness of each geometry [N/m].
        dissipation: Hunt-Crossley dissipation of each geometry [s/m].
        hydroelastic_modulus: ball's hydroelastic modulus [Pa] (contact_model "hydroelastic").
        resolution_hint: ball's hydroelastic mesh resolution [m] (contact_model "hydroelastic").
        plate_damping_gain: D gain of the plate's velocity feedback [N m s/rad].
        ball_spin: the ball's initial angular velocity about world z [rad/s]; 0 is the thesis's
            case (relative spin -7 rad/s). It does not affect ideal point-contact rolling.
        log_period: sampling period of the recorded trajectory [s] (100 Hz by default).
        check_period: how often [s] the run is checked for a lost ball (and stopped if so).

    Returns:
        dict with
          times (N,) [s]; xy (N, 2) ball centre in world xy [m]; z (N,) centre height [m];
          xy_analytic (N, 2) [m]; radius_drift = max_t | |xy - (1,0)| - 1 | / 1;
          final_radius_drift (the same at the last sample); max_position_error [m] and
          final_position_error [m] against the analytic p_xy(t); max_z_deviation [m] from the
          initial height; plate_rate_min / plate_rate_max [rad/s] and plate_rate_max_error
          [rad/s] = max_t |w_plate - 7|; wall_time_s; real_time_factor (sim time / wall time);
          simulated_time [s]; lost_ball (bool); lost_reason (str or None); settings (dict of the
          arguments and derived values used).
    """
    if contact_model not in ("point", "hydroelastic", "hydroelastic_with_fallback"):
        raise ValueError(f"unknown contact_model {contact_model!r}")
    plant_contact_model = "point" if contact_model == "point" else contact_model

    builder = DiagramBuilder()
    config = MultibodyPlantConfig(
        time_step=time_step,
        contact_model=plant_contact_model,
        discrete_contact_approximation=discrete_contact_approximation,
    )
    plant, _ = AddMultibodyPlant(config, builder)
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -GRAVITY])

    # Ball: solid homogeneous sphere, I = 2/5 m rho^2.
    ball_instance = plant.AddModelInstance("ball")
    ball = plant.AddRigidBody(
        "ball",
        ball_instance,
        SpatialInertia(BALL_MASS, np.zeros(3), UnitInertia.SolidSphere(BALL_RADIUS)),
    )
    plant.RegisterCollisionGeometry(
        ball,
        RigidTransform(),
        Sphere(BALL_RADIUS),
        "ball_collision",
        _ball_properties(
            contact_model, mu, point_stiffness, dissipation, hydroelastic_modulus, resolution_hint
        ),
    )

    # Plate: top face at z = 0 of the plate frame P, which spins about world z.
    plate_instance = plant.AddModelInstance("plate")
    size = [2 * PLATE_HALF_WIDTH, 2 * PLATE_HALF_WIDTH, PLATE_THICKNESS]
    p_PPcm = np.array([0.0, 0.0, -PLATE_THICKNESS / 2])
    plate = plant.AddRigidBody(
        "plate",
        plate_instance,
        SpatialInertia(
            PLATE_MASS, p_PPcm, UnitInertia.SolidBox(*size).ShiftFromCenterOfMass(-p_PPcm)
        ),
    )
    plant.RegisterCollisionGeometry(
        plate,
        RigidTransform(p_PPcm),
        Box(*size),
        "plate_collision",
        _plate_properties(contact_model, mu, point_stiffness, dissipation),
    )
    spin = plant.AddJoint(
        RevoluteJoint(
            "plate_spin", plant.world_frame(), plate.body_frame(), [0.0, 0.0, 1.0], damping=0.0
        )
    )
    plant.AddJointActuator("plate_motor", spin)
    plant.Finalize()

    # Plate speed: u = kd (7 - w) (kp = ki = 0; the desired angle is unused).
    drive = builder.AddNamedSystem(
        "plate_drive", PidController(kp=[0.0], ki=[0.0], kd=[plate_damping_gain])
    )
    target = builder.AddNamedSystem("plate_target", ConstantVectorSource([0.0, PLATE_RATE]))
    builder.Connect(
        plant.get_state_output_port(plate_instance), drive.get_input_port_estimated_state()
    )
    builder.Connect(target.get_output_port(), drive.get_input_port_desired_state())
    builder.Connect(drive.get_output_port_control(), plant.get_actuation_input_port(plate_instance))
    logger = LogVectorOutput(plant.get_state_output_port(), builder, publish_period=log_period)
    logger.set_name("state_logger")
    diagram = builder.Build()
    diagram.set_name("ball_on_rotating_plate_multibody")

    # Initial state at static equilibrium (point contact: combined stiffness k/2). The point
    # contact's force acts at mid-penetration, so the no-slip angular velocity uses that lever.
    penetration = BALL_MASS * GRAVITY / (0.5 * point_stiffness)
    z0 = BALL_RADIUS - penetration
    lever = z0 + 0.5 * penetration  # |p_BoC| [m]
    w0_WB = np.array([-V0_WBo[1] / lever, V0_WBo[0] / lever, ball_spin])
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    plant.SetFreeBodyPose(plant_context, ball, RigidTransform([0.0, 0.0, z0]))
    plant.SetFreeBodySpatialVelocity(plant_context, ball, SpatialVelocity(w0_WB, V0_WBo))
    spin.set_angle(plant_context, 0.0)
    spin.set_angular_rate(plant_context, PLATE_RATE)
    simulator.Initialize()

    # Logged plant state: [q; v]; the ball's free-body q is [qw qx qy qz x y z].
    ix = ball.floating_positions_start() + 4
    iw = plant.num_positions() + spin.velocity_start()

    def lost(state_log: np.ndarray) -> str | None:
        if not np.all(np.isfinite(state_log)):
            return "non-finite state"
        z = state_log[ix + 2]
        if np.any(np.abs(z - BALL_RADIUS) > LOST_Z_TOLERANCE):
            return f"centre height left {BALL_RADIUS} m +- {LOST_Z_TOLERANCE} m"
        if np.any(np.hypot(state_log[ix], state_log[ix + 1]) > PLATE_HALF_WIDTH):
            return "ball left the plate"
        return None

    lost_reason = None
    start = time.perf_counter()
    t = 0.0
    try:
        while t < duration - 1e-12 and lost_reason is None:
            t = min(t + check_period, duration)
            simulator.AdvanceTo(t)
            lost_reason = lost(logger.FindLog(context).data()[:, -1])
    except RuntimeError as err:  # e.g. the contact solver failed; report, do not crash
        lost_reason = f"simulation failed: {err}"
    wall_time = time.perf_counter() - start
    simulated_time = context.get_time()

    log = logger.FindLog(context)
    times = log.sample_times()
    data = log.data()
    xy = data[ix : ix + 2].T
    z = data[ix + 2]
    w_plate = data[iw]
    if lost_reason is None:
        lost_reason = lost(data)
    xy_analytic = analytic_contact_xy(times)
    radius_error = np.abs(np.linalg.norm(xy - CIRCLE_CENTER, axis=1) - CIRCLE_RADIUS)
    position_error = np.linalg.norm(xy - xy_analytic, axis=1)
    with np.errstate(invalid="ignore"):
        return dict(
            times=times,
            xy=xy,
            z=z,
            xy_analytic=xy_analytic,
            radius_drift=float(np.max(radius_error) / CIRCLE_RADIUS),
            final_radius_drift=float(radius_error[-1] / CIRCLE_RADIUS),
            max_position_error=float(np.max(position_error)),
            final_position_error=float(position_error[-1]),
            max_z_deviation=float(np.max(np.abs(z - z0))),
            plate_rate_min=float(np.min(w_plate)),
            plate_rate_max=float(np.max(w_plate)),
            plate_rate_max_error=float(np.max(np.abs(w_plate - PLATE_RATE))),
            wall_time_s=wall_time,
            real_time_factor=simulated_time / wall_time if wall_time > 0 else float("inf"),
            simulated_time=simulated_time,
            lost_ball=lost_reason is not None,
            lost_reason=lost_reason,
            settings=dict(
                engine="drake.MultibodyPlant (discrete)",
                duration=duration,
                time_step=time_step,
                contact_model=contact_model,
                plant_contact_model=plant_contact_model,
                discrete_contact_approximation=discrete_contact_approximation,
                mu=mu,
                point_stiffness=point_stiffness,
                dissipation=dissipation,
                hydroelastic_modulus=hydroelastic_modulus if contact_model != "point" else None,
                resolution_hint=resolution_hint if contact_model != "point" else None,
                plate_drive="PidController(kp=0, ki=0, kd) on the revolute joint",
                plate_damping_gain=plate_damping_gain,
                ball_spin=ball_spin,
                plate_mass=PLATE_MASS,
                plate_izz=float(plate.default_rotational_inertia().get_moments()[2]),
                initial_height=z0,
                initial_angular_velocity=w0_WB.tolist(),
                log_period=log_period,
            ),
        )


def main(argv: list[str] | None = None) -> None:
    """Prints the peer's drift table for the ball on the rotating plate (10 s and 120 s)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--durations", type=float, nargs="+", default=[10.0, 120.0])
    parser.add_argument("--time-step", type=float, default=1e-3)
    parser.add_argument(
        "--contact-model",
        default="point",
        choices=["point", "hydroelastic", "hydroelastic_with_fallback"],
    )
    parser.add_argument(
        "--approximation", default="lagged", choices=["lagged", "sap", "similar", "tamsi"]
    )
    parser.add_argument("--mu", type=float, default=1.0)
    args = parser.parse_args(argv)

    print("Ball on a plate spinning at 7 rad/s: Drake MultibodyPlant (discrete) vs the analytic")
    print("circle (radius 1 m about (1, 0), 2 rad/s). drift = max_t | |xy - (1,0)| - 1 | / 1.")
    header = (
        f"{'T [s]':>6} {'h [s]':>7} {'contact':>9} {'approx':>7} {'mu':>4} "
        f"{'drift':>9} {'final':>9} {'pos err':>8} {'|w-7|max':>9} "
        f"{'wall [s]':>8} {'RTF':>6}  lost"
    )
    print(header)
    print("-" * len(header))
    for duration in args.durations:
        r = simulate_ball_on_rotating_plate_multibody(
            duration=duration,
            time_step=args.time_step,
            contact_model=args.contact_model,
            mu=args.mu,
            discrete_contact_approximation=args.approximation,
        )
        lost = f"yes at {r['simulated_time']:.2f} s: {r['lost_reason']}" if r["lost_ball"] else "no"
        print(
            f"{duration:6.0f} {args.time_step:7.0e} {args.contact_model:>9.9} "
            f"{args.approximation:>7} {args.mu:4.1f} {r['radius_drift']:9.3e} "
            f"{r['final_radius_drift']:9.3e} {r['final_position_error']:8.3e} "
            f"{r['plate_rate_max_error']:9.2e} {r['wall_time_s']:8.2f} "
            f"{r['real_time_factor']:6.1f}  {lost}"
        )


if __name__ == "__main__":
    main()
