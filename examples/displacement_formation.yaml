schema: 1
name: displacement-formation
notes: >-
  Not in the paper: displacement-based formation consensus (Ren & Sorensen 2008, the paper's
  ref. [23]) on the robots, graph and leader reference of Example 1 (paper_example1_consensus.yaml).
  Each follower tracks its neighbour's look-ahead point plus the difference of their offsets: a
  V-shaped wedge behind the leader, held while the fleet moves, where first-order consensus only
  aligns headings and speeds. The controller is the user plugin examples/displacement_consensus.py.
seed: 0
duration: 20.0
control_dt: 0.01
robot: p3dx
plugins: [displacement_consensus.py]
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
  type: displacement
  k: 1.0
  lookahead: 0.3
  offsets:                 # world frame, metres: a wedge opening behind the leader heading pi/4
    L0: [0.0, 0.0]
    F1: [0.0, -1.5]
    F2: [-1.5, 0.0]
    F3: [-1.5, -1.5]
    F4: [-3.0, 0.0]
