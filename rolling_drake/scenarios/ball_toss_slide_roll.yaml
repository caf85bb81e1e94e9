# RD-7 (hybrid contact): the hand tosses a ball up, moves sideways under it while it flies, and
# catches it: flight -> plastic impact (sliding: the no-slip impulse leaves the friction cone)
# -> sliding -> rolling, where the slip's Coulomb friction has spun the ball up to roll with the
# moving hand. The hand accelerates up (a_z = 8 m/s^2), then down faster than gravity (-20):
# the normal force crosses zero (contact_lost), the ball flies; the hand stops its vertical
# motion and accelerates sideways (a_y = 10 m/s^2 for 0.07 s) to 0.7 m/s. Without `hybrid` the run
# stops at contact_lost, as every dynamic scenario stops at the friction cone or lost contact.
name: ball_toss_slide_roll
description: "RD-7 hybrid: a ball tossed off the hand, caught by the sideways-moving hand, slides and then rolls."
pair:
  object: {shape: sphere, radius: 0.04}     # [m]
  hand: {shape: plane}
  friction_model: rolling
object_inertia:
  mass: 0.1                                 # [kg]
  inertia: [6.4e-5, 6.4e-5, 6.4e-5]         # 2/5 m r^2 [kg m^2]
gravity: [0.0, 0.0, -9.81]
friction: {mu_s: 0.15, mu_spin: 1.0}
hybrid: {enabled: true, mu_k: 0.12, restitution: 0.0, capture_speed: 0.05}
initial:
  Phi_sh: [0.0, 0.0, 0.0]
  r_sh: [0.0, 0.0, 0.0]
  q: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]   # the ball's equator on the hand's origin
  V_sh: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  omega_rel: [0.0, 0.0, 0.0]
hand_acceleration:                          # (alpha [rad/s^2], a [m/s^2]) in {h}, linear between rows
  t: [0.0, 0.05, 0.10, 0.12, 0.16, 0.17, 0.18, 0.225, 0.23, 0.24, 0.245]
  values:
    - [0, 0, 0, 0, 0.0, 0.0]
    - [0, 0, 0, 0, 0.0, 8.0]
    - [0, 0, 0, 0, 0.0, 8.0]
    - [0, 0, 0, 0, 0.0, -20.0]
    - [0, 0, 0, 0, 0.0, -20.0]
    - [0, 0, 0, 0, 10.0, -6.0]
    - [0, 0, 0, 0, 10.0, 8.0]
    - [0, 0, 0, 0, 10.0, 8.0]
    - [0, 0, 0, 0, 10.0, 6.0]
    - [0, 0, 0, 0, 0.0, 2.0]
    - [0, 0, 0, 0, 0.0, 0.0]
duration: 1.0                               # [s]
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-9}
