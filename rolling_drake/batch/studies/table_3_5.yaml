# Thesis Table 3.5: planning quality against the solver's work limit, as
# benchmarks/evaluation_limits.py: fmincon's 5k ... 200k evaluations as IPOPT's max_iter
# = round(E / 147) (34 ... 1361), iDC from N = 20, no retries, eta = 0.1, 10 ellipsoid goals
# (default_rng(20240)), the planner's defaults otherwise.
name: table_3_5
description: "Table 3.5: IPOPT max_iter limits on 10 random ellipsoid goals (eta = 0.1)"
base: ellipsoid_on_ellipsoid
command: plan
seed: 20240
axes:
  planner.solver_options:
    - {max_iter: 34}
    - {max_iter: 102}
    - {max_iter: 170}
    - {max_iter: 340}
    - {max_iter: 680}
    - {max_iter: 1361}
  random_goals: {count: 10, sampler: table_3_3}
  planner.segments: [20]
  planner.retry: [[]]
  planner.goal_tolerance: [0.1]
  planner.initial_guess: [tsc_hand]
  planner.shooting_correction: [true]
summary: {group_by: [planner.solver_options], metrics: [success, solve_time_s, cost, final_error]}
