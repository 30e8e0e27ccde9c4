schema: 1
name: study-obstacle-field-consensus
notes: >-
  Five p3dx robots abreast, first-order consensus behind a leader at 0.5 m/s due east, through a
  field of posts and crates placed on their lanes (slightly off-centre, so that no robot meets an
  obstacle exactly head-on). The safety filter is on (`safety: {}`); compare without it:
  mjformation run scenarios/studies/obstacle_field_consensus.yaml --backend physics --set safety=null .
  Without the filter the robots drive into the obstacles (obstacle_contacts); with it they steer
  around them (min_clearance > 0) and the consensus pulls their headings back together.
seed: 0
duration: 30.0
control_dt: 0.01
robot: p3dx
robots:
  - {name: L, pose: [0, 0, 0]}
  - {name: F1, pose: [0, 1.0, 0]}
  - {name: F2, pose: [0, -1.0, 0]}
  - {name: F3, pose: [0, 2.0, 0]}
  - {name: F4, pose: [0, -2.0, 0]}
leader:
  robot: L
  reference: {speed: 0.5, heading: 0}
graph:
  edges: [[L, F1], [L, F2], [F1, F3], [F2, F4]]
controller:
  type: consensus
  k_heading: 1.0
  k_speed: 1.0
obstacles:
  - {shape: cylinder, center: [4.0, 0.15], radius: 0.25, name: post1}
  - {shape: cylinder, center: [6.0, 1.85], radius: 0.3, name: post2}
  - {shape: box, center: [7.0, -1.1], size: [0.6, 0.5], yaw: 0.4, name: crate1}
  - {shape: cylinder, center: [9.5, -2.1], radius: 0.25, name: post3}
  - {shape: box, center: [10.5, 0.9], size: [0.8, 0.4], yaw: -0.3, name: crate2}
safety: {}
