schema: 1
name: study-ice-patch-turn
notes: >-
  Paper Example 2, l-phi apart, with an ice patch (mu = 0.05) where the leader turns: the patch
  covers the leader's path during t = 5-15 s, x in [2.38, 4.88] m, y in [0, 3.53] m (measured on a
  kinematic run), with a 0.1 m margin. Elsewhere mu = 1. The followers cross the patch too. The
  leader schedule is the STAND-IN of paper_example2_lphi.yaml (the paper gives Fig. 10 only as a
  plot).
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
  patches: [{center: [3.63, 1.77], size: [2.7, 3.75], friction: 0.05}]
