"""SpatialHybridPlant: a smooth object on the acceleration-controlled 6-DoF hand through rolling,
sliding, flight and impacts in 3D (rolling_drake.hybrid.spatial), as one Drake system.

The continuous state is the model's fixed 38-vector (the RollingDynamics 22-state, the free body,
the slip direction); the current mode is a discrete state (its index in the transition map);
each continuous mode's guards are witness functions (one per guard name), returned by
DoGetWitnessFunctions only for the current mode; a crossing runs an unrestricted update that
takes the first guard of that name whose condition holds, applies its reset, and, through the
instantaneous impact mode, the first of that mode's guards that holds. Entering a terminal mode
(the plate's edge, a chart boundary) ends the simulation (ReachedTermination naming it). The
mode history (ModeRecord: mode, entry time, guard, entry state) is abstract state, read with
mode_history(context) or the `mode_history` output port. Not scalar-convertible (a plain
LeafSystem: it is for simulation, as PlanarHybridPlant).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform

from rolling_drake.hybrid.framework import HybridError
from rolling_drake.hybrid.spatial import SpatialHybridModel
from rolling_drake.systems.hybrid_plant import HybridPlant


class SpatialHybridPlant(HybridPlant):
    """The hybrid 3D object on the hand (module docstring).

    Args:
        model: the SpatialHybridModel (pair, mass, mu_s, mu_k, restitution, capture_speed, the
            hand's shape).
        initial_mode: the default context's mode (a continuous mode of the map).
        max_transitions_per_event: a guard chain longer than this in one update is an error
            (an instantaneous loop).

    State: continuous (38): model.state_names; discrete (1): the mode's index in
    model.transition_map.names; abstract: the mode history (a tuple of ModeRecord).

    Input ports:
        hand_acceleration: (alpha [rad/s^2], a [m/s^2]) (6), the hand body twist's derivative
            in {h}.
    Output ports:
        object_pose: X_SO (abstract RigidTransform).
        object_state: the free body (13: p_so, quaternion (w, x, y, z), velocity in {s}, body
            angular velocity).
        contact_wrench: the hand's wrench on the object in {c_h} (6; zero in flight).
        hybrid_state: the continuous state (38).
        mode: the mode's index (1).
        mode_history: the tuple of ModeRecord (abstract).
    """

    NAME = "SpatialHybridPlant"

    def __init__(
        self,
        model: SpatialHybridModel,
        *,
        initial_mode: str = "rolling",
        max_transitions_per_event: int = 8,
    ):
        if not isinstance(model, SpatialHybridModel):
            raise HybridError(
                f"SpatialHybridPlant: model must be a SpatialHybridModel, got {model!r}"
            )
        super().__init__(
            model, initial_mode=initial_mode, max_transitions_per_event=max_transitions_per_event
        )

    def _declare_object_outputs(self, state) -> None:
        self.DeclareAbstractOutputPort(
            "object_pose",
            lambda: AbstractValue.Make(RigidTransform()),
            self._calc_pose,
            prerequisites_of_calc=state,
        )
        self.DeclareVectorOutputPort(
            "object_state", 13, self._calc_object_state, prerequisites_of_calc=state
        )
        self.DeclareVectorOutputPort(
            "contact_wrench",
            6,
            self._calc_wrench,
            prerequisites_of_calc={self.all_sources_ticket()},
        )

    def _calc_pose(self, context, output):
        output.set_value(self.model.object_pose(self.mode(context), self.state(context)))

    def _calc_wrench(self, context, output):
        mode = self.mode(context)
        if mode in ("rolling", "sliding"):
            u = self.hand_acceleration(context)
            w = self.model.contact_wrench(mode, self.state(context), u)
        else:
            w = np.zeros(6)
        output.SetFromVector(w)
