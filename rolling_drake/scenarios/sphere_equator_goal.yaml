# A near-degenerate planning task (RD-4 item 5, beyond the thesis): plan from q_start to where
# the Fig 3.3 equator roll ends. Without a controllability term the Eq 3.5 optimum IS that roll,
# whose linearization has rank 4 (Eq 3.13), so TVLQR cannot remove errors along the missing
# direction. `controllability_weight` adds c tr(W^-1) (W the knots' Gramian) to the objective:
# the plan leaves the equator a little (cost 3.5 instead of 0.9), its Gramian becomes full rank
# (lambda_min ~ 1e-3), and `rolling-drake stabilize sphere_equator_goal` recovers from the
# perturbation below to ~1e-3 instead of ~0.02 (set the weight to 0 to compare;
# benchmarks/controllability_term.py tabulates both over many perturbations). lambda_min ~ 1e-3
# is still small: from the full Fig 3.9 perturbation (|eps| = 0.158) TVLQR saturates and the
# recovery is erratic, so the default perturbation here is Fig 3.9's scaled by 1/4.
name: sphere_equator_goal
description: "Plan to the end of the Fig 3.3 equator roll with a controllability term (rank 4 -> 5)."
pair:
  object: {shape: sphere, radius: 1.0}    # [m]
  hand: {shape: sphere, radius: 3.0}      # [m]
  friction_model: pure_rolling
q_start: [1.5707963267948966, 0.0, 1.5707963267948966, 0.0, 0.0]
q_goal: [1.5707963267948966, 3.141592653589793, 1.5707963267948966, -1.0471975511965976, 0.0]
duration: 1.0                             # [s]
omega_rel: [4.1887902047863905, 0.0]      # the equator roll itself, for `simulate`
planner:                                  # Table 3.1 plus the controllability term
  controllability_weight: 1.0e-3
stabilize:                                # Table 3.2: P1 = Qf = 1e5 I, Q = 100 I, R = 0.1 I
  Q: [100, 100, 100, 100, 100]
  R: [0.1, 0.1]
  Qf: [1.0e+5, 1.0e+5, 1.0e+5, 1.0e+5, 1.0e+5]
  command_limits: [30.0, 30.0]            # |w_x|, |w_y| [rad/s] (Table 3.1)
perturbation: [0.025, 0.0125, -0.0125, -0.025, 0.0]   # Fig 3.9's eps / 4, |eps| = 0.0395
simulator: {integration_scheme: runge_kutta5, accuracy: 1.0e-10}
