"""Static geoms of a MuJoCo world: the yawed box every static shape is built from, the contact
bits the chassis boxes collide on, and the scenario obstacles as geoms (with the decoding of their
contacts). world.py (the scenario's world) and robotarium/arena.py (walls, sensor targets) use it.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .obstacles import HEIGHT, check_names

CHASSIS_BITS = 2  # contype/conaffinity of the chassis boxes (models/robot.xml): walls and obstacles touch only them
GEOM_PREFIX = "obstacle_"  # MuJoCo geom name of obstacle `name`: obstacle_<name>
RGBA = (0.45, 0.45, 0.5, 1.0)


def add_box(spec: mujoco.MjSpec, name: str, center, half, yaw: float, rgba, bits: int):
    """A box geom on the world body: centre (x, y, z), half sizes (3,), turned by `yaw` about z,
    colliding on contact bits `bits` (0: with nothing). Returns the geom for further settings."""
    g = spec.worldbody.add_geom()
    g.name = name
    g.type = mujoco.mjtGeom.mjGEOM_BOX
    g.size = list(half)
    g.pos = list(center)
    g.quat = [math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)]
    g.rgba = list(rgba)
    g.contype = g.conaffinity = bits
    return g


def add_obstacles(spec: mujoco.MjSpec, obstacles) -> None:
    """The scenario's obstacles as static geoms, HEIGHT tall, that collide with the chassis boxes only."""
    for name, ob in zip(check_names(obstacles), obstacles):
        (cx, cy) = (float(c) for c in ob.center)
        if ob.shape == "box":
            g = add_box(spec, GEOM_PREFIX + name, (cx, cy, HEIGHT / 2.0),
                        (ob.size[0] / 2.0, ob.size[1] / 2.0, HEIGHT / 2.0), float(ob.yaw or 0.0), RGBA, CHASSIS_BITS)
        else:
            g = spec.worldbody.add_geom()
            g.name = GEOM_PREFIX + name
            g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [ob.radius, HEIGHT / 2.0, 0.0]
            g.pos = [cx, cy, HEIGHT / 2.0]
            g.contype, g.conaffinity = CHASSIS_BITS, CHASSIS_BITS
            g.rgba = list(RGBA)
        g.condim = 3


def geom_obstacle_index(model, obstacles) -> np.ndarray:
    """(ngeom,) obstacle index of every geom of a compiled world, −1 for the others."""
    out = np.full(model.ngeom, -1, dtype=np.intp)
    for k, name in enumerate(check_names(obstacles)):
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, GEOM_PREFIX + name)
        if gid < 0:
            raise ValueError(f"world model lacks the geom of obstacle {name!r}: is it built by build_world?")
        out[gid] = k
    return out


def robot_obstacle_contacts(geoms: np.ndarray, geom_robot: np.ndarray, geom_obstacle: np.ndarray, row: np.ndarray) -> int:
    """Robot–obstacle pairs among MuJoCo's contacts (geom id pairs (ncon, 2)): writes each robot's
    lowest-index touching obstacle into `row` (N,) (left −1 where none) and returns the pair count."""
    if len(geoms) == 0:
        return 0
    rob, obs = geom_robot[geoms], geom_obstacle[geoms]
    a = (rob[:, 0] >= 0) & (obs[:, 1] >= 0)
    b = (rob[:, 1] >= 0) & (obs[:, 0] >= 0)
    if not (a.any() or b.any()):
        return 0
    pairs = np.unique(np.concatenate([np.column_stack([rob[a, 0], obs[a, 1]]), np.column_stack([rob[b, 1], obs[b, 0]])]), axis=0)
    first = np.unique(pairs[:, 0], return_index=True)[1]  # sorted by robot, then obstacle
    row[pairs[first, 0]] = pairs[first, 1]
    return len(pairs)
