# Thesis Fig 3.3: a sphere of radius 1 rolls along the equator of a sphere of radius 3 with
# constant relative angular velocity Omega = (4 pi / 3, 0) in {c_h}. Expected: v_o grows at
# rho2 w / (rho1 + rho2) = pi rad/s, v_h at -rho1 w / (rho1 + rho2) = -pi/3 rad/s; u_o, u_h, psi
# stay constant. `rolling-drake stabilize` stabilizes this nominal by TVLQR (Table 3.2 weights)
# from the Fig 3.9 perturbation: the linearization has rank 4 (Eq 3.13), so the error goes from
# 0.158 only to about 0.08 (Fig 3.9(a)).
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
stabilize:                                # Table 3.2: P1 = Qf = 1e5 I, Q = 100 I, R = 0.1 I
  Q: [100, 100, 100, 100, 100]
  R: [0.1, 0.1]
  Qf: [1.0e+5, 1.0e+5, 1.0e+5, 1.0e+5, 1.0e+5]
  command_limits: [30.0, 30.0]            # |w_x|, |w_y| [rad/s] (Table 3.1)
perturbation: [0.1, 0.05, -0.05, -0.1, 0.0]   # Fig 3.9: eps(q(0)), |eps| = 0.158
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-10}
