# Thesis Sec 3.8.1 (compared with Rehan et al.): a sphere of radius 2 on a sphere of radius 10,
# planned from q_start to q_goal in T = 1 s by `rolling-drake plan` (thesis: 4 iDC iterations,
# final error 0.002, cost 5.3). The planner block is Table 3.1's defaults. omega_rel is only
# for `simulate` (a constant roll from q_start); `plan` and `stabilize` use the planner.
name: sphere_on_sphere
description: "Sec 3.8.1: a radius-2 sphere rolls on a radius-10 sphere (planning start and goal)."
pair:
  object: {shape: sphere, radius: 2.0}    # [m]
  hand: {shape: sphere, radius: 10.0}     # [m]
  friction_model: pure_rolling
q_start: [1.5707963, 0.7853982, 1.5707963, 0.0, 0.0]
q_goal: [2.19, -2.3561945, 0.96, 0.7853982, 0.0]
duration: 1.0                             # [s] T of the plan
omega_rel: [0.5, 0.5]                     # (wx, wy) [rad/s] in {c_h}, for `simulate`
planner:                                  # Table 3.1
  initial_guess: tsc_hand                 # tsc_object | linear | stationary
  collocation: trapezoidal                # hermite_simpson
  segments: 25                            # N of the first iDC iteration (doubled each time)
  max_iterations: 4
  goal_tolerance: 0.01                    # eta on the fine re-simulated goal error
  control_limit: 30.0                     # |w_x|, |w_y| [rad/s]
  P1: [100, 100, 100, 100, 100]
  Q: [1, 1, 1, 1, 1]
  R: [0.1, 0.1]
  solver: ipopt                           # snopt
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-10}
