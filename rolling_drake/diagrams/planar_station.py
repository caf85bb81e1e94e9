"""MakePlanarStation: the simulated planar rolling station (RD-6 item 8), wiring only.

Conventions (rolling_drake.dynamics.planar_arm has them in full):

- Table frame T: origin at the shoulder joint, x_T horizontal along the table, y_T up the
  slope, z_T out of the table; in-plane gravity (0, -9.81 sin 24 deg, 0) = (0, -3.99, 0) m/s^2.
  Joint angles are positive about z_T; all zero is the arm straight along +x_T.
- Hand frame H: the centre of the plate's top surface at the end of link 3; y_H the plate's
  outward normal along link 3, x_H along the plate (|x_H| <= plate_width / 2 is on the plate).
- The rolling model's frame {s}: origin at the home hand position (computed from the link
  lengths: 3.59 mm below the issue's (0.55, 0.50) m), x_s = x_T, z_s = y_T, y_s = -z_T, so an
  angle beta about y_s is -theta about z_T; {h} likewise for H (x_h = x_H, z_h = y_H).
- The planar object state (10, in {s}): (beta_sh, x_sh, z_sh, s_o, u_h, omega_y, v_x, v_z,
  ds_o, du_h) (rolling_drake.dynamics.planar_curve).
- Contact wrench: (tau_y, f_x, f_z) of the hand on the object in {c_h} (axes of {h}), torque
  about the contact point; f_z > 0 while the plate pushes on the object (in contact).

The station is the plant (PlanarStationPlant: the arm and the object coupled exactly; with the
scenario's `hybrid.enabled`, PlanarHybridStationPlant: the same coupling through rolling,
sliding, flight and impacts), the camera (MocapCamera, seeded by `station.random_seed`) and the
encoders (JointEncoders); in simulation the e-stop is a constant 0.
"""

from __future__ import annotations

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from rolling_drake.diagrams.planar_hardware_station import MakePlanarHardwareStation
from rolling_drake.dynamics.station_truth import PlanarStationTruth, station_truth
from rolling_drake.errors import ScenarioError
from rolling_drake.hybrid.planar import ROLLING
from rolling_drake.systems.joint_encoders import JointEncoders
from rolling_drake.systems.mocap_camera import MocapCamera
from rolling_drake.systems.planar_hybrid_station_plant import PlanarHybridStationPlant
from rolling_drake.systems.planar_station_plant import PlanarStationPlant

# The station's exported ports, name -> size: the contract shared with the hardware station.
STATION_INPUTS = {"arm.torque": 3, "disturbance_wrench": 3}
STATION_OUTPUTS = {
    "arm.position_measured": 3,
    "arm.velocity_estimated": 3,
    "arm.torque_measured": 3,
    "arm.status_time": 1,
    "operator.estop": 1,
    "camera.object_pose": 3,
    "camera.capture_time": 1,
    "camera.fresh": 1,
    "truth.arm_state": 6,
    "truth.object_state": 10,
    "truth.contact_wrench": 3,
}
# The hybrid station's (scenario.hybrid.enabled) outputs beyond STATION_OUTPUTS, name -> size;
# and `truth.mode_history` (abstract: the tuple of StationModeRecord).
HYBRID_STATION_OUTPUTS = {"truth.mode": 1, "truth.object_body_state": 6}


