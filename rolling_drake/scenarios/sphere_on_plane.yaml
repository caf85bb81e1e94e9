# A unit sphere rolls on the plane z = 0 (normal +z) with free spin about the contact normal:
# the contact point moves at |omega| * radius on the plane while the ball spins.
name: sphere_on_plane
description: "A unit sphere rolls and spins on a plane (rolling model, 3-valued omega_rel)."
pair:
  object: {shape: sphere, radius: 1.0}    # [m]
  hand: {shape: plane}
  friction_model: rolling
q_start: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]
duration: 2.0                             # [s]
omega_rel: [1.0, 0.5, 0.3]                # (wx, wy, wz) [rad/s] in {c_h}
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-10}
