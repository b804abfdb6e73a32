# Where matched rejection holds: M1 against the amplitude of p1, and M2 against that of p3.
# Theory (ismc_controller/core/control_law.py): V = s's/2 decreases while M exceeds the bound
# of the matched disturbance, with the filter's lag roughly |(p1, p3)| + tau |(dp1, dp3)|.
# p1 = A1 sin 20t drives s2, p3 = A3 sin 8t drives s1 (s' = Hg (udisc + d)); tau = 0.02 s at
# 200 Hz, so the rough bound is M = 1.4 A1 for p1 and M = 1.16 A3 for p3. The verdict is
# "sliding held": max |s1|, |s2| <= 0.05 (in sliding they stay at 0.005-0.03 here).
name: matched_boundary
description: M1 against the amplitude of p1, M2 against that of p3 (ISMC, 200 Hz, tau 0.02 s)
base: paper_b
set:
  plant.duration: 6.0
parts:
  - name: p1
    set:
      disturbance.p3.sine_amplitude: 0.0
    axes:
      disturbance.p1.sine_amplitude: {linspace: [0.0, 5.0, 26]}
      controller.m1: {linspace: [0.2, 6.0, 30]}
  - name: p3
    set:
      disturbance.p1.sine_amplitude: 0.0
    axes:
      disturbance.p3.sine_amplitude: {linspace: [0.0, 5.0, 26]}
      controller.m2: {linspace: [0.2, 6.0, 30]}
check:
  description: sliding held
  metrics:
    max_abs_s1: {max: 0.05, why: 'sliding held [rad]'}
    max_abs_s2: {max: 0.05, why: 'sliding held [m]'}
  invariants:
    surface_bound: 0.05
plots:
  heatmaps:
    - x: disturbance.p1.sine_amplitude
      y: controller.m1
      metric: max_abs_s2
      part: p1
      boundary: true
      file: matched_boundary_p1.png
      lines:
        - {label: 'M1 = A1 (static bound)', slope: 1.0}
        - {label: 'M1 = A1 (1 + tau w), w = 20 (with the lag)', slope: 1.4}
    - x: disturbance.p3.sine_amplitude
      y: controller.m2
      metric: max_abs_s1
      part: p3
      boundary: true
      file: matched_boundary_p3.png
      lines:
        - {label: 'M2 = A3 (static bound)', slope: 1.0}
        - {label: 'M2 = A3 (1 + tau w), w = 8 (with the lag)', slope: 1.16}
