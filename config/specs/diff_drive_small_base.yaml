# Spec of diff_drive_small_base: a small base (r = 0.033 m, b = 0.16 m, 6.67 rad/s = 0.22 m/s,
# 60 rad/s^2, 4096 ticks/rev) on a feasible circle R = 0.5 m at 0.15 m/s (wheels 3.8 and
# 5.3 rad/s), encoder odometry, stamped cmd_vel, 20 s. Read by `ismc_check`.
# Simulated over [10, 20] s: RMS 0.013 m, settles at 5.2 s, drift 0.05 mm.
scenario: diff_drive_small_base
description: a small base tracks a feasible circle within its wheel limits
expected_verdict: pass
window: [10.0, 20.0]
metrics:
  rms_position_error:
    max: 0.02
    why: tracks the feasible circle (the gains act through |vr| = 0.15 m/s)
  settling_time:
    is_null: false
    max: 8.0
    why: settles below 5 cm
  wheel_saturated_fraction:
    max: 0.01
    why: the reference is feasible
  odom_drift_max:
    max: 0.001
    why: no slip, exact calibration: only the tick quantization
invariants:
  surface_bound: 0.03
  wheel_limits: true
