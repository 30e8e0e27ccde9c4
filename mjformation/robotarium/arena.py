"""The Robotarium's arena and the robots' sensors in the MuJoCo world of a run.

`decorate(spec, names, walls, obstacles, distance_sensors)` adds to a world that
`mjformation.world.build_world` composed, before it is compiled, and changes no robot:
  - walls (arena "walls"): four boxes whose inner faces are the 3.2 × 2 m boundary; they touch
    the chassis boxes (contact bits 2/2, like robot–robot contact), not the wheels;
  - obstacles: rps's line segments (M, 2, 2), which rps gives to the distance sensors only, as
    thin boxes that collide with nothing and that only the rangefinders see;
  - per robot a site "<name>/imu" on the chassis at rps's IMU position with a gyro, an
    accelerometer, a magnetometer (the world's field set to the one rps's robots read) and a
    framequat sensor; with distance sensors, 7 sites "<name>/range<j>" at rps's sensor
    positions (0.03 m above the floor), each with a MuJoCo rangefinder along its z axis.
`Arena` is what decorate adds, as the plain data that names a decorated world in the compiled-world
cache. `Readout` holds the sensordata addresses of a compiled world and reads them for all robots.
MuJoCo evaluates sensors at the start of each mj_step, so after a control tick's
mj_step(m, d, nstep) they describe the state one physics step (1.65 ms) before the tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from ..geoms import CHASSIS_BITS, add_box
from .constants import ARENA, CENTER_OFFSET, DISTANCE_SENSORS, GRAVITY, IMU_POSITION, MAGNETIC_FIELD

WALL_THICKNESS = 0.05  # m
WALL_HEIGHT = 0.12  # m, above the GRITSbot's 0.07 m body
OBSTACLE_THICKNESS = 0.002  # m: a ray reads the segment 1 mm short
OBSTACLE_HEIGHT = 0.1
SENSOR_HEIGHT = 0.03  # m above the floor: inside every robot's chassis box (0.008–0.07 m)
IMU_HEIGHT = 0.03
WALL_RGBA = (0.35, 0.35, 0.38, 1.0)
OBSTACLE_RGBA = (0.5, 0.5, 0.5, 1.0)


def boundary_segments(arena=ARENA) -> np.ndarray:
    """The four sides of the arena as segments (4, 2, 2)."""
    x0, x1, y0, y1 = arena
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)
    return np.stack([corners, np.roll(corners, -1, axis=0)], axis=1)


def _check_segment(name: str, a: np.ndarray, b: np.ndarray) -> float:
    """The length of segment a→b; a ValueError naming it if its end points coincide."""
    length = float(np.hypot(*(b - a)))
    if length <= 0:
        raise ValueError(f"{name}: a segment needs two distinct end points, got {a.tolist()} twice")
    return length


def _segment_box(spec: mujoco.MjSpec, name: str, a, b, thickness: float, height: float,
                 outward: float, rgba, collides: bool) -> None:
    """A box along segment a→b of the given thickness, shifted `outward` (m) to the segment's right."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = b - a
    length = _check_segment(name, a, b)
    angle = math.atan2(d[1], d[0])
    normal = np.array([d[1], -d[0]]) / length  # to the right of a→b
    centre = (a + b) / 2.0 + outward * normal
    g = add_box(spec, name, (centre[0], centre[1], height / 2.0),
                (length / 2.0 + (thickness if collides else 0.0), thickness / 2.0, height / 2.0), angle, rgba,
                CHASSIS_BITS if collides else 0)
    g.friction = [0.3, 0.005, 0.0001]


def _site(spec: mujoco.MjSpec, body: str, name: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
    parent = spec.body(body)
    if parent is None:
        raise ValueError(f"the world has no body {body!r}: is it composed by build_world?")
    s = parent.add_site()
    s.name = name
    s.pos = list(pos)
    s.quat = list(quat)
    s.size = [0.003, 0.0, 0.0]
    s.group = 4  # hidden in videos and the viewer's default groups


def _sensor(spec: mujoco.MjSpec, kind, name: str, site: str) -> None:
    s = spec.add_sensor()
    s.name = name
    s.type = kind
    s.objtype = mujoco.mjtObj.mjOBJ_SITE
    s.objname = site
    if kind == mujoco.mjtSensor.mjSENS_RANGEFINDER:  # what it outputs: the distance only
        s.intprm[0] = 1 << int(mujoco.mjtRayDataField.mjRAYDATA_DIST)


def _ray_quat(heading: float) -> list[float]:
    """Site orientation whose z axis points along `heading` in the chassis plane."""
    tilt = np.array([math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])  # z → x
    yaw = np.array([math.cos(heading / 2.0), 0.0, 0.0, math.sin(heading / 2.0)])
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, yaw, tilt)
    return q.tolist()


