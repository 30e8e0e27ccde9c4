"""First-order consensus on heading and speed (paper §III, eqs. 3–8; SPEC §5.1).

Follower i, over the edges j → i of the communication graph:
    w_i = k_heading Σ_j A[i,j] wrap(θ_j − θ_i)        (eq. 5, read as w_f = θ_l − θ_f; eq. 6 is a typo)
    u_i = k_speed   Σ_j A[i,j] (s_j − s_i)             (eq. 7), v_i = s_i, s_i ← s_i + dt · u_i
The leader follows its reference or schedule (SPEC §5.0) and its s_0 is what followers read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import wrap
from ..schema import option
from . import register
from .leader import Leader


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


@register("consensus", ConsensusConfig, uses_graph=True)
class Consensus:
    """First-order consensus of headings and speeds over a directed graph (paper §III)."""

    def __init__(self, scenario):
        cfg = scenario.controller
        self.kh, self.ks = cfg.k_heading, cfg.k_speed
        self.dt = scenario.control_dt
        self.graph = scenario.links
        self.leader = Leader(scenario, default_gains=(cfg.k_heading, cfg.k_speed))
        self.n = len(scenario.robots)
        self.s = np.array([r.speed for r in scenario.robots], dtype=float)  # speed states s_i
        self.cmd = np.zeros((self.n, 2))

    def __call__(self, state, k: int) -> np.ndarray:
        g, lead, s = self.graph, self.leader, self.s
        lead.begin(k)
        s[lead.index] = lead.s
        theta = state.pose[:, 2]
        heading_err = g.weight * wrap(theta[g.src] - theta[g.dst])
        speed_err = g.weight * (s[g.src] - s[g.dst])
        w = self.kh * np.bincount(g.dst, weights=heading_err, minlength=self.n)
        u = self.ks * np.bincount(g.dst, weights=speed_err, minlength=self.n)
        v0, w0 = lead.command(theta[lead.index], k)
        cmd = self.cmd
        cmd[:, 0] = s
        cmd[:, 1] = w
        cmd[lead.index] = (v0, w0)
        u[lead.index] = 0.0
        s += self.dt * u
        lead.end()
        s[lead.index] = lead.s
        return cmd
