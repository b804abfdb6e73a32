# Spec of paper case (c): ISMC, matched and unmatched disturbance (Bessas et al. 2016,
# Figs. 4-7 (c)). Read by `ismc_check` (ismc_controller/bag/check/spec.py documents the schema).
# Theory: ISMC rejects p1, p3 and passes the unmatched p2 through unchanged, so (c) tracks as
# the nominal law with p2 only (preset nominal_unmatched): RMS error 0.0364 m, the yardstick.
scenario: paper_c
description: converges to a small ripple caused by the unmatched p2 alone
expected_verdict: pass
window: [3.0, 10.0]
metrics:
  rms_position_error:
    - max: 0.05
      why: converges to a small ripple
    - min: 0.0328
      max: 0.0401
      why: within 10 % of the nominal-with-p2-only yardstick 0.0364 m
  first_time_below_threshold:
    is_null: false
    why: reaches the 5 cm band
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
