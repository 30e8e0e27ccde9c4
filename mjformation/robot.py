"""Robot presets, the differential-drive wheel mapping and the wheel limits (SPEC §2).

Everything here is a pure function of arrays, vectorised over robots: rows are robots.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class Preset:
    """Physical parameters of one kind of differential-drive robot (SPEC §2 table)."""

    name: str
    wheel_radius: float  # r (m)
    track: float  # b, distance between the wheels (m)
    mass: float  # total mass (kg)
    length: float  # footprint along the heading (m)
    width: float  # footprint across the heading (m)
    max_speed: float  # forward speed limit (m/s); ω_max = max_speed / r
    max_accel: float  # forward acceleration limit (m/s²); α_wheel = max_accel / r

    @property
    def omega_max(self) -> float:
        """Wheel speed limit ω_max (rad/s)."""
        return self.max_speed / self.wheel_radius

    @property
    def alpha_wheel(self) -> float:
        """Wheel acceleration limit α_wheel (rad/s²)."""
        return self.max_accel / self.wheel_radius

    def with_limits(self, max_speed: float, max_accel: float) -> "Preset":
        return replace(self, max_speed=max_speed, max_accel=max_accel)


PRESETS: dict[str, Preset] = {
    "p3dx": Preset("p3dx", 0.0975, 0.33, 9.0, 0.455, 0.381, 1.2, 1.0),
    "burger": Preset("burger", 0.033, 0.16, 1.0, 0.138, 0.178, 0.22, 0.5),
}
DEFAULT_PRESET = "p3dx"


def wheel_speeds(v, w, r, b):
    """Wheel speed targets of a unicycle command: ω_R = (v + w b/2)/r, ω_L = (v − w b/2)/r.

    Returns an array (..., 2) with columns (ω_R, ω_L).
    """
    half = np.multiply(w, b) / 2.0
    return np.stack([(v + half) / r, (v - half) / r], axis=-1)


def unicycle(omega, r, b):
    """Inverse wheel mapping: v = r(ω_R + ω_L)/2, w = r(ω_R − ω_L)/b.

    `omega` is (..., 2) with columns (ω_R, ω_L); returns (..., 2) with columns (v, w).
    """
    wr, wl = omega[..., 0], omega[..., 1]
    return np.stack([r * (wr + wl) / 2.0, r * (wr - wl) / b], axis=-1)


@dataclass(frozen=True)
class FleetLimits:
    """Per-robot constants the limits need, as arrays of shape (N,).

    `omega_max` and `alpha_wheel` are +inf for `limits: none` (steps 2 and 3 skipped).
    """

    r: np.ndarray
    b: np.ndarray
    omega_max: np.ndarray
    alpha_wheel: np.ndarray

    @property
    def enabled(self) -> bool:
        return bool(np.isfinite(self.omega_max).any() or np.isfinite(self.alpha_wheel).any())


def apply_limits(cmd, omega_prev, limits: FleetLimits, dt: float):
    """SPEC §2 steps 1–4 on the raw commands of all robots at one tick.

    Args:
      cmd: raw (v, w) per robot, shape (N, 2).
      omega_prev: wheel speeds applied over the previous interval, shape (N, 2).
      limits: per-robot radius, track and bounds.
      dt: the control interval.

    Returns:
      (applied, omega, saturated): applied (v, w) (N, 2); applied wheel speeds (N, 2);
      a boolean (N,) that is True where the speed or the acceleration limit changed the command.
    """
    applied, omega, saturated = Limiter(limits, dt)(np.asarray(cmd, dtype=float), np.asarray(omega_prev, dtype=float))
    return applied.copy(), omega.copy(), saturated.copy()


class Limiter:
    """`apply_limits` for one fleet, with its constants and work arrays prepared once.

    The run loop calls it every tick, so it allocates nothing: each step writes into its own
    buffers (the returned arrays are reused by the next call; copy them to keep them).
    The arithmetic is SPEC §2's, in its order:
      1. ω* = ((v + w·b/2)/r, (v − w·b/2)/r)
      2. m = max |ω*|; if m > ω_max: ω* ← ω* · (ω_max / m)
      3. ω = ω_prev + clip(ω* − ω_prev, −α·dt, +α·dt)
      4. v = r(ω_R + ω_L)/2, w = r(ω_R − ω_L)/b
    """

    def __init__(self, limits: FleetLimits, dt: float):
        n = len(limits.r)
        self.enabled = limits.enabled
        self.r = limits.r
        self.b = limits.b
        self.r2 = np.repeat(limits.r[:, None], 2, axis=1)  # r per wheel column
        self.half_b = np.stack([limits.b / 2.0, -limits.b / 2.0], axis=1)  # (+b/2, −b/2)
        self.omega_max = limits.omega_max
        self.step = np.repeat((limits.alpha_wheel * dt)[:, None], 2, axis=1)
        self.neg_step = -self.step
        self.target = np.empty((n, 2))
        self.mag = np.empty((n, 2))
        self.m = np.empty(n)
        self.scale = np.empty(n)
        self.over = np.empty(n, dtype=bool)
        self.delta = np.empty((n, 2))
        self.clipped = np.empty((n, 2))
        self.changed = np.empty((n, 2), dtype=bool)
        self.omega = np.empty((n, 2))
        self.applied = np.empty((n, 2))
        self.saturated = np.zeros(n, dtype=bool)
        self.tmp = np.empty(n)
        # column views, made once
        self._mag_R, self._mag_L = self.mag[:, 0], self.mag[:, 1]
        self._om_R, self._om_L = self.omega[:, 0], self.omega[:, 1]
        self._ch_R, self._ch_L = self.changed[:, 0], self.changed[:, 1]
        self._v, self._w = self.applied[:, 0], self.applied[:, 1]
        self._scale_col = self.scale[:, None]

    def __call__(self, cmd: np.ndarray, omega_prev: np.ndarray):
        target = self.target
        # 1. wheel targets (v ± w·b/2) / r, both wheels in one broadcast
        np.multiply(cmd[:, 1:2], self.half_b, out=target)
        np.add(cmd[:, 0:1], target, out=target)
        np.divide(target, self.r2, out=target)
        omega = self.omega
        if self.enabled:
            # 2. speed limit: one factor for both wheels keeps w/v
            np.abs(target, out=self.mag)
            np.maximum(self._mag_R, self._mag_L, out=self.m)
            np.greater(self.m, self.omega_max, out=self.over)
            if self.over.any():
                np.maximum(self.m, self.omega_max, out=self.scale)  # ≥ ω_max > 0: no 0/0, no inf
                np.divide(self.omega_max, self.scale, out=self.scale)  # ω_max / m where m > ω_max, else 1
                np.multiply(target, self._scale_col, out=target)
                if not np.isfinite(self.m).all():  # finite commands whose wheel targets overflowed
                    self._rescale_overflowed(cmd)
            # 3. acceleration limit per wheel against the previous interval's speeds
            delta, clipped = self.delta, self.clipped
            np.subtract(target, omega_prev, out=delta)
            np.maximum(delta, self.neg_step, out=clipped)
            np.minimum(clipped, self.step, out=clipped)
            np.add(omega_prev, clipped, out=omega)
            np.not_equal(clipped, delta, out=self.changed)
            np.logical_or(self._ch_R, self._ch_L, out=self.saturated)
            np.logical_or(self.saturated, self.over, out=self.saturated)
        else:  # `limits: none`: steps 2 and 3 skipped
            np.copyto(omega, target)
        # 4. the applied command is the inverse map of the applied wheel speeds
        tmp = self.tmp
        np.add(self._om_R, self._om_L, out=tmp)
        np.multiply(self.r, tmp, out=self._v)
        self._v /= 2.0
        np.subtract(self._om_R, self._om_L, out=tmp)
        np.multiply(self.r, tmp, out=self._w)
        self._w /= self.b
        return self.applied, omega, self.saturated

    def _rescale_overflowed(self, cmd: np.ndarray) -> None:
        """Step 2 for rows whose targets overflowed to inf: the same direction in wheel space,
        computed from the command normalised first (the speed limit only keeps w/v anyway)."""
        bad = ~np.isfinite(self.m)
        c = cmd[bad]
        unit = c / np.abs(c).max(axis=1, keepdims=True)
        t = (unit[:, 0:1] + unit[:, 1:2] * self.half_b[bad]) / self.r2[bad]
        self.target[bad] = t * (self.omega_max[bad] / np.abs(t).max(axis=1))[:, None]
