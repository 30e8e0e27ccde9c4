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

from .. import wording
from ..geometry import pair_errors, pair_geometry, pair_slots, relative_geometry, wrap
from ..graph import Graph
from ..metrics import FLOOR_ANGLE, FLOOR_DISTANCE, SeriesMetrics, convergence_time
from ..schema import ScenarioError, option
from .leader import Leader
from .registry import ControllerType, Overlay, TimeSeries, Tracking, register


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
    D, _, alpha, beta = relative_geometry(p_f, p_l, d_min)  # d_min > 0: D = max(|p_l − p_f|, d_min)
    e_D = D_d - D
    e_alpha = wrap(alpha_d - alpha)
    cos_a = np.cos(alpha)
    mag = np.maximum(np.abs(cos_a), cos_eps)
    c = np.where(cos_a < 0, -mag, mag)  # copysign(·, cos α) with copysign(·, 0) = +
    v_f = v_l * np.cos(beta) / c - k_v * e_D * c
    w_f = k_w * e_alpha + (v_l * np.sin(beta) - v_f * np.sin(alpha)) / D
    return v_f, w_f, e_D, e_alpha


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


# --- what the l–φ type adds to a scenario and its runs ---------------------------------------------


def check_pairs(scenario) -> None:
    """The pairs form a tree rooted at the fleet leader: every follower in exactly one pair."""
    lead = scenario.index(scenario.leader.robot)
    parent: dict[int, int] = {}
    for i, p in enumerate(scenario.controller.pairs):
        f = scenario.check_robot(f"controller.pairs.{i}.follower", p.follower)
        l = scenario.check_robot(f"controller.pairs.{i}.leader", p.leader)
        if f == lead:
            raise ScenarioError(f"controller.pairs.{i}.follower", f"{p.follower} is the fleet leader")
        if f in parent:
            raise ScenarioError(f"controller.pairs.{i}.follower", f"{p.follower} is the follower of two pairs")
        parent[f] = l
    for i, r in enumerate(scenario.robots):
        if i != lead and i not in parent:
            raise ScenarioError("controller.pairs", f"robot {r.name} is in no pair (every follower needs one)")
    for start in parent:
        node, steps = start, 0
        while node != lead:
            node = parent[node]
            steps += 1
            if steps > len(scenario.robots):
                raise ScenarioError("controller.pairs", f"the pairs through {scenario.names[start]} form a cycle")


def pair_links(scenario) -> Graph:
    """The pairs are the links: each pair leader sends its state to its follower."""
    edges = [(scenario.index(p.leader), scenario.index(p.follower), 1.0) for p in scenario.controller.pairs]
    return Graph.from_edges(len(scenario.robots), edges)


def _pairs(scenario):
    """(f, l, D_d, α_d) of the scenario's pairs, in pair order: two (P,) int and two (P,) float arrays."""
    pairs = scenario.controller.pairs
    return (np.array([scenario.index(p.follower) for p in pairs], dtype=np.intp),
            np.array([scenario.index(p.leader) for p in pairs], dtype=np.intp),
            np.array([float(p.distance) for p in pairs]), np.array([float(p.angle) for p in pairs]))


def _follower_series(scenario, arrays) -> dict:
    """Per tick, every pair's e_D and e_α (T, P)."""
    f, l, D_d, alpha_d = _pairs(scenario)
    D, _, alpha, _ = pair_geometry(arrays["pose"], f, l)
    e_D, e_a = pair_errors(D, alpha, D_d, alpha_d)
    return {"e_D": e_D, "e_alpha": e_a}


def _follower_summary(scenario, t, series) -> dict:
    e_D, e_a = series["e_D"], series["e_alpha"]
    return {"followers": {
        p.follower: {
            "distance_error": float(abs(e_D[-1, i])),
            "angle_error": float(abs(e_a[-1, i])),
            "convergence_time_distance": convergence_time(t, e_D[:, i], FLOOR_DISTANCE),
            "convergence_time_angle": convergence_time(t, e_a[:, i], FLOOR_ANGLE),
        }
        for i, p in enumerate(scenario.controller.pairs)
    }}


# Per follower (SPEC §7): the final |e_D| and |e_α| and when each settled.
follower_metrics = SeriesMetrics(_follower_series, _follower_summary)


def follower_findings(km, pm) -> list[str]:
    """The comparison report's sentence per follower: final distance and angle errors and how
    their convergence times differ (kinematic → physics)."""
    fk, fp = km.get("followers") or {}, pm.get("followers") or {}
    out = []
    for f, b in fp.items():
        a = fk.get(f, {})
        s = (f"{f}: final distance error {wording.length_or(a.get('distance_error'))} → "
             f"{wording.length_or(b.get('distance_error'))}, angle error {wording.angle_or(a.get('angle_error'))} → "
             f"{wording.angle_or(b.get('angle_error'))}")
        s += wording.convergence(a, b, ("convergence_time_distance", "distance"), ("convergence_time_angle", "angle"))
        out.append(s + " (kinematic → physics).")
    return out


_FIGURES = {  # key: (quantity, what, paper figure, y label, desired-value symbol)
    "distances": ("D", "distances D to the pair leader and desired D_d", "cf. paper Fig. 16", "D (m)", "D_d"),
    "distance_errors": ("e_D", "distance errors e_D = D_d − D", "cf. paper Fig. 17", "e_D (m)", None),
    "angles": ("alpha", "deviation angles α and desired α_d", "cf. paper Fig. 18", "α (rad)", "α_d"),
    "angle_errors": ("e_alpha", "angle errors e_α = wrap(α_d − α)", "cf. paper Fig. 19", "e_α (rad)", None),
}


