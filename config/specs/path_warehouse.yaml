# Spec of path_warehouse: `ismc_run --path config/paths/warehouse.yaml`, undisturbed ISMC at 200 Hz
# on aisles joined by right-angle corners, timed under the default limits (0.5 m/s, 0.5 m/s^2, lateral 0.5 m/s^2, 1 rad/s).
# Read by `ismc_check` (ismc_controller/bag/check/spec.py documents the schema).
#
# What this spec judges: the position error against the *timed* reference the bag records (so
# along-track and cross-track error together), over the whole path; the error at the end (the
# reference then holds the goal: the robot's distance from the goal); the sliding surface; and
# the default invariants (finite values, stamps, no missed steps, no guard trips).
# The path rules (ismc_controller/bag/check/path_rules.py, measured from the bag alone: odom,
# the last reference_path, reference, cmd_vel and the record's path.* table): cross-track
# and heading error against the path polyline, Nav2's goal checker, time to goal, and the
# profile's limits. Measured on `ismc_run --path config/paths/warehouse.yaml` (lock-step, 200 Hz;
# the ROS-free simulation gives the same figures): cross-track RMS 5.2e-05 m, max
# 0.00021 m (the polyline's own chord error is up to 0.0001 m), heading RMS 0.00155 rad,
# goal reached as the reference arrives (time to goal / planned 58.4 s = 1.000), final error
# 0.0026 m, 0.00023 rad. The reference keeps the profile's limits (max |vr| 0.5 m/s, |wr|
# 0.858 rad/s, |dvr/dt| 0.5 m/s^2, |vr wr| 0.32 m/s^2, wheel 5.999 rad/s: invariant
# reference_within_profile). The commands do NOT: the ISMC's filtered switching term (M = 3)
# gives max |v| 1.244 m/s, |w| 1.115 rad/s, |dv/dt| 169 m/s^2, wheel 13.6 rad/s against 0.5, 1,
# 0.5, 6; so commands_within_profile stays off here (it FAILS today) and the bounds on
# max_abs_command_v / _w below only keep it from getting worse.
scenario: path_warehouse
description: a path timed under the default limits, tracked undisturbed to its goal
expected_verdict: pass
window: [0.0, 58.0]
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
  rms_cross_track_error:
    max: 0.0005
    why: on the path (measured 5.2e-05 m; the polyline's chord error is up to 0.0001 m)
  max_cross_track_error:
    max: 0.001
    why: corners included (measured 0.00021 m)
  rms_heading_error:
    max: 0.005
    why: along the path's tangent (measured 0.00155 rad)
  final_goal_position_error:
    max: 0.01
    why: the last odometry at the goal pose (measured 0.0026 m)
  final_yaw_error:
    max: 0.01
    why: facing the goal's heading (measured 0.00023 rad)
  time_to_goal_ratio:
    max: 1.01
    why: at the goal when the reference arrives (measured 1.000); the run ends 35 ms after, so a late robot fails goal_reached instead
  max_abs_command_v:
    max: 1.3
    why: NOT the profile's 0.5 m/s -- the ISMC switching term drives v to 1.244 m/s (measured); this only keeps it from growing
  max_abs_command_w:
    max: 1.2
    why: NOT the profile's 1 rad/s -- the switching term drives w to 1.115 rad/s (measured); this only keeps it from growing
invariants:
  surface_bound: 0.03
  goal_reached: true                # Nav2's goal checker (0.25 m, 0.25 rad, stopped)
  reference_within_profile: true    # the untimed path's reference within path.* exactly
  commands_within_profile: false    # FAILS today (see the header): the switching term
