"""The sensors of the current rps release: true values computed geometrically, and rps's noise.

The physics backend reads the true values from MuJoCo's own sensors (arena.py); the kinematic
backend computes them here from the ideal robot. Both pass them through the same noise models,
those rps defines (constants.py), drawn from one seeded generator:
  distances  7 rays per robot (constants.DISTANCE_SENSORS, 1.2 m). A ray that hits something
             within range reads: -1 with probability 3.5 % (dropout); else uniform in [0, 1.2]
             with probability 1.4 % (outlier); else d + 3 % · d · N(0, 1), clipped to [0, 1.2].
             Nothing in range reads -1. Never NaN.
  encoders   counts of each wheel, [left; right]: every iteration the wheel turned Δφ rad gives
             Δφ · 28 · 100.37 / 2π counts plus N(0, (0.25 √max(|Δ|, 1))²), rounded, accumulated.
  gyros      body angular velocity (3, N) + N(0, GYRO_NOISE_STDS²)
  accelerations  body acceleration (3, N) at the IMU, rps's sign: z reads −9.81 at rest
  magnetic fields, orientations (heading in degrees, wrapped to [0, 360)).
What the kinematic backend sees: other robots as their chassis footprints (L × W rectangles at
the axle midpoint, as the physics world has them), walls, rps's obstacle segments and the
scenario's obstacles (`--set obstacles=...`: boxes as their four sides, cylinders as circles),
as the physics world's rangefinders see them; the IMU of an
ideal unicycle moving with the applied command (rps's formulas with the applied, not the
commanded, velocities).
"""

from __future__ import annotations

import numpy as np

from .constants import (ACCELEROMETER_NOISE_STDS, CENTER_OFFSET, COUNTS_PER_RADIAN, DISTANCE_DROPOUT,
                        DISTANCE_ERROR, DISTANCE_OUTLIER, DISTANCE_RANGE, DISTANCE_SENSORS, ENCODER_NOISE_STD,
                        GRAVITY, GYRO_NOISE_STDS, IMU_POSITION, MAGNETIC_FIELD, MAGNETOMETER_NOISE_STDS, NO_READING,
                        ORIENTATION_NOISE_STD)


def sensor_rays(pose: np.ndarray):
    """Origins and unit directions of every robot's 7 distance sensors: two (N, 7, 2) arrays.

    pose (N, 3) of the axle midpoints; the sensors sit at DISTANCE_SENSORS relative to the robot
    centre, CENTER_OFFSET ahead of the axle midpoint."""
    x, y, th = pose[:, 0:1], pose[:, 1:2], pose[:, 2:3]
    c, s = np.cos(th), np.sin(th)
    sx, sy, heading = DISTANCE_SENSORS[0] + CENTER_OFFSET, DISTANCE_SENSORS[1], DISTANCE_SENSORS[2]
    origin = np.stack([x + c * sx - s * sy, y + s * sx + c * sy], axis=-1)
    direction = np.stack([np.cos(th + heading), np.sin(th + heading)], axis=-1)
    return origin, direction


