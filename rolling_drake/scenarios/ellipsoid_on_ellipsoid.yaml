# Thesis Sec 3.8.2: an ellipsoid (1, 1, 1.5) rolls on an ellipsoid (3, 3, 5). q_goal is the
# planning goal of the thesis; until the planner lands, `simulate` uses a constant omega_rel.
name: ellipsoid_on_ellipsoid
description: "Sec 3.8.2: a (1, 1, 1.5) ellipsoid rolls on a (3, 3, 5) ellipsoid (planning start and goal)."
pair:
  object: {shape: ellipsoid, a: 1.0, b: 1.0, c: 1.5}   # semi-axes [m]
  hand: {shape: ellipsoid, a: 3.0, b: 3.0, c: 5.0}     # semi-axes [m]
  friction_model: pure_rolling
q_start: [1.5707963267948966, 0.0, 1.5707963267948966, 0.0, 0.0]
q_goal: [1.5707963267948966, 0.0, 0.7853981633974483, -1.5707963267948966, -0.7853981633974483]
duration: 1.0                             # [s]
omega_rel: [1.0, 0.5]                     # (wx, wy) [rad/s] in {c_h}
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-10}
