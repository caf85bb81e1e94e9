"""The planar station's simulated truth (RD-6): the arm and the object as simulated, which
trials randomize against the controller's nominal models (model mismatch)."""

import dataclasses as dc
import math

import numpy as np

from rolling_drake.config.station import PlanarArmParams
from rolling_drake.dynamics.planar_curve import EllipseCurve, PlanarRollingModel
from rolling_drake.errors import OptionsError, ScenarioError


def disk_inertia(mass: float, a: float, c: float) -> float:
    """The moment of inertia of a uniform elliptical disk with semi-axes a, c about its centre
    and the axis normal to it: m (a^2 + c^2) / 4 [kg m^2]."""
    return mass * (a * a + c * c) / 4.0


@dc.dataclass
class PlanarStationTruth:
    """The simulated truth of the station: what trials randomize (model mismatch).

    Attributes:
        arm: the arm's parameters (its gravity and incline also set the object's gravity).
        semi_axes: (a, c) of the ellipse x = a sin s_o, z = c cos s_o in {o} [m].
        mass: the object's mass [kg].
        inertia: its moment of inertia about the centre of mass [kg m^2].
        com_offset: (x, z) of the centre of mass in {o} [m].
        mu_s: static friction coefficient against the plate.
        rolling_resistance: the rolling-resistance lever mu_r [m] (0: lossless).
    """

    arm: PlanarArmParams
    semi_axes: tuple[float, float]
    mass: float
    inertia: float
    com_offset: tuple[float, float] = (0.0, 0.0)
    mu_s: float = 0.8
    rolling_resistance: float = 0.0

    def with_draw(self, draw) -> "PlanarStationTruth":
        """A randomized copy for one trial: a config.station.TrialDraw's inertia scale, centre
        of mass offset, semi-axis changes and friction change (None: this truth)."""
        if draw is None:
            return self
        return dc.replace(
            self,
            semi_axes=(
                self.semi_axes[0] + draw.axes_delta[0],
                self.semi_axes[1] + draw.axes_delta[1],
            ),
            inertia=self.inertia * (1.0 + draw.inertia_scale),
            com_offset=tuple(draw.com_offset),
            mu_s=max(0.0, self.mu_s + draw.mu_s_delta),
        )

    def object_model(self) -> PlanarRollingModel:
        """The object's PlanarRollingModel, with the arm's in-plane gravity expressed in {s}.

        Raises:
            OptionsError: a bad field (named `truth.<field>`).
        """
        self.arm.validate("truth.arm")
        for name in ("mass", "inertia", "mu_s", "rolling_resistance"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
                raise OptionsError(f"truth.{name}", f"must be a finite number >= 0, got {value!r}")
        for name in ("mass", "inertia"):
            if getattr(self, name) <= 0:
                raise OptionsError(f"truth.{name}", f"must be > 0, got {getattr(self, name)}")
        axes = np.asarray(self.semi_axes, dtype=float)
        if axes.shape != (2,) or not np.all(np.isfinite(axes)) or np.any(axes <= 0):
            raise OptionsError("truth.semi_axes", f"must be two numbers > 0, got {self.semi_axes}")
        offset = np.asarray(self.com_offset, dtype=float)
        if offset.shape != (2,) or not np.all(np.isfinite(offset)):
            raise OptionsError("truth.com_offset", f"must be a finite (x, z), got {offset}")
        g_T = self.arm.gravity_vector()  # (0, -g sin(incline), 0) in T; z_s = y_T.
        return PlanarRollingModel(
            EllipseCurve(float(axes[0]), float(axes[1])),
            mass=float(self.mass),
            inertia=float(self.inertia),
            gravity=(float(g_T[0]), 0.0, float(g_T[1])),
            mu_s=float(self.mu_s),
            rolling_resistance=float(self.rolling_resistance),
            com_offset=(float(offset[0]), float(offset[1])),
        )


def station_truth(scenario) -> PlanarStationTruth:
    """The scenario's nominal truth: its arm, the ellipse (a, c) = (pair.object.a, pair.object.c)
    with the station object's mass and friction, the uniform elliptical disk's inertia
    m (a^2 + c^2) / 4, the centre of mass at the centre.

    Raises:
        ScenarioError: the scenario has no `station`, or its object is not an ellipsoid of
            revolution (a = b).
    """
    station = getattr(scenario, "station", None)
    if station is None:
        raise ScenarioError("station: the scenario has no `station` (use planar_station)")
    shape = scenario.pair.object
    if shape.shape != "ellipsoid" or shape.a is None or shape.a != shape.b:
        raise ScenarioError(
            "pair.object: the station's object must be an ellipsoid of revolution "
            f"(shape ellipsoid, a = b), got {shape}"
        )
    a, c, m = float(shape.a), float(shape.c), float(station.object.mass)
    return PlanarStationTruth(
        arm=station.arm,
        semi_axes=(a, c),
        mass=m,
        inertia=disk_inertia(m, a, c),
        mu_s=float(station.object.mu_s),
        rolling_resistance=float(station.object.rolling_resistance),
    )
