# The damping experiment (Ch. 5.9.3) as a study: 20 trials on the planar station, each one
# trial closed and open loop (experiments.run_single_trial) with the draw of
# SeedSequence(seed).spawn(20)[i], as `rolling-drake experiment damping --trials 20 --seed 1`.
name: damping_trials
description: "Damping trials on the planar station"
base: planar_station
command: experiment:damping
seed: 1
repeat: 20
summary: {metrics: [success, wall_time_s]}
