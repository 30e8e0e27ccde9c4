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
