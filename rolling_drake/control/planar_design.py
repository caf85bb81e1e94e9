"""A precomputed feedback design for the planar rolling station (RD-6): what `experiments`
computes (plans and gains) and `diagrams.MakePlanarController` runs.

The planar state x (10) is the native planar model's (rolling_drake.dynamics.planar_curve):
(beta_sh, x_sh, z_sh, s_o, u_h, omega_y, v_x, v_z, ds_o, du_h) in {s}; the command u (3) is the
hand's body acceleration (alpha_y, a_x, a_z) in {h}. The law is

    u = u_nom(t) - K(t) (x - x_nom(t))      for t0 <= t <= t_end (first-order hold in t),
    u = u_final - K_final (x - x_final)     after t_end (an infinite-horizon LQR),

with the errors of the angle states (`periodic`) wrapped to [-pi, pi). A constant design (the
damping LQR about rest) has one knot and t_end = t0.
"""

import dataclasses as dc

import numpy as np

from rolling_drake.errors import RollingDrakeError

PLANAR_STATE_SIZE = 10
PLANAR_INPUT_SIZE = 3


class DesignError(RollingDrakeError, ValueError):
    """A PlanarControllerDesign is malformed (names the field)."""


@dc.dataclass
class PlanarControllerDesign:
    """Plan and gains for the station's rolling controller (see the module docstring).

    Attributes:
        name: what the design is for (e.g. "damping", "flip_up").
        t: knot times (K,) [s] of the nominal and its gains.
        x_nominal: (K, 10) nominal planar states.
        u_nominal: (K, 3) nominal hand accelerations.
        gains: (K, 3, 10) TVLQR gains along the nominal.
        x_final, u_final, gain_final: the LQR after the nominal ends (10,), (3,), (3, 10).
        periodic: indices of x whose errors are wrapped (angles: beta_sh, s_o).
        info: plain numbers about the design (plan status, costs, times) for result.json.
    """

    name: str
    t: np.ndarray
    x_nominal: np.ndarray
    u_nominal: np.ndarray
    gains: np.ndarray
    x_final: np.ndarray
    u_final: np.ndarray
    gain_final: np.ndarray
    periodic: tuple[int, ...] = (0, 3)
    info: dict = dc.field(default_factory=dict)

    def __post_init__(self):
        self.t = np.atleast_1d(np.asarray(self.t, dtype=float))
        k = self.t.size
        shapes = {
            "x_nominal": (k, PLANAR_STATE_SIZE),
            "u_nominal": (k, PLANAR_INPUT_SIZE),
            "gains": (k, PLANAR_INPUT_SIZE, PLANAR_STATE_SIZE),
            "x_final": (PLANAR_STATE_SIZE,),
            "u_final": (PLANAR_INPUT_SIZE,),
            "gain_final": (PLANAR_INPUT_SIZE, PLANAR_STATE_SIZE),
        }
        for name, shape in shapes.items():
            value = np.asarray(getattr(self, name), dtype=float).reshape(shape)
            if not np.all(np.isfinite(value)):
                raise DesignError(f"design.{name}: not finite")
            setattr(self, name, value)
        if k > 1 and np.any(np.diff(self.t) <= 0):
            raise DesignError("design.t: must increase")

    @property
    def end_time(self) -> float:
        """When the nominal ends and the final LQR takes over [s]."""
        return float(self.t[-1])

    def nominal(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x_nom, u_nom, K) at time t: the first-order hold through the knots; the final LQR's
        (x_final, u_final, K_final) after end_time and before t[0] the first knot's."""
        if t > self.end_time or self.t.size == 1 and t >= self.end_time:
            return self.x_final, self.u_final, self.gain_final
        if t <= self.t[0]:
            return self.x_nominal[0], self.u_nominal[0], self.gains[0]
        i = int(np.searchsorted(self.t, t) - 1)
        w = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        return (
            (1 - w) * self.x_nominal[i] + w * self.x_nominal[i + 1],
            (1 - w) * self.u_nominal[i] + w * self.u_nominal[i + 1],
            (1 - w) * self.gains[i] + w * self.gains[i + 1],
        )

    def error(self, x, x_ref) -> np.ndarray:
        """x - x_ref with the periodic coordinates wrapped to [-pi, pi)."""
        e = np.asarray(x, dtype=float) - np.asarray(x_ref, dtype=float)
        idx = list(self.periodic)
        e[idx] = (e[idx] + np.pi) % (2 * np.pi) - np.pi
        return e

    def command(self, t: float, x) -> np.ndarray:
        """The feedback law's hand acceleration u (3) at time t and planar state x (10)."""
        x_nom, u_nom, K = self.nominal(t)
        return u_nom - K @ self.error(x, x_nom)

    def open_loop_command(self, t: float) -> np.ndarray:
        """The nominal's hand acceleration alone (the open-loop runs)."""
        return self.nominal(t)[1].copy()
