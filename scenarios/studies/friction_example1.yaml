schema: 1
name: study-friction-example1
notes: >-
  Base of a friction sweep on paper Example 1 (consensus, 5 robots, V_ref = 1 m/s, theta_ref =
  pi/4). The sweep is the command: mjformation sweep scenarios/studies/friction_example1.yaml
  --param physics.friction=1.0,0.5,0.3,0.2,0.1,0.05,0.02 --seeds 1 --backend physics --out
  sweeps/friction-example1 . The leader accelerates to 1 m/s at the 1 m/s^2 limit: traction is
  about 0.8 mu g, so expect wheel spin and deviation from the kinematic run to appear below mu =
  0.1.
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
physics:
  friction: 1.0
