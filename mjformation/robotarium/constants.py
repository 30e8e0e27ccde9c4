"""The Robotarium's figures as its simulator `rps` publishes them: one declaration, used by the
gritsbot preset (mjformation.robot), the wheel limits, the sensors and the `Robotarium` class.

The GRITSbot constants are those of the current upstream release, rps 2.1
(robotarium/robotarium_python_simulator, `ARobotarium`'s class attributes), under its names.
The PyPI wheel `robotarium-python-simulator` (the 2.0-era API: `r.call_at_scripts_end()`,
`r.time_step`) publishes a 0.105 m axle and other error rules; `Release` keeps what differs
between the two for counting errors as each release would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# --- the GRITSbot and the arena (rps 2.1) ---------------------------------------------------------
TIME_STEP = 0.033  # s per iteration (one control tick)
MAX_LINEAR_VELOCITY = 0.2  # m/s
ROBOT_DIAMETER = 0.11  # m, the square body's side
WHEEL_RADIUS = 0.016  # m
BASE_LENGTH = 0.11  # m, the axle: wheel speeds, wheel clipping, encoders
COLLISION_DIAMETER = 0.135  # m between collision centres
COLLISION_OFFSET = 0.025  # m, collision centre ahead of the axle midpoint
ARENA = (-1.6, 1.6, -1.0, 1.0)  # BOUNDARIES: x_min, x_max, y_min, y_max (m)
MAX_WHEEL_VELOCITY = MAX_LINEAR_VELOCITY / WHEEL_RADIUS  # 12.5 rad/s
MAX_ANGULAR_VELOCITY = 2.0 * (WHEEL_RADIUS / ROBOT_DIAMETER) * MAX_WHEEL_VELOCITY  # 3.64 rad/s, rps's formula
MAX_ROBOTS = 50
REPLAY_TYPE = "robotarium_replay"  # the controller of a Robotarium run's scenario.yaml (replay.py)
PYPI_BASE_LENGTH = 0.105  # m, the axle the PyPI wheel publishes (its actuator-error rule only)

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


PYPI = Release("pypi", PYPI_BASE_LENGTH, ROBOT_DIAMETER, 0.0, True, True, False, "call_at_scripts_end")
CURRENT = Release("2.x", BASE_LENGTH, COLLISION_DIAMETER, COLLISION_OFFSET, False, False, True, "debug")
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
COUNTS_PER_RADIAN = ENCODER_COUNTS_PER_REVOLUTION * MOTOR_GEAR_RATIO / (2.0 * math.pi)  # of the wheel
ENCODER_NOISE_STD = 0.25  # counts, std per √count of each step's increment (at least one count)
IMU_ORIENTATION = np.array([0.0594 - 0.00319, 0.0344628 - 0.0475, 0.0])  # x, y from the axle midpoint (m), heading (rad)
ACCELEROMETER_NOISE_STDS = np.array([0.012929, 0.012127, 0.052979])  # m/s², body x, y, z
GYRO_NOISE_STDS = np.array([0.001663, 0.001216, 0.002372])  # rad/s
MAGNETOMETER_NOISE_STDS = np.array([3.275843, 2.365798, 5.232685])  # µT
MAGNETOMETER_XY_AVG = 6.0712  # µT, the horizontal field rps's robots read (along the arena's x)
MAGNETOMETER_Z_AVG = -39.8594  # µT
ORIENTATION_NOISE_STD = 0.310830  # degrees
IMU_POSITION = (float(IMU_ORIENTATION[0]), float(IMU_ORIENTATION[1]))  # (x, y) from the axle midpoint (m)
MAGNETIC_FIELD = (MAGNETOMETER_XY_AVG, 0.0, MAGNETOMETER_Z_AVG)  # µT in the arena frame
GRAVITY = 9.81  # m/s²; rps's accelerometer reads −g on z at rest
