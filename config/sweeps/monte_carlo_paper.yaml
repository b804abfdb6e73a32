# Case (c) (ISMC, disturbance (46)) from 10,000 random initial poses and disturbance phases:
# the distribution of the RMS error and the fraction that pass the paper-case spec
# (config/specs/paper_c.yaml: RMS within 10 % of the p2-only yardstick, |s| <= 0.03, ...).
name: monte_carlo_paper
description: case (c) from random initial poses and disturbance phases
base: paper_c
seed: 2016
samples: 10000
axes:
  plant.initial_x: {uniform: [1.5, 2.5]}
  plant.initial_y: {uniform: [0.0, 1.0]}
  plant.initial_theta: {uniform: [0.0, 0.7]}
  disturbance.p1.sine_phase: {uniform: [-3.14159, 3.14159]}
  disturbance.p2.sine_phase: {uniform: [-3.14159, 3.14159]}
  disturbance.p3.sine_phase: {uniform: [-3.14159, 3.14159]}
check: paper_c
plots:
  distributions: [rms_position_error, max_abs_s1, max_abs_s2, settling_time]
