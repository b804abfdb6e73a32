# Spec of path_slalom: `ismc_run --path config/paths/slalom.csv`, undisturbed ISMC at 200 Hz
# on a slalom, cones 4 m apart, timed under the default limits (0.5 m/s, 0.5 m/s^2, lateral 0.5 m/s^2, 1 rad/s).
# Read by `ismc_check` (ismc_controller/bag/check/spec.py documents the schema).
#
# What this spec judges: the position error against the *timed* reference the bag records (so
# along-track and cross-track error together), over the whole path; the error at the end (the
# reference then holds the goal: the robot's distance from the goal); the sliding surface; and
# the default invariants (finite values, stamps, no missed steps, no guard trips).
# TODO(issue 26, checker rules): the checker has no path rules yet -- signed cross-track RMS and
# max, heading RMS, goal reached within Nav2's xy/yaw tolerances, time to goal against the
# planned duration, and the commands against the limits the profile promised. The last would
# FAIL today: the reference keeps |vr| <= 0.5 m/s and the nominal command stays within 2.4 %,
# but the applied command carries the ISMC's filtered switching term (M = 3), max |v| ~1.25
# m/s. Nothing here bounds v or w.
scenario: path_slalom
description: a path timed under the default limits, tracked undisturbed to its goal
expected_verdict: pass
window: [0.0, 42.0]
metrics:
  rms_position_error:
    max: 0.005
    why: on the timed path from its first pose (simulated 0.0019 m)
  max_position_error:
    max: 0.01
    why: corners included (simulated 0.0033 m)
  final_position_error:
    max: 0.01
    why: at rest at the goal (simulated 0.002 m)
  max_abs_s1:
    max: 0.03
    why: the surface stays near zero from t = 0 [rad]
  max_abs_s2:
    max: 0.03
    why: the surface stays near zero from t = 0 [m]
invariants:
  surface_bound: 0.03
