# Thesis Sec 5.6.3 (Fig 5.6): the ball of ball_on_rotating_plate on the same plate spinning at
# 7 rad/s, tilted by theta = 0.1 rad about the space x axis (Phi_sh = (0.1, 0, 0); the author's
# MATLAB example uses 0.01 rad, CONVENTIONS erratum 9). Expected: the orbit's centre drifts
# along +x at 5/2 (g / omega) sin(theta) = 2.5 * 9.81 / 7 * sin(0.1) = 0.35 m/s (perpendicular
# to the downhill direction: the ball does not roll off), the loop itself slightly larger than
# 1 m. The plate does work on the ball, so energy is not conserved.
name: ball_on_tilted_rotating_plate
description: "Sec 5.6.3: the ball on the spinning plate tilted 0.1 rad drifts at 5/2 (g/w) sin(theta) = 0.35 m/s along +x."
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
  Phi_sh: [0.1, 0.0, 0.0]                   # [rad] plate tilted 0.1 rad about x
  r_sh: [0.0, 0.0, 0.0]                     # [m]
  q: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]   # (u_o, v_o, u_h, v_h, psi)
  V_sh: [0.0, 0.0, 7.0, 0.0, 0.0, 0.0]      # plate body twist (w, v) [rad/s, m/s]
  omega_rel: [1.0, 0.0, -7.0]               # (wx, wy, wz) [rad/s] in {c_h}
duration: 3.141592653589793                 # [s] one orbit; hand_acceleration absent = zero
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-8}
