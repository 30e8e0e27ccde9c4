schema: 1
name: paper-example-1
notes: >-
  Paper Example 1 (Figs. 6-9): first-order consensus of five robots over the tree of Fig. 6
  (L0 -> F1, L0 -> F2, F2 -> F3, F2 -> F4). The leader tracks V_ref = 1 m/s, theta_ref = pi/4;
  all headings reach pi/4 (Fig. 7) and all speeds 1 m/s (Fig. 8). Gains not given in the paper are 1.
seed: 0
duration: 20.0
control_dt: 0.01
robot: p3dx
robots:
  - {name: L0, pose: [0, 2, pi/3]}
  - {name: F1, pose: [2, 2, 0]}
  - {name: F2, pose: [0, 0, pi]}
  - {name: F3, pose: [1, 0, pi/2]}
  - {name: F4, pose: [0, -1, pi/2]}
leader:
  robot: L0
  reference: {speed: 1.0, heading: pi/4}
graph:
  edges: [[L0, F1], [L0, F2], [F2, F3], [F2, F4]]
controller:
  type: consensus
  k_heading: 1.0
  k_speed: 1.0
