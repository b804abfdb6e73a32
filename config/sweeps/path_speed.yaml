# A path's speed limit against the matched disturbance: ISMC (case (b): p1 = A1 sin 20t and
# p3 = 0.8 sin 8t, M = 3, tau = 0.02 s, 200 Hz) on the slalom of config/paths/slalom.csv,
# timed at path.v_max = 0.3, 0.55, 0.8 m/s. The wheels' default 6 rad/s (0.6 m/s, less on the
# bends) would cap the two faster ones alike, so they are raised to 12 rad/s and the limit
# swept is the one that binds; the lateral acceleration 0.5 m/s^2 allows 0.9 m/s on the
# sharpest bend. Each row starts on the path and runs to its end (the sweep places path rows:
# the first pose heading along it, the path's duration: 61, 38, 34 s), so the whole path is
# judged. Theory (ismc_controller/core/control_law.py): the matched disturbance is rejected
# while M1 = 3 exceeds |p1| (matched_boundary finds the boundary at M = 0.9-1.0 x A1),
# whatever speed the reference drives at: the boundary should lie between A1 = 3 and 3.5 at
# every speed. Verdict: sliding held (max |s| <= 0.05) and the matched disturbance rejected
# (RMS <= 0.01 m) over the whole path.
# Every speed is its own timing group (its own duration; its rows cost little more than one
# row): `--chunk-size 6` gives each worker whole speeds (~1 min on 2 cores).
name: path_speed
description: a path's speed limit x the matched disturbance amplitude, ISMC on the slalom
base: paper_b
set:
  trajectory.kind: path
  trajectory.path_file: paths/slalom.csv
  trajectory.path.wheel_speed_max: 12.0
axes:
  trajectory.path.v_max: {linspace: [0.3, 0.8, 3]}
  disturbance.p1.sine_amplitude: {values: [0.0, 1.0, 2.0, 3.0, 3.5, 4.0]}
check:
  description: sliding held, matched disturbance rejected along the path
  window: [0.0, 100.0]
  metrics:
    max_abs_s1: {max: 0.05, why: 'sliding held [rad]'}
    max_abs_s2: {max: 0.05, why: 'sliding held [m]'}
    rms_position_error: {max: 0.01, why: matched disturbance rejected along the path}
  invariants:
    surface_bound: 0.05
plots:
  heatmaps:
    - x: trajectory.path.v_max
      y: disturbance.p1.sine_amplitude
      metric: rms_position_error
      file: path_speed.png
