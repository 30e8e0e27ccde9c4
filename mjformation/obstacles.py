"""Static obstacles in the world: their scenario keys and their geometry (pure, vectorised).

An obstacle is a box (`center`, `size` = [length, width], `yaw`) or a vertical cylinder
(`center`, `radius`) standing on the floor. The same shapes serve every consumer:

- the safety filter (mjformation.safety): signed distance and outward normal from points;
- the kinematic backend's clearance and overlap: robot footprint rectangle against box or cylinder;
- the physics world (mjformation.world): static geoms the chassis boxes collide with;
- plots and videos, which draw them.

`ObstacleSet` holds a scenario's obstacles as arrays (one row per obstacle), so every geometric
question is a handful of array operations over (point, obstacle) or (robot, obstacle) pairs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numba
import numpy as np

from .schema import ScenarioError, join, option

BOX, CYLINDER = 0, 1
HEIGHT = 0.5  # m: how tall the obstacles stand in the physics world and in videos


# --- scenario keys --------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Obstacle:
    shape: Literal["box", "cylinder"] = option(doc="box (center, size, yaw) or cylinder (center, radius)")
    center: tuple[float, float] = option(doc="centre [x, y] (m)")
    size: tuple[float, float] | None = option(None, "box: side lengths [length, width] (m), length along `yaw`")
    yaw: float | None = option(None, "box: heading of its length side (rad); default 0")
    radius: float | None = option(None, "cylinder: radius (m)")
    name: str | None = option(None, "name in metrics and videos; default obstacle<index>")

    def check(self, path: str) -> None:
        if self.shape == "box":
            if self.size is None:
                raise ScenarioError(join(path, "size"), "is required for a box")
            if self.radius is not None:
                raise ScenarioError(join(path, "radius"), "is for cylinders (a box has `size`)")
            if min(self.size) <= 0:
                raise ScenarioError(join(path, "size"), f"side lengths must be positive, got {list(self.size)}")
        else:
            if self.radius is None:
                raise ScenarioError(join(path, "radius"), "is required for a cylinder")
            if self.size is not None:
                raise ScenarioError(join(path, "size"), "is for boxes (a cylinder has `radius`)")
            if self.yaw is not None:
                raise ScenarioError(join(path, "yaw"), "is for boxes (a cylinder has no heading)")
            if self.radius <= 0:
                raise ScenarioError(join(path, "radius"), f"must be positive, got {self.radius:g}")


def check_names(obstacles, path: str = "obstacles") -> list[str]:
    """The obstacles' names (given or obstacle<index>), refusing duplicates."""
    names, seen = [], {}
    for i, ob in enumerate(obstacles):
        name = ob.name if ob.name is not None else f"obstacle{i}"
        if not name or not all(c.isalnum() or c in "_-" for c in name):
            raise ScenarioError(join(path, f"{i}.name"), f"{name!r} is not a valid name ([A-Za-z0-9_-]+)")
        if name in seen:
            raise ScenarioError(join(path, f"{i}.name"), f"duplicate obstacle name {name!r}")
        seen[name] = i
        names.append(name)
    return names


# --- the obstacles as arrays ----------------------------------------------------------------------


@dataclass(frozen=True)
class ObstacleSet:
    """M obstacles as arrays: kind (BOX or CYLINDER), centre (M, 2), half sizes (M, 2) (boxes; a
    cylinder has (radius, radius)), yaw (M,), bound (M,) the radius of the circle around the centre
    that contains the shape."""

    names: tuple[str, ...]
    kind: np.ndarray
    center: np.ndarray
    half: np.ndarray
    yaw: np.ndarray

    @classmethod
    def of(cls, obstacles, names=None) -> "ObstacleSet":
        obstacles = tuple(obstacles)
        names = tuple(names) if names is not None else tuple(check_names(obstacles))
        kind = np.array([BOX if o.shape == "box" else CYLINDER for o in obstacles], dtype=np.int8)
        center = np.array([o.center for o in obstacles], dtype=float).reshape(-1, 2)
        half = np.array([np.divide(o.size, 2.0) if o.shape == "box" else (o.radius, o.radius) for o in obstacles],
                        dtype=float).reshape(-1, 2)
        yaw = np.array([o.yaw or 0.0 for o in obstacles], dtype=float)
        return cls(names, kind, center, half, yaw)

    def __len__(self) -> int:
        return len(self.kind)

    @cached_property
    def bound(self) -> np.ndarray:
        return np.where(self.kind == BOX, np.hypot(self.half[:, 0], self.half[:, 1]), self.half[:, 0])

    @cached_property
    def bound_max(self) -> float:
        return float(self.bound.max()) if len(self) else 0.0

    @cached_property
    def cos_yaw(self) -> np.ndarray:
        return np.cos(self.yaw)

    @cached_property
    def sin_yaw(self) -> np.ndarray:
        return np.sin(self.yaw)


