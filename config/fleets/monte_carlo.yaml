# A small Monte Carlo over DDS: case (b) with a noisy matched disturbance (|p1 noise| <= 0.5
# m/s, held 50 ms), four robots with their own seeds and start poses, each in its namespace
# and on its own clock.  ismc_run --fleet config/fleets/monte_carlo.yaml; the bag is
# runs/monte_carlo/fleet.mcap (ismc_check prints one row per robot).  Overrides use the
# tables' field names (python -m ismc_controller.system.scenarios shows them).
scenario: paper_b
overrides:
  disturbance: {p1_noise_amplitude: 0.5, p1_noise_hold: 0.05}
robots:
  - name: robot_0
    overrides: {disturbance: {seed: 1}}
  - name: robot_1
    overrides: {disturbance: {seed: 2}, plant: {initial_x: 2.5, initial_y: 0.0}}
  - name: robot_2
    overrides: {disturbance: {seed: 3}, plant: {initial_x: 1.5, initial_theta: 0.0}}
  - name: robot_3
    overrides: {disturbance: {seed: 4}, plant: {initial_y: -0.5, initial_theta: 1.0}}
