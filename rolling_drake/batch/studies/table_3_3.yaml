# Thesis Table 3.3: 100 random goals on spheres (2 on 10) and on ellipsoids ((1, 1, 1.5) on
# (3, 3, 5)), as benchmarks/kinematic_planning.py: goals from default_rng(20240) uniform in
# (0, -pi, 0, -pi, -pi) < q_goal < pi, start (pi/2, 0, pi/2, 0, 0), T = 1 s, eta = 0.1, the
# planner's defaults (Table 3.1: tsc_hand, trapezoidal, with the shooting correction).
name: table_3_3
description: "Table 3.3: 100 random goals each on spheres and ellipsoids (eta = 0.1)"
base: sphere_on_sphere
command: plan
seed: 20240
axes:
  pair:
    - {object: {shape: sphere, radius: 2.0}, hand: {shape: sphere, radius: 10.0}}
    - {object: {shape: ellipsoid, a: 1.0, b: 1.0, c: 1.5}, hand: {shape: ellipsoid, a: 3.0, b: 3.0, c: 5.0}}
  random_goals: {count: 100, sampler: table_3_3}
  planner.goal_tolerance: [0.1]
summary: {group_by: [pair], metrics: [success, solve_time_s, cost, final_error]}
