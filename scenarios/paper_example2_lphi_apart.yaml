schema: 1
name: paper-example-2-lphi-apart
notes: >-
  Variant of paper Example 2, l-phi part (Figs. 16-20), with the followers on opposite sides of the
  leader: alpha_d = +0.5 for F1 (D_d = 1) and -0.5 for F2 (D_d = 1.5), so that the p3dx footprints
  never touch (the paper's alpha_d = 0.15 for both leaves a 4.5 cm gap). Same
  singular start and STAND-IN leader schedule as paper_example2_lphi.yaml. Gains are 1.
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