def decorate(spec: mujoco.MjSpec, names, wheel_radius, *, walls: bool, obstacles=None,
             distance_sensors: bool) -> None:
    """Add the arena walls, obstacles and the robots' sensors to a composed world (module doc).

    wheel_radius (N,): each robot's chassis frame sits this high above the floor."""
    spec.option.magnetic = list(MAGNETIC_FIELD)
    if walls:
        for k, (a, b) in enumerate(boundary_segments()):
            # corners walk counter-clockwise: a segment's right is outside the arena
            _segment_box(spec, f"arena_wall{k}", a, b, WALL_THICKNESS, WALL_HEIGHT,
                         WALL_THICKNESS / 2.0, WALL_RGBA, collides=True)
    for k, (a, b) in enumerate(np.asarray(obstacles if obstacles is not None else np.zeros((0, 2, 2)),
                                          dtype=float).reshape(-1, 2, 2)):
        _segment_box(spec, f"obstacle{k}", a, b, OBSTACLE_THICKNESS, OBSTACLE_HEIGHT, 0.0,
                     OBSTACLE_RGBA, collides=False)
    S = mujoco.mjtSensor
    for name, r in zip(names, wheel_radius):
        body = f"{name}/chassis"
        imu = f"{name}/imu"
        _site(spec, body, imu, (IMU_POSITION[0], IMU_POSITION[1], IMU_HEIGHT - r))
        for kind, label in ((S.mjSENS_GYRO, "gyro"), (S.mjSENS_ACCELEROMETER, "accelerometer"),
                            (S.mjSENS_MAGNETOMETER, "magnetometer"), (S.mjSENS_FRAMEQUAT, "orientation")):
            _sensor(spec, kind, f"{name}/{label}", imu)
        if distance_sensors:
            for j, (sx, sy, heading) in enumerate(DISTANCE_SENSORS.T):
                site = f"{name}/range{j}"
                _site(spec, body, site, (sx + CENTER_OFFSET, sy, SENSOR_HEIGHT - r), _ray_quat(heading))
                _sensor(spec, S.mjSENS_RANGEFINDER, site, site)


@dataclass(frozen=True)
class Arena:
    """What `decorate` adds to a scenario's composed world, as plain data: with the scenario, it
    names the compiled decorated world, so that a series of trials in one arena compiles it once
    (`mjformation.worldcache.compiled_world(scenario, arena)`). The robots' sites and sensors follow
    from the scenario's robots (their names and nominal wheel radii, part of its structure)."""

    walls: bool
    obstacles: tuple = ()  # rps's segments ((x0, y0), (x1, y1)), sensed only
    distance_sensors: bool = False
    SOURCES = ("robotarium/arena.py", "robotarium/constants.py")  # the code the decorated world is made by

    @classmethod
    def of(cls, walls: bool, obstacles, distance_sensors: bool) -> "Arena":
        segments = np.asarray(obstacles if obstacles is not None else np.zeros((0, 2, 2)), dtype=float).reshape(-1, 2, 2)
        for k, (a, b) in enumerate(segments):
            _check_segment(f"obstacle{k}", a, b)
        return cls(bool(walls), tuple(tuple(map(tuple, s.tolist())) for s in segments), bool(distance_sensors))

    def key(self) -> dict:
        return {"walls": self.walls, "obstacles": [[list(a), list(b)] for a, b in self.obstacles],
                "distance_sensors": self.distance_sensors}

    def apply(self, spec: mujoco.MjSpec, scenario) -> None:
        """Decorate `spec`, the composed world of `scenario`."""
        decorate(spec, [r.name for r in scenario.robots], [r.preset.wheel_radius for r in scenario.robots],
                 walls=self.walls, obstacles=np.array(self.obstacles, dtype=float).reshape(-1, 2, 2),
                 distance_sensors=self.distance_sensors)


class Readout:
    """The sensordata addresses of every robot's sensors in a compiled, decorated world."""

    def __init__(self, model: mujoco.MjModel, names, distance_sensors: bool):
        def adr(name: str, dim: int) -> np.ndarray:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
            if i < 0:
                raise ValueError(f"the world has no sensor {name!r}: is it decorated by arena.decorate?")
            return model.sensor_adr[i] + np.arange(dim)

        self.gyro = np.array([adr(f"{n}/gyro", 3) for n in names])  # (N, 3)
        self.acc = np.array([adr(f"{n}/accelerometer", 3) for n in names])
        self.mag = np.array([adr(f"{n}/magnetometer", 3) for n in names])
        self.quat = np.array([adr(f"{n}/orientation", 4) for n in names])
        self.range = (np.array([[adr(f"{n}/range{j}", 1)[0] for j in range(DISTANCE_SENSORS.shape[1])]
                                for n in names]) if distance_sensors else None)

    def imu(self, data: mujoco.MjData):
        """(gyro, accelerometer in rps's sign, magnetometer, heading) of all robots: (3, N) ×3, (N,)."""
        s = data.sensordata
        acc = s[self.acc].T.copy()
        acc[2] -= 2.0 * GRAVITY  # MuJoCo reads +g upward at rest; rps reads −g
        qw, qx, qy, qz = s[self.quat].T
        heading = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        return s[self.gyro].T.copy(), acc, s[self.mag].T.copy(), heading

    def distances(self, data: mujoco.MjData) -> np.ndarray:
        """True rangefinder distances (7, N), +inf where a ray hit nothing (MuJoCo's −1)."""
        d = data.sensordata[self.range].T.copy()
        d[d < 0] = np.inf
        return d