def MakePlanarStation(
    scenario,
    hardware: bool = False,
    *,
    lcm=None,
    truth: PlanarStationTruth | None = None,
    sensor_seed: int | None = None,
) -> Diagram:
    """The simulated planar rolling station (conventions: the module docstring), or with
    hardware=True the LCM hardware station (RD-9: diagrams.planar_hardware_station), which
    exports the same ports minus `truth.*`.

    Args:
        scenario: a station scenario (LoadScenario("planar_station")): its `station` gives the
            arm, the object's mass and friction, the sensors and the camera's seed; its
            `pair.object` the ellipse.
        hardware: True makes the LCM hardware station (MakePlanarHardwareStation): arm status
            and mocap frames from LCM, arm.torque published as arm commands (docs/hardware.md).
        lcm: the hardware station's DrakeLcm (default: from the scenario's station.lcm.url,
            else memq://); the simulated station uses none.
        truth: the simulated truth (default station_truth(scenario)); trials pass randomized
            copies (PlanarStationTruth.with_draw: model mismatch).
        sensor_seed: the camera's noise seed (default the scenario's station.random_seed);
            trials pass their draw's seed.

    Input ports:
        arm.torque: joint torques (3) [N m] (clipped at the torque limits).
        disturbance_wrench: applied to the object (3): torque about its centre of mass about
            y_s [N m], force along x_s, z_s [N]; optional, zero when unconnected.
    Output ports:
        arm.position_measured: encoder joint angles (3) [rad].
        arm.velocity_estimated: filtered encoder velocities (3) [rad/s].
        arm.torque_measured: the torque applied after saturation (3) [N m].
        arm.status_time: when the latest arm status was sampled (1) [s].
        operator.estop: 1.0 once an e-stop was requested, else 0.0 (1; 0 in simulation; on
            hardware latched by an experiment_control_t ESTOP).
        camera.object_pose: (x_T, y_T [m], theta_T [rad]) of the object in T (3).
        camera.capture_time: when that frame was captured (1) [s] (-inf before the first).
        camera.fresh: 1.0 when that frame is at most two camera periods old, else 0.0 (1).
        truth.arm_state: (q [rad], v [rad/s]) (6).
        truth.object_state: the planar state in {s} (10).
        truth.contact_wrench: (tau_y [N m], f_x, f_z [N]) of the hand on the object (3); zero
            in flight.
    With scenario.hybrid.enabled, also:
        truth.mode: the plant's mode index (1) in PlanarHybridStationPlant.mode_names
            (rolling, sliding_forward, sliding_backward, flight, impact, edge,
            joint_velocity_limit).
        truth.object_body_state: (x, z [m], theta [rad] and their rates) of the object in {s}
            (6), in every mode (truth.object_state's contact part is held in flight): the
            centre of mass's position and velocity (camera.object_pose sees {o}'s, the
            ellipse's centre).
        truth.mode_history: the tuple of StationModeRecord (mode, time, guard, state,
            state_before, impulse) (abstract).

    Without hybrid a run ends through the plant's named termination events (contact_lost,
    friction_cone_exceeded, off_plate_edge, joint_velocity_limit), never an exception. With
    scenario.hybrid.enabled it goes on through the contact transitions (hybrid.mu_k,
    restitution, capture_speed) and ends only at the plate's edge (`edge`) or a joint's
    velocity limit (`joint_velocity_limit`), named in the simulator's status.

    Raises:
        ScenarioError: the scenario has no station (or its object is not a spheroid), or
            hardware=True with the simulation-only `truth` or `sensor_seed`, or an LCM URL
            that cannot be opened.
        OptionsError: a bad truth field (named `truth.<field>`).
    """
    if hardware:
        if scenario.station is None:
            raise ScenarioError("station: the hardware station needs a station scenario")
        if truth is not None or sensor_seed is not None:
            raise ScenarioError("truth, sensor_seed: simulation only (hardware=True)")
        return MakePlanarHardwareStation(scenario, lcm=lcm)
    del lcm  # the simulated station talks to no LCM
    truth = station_truth(scenario) if truth is None else truth
    station = scenario.station
    hybrid = getattr(scenario, "hybrid", None)
    hybrid = hybrid if hybrid is not None and hybrid.enabled else None
    builder = DiagramBuilder()
    if hybrid is None:
        plant = builder.AddNamedSystem("plant", PlanarStationPlant(truth))
    else:
        plant = builder.AddNamedSystem(
            "plant",
            PlanarHybridStationPlant(
                truth,
                mu_k=hybrid.mu_k,
                restitution=hybrid.restitution,
                capture_speed=hybrid.capture_speed,
            ),
        )
    camera = builder.AddNamedSystem(
        "camera",
        MocapCamera(station.camera, station.random_seed if sensor_seed is None else sensor_seed),
    )
    encoders = builder.AddNamedSystem("encoders", JointEncoders(station.encoders))
    estop = builder.AddNamedSystem("estop", ConstantVectorSource([0.0]))
    builder.Connect(plant.GetOutputPort("arm_state"), encoders.GetInputPort("arm_state"))
    builder.Connect(plant.GetOutputPort("object_pose_T"), camera.GetInputPort("true_pose"))
    builder.ExportInput(plant.GetInputPort("torque"), "arm.torque")
    builder.ExportInput(plant.GetInputPort("disturbance_wrench"), "disturbance_wrench")
    for system, port, name in (
        (encoders, "position_measured", "arm.position_measured"),
        (encoders, "velocity_estimated", "arm.velocity_estimated"),
        (plant, "torque_applied", "arm.torque_measured"),
        (encoders, "status_time", "arm.status_time"),
        (camera, "object_pose", "camera.object_pose"),
        (camera, "capture_time", "camera.capture_time"),
        (camera, "fresh", "camera.fresh"),
        (plant, "arm_state", "truth.arm_state"),
        (plant, "object_state", "truth.object_state"),
        (plant, "contact_wrench", "truth.contact_wrench"),
    ):
        builder.ExportOutput(system.GetOutputPort(port), name)
    if hybrid is not None:
        for port, name in (
            ("mode", "truth.mode"),
            ("object_body_state", "truth.object_body_state"),
            ("mode_history", "truth.mode_history"),
        ):
            builder.ExportOutput(plant.GetOutputPort(port), name)
    builder.ExportOutput(estop.get_output_port(), "operator.estop")
    diagram = builder.Build()
    diagram.set_name("planar_station")
    return diagram


def SetPlanarStationInitialState(station, context, scenario, s_o=None, u_h=None) -> None:
    """Puts the arm at home at rest and the object at rest on the plate (a consistent state),
    and, when the context has none, sets its accuracy to scenario.simulator.accuracy (the
    termination events' witness isolation needs one with an error-controlled integrator).

    Call before the simulator initializes (the encoders sample the state then).

    Args:
        station: MakePlanarStation's diagram.
        context: the root context of the station or of a diagram that holds it.
        scenario: the station scenario (its station.initial gives the defaults).
        s_o: the contact's curve parameter on the object [rad] (default initial.s_o).
        u_h: the contact's position along x_h [m] (default initial.u_h; beyond the plate's
            edge the run stops at once, `off_plate_edge`).
    """
    initial = scenario.station.initial
    plant = station.GetSubsystemByName("plant")
    s_o = initial.s_o if s_o is None else s_o
    u_h = initial.u_h if u_h is None else u_h
    plant_context = plant.GetMyMutableContextFromRoot(context)
    if isinstance(plant, PlanarHybridStationPlant):
        x = plant.contact_state(s_o, u_h)
        plant.set_state(plant_context, ROLLING, x)  # rolling at rest; the history restarts
    else:
        x = plant.consistent_state(s_o, u_h)
        plant_context.SetContinuousState(x)
    # Initialization events all read the state from before any of them: hold the initial arm
    # sample in the encoders already, so a controller's initialization reads the true start.
    encoders = station.GetSubsystemByName("encoders")
    encoders.SetSample(encoders.GetMyMutableContextFromRoot(context), x[:6], context.get_time())
    if context.get_accuracy() is None:
        context.SetAccuracy(scenario.simulator.accuracy)
