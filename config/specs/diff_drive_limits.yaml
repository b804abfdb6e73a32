# Spec of diff_drive_limits: the small base of diff_drive_small_base asked for 0.3 m/s on the
# circle R = 0.5 m (wheels 7.6 and 10.5 rad/s > 6.67). Read by `ismc_check`. The shaping scales
# each command to fit the wheels, curvature kept (0.19 m/s on this circle), and the integral
# follows the applied command: the surface stays bounded, the robot falls behind, and the check
# says how much of the run was saturated. Simulated over [10, 20] s: RMS 0.27 m, max|s|
# 0.0013 / 0.0006, 77 % of the samples at a wheel limit (without the shaping: s1 = 94).
scenario: diff_drive_limits
description: infeasible reference; commands scaled to the wheels, surface bounded, saturation reported
expected_verdict: pass
window: [10.0, 20.0]
metrics:
  wheel_saturated_fraction:
    is_null: false
    min: 0.5
    why: the reference is faster than the wheels allow; the saturation is reported
  settling_time:
    is_null: true
    why: the robot cannot keep up with an infeasible reference
  max_abs_s1:
    max: 0.03
    why: the integral follows the applied command, s does not wind up [rad]
  max_abs_s2:
    max: 0.03
    why: s does not wind up [m]
invariants:
  surface_bound: 0.03
  wheel_limits: true
