# Thesis Fig 3.3: a sphere of radius 1 rolls along the equator of a sphere of radius 3 with
# constant relative angular velocity Omega = (4 pi / 3, 0) in {c_h}. Expected: v_o grows at
# rho2 w / (rho1 + rho2) = pi rad/s, v_h at -rho1 w / (rho1 + rho2) = -pi/3 rad/s; u_o, u_h, psi
# stay constant.
name: sphere_equator_roll
description: "Fig 3.3: a unit sphere rolls along the equator of a radius-3 sphere at constant Omega."
pair:
  object: {shape: sphere, radius: 1.0}    # [m]
  hand: {shape: sphere, radius: 3.0}      # [m]
  friction_model: pure_rolling
q_start: [1.5707963267948966, 0.0, 1.5707963267948966, 0.0, 0.0]
# The state Omega reaches at T = 1 s (the stars of Fig 3.3(b)).
q_goal: [1.5707963267948966, 3.141592653589793, 1.5707963267948966, -1.0471975511965976, 0.0]
duration: 1.0                             # [s]
omega_rel: [4.1887902047863905, 0.0]      # (wx, wy) [rad/s] in {c_h}
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-10}
