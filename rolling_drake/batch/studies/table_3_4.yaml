# Thesis Table 3.4: the four initial guesses on the ellipsoids ((1, 1, 1.5) on (3, 3, 5)),
# the same 100 goals as table_3_3 (default_rng(20240)), eta = 0.1, the planner's defaults
# otherwise (as benchmarks/kinematic_planning.py: no SPRAL nemin override, with the shooting
# correction).
name: table_3_4
description: "Table 3.4: initial guesses on ellipsoids, 100 random goals (eta = 0.1)"
base: ellipsoid_on_ellipsoid
command: plan
seed: 20240
axes:
  planner.initial_guess: [tsc_object, tsc_hand, linear, stationary]
  random_goals: {count: 100, sampler: table_3_3}
  planner.goal_tolerance: [0.1]
  planner.shooting_correction: [true]
  planner.solver_options: [{}]
summary: {group_by: [planner.initial_guess], metrics: [success, solve_time_s, cost, final_error]}
