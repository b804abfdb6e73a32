# Spec of paper case (b): ISMC, matched disturbance only (Bessas et al. 2016, Figs. 4-7 (b)).
# Read by `ismc_check` (ismc_controller/bag/check/spec.py documents the schema). A bound is
# {min, max} (inclusive; a null value fails them), is_null (true: must be null, false: must
# not be) and why. Invariants not listed keep their defaults.
scenario: paper_b
description: matched disturbance rejected, the loop converges as the undisturbed one
expected_verdict: pass
window: [3.0, 10.0]
metrics:
  rms_position_error:
    max: 0.005
    why: matched disturbance rejected (undisturbed nominal loop ~0.0034 m)
  settling_time:
    is_null: false
    max: 2.0
    why: settles below 5 cm within 2 s
  max_abs_s1:
    max: 0.03
    why: Fig. 6, s stays near zero from t = 0 [rad]
  max_abs_s2:
    max: 0.03
    why: Fig. 6, s stays near zero from t = 0 [m]
  max_abs_v_after_0_5s:
    max: 10.0
    why: Fig. 7, v within +-10 m/s after the start-up spike
  max_abs_w_after_0_5s:
    max: 5.0
    why: Fig. 7, w within +-5 rad/s after the start-up spike
invariants:
  surface_bound: 0.03
