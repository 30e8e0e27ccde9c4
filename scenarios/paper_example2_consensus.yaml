schema: 1
name: paper-example-2-consensus
notes: >-
  Paper Example 2, consensus part (Figs. 10-15): leader and two followers on the chain
  leader -> F1 -> F2 of Fig. 11 (the paper prints this adjacency matrix sender-per-row; here it is
  given as edges). The leader's inputs of Fig. 10 are not given as numbers: the schedule below is a
  STAND-IN (v = 0.5 m/s; w = 0, 0.2, -0.2, 0 rad/s from t = 0, 5, 15, 25 s). Gains are 1.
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
graph:
  edges: [[L, F1], [F1, F2]]
controller:
  type: consensus
  k_heading: 1.0
  k_speed: 1.0
