"""The l–φ (distance–angle) leader–follower law (paper §IV, eqs. 9–19; SPEC §5.2), corrected.

For each pair (follower f, leader l) with desired distance D_d and angle α_d:
    D = max(|p_l − p_f|, d_min),  φ = atan2(y_l − y_f, x_l − x_f)
    α = wrap(θ_f − φ),  β = wrap(θ_l − φ),  e_D = D_d − D,  e_α = wrap(α_d − α)
    c = copysign(max(|cos α|, cos_eps), cos α)             (guard at α = ±π/2)
    v_f = v_l cos β / c − k_v e_D c
    w_f = k_w e_α + (v_l sin β − v_f sin α) / D
With Ḋ = v_l cos β − v_f cos α and α̇ = w_f − (v_l sin β − v_f sin α)/D, away from the guard this
gives ė_D = −k_v cos²α e_D and ė_α = −k_w e_α. The paper's eq. 19 writes −k_w α (driving α to 0,
not α_d) and its eqs. 12, 14, 18 carry sign errors; see SPEC §5.2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import wrap
from ..schema import ScenarioError, option
from . import register
from .leader import Leader


@dataclass(frozen=True, kw_only=True)
class Pair:
    follower: str = option(doc="robot that keeps the distance and angle")
    leader: str = option(doc="robot it follows: the fleet leader or another follower")
    distance: float = option(doc="desired distance D_d (m), > 0")
    angle: float = option(doc="desired deviation angle α_d (rad)")

    def check(self, path: str) -> None:
        if self.distance <= 0:
            raise ScenarioError(f"{path}.distance", f"must be positive, got {self.distance:g}")
        if self.follower == self.leader:
            raise ScenarioError(f"{path}.leader", f"{self.follower} cannot follow itself")


@dataclass(frozen=True, kw_only=True)
class LphiConfig:
    type: str = option("lphi", "controller law")
    pairs: tuple[Pair, ...] = option(doc="one pair per follower; the pairs form a tree rooted at the leader")
    k_v: float = option(1.0, "distance gain k_v > 0")
    k_w: float = option(1.0, "angle gain k_w > 0")
    cos_eps: float = option(0.01, "guard on |cos α| in 0 < cos_eps ≤ 1")
    d_min: float = option(1e-3, "guard on the distance D (m), > 0")

    def check(self, path: str) -> None:
        for key in ("k_v", "k_w", "d_min"):
            if getattr(self, key) <= 0:
                raise ScenarioError(f"{path}.{key}", "must be positive")
        if not 0 < self.cos_eps <= 1:
            raise ScenarioError(f"{path}.cos_eps", "must be in (0, 1]")


def lphi_law(pose, v_l, f, l, D_d, alpha_d, k_v, k_w, cos_eps, d_min):
    """The l–φ command (v_f, w_f) of every pair, vectorised over pairs, in SPEC §5.2's order.

    pose (N, 3); v_l (P,) the pair leaders' measured speeds; f, l (P,) indices; D_d, alpha_d (P,).
    Returns v_f, w_f (P,) and the errors e_D, e_α (P,).
    """
    return lphi_pairs(pose[f], pose[l], v_l, D_d, alpha_d, k_v, k_w, cos_eps, d_min)


def lphi_pairs(p_f, p_l, v_l, D_d, alpha_d, k_v, k_w, cos_eps, d_min):
    """`lphi_law` on per-pair poses: the follower's own p_f (P, 3), the leader's p_l (P, 3) as received."""
    dx = p_l[:, 0] - p_f[:, 0]
    dy = p_l[:, 1] - p_f[:, 1]
    D = np.maximum(np.hypot(dx, dy), d_min)
    phi = np.arctan2(dy, dx)
    alpha = wrap(p_f[:, 2] - phi)
    beta = wrap(p_l[:, 2] - phi)
    e_D = D_d - D
    e_alpha = wrap(alpha_d - alpha)
    cos_a = np.cos(alpha)
    mag = np.maximum(np.abs(cos_a), cos_eps)
    c = np.where(cos_a < 0, -mag, mag)  # copysign(·, cos α) with copysign(·, 0) = +
    v_f = v_l * np.cos(beta) / c - k_v * e_D * c
    w_f = k_w * e_alpha + (v_l * np.sin(beta) - v_f * np.sin(alpha)) / D
    return v_f, w_f, e_D, e_alpha


@register("lphi", LphiConfig, uses_graph=False)
class Lphi:
    """Distance–angle leader–follower formation (paper §IV), pairs may chain."""

    def __init__(self, scenario, channel):
        cfg = scenario.controller
        self.channel = channel
        self.cfg = cfg
        self.f = np.array([scenario.index(p.follower) for p in cfg.pairs], dtype=np.intp)
        self.l = np.array([scenario.index(p.leader) for p in cfg.pairs], dtype=np.intp)
        self.D_d = np.array([p.distance for p in cfg.pairs])
        self.alpha_d = np.array([p.angle for p in cfg.pairs])
        self.leader = Leader(scenario)
        self.cmd = np.zeros((len(scenario.robots), 2))
        self.message = np.zeros((len(scenario.robots), 4))  # what each robot sends: x, y, θ, v

    def __call__(self, state, k: int) -> np.ndarray:
        c, lead, msg = self.cfg, self.leader, self.message
        lead.begin(k)
        msg[:, :3] = state.pose
        msg[:, 3] = state.vel[:, 0]
        received = self.channel.exchange(k, msg)  # the pair leader's state, as the follower has it
        v_f, w_f, _, _ = lphi_pairs(
            state.pose[self.f], received[:, :3], received[:, 3], self.D_d, self.alpha_d,
            c.k_v, c.k_w, c.cos_eps, c.d_min,
        )
        cmd = self.cmd
        cmd[self.f, 0] = v_f
        cmd[self.f, 1] = w_f
        cmd[lead.index] = lead.command(state.pose[lead.index, 2], k)
        lead.end()
        return cmd
