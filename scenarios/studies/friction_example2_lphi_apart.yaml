schema: 1
name: study-friction-example2-lphi-apart
notes: >-
  Base of a friction sweep on paper Example 2, l-phi, followers apart (alpha_d = +0.5 / -0.5, no
  contacts). The sweep is the command: mjformation sweep
  scenarios/studies/friction_example2_lphi_apart.yaml --param
  physics.friction=1.0,0.3,0.1,0.05,0.02 --backend physics --out sweeps/friction-example2 .
  Columns deviation.* give the deviation from the kinematic run, slip_* the slip. The leader
  schedule is the STAND-IN of paper_example2_lphi.yaml (the paper gives Fig. 10 only as a plot).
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
