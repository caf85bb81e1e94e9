"""Parameters of the block-to-ledge task (thesis Ch. 2.5, RD-8), as dataclasses with a
`validate()` naming the bad field (later the fields of a scenario block).

Frames are RD-6's (docs/station.md): the table frame T (origin at the shoulder, y_T up the
slope, in-plane gravity (0, -g sin 24 deg) = (0, -3.99) m/s^2) and the hand frame H at the
centre of the plate's top surface, so the thesis's h_m = 0 in Eq 2.1.
"""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np

from rolling_drake.config.station import PlanarArmParams
from rolling_drake.errors import OptionsError


def _finite(path: str, name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise OptionsError(f"{path}.{name}", f"must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise OptionsError(f"{path}.{name}", f"must be a finite number, got {value!r}")
    return v


def _positive(path: str, name: str, value, *, zero_ok: bool = False) -> None:
    v = _finite(path, name, value)
    if v < 0.0 or (v == 0.0 and not zero_ok):
        raise OptionsError(f"{path}.{name}", f"must be {'>= 0' if zero_ok else '> 0'}, got {v}")


@dc.dataclass
class BlockParams:
    """The rectangular block (stand-ins of RD-8).

    Attributes:
        width: along the block's x_B [m] (the face that starts on the plate).
        height: along y_B [m].
        mass: [kg].
        inertia: about the centre [kg m^2]; None: uniform, m (w^2 + h^2) / 12.
        mu: Coulomb friction against the plate (static = kinetic).
        mu_ledge: Coulomb friction against the ledge.
    """

    width: float = 0.06
    height: float = 0.03
    mass: float = 0.1
    inertia: float | None = None
    mu: float = 0.5
    mu_ledge: float = 0.5

    def validate(self, path: str = "block") -> None:
        for name in ("width", "height", "mass", "mu", "mu_ledge"):
            _positive(path, name, getattr(self, name))
        if self.inertia is not None:
            _positive(path, "inertia", self.inertia)

    @property
    def rotational_inertia(self) -> float:
        """j_o [kg m^2]: the given inertia, or the uniform block's m (w^2 + h^2) / 12."""
        if self.inertia is not None:
            return float(self.inertia)
        return self.mass * (self.width**2 + self.height**2) / 12.0

    def corners(self) -> np.ndarray:
        """The 4 corners in the block frame B (4 x 2), counter-clockwise from bottom-left:
        c0 (-w, -h), c1 (w, -h), c2 (w, h), c3 (-w, h) with w, h the half sizes. Face k joins
        corners k and k+1 (face 0 the bottom, 1 the right, 2 the top, 3 the left side)."""
        w, h = self.width / 2, self.height / 2
        return np.array([[-w, -h], [w, -h], [w, h], [-w, h]])


@dc.dataclass
class LedgeParams:
    """The ledge: a fixed box in T whose top surface is the contact line.

    Attributes:
        top: y_T of the top surface [m].
        x_min, x_max: the top surface's extent along x_T [m].
        bottom: y_T of the box's bottom [m] (only for the clearance check and drawing).
    """

    top: float = 0.35
    x_min: float = 1.20
    x_max: float = 1.45
    bottom: float = 0.0

    def validate(self, path: str = "ledge") -> None:
        for name in ("top", "x_min", "x_max", "bottom"):
            _finite(path, name, getattr(self, name))
        if not self.x_max > self.x_min:
            raise OptionsError(
                f"{path}.x_max", f"must exceed x_min ({self.x_min}), got {self.x_max}"
            )
        if not self.top > self.bottom:
            raise OptionsError(f"{path}.top", f"must exceed bottom ({self.bottom}), got {self.top}")


@dc.dataclass
class BlockTaskParams:
    """Everything the block-on-manipulator model needs.

    Attributes:
        block: the block.
        ledge: the ledge.
        arm: RD-6's arm (gravity, incline, plate width, link lengths and home angles).
        contact_tolerance: |gap| [m] under which a corner counts as touching at an impact.
        capture_speed: [m/s] a face landing whose corners approach at most this fast is a catch:
            the block sticks flat (the limit of the Zeno sequence of rocking impacts a plastic
            landing on a slender face would start; relative kinetic energy goes to zero).
    """

    block: BlockParams = dc.field(default_factory=BlockParams)
    ledge: LedgeParams = dc.field(default_factory=LedgeParams)
    arm: PlanarArmParams = dc.field(default_factory=PlanarArmParams)
    contact_tolerance: float = 1e-6
    capture_speed: float = 0.05

    def validate(self, path: str = "block_task") -> None:
        self.block.validate(f"{path}.block")
        self.ledge.validate(f"{path}.ledge")
        self.arm.validate(f"{path}.arm")
        _positive(path, "contact_tolerance", self.contact_tolerance)
        _positive(path, "capture_speed", self.capture_speed, zero_ok=True)
        if self.block.width > self.arm.plate_width:
            raise OptionsError(
                f"{path}.block.width",
                f"must not exceed the plate width {self.arm.plate_width}, got {self.block.width}",
            )
        reach, distance = self.arm_reach(), self.ledge_distance()
        if not distance > reach:
            raise OptionsError(
                f"{path}.ledge",
                f"the arm reaches {reach:.4f} m from the shoulder but the ledge box is "
                f"{distance:.4f} m away: the arm would touch it",
            )

    @property
    def gravity(self) -> float:
        """In-plane gravity magnitude [m/s^2] (along -y_T): g sin(incline) = 3.99."""
        return float(-self.arm.gravity_vector()[1])

    def home_hand_pose(self) -> np.ndarray:
        """(x_m, y_m, theta_m) of H in T at the arm's home angles (forward kinematics of the
        planar 3R arm; (0.55, 0.49641, 0) by default)."""
        L = self.arm.link_lengths
        angles = np.cumsum(self.arm.home_positions)
        x = sum(L[i] * math.cos(angles[i]) for i in range(3))
        y = sum(L[i] * math.sin(angles[i]) for i in range(3))
        return np.array([x, y, angles[2] - math.pi / 2])

    def arm_reach(self) -> float:
        """An upper bound [m] on any arm point's distance from the shoulder: L1 + L2 + the
        distance from the wrist to the plate's far top corner (0.990 m by default)."""
        L = self.arm.link_lengths
        return float(L[0] + L[1] + math.hypot(L[2], self.arm.plate_width / 2))

    def ledge_distance(self) -> float:
        """The ledge box's distance [m] from the shoulder (the closest point of the box)."""
        ld = self.ledge
        px = min(max(0.0, ld.x_min), ld.x_max)
        py = min(max(0.0, ld.bottom), ld.top)
        return float(math.hypot(px, py))
