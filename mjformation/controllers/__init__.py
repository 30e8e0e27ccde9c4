"""Formation controllers, looked up by name (`controller.type` in a scenario).

A controller is built once from a validated Scenario and the communication channel (what each
robot receives from the robots it listens to goes through `channel.exchange`), then called every
control tick:
`controller(state, k) -> (N, 2)` raw (v, w) for all robots, vectorised over robots. Each law lives
in its own module and registers a `ControllerType` (registry.py): its configuration dataclass
(the schema of its keys under `controller:`), its factory and the hooks that say what is specific
to it. The built-in laws are imported here, so the registry holds them whenever it is read.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from . import consensus, lphi  # noqa: F401  (the built-in laws register themselves)
from .registry import REGISTRY, ControllerType, Overlay, TimeSeries, Tracking, register, type_of, types_with_key
from .user import register_controller


class Controller(Protocol):
    def __call__(self, state, k: int) -> np.ndarray:
        """Raw (v, w) of every robot at tick k, shape (N, 2)."""


def make_controller(scenario, channel=None) -> Controller:
    """The scenario's controller; `channel` (channel.Channel) carries what robots receive."""
    if channel is None:
        from ..channel import make_channel

        channel = make_channel(scenario)
    return scenario.controller_type.factory(scenario, channel)


__all__ = ["Controller", "ControllerType", "TimeSeries", "Overlay", "Tracking", "REGISTRY", "register",
           "register_controller", "type_of", "types_with_key", "make_controller"]
