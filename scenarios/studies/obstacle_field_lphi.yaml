schema: 1
name: study-obstacle-field-lphi
notes: >-
  The l-phi formation of paper Example 2 in its apart layout (F1 at (1 m, +0.5 rad), F2 at
  (1.5 m, -0.5 rad) behind the leader) driving due east at 0.5 m/s through a field of posts and
  crates on the robots' paths (slightly off-centre). The safety filter is on (`safety: {}`);
  compare without it: mjformation run scenarios/studies/obstacle_field_lphi.yaml --backend physics
  --set safety=null . Without the filter the followers drive into the obstacles; with it they
  steer around them and re-form behind them.
seed: 0
duration: 30.0
control_dt: 0.01
robot: p3dx
robots:
  - {name: L, pose: [0, 0, 0]}
  - {name: F1, pose: [-0.88, -0.48, 0]}
  - {name: F2, pose: [-1.32, 0.72, 0]}
leader:
  robot: L
  inputs: [[0, 0.5, 0.0]]
controller:
  type: lphi
  pairs:
    - {follower: F1, leader: L, distance: 1.0, angle: 0.5}
    - {follower: F2, leader: L, distance: 1.5, angle: -0.5}
  k_v: 1.0
  k_w: 1.0
obstacles:
  - {shape: cylinder, center: [4.0, -0.35], radius: 0.25, name: post1}
  - {shape: box, center: [7.0, 0.85], size: [0.6, 0.5], yaw: 0.4, name: crate1}
  - {shape: cylinder, center: [9.0, 0.1], radius: 0.3, name: post2}
  - {shape: box, center: [11.5, -0.6], size: [0.8, 0.4], yaw: -0.3, name: crate2}
safety: {}
