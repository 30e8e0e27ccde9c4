"""Camera paths of a video: one free-camera pose per frame, smoothed over time.

"follow" (default) is a top-down camera (x right, y up) whose look-at point follows the centre of
the formation and whose distance is chosen from fovy and the aspect ratio so that every robot's
bounding disc plus a margin stays in the frame; both are smoothed (a zero-phase Gaussian; the
distance is an envelope of a running maximum) and never below what the frame needs. "chase" is a
perspective camera behind the fleet's mean heading whose distance keeps the formation's bounding
sphere inside the view cone. `project` maps world points to pixels, as MuJoCo's free camera does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

CAMERAS = ("follow", "chase")


@dataclass
class CameraPath:
    """A free camera per frame: look-at point (F, 3), distance, azimuth and elevation (deg) (F,)."""

    lookat: np.ndarray
    distance: np.ndarray
    azimuth: np.ndarray
    elevation: np.ndarray

    def __len__(self) -> int:
        return len(self.distance)

    def apply(self, cam, i: int) -> None:
        """Set frame i's pose on a mujoco.MjvCamera (free camera)."""
        cam.lookat[:] = self.lookat[i]
        cam.distance = float(self.distance[i])
        cam.azimuth = float(self.azimuth[i])
        cam.elevation = float(self.elevation[i])


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0 or len(x) < 2:
        return np.array(x, dtype=float, copy=True)
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(np.asarray(x, dtype=float), sigma, axis=0, mode="nearest")


def _envelope(need: np.ndarray, sigma: float) -> np.ndarray:
    """A smooth curve >= need: Gaussian of a running maximum (radius 3σ), then max with need."""
    if sigma <= 0 or len(need) < 2:
        return need.copy()
    from scipy.ndimage import maximum_filter1d

    radius = int(math.ceil(3 * sigma))
    env = _smooth(maximum_filter1d(need, 2 * radius + 1, mode="nearest"), sigma)
    return np.maximum(env, need)


def follow_camera(xy, radius, top, *, fovy: float, aspect: float, margin: float = 0.5,
                  smooth_frames: float = 15.0, min_view: float = 3.0) -> CameraPath:
    """Top-down camera path that keeps every robot (its bounding disc + margin) in the frame.

    xy (F, N, 2) robot positions per frame; radius (N,) bounding-disc radius of each robot's geoms in
    the xy plane; top (N,) height of each robot's highest point; fovy (deg, vertical) and aspect
    (width/height) of the view. The camera looks straight down (elevation −90°, azimuth 90°: world x
    to the right, y up). A horizontal disc of radius ρ at height z, centred (x, y), projects inside
    the frame iff |x − cx| + ρ ≤ (d − z)·tan(fovy/2)·aspect and |y − cy| + ρ ≤ (d − z)·tan(fovy/2),
    so the distance each frame needs is max_i z_i + max(...). The look-at point (the centre of the
    robots' bounding box) is smoothed with a Gaussian of `smooth_frames` frames; the distance is a
    smooth envelope of the need and never below it; the narrower side of the view shows at least
    `min_view` metres of floor.
    """
    xy = np.asarray(xy, dtype=float)
    rho = np.asarray(radius, dtype=float) + margin
    top = np.asarray(top, dtype=float)
    t = math.tan(math.radians(fovy) / 2.0)
    lo = (xy - rho[None, :, None]).min(axis=1)
    hi = (xy + rho[None, :, None]).max(axis=1)
    centre = _smooth((lo + hi) / 2.0, smooth_frames)
    off = np.abs(xy - centre[:, None, :]) + rho[None, :, None]
    need = (top[None, :] + np.maximum(off[..., 0] / (t * aspect), off[..., 1] / t)).max(axis=1)
    need = np.maximum(need, 0.5 * min_view / (t * min(1.0, aspect)))
    dist = _envelope(need, smooth_frames)
    F = len(xy)
    lookat = np.column_stack([centre, np.zeros(F)])
    return CameraPath(lookat, dist, np.full(F, 90.0), np.full(F, -90.0))


