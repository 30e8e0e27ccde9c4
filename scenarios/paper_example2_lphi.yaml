schema: 1
name: paper-example-2-lphi
notes: >-
  Paper Example 2, l-phi part (Figs. 16-20): F1 and F2 both follow the leader with
  (D_d, alpha_d) = (1, 0.15) and (1.5, 0.15). The start is singular: alpha = beta = pi/2 exactly
  (cos alpha = 0), which exercises the cos_eps guard. The leader's inputs of Fig. 10 are not given as
  numbers: the schedule below is a STAND-IN. This layout leaves F2 0.5 m behind F1 on one line, a
  4.5 cm gap for a 0.455 m long p3dx: too tight for a robot of this size (the footprints overlap in
  the kinematic run and the robots collide in physics); see
  paper_example2_lphi_apart.yaml. Gains are 1.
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
