"""The exact kinematic unicycle (SPEC §3): a held command integrated along its arc, no error.

    x1 = x + v·dt·sinc(w·dt/2)·cos(θ + w·dt/2)
    y1 = y + v·dt·sinc(w·dt/2)·sin(θ + w·dt/2)
    θ1 = θ + w·dt                                   with sinc(u) = sin(u)/u, sinc(0) = 1.
The measured velocity at t_k is the command applied over the interval before t_k.
"""

from __future__ import annotations

import numpy as np

from .. import _kernels
from .base import Backend, FleetState


def arc_step(pose: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """Advance `pose` (N, 3) in place by holding (v, w) for dt; exact, stable through w = 0.

    sinc(u) is computed as sin(a)/a with a = max(|u|, 1e-300) (sinc is even): exactly sin(u)/u
    for every u ≠ 0 and 1 at u = 0, with no threshold on w. Returns `pose`.
    """
    _kernels.arc(pose, np.asarray(v, dtype=float), np.asarray(w, dtype=float), float(dt))
    return pose


class KinematicBackend(Backend):
    """The ideal robot: exact arc integration of the applied, limited command."""

    name = "kinematic"

    def __init__(self, scenario):
        self.dt = scenario.control_dt
        self.pose0 = np.array([r.pose for r in scenario.robots], dtype=float)
        self.speed0 = np.array([r.speed for r in scenario.robots], dtype=float)
        self.state = FleetState(self.pose0.copy(), np.zeros((len(self.pose0), 2)))

    def reset(self) -> FleetState:
        self.state.pose[:] = self.pose0
        self.state.vel[:] = 0.0
        self.state.vel[:, 0] = self.speed0
        return self.state

    def advance(self, applied: np.ndarray, omega: np.ndarray) -> FleetState:
        s = self.state
        arc_step(s.pose, applied[:, 0], applied[:, 1], self.dt)
        s.vel[:] = applied
        return s