def chase_camera(xy, heading, radius, top, *, fovy: float, aspect: float, margin: float = 0.5,
                 elevation: float = -35.0, smooth_frames: float = 30.0) -> CameraPath:
    """Perspective camera behind the fleet, looking along its (smoothed) mean heading.

    The formation's bounding sphere (about the smoothed centroid, robots' discs + margin, up to their
    tops) stays inside the view cone: d ≥ R / sin(min(vertical, horizontal half-angle)).
    """
    xy = np.asarray(xy, dtype=float)
    heading = np.asarray(heading, dtype=float)
    rho = np.asarray(radius, dtype=float) + margin
    top = np.asarray(top, dtype=float)
    F = len(xy)
    centre = _smooth(xy.mean(axis=1), smooth_frames)
    mean_dir = np.arctan2(np.sin(heading).mean(axis=1), np.cos(heading).mean(axis=1))
    az = np.degrees(_smooth(np.unwrap(mean_dir), 2.0 * smooth_frames))
    zc = 0.5 * float(top.max())
    horiz = np.linalg.norm(xy - centre[:, None, :], axis=2) + rho[None, :]
    R = np.sqrt(horiz**2 + zc**2).max(axis=1)
    half_v = math.radians(fovy) / 2.0
    half = min(half_v, math.atan(math.tan(half_v) * aspect))
    dist = _envelope(R / math.sin(half), smooth_frames)
    lookat = np.column_stack([centre, np.full(F, zc)])
    return CameraPath(lookat, dist, az, np.full(F, float(elevation)))


def project(points, lookat, distance: float, azimuth: float, elevation: float, *, fovy: float,
            width: int, height: int) -> np.ndarray:
    """Pixel coordinates (u right, v down; pixel i spans [i, i+1)) of world points (..., 3) seen by a
    MuJoCo free camera; points behind the camera give NaN."""
    p = np.asarray(points, dtype=float)
    az, el = math.radians(azimuth), math.radians(elevation)
    ca, sa, ce, se = math.cos(az), math.sin(az), math.cos(el), math.sin(el)
    fwd = np.array([ce * ca, ce * sa, se])
    up = np.array([-se * ca, -se * sa, ce])
    right = np.cross(fwd, up)
    eye = np.asarray(lookat, dtype=float) - distance * fwd
    rel = p - eye
    z = rel @ fwd
    t = math.tan(math.radians(fovy) / 2.0)
    aspect = width / height
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (rel @ right) / (z * t * aspect)
        y = (rel @ up) / (z * t)
    uv = np.stack([width / 2.0 * (1.0 + x), height / 2.0 * (1.0 - y)], axis=-1)
    uv[z <= 0] = np.nan
    return uv


def fleet_camera(camera: str, pose, ghost, radius, top, *, fovy: float, aspect: float, margin: float,
                 fps: float) -> CameraPath:
    """The "follow" or "chase" path of a video of poses (F, N, 3), and of its ghosts (F, N, 3) or
    None: follow keeps robots and ghosts in view over about half a second of smoothing, chase
    follows the robots' mean heading over about a second."""
    if camera == "follow":
        xy = pose[..., :2] if ghost is None else np.concatenate([pose[..., :2], ghost[..., :2]], axis=1)
        rad = radius if ghost is None else np.concatenate([radius, radius])
        tops = top if ghost is None else np.concatenate([top, top])
        return follow_camera(xy, rad, tops, fovy=fovy, aspect=aspect, margin=margin, smooth_frames=0.5 * fps)
    if camera == "chase":
        return chase_camera(pose[..., :2], pose[..., 2], radius, top, fovy=fovy, aspect=aspect,
                            margin=margin, smooth_frames=1.0 * fps)
    raise ValueError(f"{camera!r} is not one of the camera paths {CAMERAS}")
