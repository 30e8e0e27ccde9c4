"""`controller: {type: robotarium_replay}`: a Robotarium script's commands, replayed open loop.

The scenario.yaml of a `mjformation robotarium` run names this module in `plugins:` and holds,
per robot, the raw (v, w) the script set at every iteration as rows [t_start, v, w] (a row only
where the command changed, like `leader.inputs`). `mjformation run` of that file sends the same
raw commands through the same limits: on the kinematic backend it reproduces the run exactly, on
physics too (the commands never depended on anything but the script's own run). It commands every
robot, the leader included (the `leader:` entry is required by the format, not used).

`arena` and `obstacles` record the Robotarium settings of the run: walls and obstacles exist only
in worlds that `mjformation robotarium` composes, so a replay with `mjformation run` drives on the
open floor (identical unless a robot touched a wall).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..controllers.registry import ControllerType, no_findings, register
from ..schema import ScenarioError, join, option, parse_number
from .constants import REPLAY_TYPE as TYPE


def _parse_commands(value, path: str) -> dict[str, tuple[tuple[float, float, float], ...]]:
    if not isinstance(value, dict):
        raise ScenarioError(path, "expected a mapping robot name -> rows [t_start, v, w]")
    out = {}
    for name, rows in value.items():
        where = join(path, name)
        if not isinstance(rows, list) or not rows:
            raise ScenarioError(where, "expected a non-empty list of rows [t_start, v, w]")
        parsed = []
        for i, row in enumerate(rows):
            if not isinstance(row, list) or len(row) != 3:
                raise ScenarioError(join(where, i), f"expected [t_start, v, w], got {row!r}")
            parsed.append(tuple(parse_number(x, join(join(where, i), j)) for j, x in enumerate(row)))
        if parsed[0][0] != 0:
            raise ScenarioError(join(where, 0), "the first row must start at t = 0")
        if any(b[0] <= a[0] for a, b in zip(parsed, parsed[1:])):
            raise ScenarioError(where, "t_start must be strictly increasing")
        out[str(name)] = tuple(parsed)
    return out


def _parse_obstacles(value, path: str):
    arr = np.asarray(value, dtype=float) if isinstance(value, list) else None
    if arr is None or (arr.size and arr.shape[1:] != (2, 2)) or not np.isfinite(arr).all():
        raise ScenarioError(path, "expected a list of segments [[x1, y1], [x2, y2]]")
    return tuple(tuple(tuple(float(c) for c in p) for p in seg) for seg in arr.reshape(-1, 2, 2))


@dataclass(frozen=True, kw_only=True)
class ReplayConfig:
    type: str = option(TYPE, "controller law")
    commands: dict = option(None, "per robot, rows [t_start, v, w] of the raw command the script set",
                            parse=_parse_commands, factory=dict,
                            shown="mapping robot -> list of [t_start, v, w]")
    arena: Literal["open", "walls"] = option("open", "the Robotarium arena of the run: open, or walls")
    obstacles: tuple = option((), "rps's obstacle segments of the run (seen by distance sensors only)",
                              parse=_parse_obstacles, shown="list of [[x1, y1], [x2, y2]]")

    def to_plain(self) -> dict:
        out = {"type": self.type, "arena": self.arena,
               "commands": {n: [list(r) for r in rows] for n, rows in self.commands.items()}}
        if self.obstacles:
            out["obstacles"] = [[list(p) for p in seg] for seg in self.obstacles]
        return out


def command_rows(cmd: np.ndarray, dt: float, names) -> dict:
    """Rows [t_start, v, w] per robot of a (K, N, 2) command series: one row where it changes."""
    out = {}
    for i, name in enumerate(names):
        series = cmd[:, i]
        change = np.ones(len(series), dtype=bool)
        change[1:] = np.any(series[1:] != series[:-1], axis=1)
        out[name] = [[round(k * dt, 9), float(series[k, 0]), float(series[k, 1])] for k in np.flatnonzero(change)]
    return out


class Replay:
    """The recorded raw commands of a Robotarium script, every robot, open loop."""

    def __init__(self, scenario, channel):
        T, n, dt = scenario.ticks, len(scenario.robots), scenario.control_dt
        self.cmd = np.zeros((T + 1, n, 2))
        given = scenario.controller.commands
        for name in given:
            if name not in scenario.names:
                raise ScenarioError(f"controller.commands.{name}", f"unknown robot {name!r}")
        for i, name in enumerate(scenario.names):
            rows = given.get(name, ((0.0, 0.0, 0.0),))
            for t0, v, w in rows:
                k0 = int(round(t0 / dt))
                if k0 > T:
                    break
                self.cmd[k0:, i] = (v, w)

    def __call__(self, state, k: int) -> np.ndarray:
        return self.cmd[k]


# A script has no leader (the `leader:` entry only satisfies the format): the comparison report says
# nothing of the agreement with robot 0 that the default metrics measure.
REPLAY = register(ControllerType(TYPE, ReplayConfig, Replay, uses_graph=False, doc=(Replay.__doc__ or "").strip(),
                                 findings=no_findings))
