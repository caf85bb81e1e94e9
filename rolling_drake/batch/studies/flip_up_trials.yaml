# The flip-up experiment (Ch. 5.9.4) as a study: 20 trials on the planar station, each one
# trial closed and open loop (experiments.run_single_trial) with the draw of
# SeedSequence(seed).spawn(20)[i], as `rolling-drake experiment flip_up --trials 20 --seed 1`.
name: flip_up_trials
description: "Flip-up trials on the planar station"
base: planar_station
command: experiment:flip_up
seed: 1
repeat: 20
summary: {metrics: [success, wall_time_s]}
