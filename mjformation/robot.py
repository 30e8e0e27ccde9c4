"""Robot presets, the differential-drive wheel mapping and the wheel limits (SPEC §2).

Everything here is a pure function of arrays, vectorised over robots: rows are robots.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import _kernels
from .robotarium import constants as _grits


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
    # The Robotarium's GRITSbot X with the figures its simulator rps 2.1 publishes
    # (mjformation/robotarium/constants.py, the one declaration): wheel radius 0.016 m, axle 0.11 m,
    # a 0.11 m square body, 0.2 m/s, so ω_max = 12.5 rad/s as rps's MAX_WHEEL_VELOCITY. Not
    # published, estimated: mass 0.25 kg (two micro gearmotors, a 1S battery, boards, printed
    # chassis: 0.15–0.3 kg) and max_accel 2 m/s² (rps steps velocities instantly; 2 m/s² reaches
    # full speed in 0.1 s, three 33 ms ticks, far below the traction limit 0.8 μ g at μ ≥ 0.3). The
    # motor torque is the project's scaling rule (world.py: 4 N·m · m r / (m r)_p3dx = 0.018 N·m).
    "gritsbot": Preset("gritsbot", _grits.WHEEL_RADIUS, _grits.BASE_LENGTH, 0.25, _grits.ROBOT_DIAMETER,
                       _grits.ROBOT_DIAMETER, _grits.MAX_LINEAR_VELOCITY, 2.0),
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
    """`apply_limits` for one fleet, with its constants and output arrays prepared once.

    The run loop calls it every tick, so it allocates nothing: the returned arrays are its own
    buffers, reused by the next call (copy them to keep them). The arithmetic is SPEC §2's, in its
    order, written out per robot in `_kernels.limit`:
      1. ω* = ((v + w·b/2)/r, (v − w·b/2)/r)
      2. m = max |ω*|; if m > ω_max: ω* ← ω* · (ω_max / m)
      3. ω = ω_prev + clip(ω* − ω_prev, −α·dt, +α·dt)
      4. v = r(ω_R + ω_L)/2, w = r(ω_R − ω_L)/b
    """

    def __init__(self, limits: FleetLimits, dt: float):
        n = len(limits.r)
        self.enabled = limits.enabled
        self.r = np.ascontiguousarray(limits.r, dtype=float)
        self.b = np.ascontiguousarray(limits.b, dtype=float)
        self.omega_max = np.ascontiguousarray(limits.omega_max, dtype=float)
        self.step = np.ascontiguousarray(limits.alpha_wheel * dt, dtype=float)
        self.target = np.empty((n, 2))
        self.omega = np.empty((n, 2))
        self.applied = np.empty((n, 2))
        self.saturated = np.zeros(n, dtype=bool)

    def __call__(self, cmd: np.ndarray, omega_prev: np.ndarray):
        _kernels.limit(cmd, omega_prev, self.r, self.b, self.omega_max, self.step, self.enabled,
                       self.target, self.omega, self.applied, self.saturated)
        return self.applied, self.omega, self.saturated
