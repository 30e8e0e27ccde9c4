"""Displacement-based formation consensus with the point-offset linearisation (a user controller).

Ren & Sorensen (2008), the paper's ref. [23]: each robot tracks its neighbours' positions plus
desired offsets. A unicycle cannot follow an arbitrary velocity at its axle midpoint, but the
look-ahead point p_i = (x_i + ℓ cos θ_i, y_i + ℓ sin θ_i) can: its velocity is
    ṗ_i = R(θ_i) (v_i, ℓ w_i),   so   (v_i, w_i) = (cos θ_i u_x + sin θ_i u_y,
                                                   (−sin θ_i u_x + cos θ_i u_y) / ℓ)
realises any desired point velocity u_i exactly. Each follower asks for
    u_i = (1 / Σ_j a_ij) Σ_j a_ij [ ṗ_j + k ((p_j − δ_j) − (p_i − δ_i)) ],
the neighbours' point velocity as feed-forward plus a pull towards the slot the offsets δ give
(world frame). With error e_i = (p_i − δ_i) − (p_j − δ_j) this gives ė_i = −k e_i on a tree: the
shape is held exactly in the limit, where first-order heading/speed consensus (paper §III) only
aligns headings and speeds and leaves the relative positions wherever the transient put them.

Use it from a scenario:
    plugins: [../examples/displacement_consensus.py]
    controller: {type: displacement, k: 1.0, lookahead: 0.3, offsets: {L0: [0, 0], F1: [-1, 1], ...}}
The leader follows its reference or schedule (`leader:` in the scenario); messages go through the channel, so
`communication:` delays and losses apply to the neighbours' positions too.

Besides the law, the registration gives what is specific to it (hooks of `register_controller`):
its runs report the shape error of each follower, e_i = |(p_i − p_L) − (δ_i − δ_L)| at the axle
midpoints (`formation_error` in metrics.json: its final value and when it settled), plot it over
time (`formation_errors.png`) and show each follower's slot p_L + δ_i − δ_L in videos.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjformation import register_controller
from mjformation.controllers import Overlay, TimeSeries
from mjformation.controllers.leader import Leader
from mjformation.metrics import FLOOR_DISTANCE, agreement, convergence_time
from mjformation.schema import ScenarioError, option


@dataclass(frozen=True, kw_only=True)
class DisplacementConfig:
    type: str = option("displacement", "controller law")
    offsets: dict[str, tuple[float, float]] = option(doc="desired position δ_i of each robot in the formation (m)")
    k: float = option(1.0, "gain of the pull towards the slot (1/s)")
    lookahead: float = option(0.3, "look-ahead distance ℓ of the controlled point (m), > 0")

    def check(self, path: str) -> None:
        if self.k <= 0:
            raise ScenarioError(f"{path}.k", "must be positive")
        if self.lookahead <= 0:
            raise ScenarioError(f"{path}.lookahead", "must be positive")


# --- what the type adds to its scenarios and runs ---------------------------------------------------


def check_offsets(scenario) -> None:
    """Every robot has an offset, and every offset names a robot."""
    offsets = scenario.controller.offsets
    missing = [n for n in scenario.names if n not in offsets]
    if missing:
        raise ScenarioError("controller.offsets", f"no offset for {', '.join(missing)}")
    unknown = [n for n in offsets if n not in scenario.names]
    if unknown:
        raise ScenarioError("controller.offsets", f"unknown robot {unknown[0]!r}")


def _followers(scenario):
    """(leader index, follower indices, offsets δ (N, 2)) of the scenario."""
    lead = scenario.index(scenario.leader.robot)
    delta = np.array([scenario.controller.offsets[n] for n in scenario.names], dtype=float)
    return lead, np.array([i for i in range(len(scenario.names)) if i != lead], dtype=np.intp), delta


def shape_error(scenario, pose) -> np.ndarray:
    """e_i = |(p_i − p_L) − (δ_i − δ_L)| of every follower (..., F) from poses (..., N, 3)."""
    lead, f, delta = _followers(scenario)
    rel = pose[..., f, :2] - pose[..., [lead], :2]
    return np.linalg.norm(rel - (delta[f] - delta[lead]), axis=-1)


def formation_metrics(scenario, arrays) -> dict:
    """The default heading and speed agreement, and each follower's shape error: its final value
    (m) and when it settled (`metrics.convergence_time`, 1 mm floor)."""
    _, f, _ = _followers(scenario)
    t, err = arrays["t"], shape_error(scenario, arrays["pose"])
    return {**agreement(scenario, arrays), "formation_error": {
        scenario.names[i]: {"final": float(err[-1, j]), "convergence_time": convergence_time(t, err[:, j], FLOOR_DISTANCE)}
        for j, i in enumerate(f)
    }}


def formation_figure(scenario) -> TimeSeries:
    _, f, _ = _followers(scenario)
    return TimeSeries("shape error |(p_i − p_L) − (δ_i − δ_L)| of each follower", "shape error (m)",
                      tuple(int(i) for i in f), lambda arrays: shape_error(scenario, arrays["pose"]))


def slots_overlay(scenario) -> Overlay:
    """Each follower's slot in the wedge: p_L + δ_i − δ_L."""
    lead, f, delta = _followers(scenario)
    return Overlay(f, lambda pose: pose[lead, :2] + (delta[f] - delta[lead]))


