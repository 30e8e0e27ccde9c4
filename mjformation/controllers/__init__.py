"""Formation controllers, looked up by name (`controller.type` in a scenario).

A controller is built once from a validated Scenario and the communication channel (what each
robot receives from the robots it listens to goes through `channel.exchange`), then called every
control tick:
`controller(state, k) -> (N, 2)` raw (v, w) for all robots, vectorised over robots. Each law lives
in its own module and registers itself here with its configuration dataclass (which is also the
schema of its keys under `controller:` in the scenario file).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np


class Controller(Protocol):
    def __call__(self, state, k: int) -> np.ndarray:
        """Raw (v, w) of every robot at tick k, shape (N, 2)."""


@dataclass(frozen=True)
class ControllerType:
    name: str
    config: type  # a frozen dataclass: the keys under `controller:` besides `type`
    factory: Callable  # factory(scenario, channel) -> Controller
    uses_graph: bool  # True: the scenario's `graph:` is required; False: it must be absent
    doc: str = ""


REGISTRY: dict[str, ControllerType] = {}


def register(name: str, config: type, *, uses_graph: bool):
    """Class or function decorator registering a controller factory under `name`."""

    def decorate(factory):
        REGISTRY[name] = ControllerType(name, config, factory, uses_graph, (factory.__doc__ or "").strip())
        return factory

    return decorate


def make_controller(scenario, channel=None) -> Controller:
    """The scenario's controller; `channel` (channel.Channel) carries what robots receive."""
    if channel is None:
        from ..channel import make_channel

        channel = make_channel(scenario)
    return REGISTRY[scenario.controller.type].factory(scenario, channel)


# The built-in laws register themselves on import.
from . import consensus, lphi  # noqa: E402,F401
from .user import register_controller  # noqa: E402,F401
