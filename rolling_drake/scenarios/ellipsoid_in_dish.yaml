# Thesis Sec 5.6.4 (Fig 5.7), the author's example: a solid ellipsoid (a, b, c) = (1, 1, 1.5),
# m = 1 kg, J = m/5 diag(b^2 + c^2, a^2 + c^2, a^2 + b^2), rolls open loop inside an ellipsoidal
# dish, the inside (inward normal) of the ellipsoid (4, 4, 8) with its chart turned pi/2 about y
# so the dish's bottom lies on the chart's equator band, away from the chart's poles. The hand
# is at rest. Expected: energy (kinetic + gravitational) conserved and the rolling-constraint
# residuals at integrator tolerance. friction_model: rolling (free spin); pure_rolling works
# too (then omega_rel's w_z must be 0, as here).
name: ellipsoid_in_dish
description: "Sec 5.6.4: a (1, 1, 1.5) ellipsoid rolls open loop in a (4, 4, 8) ellipsoidal dish at rest; energy conserved."
pair:
  object: {shape: ellipsoid, a: 1.0, b: 1.0, c: 1.5}    # semi-axes [m]
  hand: {shape: ellipsoid, a: 4.0, b: 4.0, c: 8.0, inward: true, rotation_rpy: [0.0, 1.5707963267948966, 0.0]}
  friction_model: rolling
object_inertia:
  mass: 1.0                                 # [kg]
  inertia: [0.65, 0.65, 0.4]                # m/5 (b^2 + c^2, a^2 + c^2, a^2 + b^2) [kg m^2]
gravity: [0.0, 0.0, -9.81]                  # [m/s^2] in {s}
friction: {mu_s: 1.0, mu_spin: 1.0}         # [-], [m]
initial:
  Phi_sh: [0.0, 0.0, 0.0]                   # [rad] dish at rest
  r_sh: [0.0, 0.0, 0.0]                     # [m]
  q: [1.5707963267948966, 0.0, 1.5707963267948966, 0.0, 0.0]   # (u_o, v_o, u_h, v_h, psi)
  V_sh: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]      # hand at rest
  omega_rel: [-2.0, 1.0, 0.0]               # (wx, wy, wz) [rad/s] in {c_h}
duration: 10.0                              # [s]
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-8}