def signed_distance(points: np.ndarray, obs: ObstacleSet, idx: np.ndarray | None = None):
    """Signed distance from points to obstacles (negative inside) and the outward unit normal.

    Args:
      points: (K, 2) points (the k-th point is measured against obstacle idx[k]).
      obs: the obstacles.
      idx: (K,) obstacle index per point; default: point k against obstacle k.

    Returns:
      (sd, normal): (K,) signed distances and (K, 2) unit vectors, the gradient of sd. Box: outside,
      the direction from the nearest point of the box; inside, the normal of the nearest side.
      Cylinder: radial (along +x at the centre itself).
    """
    points = np.ascontiguousarray(points, dtype=float).reshape(-1, 2)
    idx = np.arange(len(points)) if idx is None else np.ascontiguousarray(idx, dtype=np.intp)
    sd, normal = np.empty(len(points)), np.empty((len(points), 2))
    _signed_distances(points, idx, obs.kind, obs.center, obs.half, obs.cos_yaw, obs.sin_yaw, sd, normal)
    return sd, normal


@numba.njit(cache=True, nogil=True)
def _signed_distances(points, idx, kind, center, half, cyaw, syaw, sd, normal):
    for k in range(points.shape[0]):
        o = idx[k]
        sd[k], normal[k, 0], normal[k, 1] = point_obstacle(points[k, 0], points[k, 1], kind[o], center[o, 0],
                                                           center[o, 1], half[o, 0], half[o, 1], cyaw[o], syaw[o])


@numba.njit(cache=True, nogil=True)
def point_obstacle(px, py, kind, cx, cy, hx, hy, c, s):
    """Signed distance and outward normal (sd, n_x, n_y) of one point to one obstacle: a box of half
    sizes (hx, hy) turned by the yaw with cosine c and sine s, or (kind CYLINDER) a cylinder of radius hx."""
    rx, ry = px - cx, py - cy
    if kind == 1:  # cylinder of radius hx
        r = math.sqrt(rx * rx + ry * ry)
        if r > 0.0:
            return r - hx, rx / r, ry / r
        return -hx, 1.0, 0.0
    qx, qy = c * rx + s * ry, -s * rx + c * ry
    sx = -1.0 if qx < 0 else 1.0
    sy = -1.0 if qy < 0 else 1.0
    dx, dy = abs(qx) - hx, abs(qy) - hy
    ox, oy = max(dx, 0.0), max(dy, 0.0)
    out = math.sqrt(ox * ox + oy * oy)
    if out > 0.0:
        nx, ny, sd = sx * ox / out, sy * oy / out, out
    elif dx >= dy:
        nx, ny, sd = sx, 0.0, dx
    else:
        nx, ny, sd = 0.0, sy, dy
    return sd, c * nx - s * ny, s * nx + c * ny


