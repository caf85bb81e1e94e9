"""PlanarHybridPlant: the planar object on the acceleration-controlled plate through rolling,
sliding, flight and impacts (rolling_drake.hybrid.planar), as one Drake system.

The continuous state is the model's fixed 16-vector (hand, free body, contact); the current mode
is a discrete state (its index in the transition map); each continuous mode's guards are witness
functions (one per guard name, kPositiveThenNonPositive), returned by DoGetWitnessFunctions only
for the current mode; a crossing runs an unrestricted update that takes the first guard of that
name whose condition holds, applies its reset, and, through an instantaneous mode (the impact),
the first of that mode's guards that holds. Entering a terminal mode (the plate's edge) ends the
simulation (the update returns ReachedTermination naming it). The mode history (mode, entry
time, entry state) is abstract state, read with mode_history(context) or the `mode_history`
output port.
"""

from __future__ import annotations

from rolling_drake.hybrid.framework import HybridError
from rolling_drake.hybrid.planar import PlanarHybridModel
from rolling_drake.systems.hybrid_plant import HybridPlant, ModeRecord  # noqa: F401 (re-export)


class PlanarHybridPlant(HybridPlant):
    """The hybrid planar object on the plate (module docstring).

    Args:
        model: the PlanarHybridModel (mu_s, mu_k, restitution, capture_speed, rolling
            resistance, plate width).
        initial_mode: the default context's mode (a continuous mode of the map).
        max_transitions_per_event: a guard chain longer than this in one update is an error
            (an instantaneous loop).

    State: continuous (16): model.state_names; discrete (1): the mode's index in
    model.transition_map.names; abstract: the mode history (a tuple of ModeRecord).

    Input ports:
        hand_acceleration: (alpha_y [rad/s^2], a_x, a_z [m/s^2]) (3), the hand body twist's
            derivative in {h}.
    Output ports:
        object_pose: (x, z [m], theta [rad]) of the object frame {o} (the ellipse's centre) in
            {s} (3).
        object_state: (x, z, theta, x', z', theta') of the free body in {s}: the centre of
            mass's position and velocity (6; {o}'s with a zero com_offset).
        hybrid_state: the continuous state (16).
        mode: the mode's index (1).
        mode_history: the tuple of ModeRecord (abstract).
    """

    NAME = "PlanarHybridPlant"

    def __init__(
        self,
        model: PlanarHybridModel,
        *,
        initial_mode: str = "rolling",
        max_transitions_per_event: int = 8,
    ):
        if not isinstance(model, PlanarHybridModel):
            raise HybridError(
                f"PlanarHybridPlant: model must be a PlanarHybridModel, got {model!r}"
            )
        super().__init__(
            model, initial_mode=initial_mode, max_transitions_per_event=max_transitions_per_event
        )

    def _declare_object_outputs(self, state) -> None:
        self.DeclareVectorOutputPort("object_pose", 3, self._calc_pose, prerequisites_of_calc=state)
        self.DeclareVectorOutputPort(
            "object_state", 6, self._calc_object_state, prerequisites_of_calc=state
        )

    def _calc_pose(self, context, output):
        output.SetFromVector(self.model.object_pose_planar(self.mode(context), self.state(context)))