def footprint_edges(pose: np.ndarray, length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """The 4 edges of every robot's footprint rectangle, (N, 4, 2, 2): [robot, edge, end, xy]."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    hl, hw = length / 2.0, width / 2.0
    corners_local = np.stack([np.stack([hl, hw], -1), np.stack([-hl, hw], -1),
                              np.stack([-hl, -hw], -1), np.stack([hl, -hw], -1)], axis=1)  # (N, 4, 2)
    cx = pose[:, None, 0] + c[:, None] * corners_local[..., 0] - s[:, None] * corners_local[..., 1]
    cy = pose[:, None, 1] + s[:, None] * corners_local[..., 0] + c[:, None] * corners_local[..., 1]
    corners = np.stack([cx, cy], axis=-1)
    return np.stack([corners, np.roll(corners, -1, axis=1)], axis=2)


def ray_distances(origin: np.ndarray, direction: np.ndarray, segments: np.ndarray,
                  blocked: np.ndarray | None = None) -> np.ndarray:
    """Distance along each ray to the nearest segment it crosses, +inf where none.

    origin, direction: (R, 2) (unit directions); segments: (S, 2, 2); blocked: optional (R, S)
    booleans, True where a ray must ignore a segment (its own robot's edges). Solves
    o + t d = a + u (b − a) for t ≥ 0, 0 ≤ u ≤ 1."""
    R = len(origin)
    if len(segments) == 0 or R == 0:
        return np.full(R, np.inf)
    a, e = segments[:, 0], segments[:, 1] - segments[:, 0]  # (S, 2)
    d = direction[:, None, :]
    q = a[None] - origin[:, None, :]  # (R, S, 2)
    denom = d[..., 0] * e[None, :, 1] - d[..., 1] * e[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (q[..., 0] * e[None, :, 1] - q[..., 1] * e[None, :, 0]) / denom
        u = (q[..., 0] * d[..., 1] - q[..., 1] * d[..., 0]) / denom
    hit = (np.abs(denom) > 1e-12) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
    if blocked is not None:
        hit &= ~blocked
    return np.where(hit, t, np.inf).min(axis=1)


def scenario_obstacles(obstacles) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's obstacles as the rays see them: box sides (4 B, 2, 2) and cylinders (C, 3)
    as (x, y, radius)."""
    from ..obstacles import BOX, ObstacleSet

    obs = ObstacleSet.of(obstacles or ())
    box = obs.kind == BOX
    c, s = obs.cos_yaw[box], obs.sin_yaw[box]
    hx, hy = obs.half[box, 0:1], obs.half[box, 1:2]
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)  # corners in units of the half sizes
    lx, ly = local[:, 0] * hx, local[:, 1] * hy  # (B, 4)
    corners = np.stack([obs.center[box, 0:1] + c[:, None] * lx - s[:, None] * ly,
                        obs.center[box, 1:2] + s[:, None] * lx + c[:, None] * ly], axis=-1)  # (B, 4, 2)
    sides = np.stack([corners, np.roll(corners, -1, axis=1)], axis=2).reshape(-1, 2, 2)
    circles = np.concatenate([obs.center[~box], obs.half[~box, :1]], axis=1).reshape(-1, 3)
    return sides, circles


def ray_circle_distances(origin: np.ndarray, direction: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """Distance along each ray (R, 2), unit directions, to the nearest circle (C, 3) it enters, +inf
    where none: the smallest t ≥ 0 with |o + t d − c| = r."""
    if len(circles) == 0 or len(origin) == 0:
        return np.full(len(origin), np.inf)
    q = origin[:, None, :] - circles[None, :, :2]  # (R, C, 2)
    b = -(q * direction[:, None, :]).sum(-1)
    disc = b * b - ((q * q).sum(-1) - circles[None, :, 2] ** 2)
    with np.errstate(invalid="ignore"):
        t = b - np.sqrt(disc)
    return np.where((disc >= 0.0) & (t >= 0.0), t, np.inf).min(axis=1)


def true_distances(pose: np.ndarray, length: np.ndarray, width: np.ndarray, walls: np.ndarray,
                   circles: np.ndarray | None = None) -> np.ndarray:
    """What the 7 sensors of every robot see (7, N): metres to the nearest footprint of another
    robot, wall/obstacle segment (M, 2, 2) or circle (C, 3), +inf where nothing."""
    n = len(pose)
    origin, direction = sensor_rays(pose)
    edges = footprint_edges(pose, length, width).reshape(4 * n, 2, 2)
    segments = np.concatenate([edges, np.asarray(walls, dtype=float).reshape(-1, 2, 2)])
    owner = np.concatenate([np.repeat(np.arange(n), 4), np.full(len(segments) - 4 * n, -1)])
    ray_robot = np.repeat(np.arange(n), 7)
    blocked = ray_robot[:, None] == owner[None, :]
    d = ray_distances(origin.reshape(-1, 2), direction.reshape(-1, 2), segments, blocked)
    if circles is not None and len(circles):
        d = np.minimum(d, ray_circle_distances(origin.reshape(-1, 2), direction.reshape(-1, 2), circles))
    return d.reshape(n, 7).T


def noisy_distances(true: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """rps's reading of true distances (7, N) (+inf or -1 where nothing): see the module doc."""
    true = np.asarray(true, dtype=float)
    in_range = (true >= 0.0) & (true < DISTANCE_RANGE)
    drop = rng.random(true.shape) < DISTANCE_DROPOUT
    outlier = rng.random(true.shape) < DISTANCE_OUTLIER
    uniform = rng.uniform(0.0, DISTANCE_RANGE, true.shape)
    safe = np.where(in_range, true, 0.0)
    gauss = np.clip(safe + DISTANCE_ERROR * safe * rng.standard_normal(true.shape), 0.0, DISTANCE_RANGE)
    reading = np.where(outlier, uniform, gauss)
    return np.where(in_range & ~drop, reading, NO_READING)


def encoder_increment(turned: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Counts (2, N) read for wheel rotations `turned` (2, N) rad over one iteration, [left; right]."""
    counts = np.asarray(turned, dtype=float) * COUNTS_PER_RADIAN
    std = ENCODER_NOISE_STD * np.sqrt(np.maximum(np.abs(counts), 1.0))
    return np.round(counts + std * rng.standard_normal(counts.shape))


def unicycle_imu(v: np.ndarray, v_old: np.ndarray, w: np.ndarray, w_old: np.ndarray, dt: float):
    """Gyro and accelerometer (each (3, N), body frame, no noise) of an ideal unicycle whose
    command changed from (v_old, w_old) to (v, w) at this tick: rps's rigid-body terms at the IMU,
    a = (v̇ − ẇ y − w² x, ẇ x − w² y, −g)."""
    n = len(v)
    px, py = IMU_POSITION
    dv, dw = (v - v_old) / dt, (w - w_old) / dt
    gyro = np.stack([np.zeros(n), np.zeros(n), w])
    acc = np.stack([dv - dw * py - w * w * px, dw * px - w * w * py, np.full(n, -GRAVITY)])
    return gyro, acc


def magnetic_field(theta: np.ndarray) -> np.ndarray:
    """The arena's field in the body frame of robots at headings θ (3, N), no noise."""
    bx, _, bz = MAGNETIC_FIELD
    return np.stack([bx * np.cos(theta), -bx * np.sin(theta), np.full(len(theta), bz)])


def with_noise(gyro, acc, magnetic, theta, rng: np.random.Generator):
    """rps's noise on the IMU readings; returns (gyros, accelerations, magnetic fields, orientations)."""
    n = len(theta)
    gyro = gyro + GYRO_NOISE_STDS[:, None] * rng.standard_normal((3, n))
    acc = acc + ACCELEROMETER_NOISE_STDS[:, None] * rng.standard_normal((3, n))
    magnetic = magnetic + MAGNETOMETER_NOISE_STDS[:, None] * rng.standard_normal((3, n))
    orientation = np.mod(np.degrees(theta) + ORIENTATION_NOISE_STD * rng.standard_normal(n), 360.0)
    return gyro, acc, magnetic, orientation
