"""The exact kinematic unicycle (SPEC §3): a held command integrated along its arc, no error.

    x1 = x + v·dt·sinc(w·dt/2)·cos(θ + w·dt/2)
    y1 = y + v·dt·sinc(w·dt/2)·sin(θ + w·dt/2)
    θ1 = θ + w·dt                                   with sinc(u) = sin(u)/u, sinc(0) = 1.
The measured velocity at t_k is the command applied over the interval before t_k.
"""

from __future__ import annotations

import numpy as np

from .base import Backend, FleetState


class ArcWork:
    """Scratch arrays for `arc_step`, so the run loop integrates without allocating."""

    def __init__(self, n: int):
        self.wdt, self.half, self.a, self.sinc, self.chord, self.mid = (np.empty(n) for _ in range(6))
        self.cs = np.empty((n, 2))
        self.cos, self.sin = self.cs[:, 0], self.cs[:, 1]


def arc_step(pose: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float, work: ArcWork | None = None) -> np.ndarray:
    """Advance `pose` (N, 3) in place by holding (v, w) for dt; exact, stable through w = 0.

    sinc is even, so sinc(u) = sin(a)/a with a = max(|u|, 1e-300): for every u ≠ 0 that is
    exactly sin(u)/u in double precision, and for u = 0 it gives 1 — no threshold on w.
    Returns `pose`; `work` holds scratch arrays (allocated here if not given).
    """
    k = work or ArcWork(len(pose))
    np.multiply(w, dt, out=k.wdt)
    np.divide(k.wdt, 2.0, out=k.half)  # u = w·dt/2
    np.abs(k.half, out=k.a)
    np.maximum(k.a, 1e-300, out=k.a)
    np.sin(k.a, out=k.sinc)
    np.divide(k.sinc, k.a, out=k.sinc)
    np.multiply(v, dt, out=k.chord)
    np.multiply(k.chord, k.sinc, out=k.chord)  # v·dt·sinc(u)
    np.add(pose[:, 2], k.half, out=k.mid)  # θ + u
    np.cos(k.mid, out=k.cos)
    np.sin(k.mid, out=k.sin)
    np.multiply(k.cs, k.chord[:, None], out=k.cs)
    pose[:, :2] += k.cs
    pose[:, 2] += k.wdt
    return pose


class KinematicBackend(Backend):
    """The ideal robot: exact arc integration of the applied, limited command."""

    name = "kinematic"

    def __init__(self, scenario):
        self.dt = scenario.control_dt
        self.pose0 = np.array([r.pose for r in scenario.robots], dtype=float)
        self.speed0 = np.array([r.speed for r in scenario.robots], dtype=float)
        self.state = FleetState(self.pose0.copy(), np.zeros((len(self.pose0), 2)))
        self._work = ArcWork(len(self.pose0))

    def reset(self) -> FleetState:
        self.state.pose[:] = self.pose0
        self.state.vel[:] = 0.0
        self.state.vel[:, 0] = self.speed0
        return self.state

    def advance(self, applied: np.ndarray, omega: np.ndarray) -> FleetState:
        s = self.state
        arc_step(s.pose, applied[:, 0], applied[:, 1], self.dt, self._work)
        s.vel[:] = applied
        return s