def sweep_columns(columns) -> list[str]:
    """Each follower's final shape error, then the heading and speed disagreement."""
    shape = sorted(c for c in columns if c.startswith("formation_error.") and c.endswith(".final"))
    return shape + [c for c in ("heading_disagreement", "speed_disagreement") if c in columns]


@register_controller("displacement", config=DisplacementConfig, uses_graph=True, check=check_offsets,
                     metrics=formation_metrics, figures={"formation_errors": formation_figure},
                     overlay=slots_overlay, sweep_metrics=sweep_columns)
class DisplacementConsensus:
    """Displacement-based formation consensus on look-ahead points (Ren & Sorensen 2008)."""

    def __init__(self, scenario, channel):
        cfg = scenario.controller
        self.k, self.l = cfg.k, cfg.lookahead
        self.delta = np.array([cfg.offsets[n] for n in scenario.names], dtype=float)
        self.graph, self.channel = scenario.links, channel
        self.leader = Leader(scenario)
        n = len(scenario.robots)
        self.indeg = np.bincount(self.graph.dst, weights=self.graph.weight, minlength=n)
        self.message = np.zeros((n, 4))  # what robot j sends: its point p_j and point velocity ṗ_j
        self.cmd = np.zeros((n, 2))

    def __call__(self, state, k: int) -> np.ndarray:
        g, lead, msg, l = self.graph, self.leader, self.message, self.l
        lead.begin(k)
        theta = state.pose[:, 2]
        c, s = np.cos(theta), np.sin(theta)
        v, w = state.vel[:, 0], state.vel[:, 1]
        p = state.pose[:, :2] + l * np.stack([c, s], axis=1)
        msg[:, :2] = p
        msg[:, 2] = v * c - l * w * s  # ṗ = R(θ) (v, ℓ w)
        msg[:, 3] = v * s + l * w * c
        got = self.channel.exchange(k, msg)  # neighbours' points as each receiver has them
        pull = (got[:, :2] - self.delta[g.src]) - (p[g.dst] - self.delta[g.dst])
        term = g.weight[:, None] * (got[:, 2:] + self.k * pull)
        u = np.stack([np.bincount(g.dst, term[:, 0], len(p)), np.bincount(g.dst, term[:, 1], len(p))], axis=1)
        u /= np.maximum(self.indeg, 1e-300)[:, None]
        cmd = self.cmd
        cmd[:, 0] = c * u[:, 0] + s * u[:, 1]
        cmd[:, 1] = (-s * u[:, 0] + c * u[:, 1]) / l
        cmd[lead.index] = lead.command(theta[lead.index], k)
        lead.end()
        return cmd
