"""The exact kinematic unicycle (SPEC §3): a held command integrated along its arc, no error.

    x1 = x + v·dt·sinc(w·dt/2)·cos(θ + w·dt/2)
    y1 = y + v·dt·sinc(w·dt/2)·sin(θ + w·dt/2)
    θ1 = θ + w·dt                                   with sinc(u) = sin(u)/u, sinc(0) = 1.
The measured velocity at t_k is the command applied over the interval before t_k.
"""

from __future__ import annotations

import numpy as np

from .base import Backend, FleetState


def arc_step(pose: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float, out: np.ndarray | None = None) -> np.ndarray:
    """Exact pose after holding (v, w) for dt, for all robots; numerically stable through w = 0."""
    half = w * dt / 2.0
    chord = v * dt * np.sinc(half / np.pi)  # np.sinc(x) = sin(πx)/(πx)
    mid = pose[:, 2] + half
    out = np.empty_like(pose) if out is None else out
    out[:, 0] = pose[:, 0] + chord * np.cos(mid)
    out[:, 1] = pose[:, 1] + chord * np.sin(mid)
    out[:, 2] = pose[:, 2] + w * dt
    return out


class KinematicBackend(Backend):
    """The ideal robot: exact arc integration of the applied, limited command."""

    name = "kinematic"

    def __init__(self, scenario):
        self.dt = scenario.control_dt
        self.pose0 = np.array([r.pose for r in scenario.robots], dtype=float)
        self.speed0 = np.array([r.speed for r in scenario.robots], dtype=float)
        self.state = FleetState(self.pose0.copy(), np.zeros((len(self.pose0), 2)))
        self._next = np.empty_like(self.pose0)

    def reset(self) -> FleetState:
        self.state.pose[:] = self.pose0
        self.state.vel[:] = 0.0
        self.state.vel[:, 0] = self.speed0
        return self.state

    def advance(self, applied: np.ndarray, omega: np.ndarray) -> FleetState:
        s = self.state
        arc_step(s.pose, applied[:, 0], applied[:, 1], self.dt, out=self._next)
        s.pose, self._next = self._next, s.pose
        s.vel[:] = applied
        return s
