"""The backend interface: what the run loop (mjformation.simulate) needs from a simulator.

A backend owns the world between two control ticks. The loop reads its `FleetState` at tick t_k,
asks the controller for the raw command, applies the robot limits and hands the applied command to
`advance`, which integrates [t_k, t_{k+1}) and returns the state at t_{k+1} (SPEC §3).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np


@dataclass
class FleetState:
    """What the controllers see at one tick: rows are robots.

    pose: (N, 3) x, y, θ, with θ continuous (unwrapped).
    vel:  (N, 2) measured forward speed v and yaw rate w (SPEC §3: kinematic backend, the applied
          command of the interval before; physics, the chassis velocity).
    """

    pose: np.ndarray
    vel: np.ndarray

    @property
    def heading(self) -> np.ndarray:
        return self.pose[:, 2]

    @property
    def speed(self) -> np.ndarray:
        return self.vel[:, 0]


class Diverged(RuntimeError):
    """The simulation left the range where its results mean anything (NaN, a robot flipped...)."""

    def __init__(self, t: float, reason: str):
        super().__init__(f"physics diverged at t={t:.3f} s ({reason})")
        self.t = t
        self.reason = reason


class Backend(abc.ABC):
    """One simulator of the fleet. Implementations: kinematic.KinematicBackend, physics.PhysicsBackend."""

    name: str

    @abc.abstractmethod
    def reset(self) -> FleetState:
        """The fleet state at t_0."""

    @abc.abstractmethod
    def advance(self, applied: np.ndarray, omega: np.ndarray) -> FleetState:
        """Hold `applied` (N, 2) = (v, w) over one control interval and return the state after it.

        `omega` (N, 2) holds the matching applied wheel speeds (ω_R, ω_L): the motors' targets.
        Raises Diverged when the simulation breaks down.
        """

    def series(self) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
        """Extra per-tick arrays this backend records: name -> (shape of one tick, dtype)."""
        return {}

    def record(self, k: int, out: dict[str, np.ndarray]) -> None:
        """Write tick k's extra series into the preallocated arrays `out[name][k]`."""

    def close(self) -> None:
        """Release resources (renderers, files). Called once after the run."""
