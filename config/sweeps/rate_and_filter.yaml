# The tau cliff: control rate x filter time constant, case (b) (ISMC, matched disturbance).
# The low-pass filter on udisc delays the switching term; sliding holds while M exceeds the
# disturbance seen through the lag, max |d + tau d'|, and is lost when tau >~ 0.05 s at
# <= 100 Hz (ismc_controller/core/control_law.py). Verdict: sliding held (max |s| <= 0.05)
# and the matched disturbance rejected (RMS <= 0.02 m).
name: rate_and_filter
description: control rate x tau, case (b)
base: paper_b
set:
  plant.duration: 6.0
axes:
  plant.odom_rate: {values: [50, 100, 200, 500, 1000]}
  controller.tau: {values: [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.1]}
check:
  description: sliding held, matched disturbance rejected
  metrics:
    max_abs_s1: {max: 0.05, why: 'sliding held [rad]'}
    max_abs_s2: {max: 0.05, why: 'sliding held [m]'}
    rms_position_error: {max: 0.02, why: matched disturbance rejected}
  invariants:
    surface_bound: 0.05
plots:
  heatmaps:
    - x: controller.tau
      y: plant.odom_rate
      metric: rms_position_error
      file: rate_and_filter.png
