"""The station's controller diagram and the closed loop (RD-6): wiring only.

MakePlanarController consumes exactly the station's contract ports (the simulated
MakePlanarStation's and, in RD-9, the hardware station's), never `truth.` ports, so the same
controller runs against either.
"""

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Multiplexer

# The station outputs the controller reads, and the input it drives.
CONTROLLER_INPUTS = (
    "arm.position_measured",
    "arm.velocity_estimated",
    "arm.torque_measured",
    "arm.status_time",
    "operator.estop",
    "camera.object_pose",
    "camera.capture_time",
    "camera.fresh",
)
CONTROLLER_OUTPUT = "arm.torque"


def MakePlanarController(scenario, design, *, closed_loop: bool = True) -> Diagram:
    """The station's controller: ContactEstimator -> PlanarRollingController ->
    HandAccelerationController, for a precomputed design.

    Subsystems: `estimator` (systems.ContactEstimator), `rolling_controller`
    (systems.PlanarRollingController: the design's law, safe mode on a stale arm status, an
    e-stop or a lost estimate), `hand_controller` (systems.HandAccelerationController: task-space
    inverse dynamics on the controller's own arm model, with the predicted object wrench fed
    forward).

    Input ports: the station's contract outputs, CONTROLLER_INPUTS (`arm.torque_measured` is
    accepted for the contract and not used). Output ports: `arm.torque` (3, N m);
    `controller.state_estimate` (10), `controller.estimate_quality` (3),
    `controller.hand_acceleration` (3), `controller.mode` (3: mode, reason, since; see
    systems.rolling_controller), `controller.saturation` (3).

    Args:
        scenario: a station scenario (its nominal arm and object are the controller's models).
        design: a control.planar_design.PlanarControllerDesign.
        closed_loop: False runs the design's nominal commands only.
    """
    from rolling_drake.dynamics.planar_arm import build_planar_arm
    from rolling_drake.scenarios.builders import make_planar_model
    from rolling_drake.systems import (
        ContactEstimator,
        HandAccelerationController,
        PlanarRollingController,
    )

    station = scenario.station
    model = make_planar_model(scenario)
    builder = DiagramBuilder()
    estimator = builder.AddNamedSystem(
        "estimator", ContactEstimator(station, model, rate=station.controller_rate)
    )
    rolling = builder.AddNamedSystem(
        "rolling_controller",
        PlanarRollingController(
            design,
            estimator.dynamics,  # the model, compiled when a C compiler is available
            closed_loop=closed_loop,
            rate=station.controller_rate,
            status_stale_limit=station.status_stale_limit,
        ),
    )
    hand = builder.AddNamedSystem(
        "hand_controller", HandAccelerationController(build_planar_arm(station.arm))
    )
    arm_state = builder.AddNamedSystem("arm_state", Multiplexer([3, 3]))

    def export(port, name):
        builder.ExportInput(port, name)

    export(estimator.GetInputPort("position_measured"), "arm.position_measured")
    builder.ConnectInput("arm.position_measured", arm_state.get_input_port(0))
    export(estimator.GetInputPort("velocity_estimated"), "arm.velocity_estimated")
    builder.ConnectInput("arm.velocity_estimated", arm_state.get_input_port(1))
    export(estimator.GetInputPort("object_pose"), "camera.object_pose")
    export(estimator.GetInputPort("capture_time"), "camera.capture_time")
    export(estimator.GetInputPort("camera_fresh"), "camera.fresh")
    export(rolling.GetInputPort("status_time"), "arm.status_time")
    export(rolling.GetInputPort("estop"), "operator.estop")
    # Accepted for the contract (a driver-side torque check would read it), not used here.
    sink = builder.AddNamedSystem("torque_measured_sink", Multiplexer([3]))
    export(sink.get_input_port(0), "arm.torque_measured")

    builder.Connect(estimator.GetOutputPort("state"), rolling.GetInputPort("state"))
    builder.Connect(estimator.GetOutputPort("quality"), rolling.GetInputPort("quality"))
    builder.Connect(
        rolling.GetOutputPort("hand_acceleration"),
        estimator.GetInputPort("hand_acceleration_command"),
    )
    builder.Connect(arm_state.get_output_port(0), hand.GetInputPort("arm_state"))
    builder.Connect(
        rolling.GetOutputPort("hand_acceleration"), hand.GetInputPort("hand_acceleration")
    )
    builder.Connect(rolling.GetOutputPort("predicted_wrench"), hand.GetInputPort("contact_wrench"))
    builder.ExportOutput(hand.GetOutputPort("torque"), CONTROLLER_OUTPUT)
    builder.ExportOutput(estimator.GetOutputPort("state"), "controller.state_estimate")
    builder.ExportOutput(estimator.GetOutputPort("quality"), "controller.estimate_quality")
    builder.ExportOutput(rolling.GetOutputPort("hand_acceleration"), "controller.hand_acceleration")
    builder.ExportOutput(rolling.GetOutputPort("mode"), "controller.mode")
    builder.ExportOutput(hand.GetOutputPort("saturation"), "controller.saturation")
    diagram = builder.Build()
    diagram.set_name("planar_controller" if closed_loop else "planar_open_loop_controller")
    return diagram


def MakePlanarClosedLoop(station: Diagram, controller: Diagram) -> Diagram:
    """Connects a station (simulated or hardware) and a MakePlanarController diagram by port
    name: every controller input from the station output of the same name, and the controller's
    `arm.torque` to the station's.

    Subsystems: `station`, `controller`. Exported outputs: every station output and every
    `controller.*` output, under their own names. Exported inputs: the station's inputs other
    than `arm.torque` (e.g. `disturbance_wrench`).
    """
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", station)
    builder.AddNamedSystem("controller", controller)
    for name in CONTROLLER_INPUTS:
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(
        controller.GetOutputPort(CONTROLLER_OUTPUT), station.GetInputPort(CONTROLLER_OUTPUT)
    )
    for i in range(station.num_output_ports()):
        port = station.get_output_port(i)
        builder.ExportOutput(port, port.get_name())
    for i in range(controller.num_output_ports()):
        port = controller.get_output_port(i)
        if port.get_name() != CONTROLLER_OUTPUT:
            builder.ExportOutput(port, port.get_name())
    for i in range(station.num_input_ports()):
        port = station.get_input_port(i)
        if port.get_name() != CONTROLLER_OUTPUT:
            builder.ExportInput(port, port.get_name())
    diagram = builder.Build()
    diagram.set_name("planar_closed_loop")
    return diagram
