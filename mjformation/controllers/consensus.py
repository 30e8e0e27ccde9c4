"""First-order consensus on heading and speed (paper §III, eqs. 3–8; SPEC §5.1).

Follower i, over the edges j → i of the communication graph:
    w_i = k_heading Σ_j A[i,j] wrap(θ_j − θ_i)        (eq. 5, read as w_f = θ_l − θ_f; eq. 6 is a typo)
    u_i = k_speed   Σ_j A[i,j] (s_j − s_i)             (eq. 7), v_i = s_i, s_i ← s_i + dt · u_i
The leader follows its reference or schedule (SPEC §5.0) and its s_0 is what followers read.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import _kernels
from ..schema import option
from .leader import Leader
from .registry import ControllerType, leader_tracking, register


@dataclass(frozen=True, kw_only=True)
class ConsensusConfig:
    type: str = option("consensus", "controller law")
    k_heading: float = option(1.0, "heading consensus gain")
    k_speed: float = option(1.0, "speed consensus gain")

    def check(self, path: str) -> None:
        from ..schema import ScenarioError

        for key in ("k_heading", "k_speed"):
            if getattr(self, key) <= 0:
                raise ScenarioError(f"{path}.{key}", "must be positive")


class Consensus:
    """First-order consensus of headings and speeds over a directed graph (paper §III)."""

    def __init__(self, scenario, channel):
        cfg = scenario.controller
        self.kh, self.ks = cfg.k_heading, cfg.k_speed
        self.dt = scenario.control_dt
        self.graph = scenario.links
        self.channel = channel
        self.leader = Leader(scenario, default_gains=(cfg.k_heading, cfg.k_speed))
        n = self.n = len(scenario.robots)
        # x[:, 0] = θ_i (measured), x[:, 1] = s_i (speed state): the message each robot sends
        self.x = np.zeros((n, 2))
        self.theta, self.s = self.x[:, 0], self.x[:, 1]
        self.s[:] = [r.speed for r in scenario.robots]
        self.weight = np.ascontiguousarray(self.graph.weight, dtype=float)
        self.dst = np.ascontiguousarray(self.graph.dst)
        self.w, self.u = np.zeros(n), np.zeros(n)
        self.cmd = np.zeros((n, 2))

    def __call__(self, state, k: int) -> np.ndarray:
        lead, x, cmd, li = self.leader, self.x, self.cmd, self.leader.index
        lead.begin(k)
        x[li, 1] = lead.s
        self.theta[:] = state.pose[:, 2]
        received = self.channel.exchange(k, x)  # (θ_j, s_j) as receiver i has them, per edge j → i
        # followers: w_i = k_heading Σ_j A_ij wrap(θ_j − θ_i), u_i = k_speed Σ_j A_ij (s_j − s_i) with
        # i's own θ_i, s_i (local, never delayed); cmd_i = (s_i, w_i); then s_i ← s_i + dt · u_i
        _kernels.consensus_step(received, x, self.dst, self.weight, self.kh, self.ks, self.dt, li,
                                self.w, self.u, cmd)
        cmd[li, 0], cmd[li, 1] = lead.command(x[li, 0], k)
        lead.end()
        x[li, 1] = lead.s
        return cmd


def tracking(scenario, followers):
    """Every follower against the fleet leader, with the law's gains for the leader's reference."""
    cfg = scenario.controller
    return dataclasses.replace(leader_tracking(scenario, followers), gains=(float(cfg.k_heading), float(cfg.k_speed)))


# Its metrics are the default ones (heading and speed agreement), its links the `graph:`.
CONSENSUS = register(ControllerType("consensus", ConsensusConfig, Consensus, uses_graph=True, tracking=tracking))
