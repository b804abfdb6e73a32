# Spec of diff_drive_slip: paper case (c) as wheel slip (p1, p3) and skid (p2) on the base of
# diff_drive_b, the pose from encoder odometry (4096 ticks/rev, radii +0.2 % / -0.2 %,
# separation +1 %). Read by `ismc_check`. The encoders see the wheels turn, not the ground:
# the controller tracks its estimate, which drifts from the true pose. The spec bounds the
# tracking of the estimate and asks the drift to be *reported* (it is the point of the case).
# Simulated: RMS 0.0032 m (estimate), true RMS 0.525 m, drift 0.72 m at the end, 0.86 m max.
scenario: diff_drive_slip
description: the estimate tracks, the true pose drifts with the slip the encoders cannot see
expected_verdict: pass
window: [3.0, 10.0]
metrics:
  rms_position_error:
    max: 0.006
    why: the controller tracks its encoder estimate (it sees no slip)
  odom_drift_end:
    is_null: false
    min: 0.1
    why: the encoder odometry drifts from ground truth (slip and miscalibration)
  odom_drift_max:
    is_null: false
    why: ground_truth and odom in the bag
  rms_true_position_error:
    is_null: false
    min: 0.1
    why: the true pose is off the reference by the drift
invariants:
  surface_bound: 0.03
  wheel_limits: true
