# Spec of diff_drive_b: paper case (b) on a differential-drive base (r = 0.1 m, b = 0.5 m,
# wheels <= 60 rad/s, <= 3000 rad/s^2), the pose from ground truth. Read by `ismc_check`
# (ismc_controller/bag/check/spec.py documents the schema). The circle needs 17.5 / 22.5 rad/s;
# only the start-up (the paper's first command is 38 m/s) and the chattering reach the limits,
# the command shaping scales those commands, curvature kept, and the integral follows them.
# Simulated: RMS 0.0037 m, max|s| 0.013 / 0.018, 2.2 % of the samples at a wheel limit.
scenario: diff_drive_b
description: matched wheel slip rejected on a base with wheel limits
expected_verdict: pass
window: [3.0, 10.0]
metrics:
  rms_position_error:
    max: 0.006
    why: matched slip rejected (case (b) on the unicycle 0.0034 m)
  rms_true_position_error:
    max: 0.006
    why: the true pose tracks too (the pose comes from ground truth)
  settling_time:
    is_null: false
    max: 2.0
    why: settles below 5 cm within 2 s
  wheel_saturated_fraction:
    max: 0.1
    why: the circle itself is feasible; only start-up and chattering touch the limits
invariants:
  surface_bound: 0.03
  wheel_limits: true
