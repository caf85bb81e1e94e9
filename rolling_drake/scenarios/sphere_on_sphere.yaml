# Thesis Sec 3.8.1 (compared with Rehan et al.): a sphere of radius 2 on a sphere of radius 10.
# q_goal is the planning goal of the thesis; until the planner lands, `simulate` rolls the
# object with a constant omega_rel.
name: sphere_on_sphere
description: "Sec 3.8.1: a radius-2 sphere rolls on a radius-10 sphere (planning start and goal)."
pair:
  object: {shape: sphere, radius: 2.0}    # [m]
  hand: {shape: sphere, radius: 10.0}     # [m]
  friction_model: pure_rolling
q_start: [1.5707963, 0.7853982, 1.5707963, 0.0, 0.0]
q_goal: [2.19, -2.3561945, 0.96, 0.7853982, 0.0]
duration: 2.0                             # [s]
omega_rel: [0.5, 0.5]                     # (wx, wy) [rad/s] in {c_h}
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-10}
