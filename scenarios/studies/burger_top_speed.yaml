schema: 1
name: study-burger-top-speed
notes: >-
  Paper Example 1 (consensus, 5 robots) with the TurtleBot-like preset (robot: burger, 0.138 x
  0.178 m footprint, top speed 0.22 m/s) at its own top speed: V_ref = 0.22 m/s, theta_ref = pi/4,
  and the paper's initial geometry scaled by 0.5. (At scale 0.3, F2 and F3 end 0.158 m apart
  centre to centre, less than the 0.178 m body length, and collide in physics.) The leader runs at
  the speed limit, so followers that fall behind cannot catch up.
seed: 0
duration: 20.0
control_dt: 0.01
robot: burger
robots:
  - {name: L0, pose: [0, 1.0, pi/3]}
  - {name: F1, pose: [1.0, 1.0, 0]}
  - {name: F2, pose: [0, 0, pi]}
  - {name: F3, pose: [0.5, 0, pi/2]}
  - {name: F4, pose: [0, -0.5, pi/2]}
leader:
  robot: L0
  reference: {speed: 0.22, heading: pi/4}
graph:
  edges: [[L0, F1], [L0, F2], [F2, F3], [F2, F4]]
controller:
  type: consensus
  k_heading: 1.0
  k_speed: 1.0
physics:
  friction: 1.0
