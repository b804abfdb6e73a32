# Spec of paper case (a): nominal law uc only, matched and unmatched disturbance (Bessas et
# al. 2016, Figs. 4-7 (a)). Read by `ismc_check` (ismc_controller/bag/check/spec.py documents the
# schema). The bounds are the tracking goal that (b) and (c) meet; the paper's point is that
# (a) does NOT meet it: it never settles below 5 cm on the circle. So the expected verdict is
# FAIL, and `ismc_check` exits 1 on this case by design.
scenario: paper_a
description: without the switching term the robot does not settle on the circle (expected FAIL)
expected_verdict: fail
window: [3.0, 10.0]
metrics:
  settling_time:
    is_null: false
    why: settles below 5 cm - which case (a) does not, the paper's point
  rms_position_error:
    max: 0.05
    why: the tracking goal of case (c)
  max_abs_v_after_0_5s:
    max: 10.0
    why: Fig. 7, v within +-10 m/s after the start-up spike
  max_abs_w_after_0_5s:
    max: 5.0
    why: Fig. 7, w within +-5 rad/s after the start-up spike
# The |s| bound is skipped for the nominal law (mode: nominal): s is only monitored.
