# TVLQR robustness (Ch. 3.7.4, Fig 3.9): the Sec 3.8.2 ellipsoid plan stabilized from 50 random
# initial errors of each size |eps(q(0))| = 0.05, 0.158 (Fig 3.9's) and 0.3, directions uniform
# on the unit sphere of R^5 (default_rng(seed)); every job plans the same nominal (the scenario's
# planner block) and runs it open and closed loop (Table 3.2's weights).
name: tvlqr_perturbations
description: "TVLQR from random initial errors about the Sec 3.8.2 plan"
base: ellipsoid_on_ellipsoid
command: stabilize
seed: 7
zip: false
axes:
  random_perturbations: {count: 50, norm: 0.158}
summary: {metrics: [success, final_error_closed_loop, final_error_open_loop, initial_error]}
