schema: 1
name: paper-example-2-lphi-safe
notes: >-
  Paper Example 2, l-phi part, in the paper's own layout (see paper_example2_lphi.yaml) with the
  collision-avoidance safety filter on (`safety: {}`, every default): each robot keeps a disc of
  radius 0.2975 + 0.05 m (its footprint's circumscribed radius plus the projection distance)
  around its projected point clear of the others. The paper's shape puts F2 0.5 m behind F1, less
  than the 0.695 m the two discs need: the filter holds them apart, so a steady formation error
  remains, in exchange for no contact. The leader's inputs are the same STAND-IN schedule.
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
    - {follower: F1, leader: L, distance: 1.0, angle: 0.15}
    - {follower: F2, leader: L, distance: 1.5, angle: 0.15}
  k_v: 1.0
  k_w: 1.0
safety: {}