def _pair_figure(key: str):
    quantity, what, paper, ylabel, symbol = _FIGURES[key]

    def build(scenario) -> TimeSeries:
        """Figure `key` of the pairs (paper Figs. 16–19): D, e_D, α or e_α of every pair over time,
        computed from the recorded pose (D without the controller's d_min guard)."""
        f, l, D_d, alpha_d = _pairs(scenario)

        def values(arrays):
            D, _, alpha, _ = pair_geometry(arrays["pose"], f, l)
            e_D, e_a = pair_errors(D, alpha, D_d, alpha_d)
            return {"D": D, "e_D": e_D, "alpha": alpha, "e_alpha": e_a}[quantity]

        desired = {"D_d": D_d, "α_d": alpha_d}.get(symbol, ())
        refs = tuple((float(v), f"{symbol} {scenario.names[i]}", int(i)) for v, i in zip(desired, f))
        pairs = ", ".join(f"{p.follower}←{p.leader}" for p in scenario.controller.pairs)
        return TimeSeries(what, ylabel, tuple(int(i) for i in f), values, refs, paper,
                          legend_title=f"follower [backend]; pairs {pairs}")

    return build


def slots_overlay(scenario) -> Overlay:
    """Each follower's desired slot relative to its pair leader (`geometry.pair_slots`)."""
    f, l, D_d, alpha_d = _pairs(scenario)
    return Overlay(f, lambda pose: pair_slots(pose, f, l, D_d, alpha_d))


def pairs_table(scenario, arrays) -> list:
    """pairs.csv: one row per (tick, pair), `t, tick, follower, leader, D, phi, alpha, beta, D_d,
    alpha_d, e_D, e_alpha` (SPEC §5.2; paper eqs. 9–12)."""
    t, names = np.asarray(arrays["t"], dtype=float), scenario.names
    f_idx, l_idx, D_d, a_d = _pairs(scenario)
    D, phi, alpha, beta = pair_geometry(arrays["pose"], f_idx, l_idx)
    e_D, e_a = pair_errors(D, alpha, D_d, a_d)
    T1, P = D.shape
    flat = lambda a: np.asarray(a).reshape(-1).tolist()  # noqa: E731
    tile = lambda v: np.tile(np.asarray(v), T1).tolist()  # noqa: E731
    cols = [np.repeat(t, P).tolist(), np.repeat(np.arange(T1), P).tolist(),
            tile([names[i] for i in f_idx]), tile([names[i] for i in l_idx]),
            flat(D), flat(phi), flat(alpha), flat(beta), tile(D_d), tile(a_d), flat(e_D), flat(e_a)]
    header = ["t", "tick", "follower", "leader", "D", "phi", "alpha", "beta", "D_d", "alpha_d", "e_D", "e_alpha"]
    return [("pairs.csv", header, cols)]


def follower_columns(columns) -> list[str]:
    """Every follower's final distance and angle error."""
    return sorted(c for c in columns if c.startswith("followers.") and c.endswith((".distance_error", ".angle_error")))


def follower_summary(metrics) -> list[tuple[str, str]]:
    """Each follower's final distance and angle error, for the summary after `mjformation run`."""
    return [(f"{name} error", f"{m['distance_error']:.3g} m, {m['angle_error']:.3g} rad")
            for name, m in (metrics.get("followers") or {}).items()
            if isinstance(m, dict) and isinstance(m.get("distance_error"), (int, float))
            and isinstance(m.get("angle_error"), (int, float))]


@dataclass(frozen=True)
class PairTracking(Tracking):
    """`Tracking` of the followers against their pair leaders, with the pairs' D_d and α_d."""

    D_d: np.ndarray | None = None
    alpha_d: np.ndarray | None = None


def pair_tracking(scenario, followers) -> PairTracking:
    """Each follower against its pair leader; the error is (e_D, e_α) of SPEC §5.2 (true distance)."""
    pair_of = {p.follower: p for p in scenario.controller.pairs}
    pairs = [pair_of[scenario.names[i]] for i in followers]
    ref = np.array([scenario.index(p.leader) for p in pairs], dtype=np.intp)
    D_d = np.array([p.distance for p in pairs], dtype=float)
    alpha_d = np.array([p.angle for p in pairs], dtype=float)

    def error(state) -> np.ndarray:
        D, _, alpha, _ = pair_geometry(state.pose, followers, ref)
        return np.column_stack(pair_errors(D, alpha, D_d, alpha_d))

    return PairTracking(ref, error, policy=lphi_policy, D_d=D_d, alpha_d=alpha_d)


def lphi_policy(task):
    """The l–φ law (the scenario's gains and guards) as a policy on `mjformation.env` observations.

    In the pair leader's frame the leader is at (0, 0, 0) and the follower at `relative_pose`;
    the law depends only on relative geometry, so this is the law on the true poses.
    """
    if not isinstance(task.scenario.controller, LphiConfig):
        raise ValueError(f"lphi_policy needs an lphi scenario, this one is {task.scenario.controller.type!r}")
    cfg, tracking = task.scenario.controller, task.tracking
    p_l = np.zeros((task.nf, 3))

    def policy(time_step):
        obs = time_step.observation
        v, w, _, _ = lphi_pairs(obs["relative_pose"], p_l, obs["leader_velocity"][:, 0], tracking.D_d,
                                tracking.alpha_d, cfg.k_v, cfg.k_w, cfg.cos_eps, cfg.d_min)
        return np.column_stack([v, w])

    return policy


LPHI = register(ControllerType(
    "lphi", LphiConfig, Lphi, uses_graph=False, check=check_pairs, links=pair_links, metrics=follower_metrics,
    figures={key: _pair_figure(key) for key in _FIGURES}, overlay=slots_overlay, tables=pairs_table,
    sweep_metrics=follower_columns, tracking=pair_tracking, summary=follower_summary,
    findings=follower_findings,
))
