# The planar rolling station (planar_station) with hybrid contact (RD-7): the truth goes on
# through sliding, flight and impacts (PlanarHybridStationPlant: the arm coupled exactly in every
# mode, the impact's impulse acting on the arm through J M^-1 J^T) instead of stopping at the
# friction cone or a lost contact. Everything else is planar_station's (docs/station.md,
# docs/hybrid.md); its stand-in numbers stay stand-ins.
name: planar_station_hybrid
description: "Ch. 5.9 with hybrid contact (rolling, sliding, flight, impacts): an ellipse (semi-axes 25.2 x 37.7 mm, 55.3 g) on the plate of a 3R arm on a 24 deg air table."
pair:
  # The thesis's 3D model of the ellipse (its full axes 0.0504 m and 0.0754 m read as full
  # axes): an ellipsoid of revolution; the station's native planar model uses its v_o = 0
  # meridian, x = a sin s_o, z = c cos s_o.
  object: {shape: ellipsoid, a: 0.0252, b: 0.0252, c: 0.0377}   # [m]
  hand: {shape: plane}
  friction_model: rolling
q_start: [1.5707963267948966, 0.0, 0.0, 0.0, 0.0]   # lying on its side at the plate centre
duration: 5.0                                        # [s] per trial
# Fixed-step RK3 at the controller's 1 ms period: the 1 kHz updates end every step anyway, and a
# trial agrees with RK5 at accuracy 1e-8 to 5e-6 rad in the object's angle, 1.8x faster.
# The accuracy sets the witnesses' time isolation (1e-6 s): the transitions are located within
# the 1 ms steps.
simulator: {integration_scheme: runge_kutta3, max_step_size: 0.001, use_error_control: false, accuracy: 1.0e-6}
# Plastic impacts; mu_k below the truth's mu_s = 0.8; a bounce slower than 5 cm/s is captured.
hybrid: {enabled: true, mu_k: 0.6, restitution: 0.0, capture_speed: 0.05}
station:
  arm:
    link_lengths: [0.40, 0.35, 0.15]            # [m]
    link_masses: [2.0, 1.5, 0.5]                # [kg], uniform rods; link 3 includes the plate
    torque_limits: [20.0, 20.0, 20.0]           # [N m]
    velocity_limits: [6.0, 6.0, 6.0]            # [rad/s]
    plate_width: 0.375                          # [m]
    plate_thickness: 0.01                       # [m]
    gravity: 9.81                               # [m/s^2]
    table_incline_deg: 24.0                     # [deg]: in-plane gravity 3.99 m/s^2
    home_positions: [1.0471975511965976, -1.0471975511965976, 1.5707963267948966]   # [rad]
  object: {mass: 0.0553, mu_s: 0.8, rolling_resistance: 0.0}    # [kg], [-], [m]
  camera: {rate: 250.0, position_noise: 0.0002, angle_noise: 0.003, latency: 0.004, drop_rate: 0.01}
  encoders: {rate: 1000.0, counts_per_revolution: 262144, velocity_cutoff: 100.0}
  # RD-6's randomization, the centre-of-mass offset included (the hybrid free body is the
  # centre of mass; the camera sees the ellipse's centre).
  randomization: {initial_s_o: 0.02, inertia: 0.05, com_offset: 0.0005, axes: 0.0005, mu_s: 0.1}
  initial: {s_o: 1.5707963267948966, u_h: 0.0}  # [rad], [m]
  controller_rate: 1000.0                       # [Hz]
  status_stale_limit: 0.005                     # [s]
  camera_stale_limit: 0.02                      # [s]
  random_seed: 0
