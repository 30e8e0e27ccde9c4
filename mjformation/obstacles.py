"""Static obstacles in the world: their scenario keys and their geometry (pure, vectorised).

An obstacle is a box (`center`, `size` = [length, width], `yaw`) or a vertical cylinder
(`center`, `radius`) standing on the floor. The same shapes serve every consumer:

- the safety filter (mjformation.safety): signed distance and outward normal from points;
- the kinematic backend's clearance and overlap: robot footprint rectangle against box or cylinder;
- the physics world: static geoms the chassis boxes collide with (built in mjformation.geoms);
- plots, which draw them (`plots.draw_obstacles`), and metrics.json (`metrics.obstacle_metrics`).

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

from . import cells
from .geometry import circumscribed_radius, point_rect_distance, rect_corners, rectangles_intersect
from .schema import WORLD_EXTENT, ScenarioError, check_range, join, option

BOX, CYLINDER = 0, 1
HEIGHT = 0.5  # m: how tall the obstacles stand in the physics world and in videos
MIN_SIZE, MAX_SIZE = 1e-3, 1e4  # m: the range of a box side or a cylinder diameter (MuJoCo refuses tiny geoms)
MAX_YAW = 1e3  # rad: a box's heading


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
        for k, c in enumerate(self.center):
            check_range(join(path, f"center.{k}"), c, -WORLD_EXTENT, WORLD_EXTENT, "m")
        if self.shape == "box":
            if self.size is None:
                raise ScenarioError(join(path, "size"), "is required for a box")
            if self.radius is not None:
                raise ScenarioError(join(path, "radius"), "is for cylinders (a box has `size`)")
            for k, side in enumerate(self.size):
                check_range(join(path, f"size.{k}"), side, MIN_SIZE, MAX_SIZE, "m")
            if self.yaw is not None:
                check_range(join(path, "yaw"), self.yaw, -MAX_YAW, MAX_YAW, "rad")
        else:
            if self.radius is None:
                raise ScenarioError(join(path, "radius"), "is required for a cylinder")
            if self.size is not None:
                raise ScenarioError(join(path, "size"), "is for boxes (a cylinder has `radius`)")
            if self.yaw is not None:
                raise ScenarioError(join(path, "yaw"), "is for boxes (a cylinder has no heading)")
            check_range(join(path, "radius"), self.radius, MIN_SIZE / 2, MAX_SIZE / 2, "m")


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
        d = point_rect_distance(obs.center[k][:, None, :], pose[cyl], half_r[cyl])[:, 0]
        out[cyl] = np.maximum(d - obs.half[k, 0], 0.0)
    box = ~cyl
    if box.any():
        k = idx[box]
        ob_pose = np.column_stack([obs.center[k], obs.yaw[k]])
        A = rect_corners(pose[box], half_r[box])
        B = rect_corners(ob_pose, obs.half[k])
        d = np.minimum(point_rect_distance(A, ob_pose, obs.half[k]).min(1),
                       point_rect_distance(B, pose[box], half_r[box]).min(1))
        out[box] = np.where(rectangles_intersect(A, B, pose[box, 2], ob_pose[:, 2]), 0.0, d)
    return out


def _split(obs: ObstacleSet, cutoff: float):
    """Obstacle indices whose bound is at most `cutoff` (small) and the others (large)."""
    small = obs.bound <= cutoff
    return np.flatnonzero(small), np.flatnonzero(~small)


def candidate_pairs(pose: np.ndarray, reach: np.ndarray, obs: ObstacleSet, cells_=None):
    """(robot, obstacle) index pairs whose centres are within reach[i] + bound of each other,
    sorted by robot, then obstacle.

    The obstacles of bound up to max(reach) are found through a cell list of their centres (pass
    `cells_` = `_cells(obs, reach)` to reuse one), the larger ones are paired with every robot."""
    pose = np.asarray(pose, dtype=float).reshape(-1, 3)
    reach = np.broadcast_to(np.asarray(reach, dtype=float), (len(pose),))
    if len(obs) == 0 or len(pose) == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    small, large, grid, radius = cells_ if cells_ is not None else _cells(obs, reach)
    i, q = cells.near(obs.center[small], pose[:, :2], radius, grid)
    o = small[q]
    if len(large):
        i = np.concatenate([i, np.repeat(np.arange(len(pose)), len(large))])
        o = np.concatenate([o, np.tile(large, len(pose))])
    d = np.hypot(*(pose[i, :2] - obs.center[o]).T) if len(i) else np.zeros(0)
    keep = d <= reach[i] + obs.bound[o]
    i, o = i[keep], o[keep]
    order = np.lexsort((o, i))
    return i[order], o[order]


def _cells(obs: ObstacleSet, reach) -> tuple:
    """The cell list `candidate_pairs` uses: (small, large, cells of the small ones' centres, radius)."""
    r = float(np.max(reach)) if np.size(reach) else 0.0
    small, large = _split(obs, max(r, 1e-9))
    radius = r + (float(obs.bound[small].max()) if len(small) else 0.0)
    return small, large, cells.cells_of(obs.center[small], radius if radius > 0 else 1.0), radius


def clearance_series(pose: np.ndarray, size: np.ndarray, obs: ObstacleSet, slack: float = 0.0):
    """Per tick the smallest footprint–obstacle gap and where it is, and every touching pair.

    Args:
      pose: (T, N, 3) robot poses over a run; size: (N, 2) footprints.

    Returns:
      (gap, robot, obstacle, touching, pairs): gap (T,) smallest gap at each tick (inf without
      obstacles); robot and obstacle (T,) indices of that pair; touching (T, N) the lowest-index
      obstacle each robot's footprint touches or overlaps at each tick, −1 if none; pairs (K, 3)
      every (tick, robot, obstacle) that touches or overlaps (or, with `slack`, comes within it).

    Pruned by space, never every pair: the touching pairs are among those whose centres are within
    the footprint's and the obstacle's circumscribed radii (a cell list); the smallest gap of a
    robot is found among its nearest obstacle centres (a k-d tree, asking for more until the next
    centre cannot be closer: its gap is at least its centre distance minus both radii).
    """
    from scipy.spatial import cKDTree

    pose = np.asarray(pose, dtype=float)
    T, n = pose.shape[:2]
    gap = np.full(T, np.inf)
    who = np.zeros((T, 2), dtype=np.intp)
    touching = np.full((T, n), -1, dtype=np.int32)
    m = len(obs)
    if m == 0 or T == 0 or n == 0:
        return gap, who[:, 0], who[:, 1], touching, np.zeros((0, 3), dtype=np.intp)
    size = np.asarray(size, dtype=float).reshape(n, 2)
    radius = circumscribed_radius(size[:, 0], size[:, 1])
    grid = _cells(obs, radius + slack)
    small, large = grid[0], grid[1]
    tree = cKDTree(obs.center[small]) if len(small) else None
    b_small = float(obs.bound[small].max()) if len(small) else 0.0
    pairs = []
    for t in range(T):
        p = pose[t]
        i, o = candidate_pairs(p, radius + slack, obs, grid)  # may touch
        if len(i):
            hit = footprint_clearance(p[i], size[i], obs, o) <= slack
            if hit.any():
                pairs.append(np.column_stack([np.full(hit.sum(), t), i[hit], o[hit]]))
                first = np.unique(i[hit], return_index=True)[1]  # sorted by robot, then obstacle
                touching[t, i[hit][first]] = o[hit][first]
        ci, co = _nearest_candidates(p, size, radius, obs, small, large, tree, b_small)
        d = footprint_clearance(p[ci], size[ci], obs, co)
        d = np.where(np.isnan(d), np.inf, d)
        k = int(np.argmin(d))
        gap[t], who[t] = d[k], (ci[k], co[k])
    pairs = np.concatenate(pairs) if pairs else np.zeros((0, 3), dtype=np.intp)
    return gap, who[:, 0], who[:, 1], touching, pairs


def _nearest_candidates(p, size, radius, obs, small, large, tree, b_small):
    """(robot, obstacle) pairs among which every robot's smallest gap lies: its k nearest small
    obstacles, k doubled until the best exact gap among them is at most the k-th centre's distance
    minus both radii (a lower bound of every farther obstacle's gap), and every large one."""
    n = len(p)
    ci, co = [np.repeat(np.arange(n), len(large))], [np.tile(large, n)]
    if tree is not None:
        k = min(len(small), 4)
        while True:
            d, q = tree.query(p[:, :2], k=k)
            d, q = d.reshape(n, k), small[q.reshape(n, k)]
            rows = np.repeat(np.arange(n), k)
            best = footprint_clearance(p[rows], size[rows], obs, q.ravel()).reshape(n, k).min(axis=1)
            if k == len(small) or (best <= d[:, -1] - radius - b_small).all():
                break
            k = min(len(small), 2 * k)
        ci.append(rows)
        co.append(q.ravel())
    return np.concatenate(ci), np.concatenate(co)


def starts_inside(pose: np.ndarray, size: np.ndarray, obs: ObstacleSet):
    """The first (robot, obstacle) pair whose footprint touches or overlaps the obstacle, or None."""
    if len(obs) == 0 or len(pose) == 0:
        return None
    reach = circumscribed_radius(size[:, 0], size[:, 1])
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
           "candidate_pairs", "starts_inside", "check_names", "check_obstacles",
           "obstacle_at_start", "HEIGHT"]
