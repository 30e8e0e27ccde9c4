schema: 1
name: study-wheel-radius-error
notes: >-
  Paper Example 2, l-phi apart, where follower F1's real wheels are 2 % larger than the controller
  assumes (physics.overrides.F1.wheel_radius_error = 0.02): F1 drives 2 % faster than commanded
  for the same wheel speed; with sensing = truth the l-phi feedback corrects it, so expect a small
  steady extra effort. The leader schedule is the STAND-IN of paper_example2_lphi.yaml (the paper
  gives Fig. 10 only as a plot).
seed: 0
duration: 30.0
control_dt: 0.01
robot: p3dx
robots:
  - {name: L, pose: [0, 0, 0]}
  - {name: F1, pose: [0, 2, 0]}
  - {name: F2, pose: [0, 4, 0]}
leader:
  robot: L
  inputs: [[0, 0.5, 0.0], [5, 0.5, 0.2], [15, 0.5, -0.2], [25, 0.5, 0.0]]
controller:
  type: lphi
  pairs:
    - {follower: F1, leader: L, distance: 1.0, angle: 0.5}
    - {follower: F2, leader: L, distance: 1.5, angle: -0.5}
  k_v: 1.0
  k_w: 1.0
physics:
  friction: 1.0
  overrides:
    F1: {wheel_radius_error: 0.02}
