"""MakePlanarHardwareStation: the LCM hardware station (RD-9), wiring only.

The same exported ports as the simulated station (planar_station.STATION_INPUTS and
STATION_OUTPUTS) minus `truth.*`: an LcmInterfaceSystem on the station's DrakeLcm, one guarded
receiver per inbound channel (rolling_drake.hardware.interface.LcmMessageReceiver), the
converters from messages to the contract ports and the arm command sender. docs/hardware.md
has the wire format and the clock convention.
"""

from __future__ import annotations

from pydrake.lcm import DrakeLcm
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.lcm import LcmInterfaceSystem
from pydrake.systems.primitives import PassThrough

from rolling_drake.config.station import check_lcm_url
from rolling_drake.errors import ScenarioError
from rolling_drake.hardware.interface import (
    ArmCommandSender,
    ArmStatusDecoder,
    LcmMessageReceiver,
    MocapDecoder,
    is_estop,
    is_tracked,
)
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import (
    arm_status_t,
    experiment_control_t,
    mocap_frame_t,
)

DEFAULT_LCM_URL = "memq://"


def station_lcm(scenario, lcm=None, url: str | None = None, default: str = DEFAULT_LCM_URL):
    """The station's DrakeLcm by precedence: `lcm` itself, then `url` (e.g. --lcm-url), then
    the scenario's station.lcm.url, then `default` (memq:// for the Python API)."""
    if lcm is not None:
        return lcm
    chosen = url or scenario.station.lcm.url or default
    check_lcm_url(chosen, "lcm_url" if url else "station.lcm.url")
    try:
        return DrakeLcm(chosen)
    except RuntimeError as e:
        raise ScenarioError(f"station.lcm.url: cannot open {chosen!r}: {e}") from None


def MakePlanarHardwareStation(scenario, *, lcm=None) -> Diagram:
    """The hardware station (see MakePlanarStation(hardware=True) for the ports).

    Args:
        scenario: a station scenario; its station.lcm gives the URL and the channels, its
            station.controller_rate the command rate, its station.camera.rate the freshness.
        lcm: the DrakeLcm (default: one made from the scenario's URL, else memq://).

    Subsystems: `lcm` (LcmInterfaceSystem), `arm_status_receiver`, `mocap_receiver`,
    `control_receiver` (their `counts` outputs report dropped messages), `arm_status`
    (ArmStatusDecoder; `driver` output), `mocap`, `arm_command` (ArmCommandSender),
    `disturbance` (the unused disturbance_wrench input: real disturbances are physical).
    """
    station = scenario.station
    station.validate()
    lcm = station_lcm(scenario, lcm)
    channels = station.lcm.channels
    period = 1.0 / station.controller_rate
    builder = DiagramBuilder()
    builder.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))
    status_rx = builder.AddNamedSystem(
        "arm_status_receiver", LcmMessageReceiver(lcm, channels.arm_status, arm_status_t, period)
    )
    mocap_rx = builder.AddNamedSystem(
        "mocap_receiver",
        LcmMessageReceiver(lcm, channels.mocap_frame, mocap_frame_t, period, usable=is_tracked),
    )
    control_rx = builder.AddNamedSystem(
        "control_receiver",
        LcmMessageReceiver(
            lcm, channels.experiment_control, experiment_control_t, period, latch=is_estop
        ),
    )
    status = builder.AddNamedSystem("arm_status", ArmStatusDecoder())
    mocap = builder.AddNamedSystem("mocap", MocapDecoder(station.camera.rate))
    sender = builder.AddNamedSystem(
        "arm_command", ArmCommandSender(lcm, channels.arm_command, period)
    )
    disturbance = builder.AddNamedSystem("disturbance", PassThrough(3))
    builder.Connect(status_rx.GetOutputPort("message"), status.GetInputPort("status"))
    builder.Connect(mocap_rx.GetOutputPort("message"), mocap.GetInputPort("frame"))
    builder.ExportInput(sender.GetInputPort("torque"), "arm.torque")
    builder.ExportInput(disturbance.get_input_port(), "disturbance_wrench")
    for system, port, name in (
        (status, "position_measured", "arm.position_measured"),
        (status, "velocity_estimated", "arm.velocity_estimated"),
        (status, "torque_measured", "arm.torque_measured"),
        (status, "status_time", "arm.status_time"),
        (control_rx, "latched", "operator.estop"),
        (mocap, "object_pose", "camera.object_pose"),
        (mocap, "capture_time", "camera.capture_time"),
        (mocap, "fresh", "camera.fresh"),
    ):
        builder.ExportOutput(system.GetOutputPort(port), name)
    diagram = builder.Build()
    diagram.set_name("planar_hardware_station")
    return diagram
