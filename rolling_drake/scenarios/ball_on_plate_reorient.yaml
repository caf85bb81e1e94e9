# Thesis 5.7.1 (Table 5.2, Fig 5.8): reorient a ball on a plate that rotates about its x and y
# axes only (hand fixed in position, no world-z angular acceleration: 16 states, controls
# (alpha_hx, alpha_hy)). The ball starts at rest at the plate's origin; the goal is 0.033 m
# away in -y with the ball turned pi/2 about x, at rest. The thesis does not give the ball's
# size, mass or friction: a solid ball of radius 0.02 m and 0.05 kg, the `rolling` model with
# mu_s = 1. The ball's chart is turned (rotation_rpy = (0, pi/2, 0)) so its poles lie on the
# roll's axis (x) and the path stays on the chart's equator band.
# Start: X_HO = (I, (0, 0, 0.02)); goal: X_HO = (Rot(x, pi/2), (0, -0.033, 0.02)); the contact
# coordinates below reproduce these poses (to 1e-15).
# Thesis: 3 iDC iterations (50, 100, 200 segments), 24 min, hand path 0.24 m, bounding box
# 0.0037 m^2, final error 0.07.
name: ball_on_plate_reorient
description: "Ch. 5.7.1: reorient a 2 cm ball on a plate rotating about x and y (16 states)."
pair:
  object: {shape: sphere, radius: 0.02, rotation_rpy: [0.0, 1.5707963267948966, 0.0]}
  hand: {shape: plane}
  friction_model: rolling
object_inertia: {mass: 0.05, inertia: [8.0e-6, 8.0e-6, 8.0e-6]}   # 2/5 m rho^2 [kg m^2]
friction: {mu_s: 1.0, mu_spin: 1.0}
duration: 2.0                                                     # t_f [s]
initial:
  Phi_sh: [0.0, 0.0, 0.0]
  r_sh: [0.0, 0.0, 0.0]
  q: [1.5707963267948966, 0.0, 0.0, 0.0, 3.141592653589793]
  V_sh: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  omega_rel: [0.0, 0.0, 0.0]
goal:
  Phi_sh: [0.0, 0.0, 0.0]
  r_sh: [0.0, 0.0, 0.0]
  q: [1.5707963267948966, -1.5707963267948966, 0.0, -0.033, 3.141592653589793]
  V_sh: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  omega_rel: [0.0, 0.0, 0.0]
dynamic_planner:
  model: ball_on_plate
  segments: 50
  max_iterations: 4
  goal_tolerance: 0.1
  control_limit: [50.0, 50.0]                                     # |alpha_x|, |alpha_y| [rad/s^2]
  initial_guess: stationary
  # Table 5.2, state order (theta, beta, gamma, u_o, v_o, u_h, v_h, psi, w_h (3), qdot (5)):
  # P1 = blkdiag(I3, 10 I2, 1000 I2, 10, I3, 10 I5) * 1000, Q = blkdiag(...) / 100,
  # R = diag(0.001, 0.001); Q is zeroed after the first iteration (as the thesis does).
  P1: [1000, 1000, 1000, 10000, 10000, 1.0e+6, 1.0e+6, 10000, 1000, 1000, 1000, 10000, 10000, 10000, 10000, 10000]
  Q: [0.01, 0.01, 0.01, 0.1, 0.1, 10, 10, 0.1, 0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.1, 0.1]
  R: [0.001, 0.001]
  zero_Q_after_first: true
  # The goal through P1 only, as in the thesis (three iterations: 50, 100, 200 segments). From
  # the symmetric stationary guess the plan rolls straight, where position and turn cannot both
  # be met exactly: the hard goal (goal_constraint: hard) is infeasible there.
  goal_constraint: soft
  solver: snopt
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-9}
