"""The planar rolling station's parameters (RD-6), as data: the arm, the object, the sensors,
the randomization of trials and the initial state. The scenario schema holds them
(`Scenario.station`); the numbers are stand-ins where the thesis gives none, and measured
values must replace them (docs/station.md).

This module must not use `from __future__ import annotations` (yaml_load_typed reads the field
types).
"""

import dataclasses as dc
import math

import numpy as np

from rolling_drake.errors import ArmInputError, OptionsError


def _default(values):
    return dc.field(default_factory=lambda: list(values))


@dc.dataclass
class PlanarArmParams:
    """The arm's parameters (defaults: the RD-6 stand-ins; replace by measured values).

    Attributes:
        link_lengths: shoulder-elbow, elbow-wrist, wrist-H [m].
        link_masses: uniform-rod masses [kg] (link 3 includes the plate).
        torque_limits: per joint [N m] (the actuators' effort limits).
        velocity_limits: per joint [rad/s].
        position_lower, position_upper: per joint [rad] (informative: a continuous plant does
            not enforce them).
        plate_width: along x_H [m]; contact is allowed for |x_H| <= plate_width / 2.
        plate_thickness: along y_H [m]; the plate's top surface is at H.
        gravity: magnitude [m/s^2].
        table_incline_deg: the table's slope [deg]; in-plane gravity is g sin(incline) along -y_T.
        home_positions: the home joint angles [rad].
    """

    link_lengths: list[float] = _default([0.40, 0.35, 0.15])
    link_masses: list[float] = _default([2.0, 1.5, 0.5])
    torque_limits: list[float] = _default([20.0, 20.0, 20.0])
    velocity_limits: list[float] = _default([6.0, 6.0, 6.0])
    position_lower: list[float] = _default([-2.9, -2.9, -2.9])
    position_upper: list[float] = _default([2.9, 2.9, 2.9])
    plate_width: float = 0.375
    plate_thickness: float = 0.01
    gravity: float = 9.81
    table_incline_deg: float = 24.0
    home_positions: list[float] = _default([math.pi / 3, -math.pi / 3, math.pi / 2])

    def validate(self, path: str = "arm") -> None:
        """Raises ArmInputError naming the first bad field (`path`.field)."""
        for name in ("link_lengths", "link_masses", "torque_limits", "velocity_limits"):
            values = arm_vector(getattr(self, name), 3, f"{path}.{name}")
            if np.any(values <= 0.0):
                raise ArmInputError(f"{path}.{name}: every value must be > 0, got {list(values)}")
        lower = arm_vector(self.position_lower, 3, f"{path}.position_lower")
        upper = arm_vector(self.position_upper, 3, f"{path}.position_upper")
        if np.any(lower >= upper):
            raise ArmInputError(f"{path}.position_upper: must exceed position_lower")
        arm_vector(self.home_positions, 3, f"{path}.home_positions")
        for name in ("plate_width", "plate_thickness", "gravity", "table_incline_deg"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ArmInputError(f"{path}.{name}: must be a finite number, got {value!r}")
        if self.plate_width <= 0.0:
            raise ArmInputError(f"{path}.plate_width: must be > 0, got {self.plate_width}")
        if not 0.0 < self.plate_thickness < self.link_lengths[2]:
            raise ArmInputError(
                f"{path}.plate_thickness: must lie in (0, link_lengths[2]), "
                f"got {self.plate_thickness}"
            )
        if self.gravity < 0.0:
            raise ArmInputError(f"{path}.gravity: must be >= 0, got {self.gravity}")

    def gravity_vector(self) -> np.ndarray:
        """In-plane gravity in T [m/s^2]: (0, -g sin(incline), 0)."""
        return np.array([0.0, -self.gravity * math.sin(math.radians(self.table_incline_deg)), 0.0])


def arm_vector(values, n: int, name: str) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as e:
        raise ArmInputError(f"{name}: expected {n} numbers, got {values!r}") from e
    if array.shape != (n,):
        raise ArmInputError(f"{name}: expected {n} numbers, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise ArmInputError(f"{name}: values must be finite, got {list(array)}")
    return array


def _positive(path: str, name: str, value, *, zero_ok: bool = False) -> None:
    if not isinstance(value, int | float) or not math.isfinite(value):
        raise OptionsError(f"{path}.{name}", f"must be a finite number, got {value!r}")
    if value < 0 or (value == 0 and not zero_ok):
        bound = ">= 0" if zero_ok else "> 0"
        raise OptionsError(f"{path}.{name}", f"must be {bound}, got {value}")


@dc.dataclass
class StationObjectParams:
    """The rolling object (the thesis's ellipse) beyond its shape, which is `pair.object` (an
    ellipsoid of revolution (a, a, c): the planar curve x = a sin s, z = c cos s).

    Attributes:
        mass: [kg] (thesis: 0.0553).
        mu_s: friction coefficient against the plate (stand-in 0.8).
        rolling_resistance: coefficient [m] of the truth's rolling resistance (0: lossless).
    """

    mass: float = 0.0553
    mu_s: float = 0.8
    rolling_resistance: float = 0.0

    def validate(self, path: str = "station.object") -> None:
        _positive(path, "mass", self.mass)
        _positive(path, "mu_s", self.mu_s, zero_ok=True)
        _positive(path, "rolling_resistance", self.rolling_resistance, zero_ok=True)


@dc.dataclass
class CameraParams:
    """The motion-capture camera (stand-ins; measured values must replace them).

    Attributes:
        rate: frames per second [Hz].
        position_noise: standard deviation of x_T, y_T [m].
        angle_noise: standard deviation of theta_T [rad].
        latency: delay from capture to delivery [s].
        drop_rate: probability that a frame is lost.
        occlusion_rate: occlusion bursts per second (0: none).
        occlusion_length: length of each burst [s].
    """

    rate: float = 250.0
    position_noise: float = 0.0002
    angle_noise: float = 0.003
    latency: float = 0.004
    drop_rate: float = 0.01
    occlusion_rate: float = 0.0
    occlusion_length: float = 0.0

    def validate(self, path: str = "station.camera") -> None:
        _positive(path, "rate", self.rate)
        for name in ("position_noise", "angle_noise", "latency", "occlusion_rate"):
            _positive(path, name, getattr(self, name), zero_ok=True)
        _positive(path, "occlusion_length", self.occlusion_length, zero_ok=True)
        if not 0.0 <= self.drop_rate < 1.0:
            raise OptionsError(f"{path}.drop_rate", f"must lie in [0, 1), got {self.drop_rate}")


@dc.dataclass
class EncoderParams:
    """The joint encoders.

    Attributes:
        rate: samples per second [Hz].
        counts_per_revolution: quantization of the joint angles (2^18).
        velocity_cutoff: cutoff of the first-order filter on the differenced angles [Hz].
    """

    rate: float = 1000.0
    counts_per_revolution: int = 262144
    velocity_cutoff: float = 100.0

    def validate(self, path: str = "station.encoders") -> None:
        _positive(path, "rate", self.rate)
        if not isinstance(self.counts_per_revolution, int) or self.counts_per_revolution < 1:
            raise OptionsError(
                f"{path}.counts_per_revolution",
                f"must be a positive integer, got {self.counts_per_revolution!r}",
            )
        _positive(path, "velocity_cutoff", self.velocity_cutoff)


@dc.dataclass
class RandomizationParams:
    """What varies from trial to trial (uniform draws within +-the value; RD-6 defaults).

    Attributes:
        initial_s_o: the object's initial contact parameter s_o [rad].
        inertia: relative error of the controller's inertia (independent of the mass).
        com_offset: centre-of-mass offset of the truth [m] (up to, in any direction).
        axes: error of the truth's semi-axes [m].
        mu_s: error of the truth's friction coefficient.
    """

    initial_s_o: float = 0.02
    inertia: float = 0.05
    com_offset: float = 0.0005
    axes: float = 0.0005
    mu_s: float = 0.1

    def validate(self, path: str = "station.randomization") -> None:
        for field in dc.fields(self):
            _positive(path, field.name, getattr(self, field.name), zero_ok=True)


@dc.dataclass
class StationInitialState:
    """The station's initial state: the arm at rest at its home pose, the object at rest on the
    plate with contact parameter s_o [rad] (pi/2: lying on its side) at u_h [m] along x_H."""

    s_o: float = math.pi / 2
    u_h: float = 0.0


LCM_URL_SCHEMES = ("memq", "udpm", "mpudpm", "file", "tcpq")


def check_lcm_url(url, name: str) -> None:
    """Raises OptionsError naming `name` unless url looks like an LCM URL (scheme://...)."""
    scheme = url.split("://", 1)[0] if isinstance(url, str) and "://" in url else None
    if scheme not in LCM_URL_SCHEMES:
        raise OptionsError(
            name,
            f"must be an LCM URL ({', '.join(s + '://' for s in LCM_URL_SCHEMES)}), got {url!r}",
        )


@dc.dataclass
class LcmChannels:
    """The station's LCM channel names (docs/hardware.md).

    Attributes:
        arm_command: controller -> arm driver (arm_command_t).
        arm_status: arm driver -> controller (arm_status_t, 1 kHz).
        mocap_frame: camera -> controller (mocap_frame_t, one per frame).
        experiment_control: operator -> station (experiment_control_t).
        truth: hardware simulator -> judge (object_truth_t, 250 Hz; simulation only).
    """

    arm_command: str = "PLANAR_ARM_COMMAND"
    arm_status: str = "PLANAR_ARM_STATUS"
    mocap_frame: str = "PLANAR_MOCAP_FRAME"
    experiment_control: str = "PLANAR_EXPERIMENT_CONTROL"
    truth: str = "PLANAR_TRUTH"


@dc.dataclass
class LcmParams:
    """The hardware station's LCM bus (RD-9).

    Attributes:
        url: the LCM URL; "" uses the caller's default (memq:// for the Python API,
            udpm://239.255.76.67:7667?ttl=0 for the hardware CLI commands).
        channels: the channel names.
        X_TC: the camera calibration, the camera frame C's planar pose (x [m], y [m],
            theta [rad]) in the table frame T: the camera's bridge maps its poses into T with
            it before publishing mocap_frame_t (whose poses are in T).
        command_timeout: the driver damps the arm to rest when no command was accepted for
            this long, and rejects commands older than this [s].
        hold_frequency: the natural frequency of the driver's hold about the pose where
            holding began [Hz] (its PD acts through the arm's mass matrix).
        hold_damping_ratio: that hold's damping ratio.
    """

    url: str = ""
    channels: LcmChannels = dc.field(default_factory=LcmChannels)
    X_TC: list[float] = _default([0.0, 0.0, 0.0])
    command_timeout: float = 0.010
    hold_frequency: float = 4.0
    hold_damping_ratio: float = 1.0

    def validate(self, path: str = "station.lcm") -> None:
        if self.url != "":
            check_lcm_url(self.url, f"{path}.url")
        names = [getattr(self.channels, f.name) for f in dc.fields(self.channels)]
        for field, name in zip(dc.fields(self.channels), names, strict=True):
            if not isinstance(name, str) or not name:
                raise OptionsError(
                    f"{path}.channels.{field.name}", f"must be a non-empty string, got {name!r}"
                )
        if len(set(names)) != len(names):
            raise OptionsError(f"{path}.channels", f"must be distinct, got {names}")
        arm_vector(self.X_TC, 3, f"{path}.X_TC")
        _positive(path, "command_timeout", self.command_timeout)
        _positive(path, "hold_frequency", self.hold_frequency)
        _positive(path, "hold_damping_ratio", self.hold_damping_ratio)


@dc.dataclass
class StationParams:
    """The planar rolling station (RD-6): a 3R arm with a plate hand on an inclined air table,
    an object rolling on the plate, a camera and joint encoders.

    Attributes:
        arm: the arm and its plate.
        object: the object's mass and friction (its shape is the scenario's pair.object).
        camera, encoders: the sensors.
        randomization: what varies from trial to trial.
        initial: the initial state.
        controller_rate: the controller's and estimator's rate [Hz].
        status_stale_limit: arm status older than this is stale [s].
        camera_stale_limit: camera data older than this is stale [s].
        random_seed: the seed of every random draw (noise, drops, trials).
        lcm: the hardware station's LCM bus, channels and camera calibration (RD-9).
    """

    arm: PlanarArmParams = dc.field(default_factory=PlanarArmParams)
    object: StationObjectParams = dc.field(default_factory=StationObjectParams)
    camera: CameraParams = dc.field(default_factory=CameraParams)
    encoders: EncoderParams = dc.field(default_factory=EncoderParams)
    randomization: RandomizationParams = dc.field(default_factory=RandomizationParams)
    initial: StationInitialState = dc.field(default_factory=StationInitialState)
    controller_rate: float = 1000.0
    status_stale_limit: float = 0.005
    camera_stale_limit: float = 0.02
    random_seed: int = 0
    lcm: LcmParams = dc.field(default_factory=LcmParams)

    def validate(self, path: str = "station") -> None:
        """Raises OptionsError (ArmInputError for the arm) naming the first bad field."""
        self.arm.validate(f"{path}.arm")
        self.object.validate(f"{path}.object")
        self.camera.validate(f"{path}.camera")
        self.encoders.validate(f"{path}.encoders")
        self.randomization.validate(f"{path}.randomization")
        self.lcm.validate(f"{path}.lcm")
        for name in ("controller_rate", "status_stale_limit", "camera_stale_limit"):
            _positive(path, name, getattr(self, name))
        for name in ("s_o", "u_h"):
            value = getattr(self.initial, name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise OptionsError(f"{path}.initial.{name}", f"must be finite, got {value!r}")
        half = self.arm.plate_width / 2
        if abs(self.initial.u_h) > half:
            raise OptionsError(
                f"{path}.initial.u_h",
                f"must lie on the plate (|u_h| <= {half}), got {self.initial.u_h}",
            )
        if not isinstance(self.random_seed, int) or self.random_seed < 0:
            raise OptionsError(
                f"{path}.random_seed", f"must be a non-negative integer, got {self.random_seed!r}"
            )


@dc.dataclass
class TrialDraw:
    """One trial's random draws (RandomizationParams's ranges): how the simulated truth differs
    from the controller's model, and the object's initial error.

    Attributes:
        s_o_offset: added to the initial s_o [rad].
        inertia_scale: the truth's inertia is (1 + inertia_scale) times the model's.
        com_offset: the truth's centre of mass in {o} (x, z) [m].
        axes_delta: added to the truth's semi-axes (a, c) [m].
        mu_s_delta: added to the truth's friction coefficient.
        seed: the trial's seed for the sensors' noise.
    """

    s_o_offset: float = 0.0
    inertia_scale: float = 0.0
    com_offset: list[float] = _default([0.0, 0.0])
    axes_delta: list[float] = _default([0.0, 0.0])
    mu_s_delta: float = 0.0
    seed: int = 0

    @staticmethod
    def sample(randomization: "RandomizationParams", rng: np.random.Generator) -> "TrialDraw":
        """Uniform draws within +-each range (the centre-of-mass offset uniform in a disk)."""
        r = randomization
        radius = r.com_offset * math.sqrt(rng.uniform())
        angle = rng.uniform(0.0, 2 * math.pi)
        return TrialDraw(
            s_o_offset=float(rng.uniform(-r.initial_s_o, r.initial_s_o)),
            inertia_scale=float(rng.uniform(-r.inertia, r.inertia)),
            com_offset=[radius * math.cos(angle), radius * math.sin(angle)],
            axes_delta=[float(v) for v in rng.uniform(-r.axes, r.axes, 2)],
            mu_s_delta=float(rng.uniform(-r.mu_s, r.mu_s)),
            seed=int(rng.integers(0, 2**31 - 1)),
        )
