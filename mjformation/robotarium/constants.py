"""The Robotarium's figures as its simulator `rps` publishes them, per release.

Two releases of rps are in use and differ in a few constants and in how they count errors:
  PYPI     the `robotarium-python-simulator` wheel on PyPI (scripts end with
           `r.call_at_scripts_end()`; axle 0.105 m; collisions between centres ≤ 0.11 m;
           boundary errors counted per robot and iteration)
  CURRENT  the current upstream release, 2.0.0 on GitHub (scripts end with `r.debug()`;
           axle 0.11 m; collisions between centres 0.025 m ahead of the axle ≤ 0.135 m; boundary
           errors counted per iteration; the sensors below)
Both: 0.033 s per iteration, a 3.2 × 2 m arena centred on the origin, 0.2 m/s, wheel radius
0.016 m, at most 50 robots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TIME_STEP = 0.033  # s per iteration (one control tick)
ARENA = (-1.6, 1.6, -1.0, 1.0)  # x_min, x_max, y_min, y_max (m)
ROBOT_DIAMETER = 0.11  # m
WHEEL_RADIUS = 0.016  # m
MAX_LINEAR_VELOCITY = 0.2  # m/s
MAX_WHEEL_VELOCITY = MAX_LINEAR_VELOCITY / WHEEL_RADIUS  # 12.5 rad/s
MAX_ANGULAR_VELOCITY = 2.0 * MAX_LINEAR_VELOCITY / ROBOT_DIAMETER  # 3.64 rad/s
MAX_ROBOTS = 50
REPLAY_TYPE = "robotarium_replay"  # the controller of a Robotarium run's scenario.yaml (replay.py)


@dataclass(frozen=True)
class Release:
    """What differs between the two rps releases: constants and error-counting rules."""

    name: str
    base_length: float  # axle length used for the wheel speeds of the actuator check (m)
    collision_diameter: float  # two robots "collide" when their collision centres are this close (m)
    collision_offset: float  # collision centre ahead of the axle midpoint (m)
    boundary_per_robot: bool  # True: a boundary error per robot outside; False: one per iteration
    clips_commands: bool  # set_velocities stores |v| ≤ 0.2 m/s and |w| ≤ 3.64 rad/s, clipped
    thresholds_wheels: bool  # step() clips each wheel to 12.5 rad/s after the check, and holds that
    report: str  # the method that prints its report


PYPI = Release("pypi", 0.105, 0.11, 0.0, True, True, False, "call_at_scripts_end")
CURRENT = Release("2.x", 0.11, 0.135, 0.025, False, False, True, "debug")
RELEASES = {r.name: r for r in (PYPI, CURRENT)}

# --- sensors of the current release ----------------------------------------------------------
# 7 distance sensors per robot: position (x, y) in the robot frame relative to the robot centre
# (CENTER_OFFSET ahead of the axle midpoint) and heading; readings in metres, -1 = nothing in range.
DISTANCE_SENSORS = np.array([
    [-0.04, 0.0, 0.04, 0.05, 0.04, 0.0, -0.04],
    [0.04, 0.06, 0.05, 0.0, -0.05, -0.06, -0.04],
    [math.pi, math.pi / 2, math.pi / 4, 0.0, -math.pi / 4, -math.pi / 2, -math.pi],
])
CENTER_OFFSET = 0.01  # m, the robot centre ahead of the axle midpoint
DISTANCE_RANGE = 1.2  # m
DISTANCE_ERROR = 0.03  # Gaussian noise, std = 3 % of the true distance
DISTANCE_DROPOUT = 0.035  # probability that a reading in range is lost (-1)
DISTANCE_OUTLIER = 0.014  # probability that a reading is uniform in [0, range]
NO_READING = -1.0

ENCODER_COUNTS_PER_REVOLUTION = 28  # of the motor shaft
MOTOR_GEAR_RATIO = 100.37
COUNTS_PER_RADIAN = ENCODER_COUNTS_PER_REVOLUTION * MOTOR_GEAR_RATIO / (2.0 * math.pi)  # wheel
ENCODER_NOISE = 0.25  # counts, std per √count of each step's increment (at least one count)
IMU_POSITION = (0.0594 - 0.00319, 0.0344628 - 0.0475)  # (x, y) from the axle midpoint (m)
ACCELEROMETER_NOISE = np.array([0.012929, 0.012127, 0.052979])  # m/s², body x, y, z
GYRO_NOISE = np.array([0.001663, 0.001216, 0.002372])  # rad/s
MAGNETOMETER_NOISE = np.array([3.275843, 2.365798, 5.232685])  # µT
MAGNETIC_FIELD = (6.0712, 0.0, -39.8594)  # µT in the arena frame: the field rps's robots read
ORIENTATION_NOISE = 0.310830  # degrees
GRAVITY = 9.81  # m/s²; rps's accelerometer reads −g on z at rest
