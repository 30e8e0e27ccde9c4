"""Angles and leader–follower geometry shared by controllers, metrics and plots (SPEC §2, §5.2).

Pure, vectorised functions of arrays: the leading axes are free (time, runs, ...), the last axis of
a pose array is (x, y, θ) and the one before it is the robot; pair results have the pair as the
last axis.
"""

from __future__ import annotations

import math

import numpy as np


def wrap(a):
    """wrap(a) = (a + π) mod 2π − π, into [−π, π)."""
    return np.mod(np.asarray(a) + np.pi, 2.0 * np.pi) - np.pi


def pair_geometry(pose, f_idx, l_idx, d_min: float = 0.0):
    """Distance–angle geometry of leader–follower pairs (SPEC §5.2, paper Fig. 4 and eqs. 9–11).

    For every pair p with follower f = f_idx[p] and leader l = l_idx[p]:
      D = max(|p_l − p_f|, d_min),  φ = atan2(y_l − y_f, x_l − x_f),
      α = wrap(θ_f − φ),            β = wrap(θ_l − φ).

    Args:
      pose: (..., N, 3) poses x, y, θ (e.g. (T+1, N, 3) from results.npz; θ may be unwrapped).
      f_idx, l_idx: (P,) integer robot indices of each pair's follower and leader.
      d_min: the controller's distance guard; the default 0 gives the true distance (what plots and
        metrics report), the controller passes its `d_min`.

    Returns:
      (D, phi, alpha, beta), each of shape (..., P).
    """
    pose = np.asarray(pose, dtype=float)
    f_idx = np.asarray(f_idx, dtype=int)
    l_idx = np.asarray(l_idx, dtype=int)
    return relative_geometry(pose[..., f_idx, :], pose[..., l_idx, :], d_min)


def relative_geometry(p_f, p_l, d_min: float = 0.0):
    """`pair_geometry` of given per-pair poses: the followers' p_f and the leaders' p_l, (..., P, 3)
    each (e.g. a follower's own pose and its leader's as received). Returns (D, phi, alpha, beta)."""
    dx = p_l[..., 0] - p_f[..., 0]
    dy = p_l[..., 1] - p_f[..., 1]
    D = np.hypot(dx, dy)
    if d_min > 0.0:
        D = np.maximum(D, d_min)
    phi = np.arctan2(dy, dx)
    alpha = wrap(p_f[..., 2] - phi)
    beta = wrap(p_l[..., 2] - phi)
    return D, phi, alpha, beta


def pair_errors(D, alpha, D_d, alpha_d):
    """Formation errors of the l–φ law (SPEC §5.2; paper eq. 12): e_D = D_d − D, e_α = wrap(α_d − α).

    `D`, `alpha` are (..., P); `D_d`, `alpha_d` are (P,) (or broadcastable). Returns (e_D, e_alpha).
    """
    e_D = np.asarray(D_d, dtype=float) - np.asarray(D, dtype=float)
    e_alpha = wrap(np.asarray(alpha_d, dtype=float) - np.asarray(alpha, dtype=float))
    return e_D, e_alpha


def pair_slots(pose, follower, leader, distance, angle) -> np.ndarray:
    """Desired position of each l–φ follower (P, 2) given the poses (N, 3).

    The slot is where α = wrap(θ_f − φ) = α_d and |p_l − p_f| = D_d with φ the bearing from follower
    to leader: φ = θ_f − α_d and p_f = p_l − D_d (cos(θ_f − α_d), sin(θ_f − α_d)).
    """
    pose = np.asarray(pose, dtype=float)
    f, l = np.asarray(follower, dtype=np.intp), np.asarray(leader, dtype=np.intp)
    phi = pose[f, 2] - np.asarray(angle, dtype=float)
    d = np.asarray(distance, dtype=float)
    return pose[l, :2] - d[:, None] * np.column_stack([np.cos(phi), np.sin(phi)])


def wrap_scalar(a: float) -> float:
    """`wrap` for one Python float (same convention, no array overhead)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def circumscribed_radius(length, width) -> np.ndarray:
    """Radius of the circle around a rectangle's centre (the axle midpoint, for a footprint) that
    contains it."""
    return np.hypot(np.asarray(length, dtype=float), np.asarray(width, dtype=float)) / 2.0


def footprints_overlap(pose: np.ndarray, size: np.ndarray):
    """The first pair (i, j) of robots whose rectangular footprints intersect, or None.

    pose (N, 3) axle midpoints and headings; size (N, 2) length along the heading and width. The
    footprint is centred on the axle midpoint (as the physics model's chassis box is). Candidate
    pairs come from the circumscribed circles; each is then decided by the separating-axis test.
    """
    n = len(pose)
    if n < 2:
        return None
    radius = circumscribed_radius(size[:, 0], size[:, 1])
    order = np.argsort(pose[:, 0])  # sweep along x: only neighbours within 2 r_max can touch
    reach = 2.0 * radius.max()
    xs = pose[order, 0]
    for a in range(n):
        stop = np.searchsorted(xs, xs[a] + reach, side="right")
        for b in range(a + 1, stop):
            i, j = sorted((int(order[a]), int(order[b])))
            if np.hypot(*(pose[i, :2] - pose[j, :2])) < radius[i] + radius[j] and rectangles_intersect(
                rect_corners(pose[[i]], size[[i]] / 2.0), rect_corners(pose[[j]], size[[j]] / 2.0),
                pose[[i], 2], pose[[j], 2]
            )[0]:
                return i, j
    return None


def rect_corners(pose: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(K, 4, 2) corners of rectangles centred at pose[:, :2], turned by pose[:, 2], half sizes half."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    signs = np.array([(1, 1), (1, -1), (-1, -1), (-1, 1)], dtype=float)
    lx = signs[None, :, 0] * half[:, None, 0]
    ly = signs[None, :, 1] * half[:, None, 1]
    return np.stack([pose[:, None, 0] + c[:, None] * lx - s[:, None] * ly,
                     pose[:, None, 1] + s[:, None] * lx + c[:, None] * ly], axis=-1)


def point_rect_distance(p: np.ndarray, pose: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Distance (≥ 0, 0 inside) from points p (K, ..., 2) to rectangles (K,) given by centre pose and half sizes."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    extra = (slice(None),) + (None,) * (p.ndim - 2)
    rx, ry = p[..., 0] - pose[extra + (0,)], p[..., 1] - pose[extra + (1,)]
    qx, qy = c[extra] * rx + s[extra] * ry, -s[extra] * rx + c[extra] * ry
    return np.hypot(np.maximum(np.abs(qx) - half[extra + (0,)], 0.0), np.maximum(np.abs(qy) - half[extra + (1,)], 0.0))


def rectangles_intersect(A: np.ndarray, B: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """Separating-axis test of rectangles with corners A, B (K, 4, 2) and headings pa, pb (K,)."""
    hit = np.ones(len(A), dtype=bool)
    for theta in (pa, pa + np.pi / 2, pb, pb + np.pi / 2):
        axis = np.stack([np.cos(theta), np.sin(theta)], axis=-1)[:, None, :]
        a, b = (A * axis).sum(-1), (B * axis).sum(-1)
        hit &= ~((a.max(1) < b.min(1)) | (b.max(1) < a.min(1)))
    return hit
