"""Whole numbers of ticks (SPEC §3): a duration must be an integer multiple of its step, within a
relative 1e-9 (control ticks of a run, MuJoCo steps per control tick, communication delays)."""

from __future__ import annotations

import math

TICK_TOL = 1e-9


def whole_ratio(a: float, b: float, *, allow_zero: bool = False) -> int | None:
    """a / b as an integer if it is one within a relative TICK_TOL (at least 1, or 0 with
    allow_zero), else None — also for ratios that are not finite or too large to count exactly."""
    q = a / b
    if not math.isfinite(q) or q > 2.0**53:
        return None
    n = round(q)
    if n < (0 if allow_zero else 1) or abs(q - n) > TICK_TOL * max(1.0, abs(q)):
        return None
    return int(n)


def steps_per_tick(control_dt: float, timestep: float) -> int:
    """nstep = control_dt / timestep, which must be a whole number within a relative 1e-9."""
    if not (timestep > 0 and control_dt > 0):
        raise ValueError(f"physics timestep {timestep!r} and control_dt {control_dt!r} must be positive")
    n = whole_ratio(control_dt, timestep)
    if n is None:
        raise ValueError(
            f"control_dt {control_dt:g} s is not a whole number of physics timesteps {timestep:g} s "
            f"(ratio {control_dt / timestep:.12g})"
        )
    return n