def _rect_corners(pose: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(K, 4, 2) corners of rectangles centred at pose[:, :2], turned by pose[:, 2], half sizes half."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    signs = np.array([(1, 1), (1, -1), (-1, -1), (-1, 1)], dtype=float)
    lx = signs[None, :, 0] * half[:, None, 0]
    ly = signs[None, :, 1] * half[:, None, 1]
    return np.stack([pose[:, None, 0] + c[:, None] * lx - s[:, None] * ly,
                     pose[:, None, 1] + s[:, None] * lx + c[:, None] * ly], axis=-1)


def _point_rect_distance(p: np.ndarray, pose: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Distance (≥ 0, 0 inside) from points p (K, ..., 2) to rectangles (K,) given by centre pose and half sizes."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    extra = (slice(None),) + (None,) * (p.ndim - 2)
    rx, ry = p[..., 0] - pose[extra + (0,)], p[..., 1] - pose[extra + (1,)]
    qx, qy = c[extra] * rx + s[extra] * ry, -s[extra] * rx + c[extra] * ry
    return np.hypot(np.maximum(np.abs(qx) - half[extra + (0,)], 0.0), np.maximum(np.abs(qy) - half[extra + (1,)], 0.0))


def _rects_intersect(A: np.ndarray, B: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """Separating-axis test of rectangles with corners A, B (K, 4, 2) and headings pa, pb (K,)."""
    hit = np.ones(len(A), dtype=bool)
    for theta in (pa, pa + np.pi / 2, pb, pb + np.pi / 2):
        axis = np.stack([np.cos(theta), np.sin(theta)], axis=-1)[:, None, :]
        a, b = (A * axis).sum(-1), (B * axis).sum(-1)
        hit &= ~((a.max(1) < b.min(1)) | (b.max(1) < a.min(1)))
    return hit


def footprint_clearance(pose: np.ndarray, size: np.ndarray, obs: ObstacleSet, idx: np.ndarray) -> np.ndarray:
    """Gap between robot footprints and obstacles, 0 where they touch or overlap.

    Args:
      pose: (K, 3) robot poses (axle midpoint, heading); the footprint rectangle is centred there.
      size: (K, 2) footprint length (along the heading) and width.
      obs, idx: the obstacles and the obstacle index of each of the K pairs.

    Returns (K,) distances in metres: rectangle to cylinder, the distance from the cylinder's centre
    to the rectangle minus its radius; rectangle to box, zero if the separating-axis test finds
    them intersecting, else the smallest distance from a corner of one to the other.
    """
    pose = np.asarray(pose, dtype=float).reshape(-1, 3)
    half_r = np.asarray(size, dtype=float).reshape(-1, 2) / 2.0
    idx = np.asarray(idx, dtype=np.intp)
    out = np.empty(len(pose))
    cyl = obs.kind[idx] == CYLINDER
    if cyl.any():
        k = idx[cyl]
        d = _point_rect_distance(obs.center[k][:, None, :], pose[cyl], half_r[cyl])[:, 0]
        out[cyl] = np.maximum(d - obs.half[k, 0], 0.0)
    box = ~cyl
    if box.any():
        k = idx[box]
        ob_pose = np.column_stack([obs.center[k], obs.yaw[k]])
        A = _rect_corners(pose[box], half_r[box])
        B = _rect_corners(ob_pose, obs.half[k])
        d = np.minimum(_point_rect_distance(A, ob_pose, obs.half[k]).min(1),
                       _point_rect_distance(B, pose[box], half_r[box]).min(1))
        out[box] = np.where(_rects_intersect(A, B, pose[box, 2], ob_pose[:, 2]), 0.0, d)
    return out


def candidate_pairs(pose: np.ndarray, reach: np.ndarray, obs: ObstacleSet, tree=None):
    """(robot, obstacle) index pairs whose centres are within reach[i] + bound of each other.

    A k-d tree over the obstacle centres (pass `tree` to reuse one) answers it for all robots at
    once; pairs come back sorted by robot, then obstacle.
    """
    from scipy.spatial import cKDTree

    if len(obs) == 0 or len(pose) == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    tree = tree if tree is not None else cKDTree(obs.center)
    radius = float(np.max(reach) + obs.bound.max())
    robots = cKDTree(np.asarray(pose, dtype=float)[:, :2])
    m = robots.sparse_distance_matrix(tree, radius, output_type="ndarray")
    i, o = m["i"].astype(np.intp), m["j"].astype(np.intp)
    dist = np.hypot(*(pose[i, :2] - obs.center[o]).T) if len(i) else np.zeros(0)
    keep = dist <= np.asarray(reach)[i] + obs.bound[o] if len(i) else np.zeros(0, dtype=bool)
    i, o = i[keep], o[keep]
    order = np.lexsort((o, i))
    return i[order], o[order]


def clearance_series(pose: np.ndarray, size: np.ndarray, obs: ObstacleSet, chunk: int = 200_000):
    """Per tick the smallest footprint–obstacle gap and where it is.

    Args:
      pose: (T, N, 3) robot poses over a run; size: (N, 2) footprints.

    Returns:
      (gap, robot, obstacle, touching): gap (T,) smallest gap at each tick (inf without
      obstacles); robot and obstacle (T,) indices of that pair; touching (T, N) the lowest-index
      obstacle each robot's footprint touches or overlaps at each tick, −1 if none.
    """
    pose = np.asarray(pose, dtype=float)
    T, n = pose.shape[:2]
    gap = np.full(T, np.inf)
    who = np.zeros((T, 2), dtype=np.intp)
    touching = np.full((T, n), -1, dtype=np.int32)
    m = len(obs)
    if m == 0 or T == 0 or n == 0:
        return gap, who[:, 0], who[:, 1], touching
    per = max(1, chunk // (n * m))
    ii, oo = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    ii, oo = ii.ravel(), oo.ravel()
    for a in range(0, T, per):
        p = pose[a:a + per]
        t = len(p)
        d = footprint_clearance(p[:, ii].reshape(-1, 3), np.tile(size[ii], (t, 1)), obs, np.tile(oo, t)).reshape(t, n, m)
        flat = d.reshape(t, -1)
        best = np.argmin(flat, axis=1)
        gap[a:a + t] = flat[np.arange(t), best]
        who[a:a + t] = np.column_stack([ii[best], oo[best]])
        hit = d <= 0.0
        first = np.where(hit.any(axis=2), np.argmax(hit, axis=2), -1)
        touching[a:a + t] = first
    return gap, who[:, 0], who[:, 1], touching


def footprint_radius(length, width) -> np.ndarray:
    """Radius of the circle around the axle midpoint that contains the footprint rectangle."""
    return np.hypot(np.asarray(length, dtype=float), np.asarray(width, dtype=float)) / 2.0


def starts_inside(pose: np.ndarray, size: np.ndarray, obs: ObstacleSet):
    """The first (robot, obstacle) pair whose footprint touches or overlaps the obstacle, or None."""
    if len(obs) == 0 or len(pose) == 0:
        return None
    reach = footprint_radius(size[:, 0], size[:, 1])
    i, o = candidate_pairs(pose, reach, obs)
    if len(i) == 0:
        return None
    hit = np.flatnonzero(footprint_clearance(pose[i], size[i], obs, o) <= 0.0)
    return (int(i[hit[0]]), int(o[hit[0]])) if len(hit) else None


def check_obstacles(obstacles) -> None:
    """Scenario-level checks of `obstacles:` (each entry checked its own keys): unique names."""
    check_names(obstacles)


def obstacle_at_start(obstacles, pose: np.ndarray, size: np.ndarray, robot_names) -> None:
    """Refuse (physics) an obstacle that touches or overlaps a robot's footprint at its start pose:
    MuJoCo would push the two apart violently at the first step."""
    if not obstacles:
        return
    obs = ObstacleSet.of(obstacles)
    hit = starts_inside(pose, size, obs)
    if hit is not None:
        i, o = hit
        raise ScenarioError(f"obstacles.{o}", f"{obs.names[o]} ({describe(obstacles[o])}) overlaps the start "
                            f"footprint of {robot_names[i]}")


def describe(ob) -> str:
    """A short human description of one obstacle (for error messages)."""
    if ob.shape == "box":
        return f"box {ob.size[0]:g}×{ob.size[1]:g} m at ({ob.center[0]:g}, {ob.center[1]:g})"
    return f"cylinder r={ob.radius:g} m at ({ob.center[0]:g}, {ob.center[1]:g})"


__all__ = ["Obstacle", "ObstacleSet", "signed_distance", "footprint_clearance", "clearance_series",
           "candidate_pairs", "starts_inside", "footprint_radius", "check_names", "check_obstacles",
           "obstacle_at_start", "HEIGHT"]


# --- in the physics world, plots and metrics ------------------------------------------------------

GEOM_PREFIX = "obstacle_"  # MuJoCo geom name of obstacle `name`: obstacle_<name>
RGBA = (0.45, 0.45, 0.5, 1.0)
CHASSIS_BITS = 2  # contype/conaffinity of the chassis boxes (models/robot.xml): obstacles touch only them


def add_geoms(spec, obstacles) -> None:
    """Static geoms on the world body, HEIGHT tall, that collide with the chassis boxes only."""
    import mujoco

    for name, ob in zip(check_names(obstacles), obstacles):
        g = spec.worldbody.add_geom()
        g.name = GEOM_PREFIX + name
        (cx, cy) = (float(c) for c in ob.center)
        if ob.shape == "box":
            g.type = mujoco.mjtGeom.mjGEOM_BOX
            g.size = [ob.size[0] / 2.0, ob.size[1] / 2.0, HEIGHT / 2.0]
            yaw = float(ob.yaw or 0.0)
            g.quat = [math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)]
        else:
            g.type = mujoco.mjtGeom.mjGEOM_CYLINDER
            g.size = [ob.radius, HEIGHT / 2.0, 0.0]
        g.pos = [cx, cy, HEIGHT / 2.0]
        g.contype, g.conaffinity = CHASSIS_BITS, CHASSIS_BITS
        g.condim = 3
        g.rgba = list(RGBA)


def geom_obstacle_index(model, obstacles) -> np.ndarray:
    """(ngeom,) obstacle index of every geom of a compiled world, −1 for the others."""
    import mujoco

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


def draw(ax, obstacles, **style) -> None:
    """Draw a scenario's obstacles (its Obstacle objects) on matplotlib axes."""
    from matplotlib.patches import Circle, Rectangle
    from matplotlib.transforms import Affine2D

    kw = {"facecolor": "0.6", "edgecolor": "0.3", "alpha": 0.6, "zorder": 1} | style
    for i, ob in enumerate(obstacles or ()):
        (cx, cy) = (float(c) for c in ob.center)
        if ob.shape == "box":
            L, W = (float(c) for c in ob.size)
            patch = Rectangle((cx - L / 2, cy - W / 2), L, W, **kw)
            patch.set_transform(Affine2D().rotate_around(cx, cy, float(ob.yaw or 0.0)) + ax.transData)
        else:
            patch = Circle((cx, cy), float(ob.radius), **kw)
        patch.set_label("obstacles" if i == 0 else None)
        ax.add_patch(patch)


def obstacle_metrics(result) -> dict:
    """metrics.json's obstacle entries: `min_clearance` (smallest footprint–obstacle gap: distance,
    robot, obstacle, t) on both backends, and `obstacle_contacts` (ticks, first_t, pairs): MuJoCo's
    chassis–obstacle contacts on physics, footprint overlap (gap 0) on the kinematic backend."""
    sc, a = result.scenario, result.arrays
    if not sc.obstacles or len(a["t"]) == 0:
        return {}
    obs = ObstacleSet.of(sc.obstacles)
    size = np.array([(r.preset.length, r.preset.width) for r in sc.robots])
    t, names = a["t"], list(sc.names)
    pose = a["pose"]
    ok = np.isfinite(pose).all(axis=(1, 2))
    last = len(t) if ok.all() else int(np.argmin(ok))
    gap, robot, obstacle, touching = clearance_series(pose[:last], size, obs)
    out: dict = {"min_clearance": None}
    if last:
        k = int(np.argmin(gap))
        out["min_clearance"] = {"distance": float(gap[k]), "robot": names[robot[k]], "obstacle": obs.names[obstacle[k]],
                                "t": float(t[k])}
    if "obstacle_contact_with" in a:
        touching, ticks = a["obstacle_contact_with"], np.flatnonzero(a["obstacle_contacts"] > 0)
    else:
        ticks = np.flatnonzero((touching >= 0).any(axis=1))
    ks, i = np.nonzero(touching >= 0)
    pairs = sorted({(int(r), int(touching[k, r])) for k, r in zip(ks.tolist(), i.tolist())})
    out["obstacle_contacts"] = {"ticks": int(len(ticks)), "first_t": float(t[ticks[0]]) if len(ticks) else None,
                                "pairs": [[names[r], obs.names[o]] for r, o in pairs]}
    return out
