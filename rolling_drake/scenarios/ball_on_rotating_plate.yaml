# Thesis Sec 5.6.3 (Fig 5.5): a solid ball (rho = 2 m, m = 1 kg, J = 2/5 m rho^2 I = 1.6 I) on a
# horizontal plate spinning at 7 rad/s about the space z axis, hand input zero. From
# omega_rel0 = (1, 0, -7), Eq 5.31 gives q'0 = (0, 1, 0, -2, +7) (the thesis prints -7 for psi',
# CONVENTIONS erratum 8). Expected: the contact point traces a circle of radius 1 m about
# (1, 0) in the space frame with period pi s, and the contact wrench is f_z = m g = 9.81 N with
# a tangential force of m w_c^2 rho_c = 4 N. The plate does work on the ball (energy is not
# conserved here; see ellipsoid_in_dish for that check).
name: ball_on_rotating_plate
description: "Sec 5.6.3: a ball (rho = 2) on a plate spinning at 7 rad/s orbits a 1 m circle about (1, 0), period pi s."
pair:
  object: {shape: sphere, radius: 2.0}      # [m]
  hand: {shape: plane}
  friction_model: rolling
object_inertia:
  mass: 1.0                                 # [kg]
  inertia: [1.6, 1.6, 1.6]                  # principal values [kg m^2] = 2/5 m rho^2
gravity: [0.0, 0.0, -9.81]                  # [m/s^2] in {s}
friction: {mu_s: 1.0, mu_spin: 1.0}         # [-], [m]
initial:
  Phi_sh: [0.0, 0.0, 0.0]                   # [rad] plate horizontal
  r_sh: [0.0, 0.0, 0.0]                     # [m]
  q: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]   # (u_o, v_o, u_h, v_h, psi): ball's equator on the origin
  V_sh: [0.0, 0.0, 7.0, 0.0, 0.0, 0.0]      # plate body twist (w, v) [rad/s, m/s]
  omega_rel: [1.0, 0.0, -7.0]               # (wx, wy, wz) [rad/s] in {c_h}
hand_acceleration: {constant: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]}   # [rad/s^2, m/s^2] in {h}
duration: 3.141592653589793                 # [s] one orbit
# RK5 at 3e-9 keeps the orbit's radius within 1e-7 m over 120 s (benchmarks/dynamics.py).
simulator: {integration_scheme: runge_kutta5, accuracy: 3.0e-9}
