# A ball of radius 0.5 rolls on the outside of a torus (R = 3, r = 1), with an angular velocity
# that ramps (tabulated, first-order hold) so the contact leaves the torus's outer equator.
name: ball_on_torus
description: "A radius-0.5 ball rolls on a torus (R = 3, r = 1) under a tabulated omega_rel."
pair:
  object: {shape: sphere, radius: 0.5}    # [m]
  hand: {shape: torus, R: 3.0, r: 1.0}    # [m]
  friction_model: pure_rolling
q_start: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]
duration: 2.0                             # [s]
omega_rel_table:
  t: [0.0, 1.0, 2.0]                      # [s]
  values: [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]   # (wx, wy) [rad/s] in {c_h}
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-10}
