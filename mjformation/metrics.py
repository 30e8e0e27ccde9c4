"""Scalar metrics of a run (SPEC §7): pure functions of the Result arrays.

Every value is JSON-safe: no NaN or inf (undefined values are None → `null`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from ._kernels import agreement_errors
from .channel import LinkMetrics
from .geometry import wrap
from .obstacles import ObstacleSet, clearance_series
from .safety import safety_metrics
from .streaming import ClosestPairs, PairwiseSum

FLOOR_DISTANCE = 1e-3  # m
FLOOR_ANGLE = 1e-3  # rad
FLOOR_SPEED = 1e-3  # m/s
CONTACT_SLACK = 0.005  # m: a footprint this close to an obstacle counts as MuJoCo's contact (penetration, margin)
AGREEMENT_KEYS = ("heading_disagreement", "speed_disagreement", "convergence_time_heading", "convergence_time_speed")


def convergence_time(t: np.ndarray, e: np.ndarray, floor: float) -> float | None:
    """First tick after which |e| stays within max(0.05 · max|e|, floor) to the end.

    None if it never settles, or if it settles less than one second before the run ends.
    """
    a = np.abs(np.asarray(e, dtype=float))
    if len(a) == 0 or not np.isfinite(a).all():
        return None
    band = max(0.05 * float(a.max()), floor)
    outside = np.flatnonzero(a > band)
    first = 0 if len(outside) == 0 else int(outside[-1]) + 1
    if first >= len(a) or t[-1] - t[first] < 1.0 - 1e-9:
        return None
    return float(t[first])


def finite(x) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def min_separation(t, pose, names) -> dict | None:
    """Smallest centre distance between any two robots over the run, with the pair and the time
    (the first tick at which it occurs; of equal pairs at that tick, the one of the lowest indices):
    `streaming.ClosestPairs` over every tick."""
    pairs = ClosestPairs(pose.shape[1])
    pairs.add(pose)
    return _separation(pairs, t, names)


def _separation(pairs: ClosestPairs, t, names) -> dict | None:
    best = pairs.closest() if len(t) else None
    if best is None:
        return None
    dist, i, j, k = best
    return {"distance": dist, "pair": [str(names[i]), str(names[j])], "t": float(t[k])}


@dataclass(frozen=True)
class SeriesMetrics:
    """Metrics of every tick in two steps, so that a run can measure them as it goes: `series(
    scenario, arrays)` → {name: array with one row per tick}, computed row by row (any block of
    consecutive ticks gives the rows of the whole run), and `summary(scenario, t, series)` →
    metrics.json entries from the series of every tick. Called on a run's arrays, it is both."""

    series: Callable[[Any, Mapping[str, np.ndarray]], dict]
    summary: Callable[[Any, np.ndarray, Mapping[str, np.ndarray]], dict]

    def __call__(self, scenario, arrays) -> dict:
        return self.summary(scenario, arrays["t"], self.series(scenario, arrays))


class TickMetrics:
    """The metrics every run has (saturation, control effort, minimum separation), the controller
    type's where they are SeriesMetrics and a communication model's (`channel.LinkMetrics`),
    accumulated over blocks of consecutive ticks
    (`add`) and given by `entries` (the first entries of metrics.json, in their order).

    The values are those of the arrays of every tick at once, to the last bit, whatever the blocks:
    counts for the saturation, NumPy's pairwise sum for the effort (`streaming.PairwiseSum`), the
    grid search for the separation, the controller's per-tick series kept (a few numbers a tick)
    for its summary. A run that stopped early sums its effort over the tree of the whole planned
    run (the ticks not run count 0), so that it does not depend on how the run was recorded."""

    def __init__(self, scenario):
        n = len(scenario.robots)
        self.scenario, self.n, self.k = scenario, n, 0
        self.saturated = np.zeros(n, dtype=np.int64)
        self.effort = PairwiseSum(scenario.ticks * n * 2, square=True)  # the held commands of ticks 0 … T − 1
        self.pairs = ClosestPairs(n)
        kind = scenario.controller_type.metrics
        self.controller = kind if isinstance(kind, SeriesMetrics) else None
        self._series: dict[str, list] = {}
        # a communication model's link records (`channel` arrays), planned for every tick of the run
        self.links = LinkMetrics(len(scenario.links.src), scenario.ticks + 1) if scenario.communication else None
        self._applied_last = None  # the newest tick's command: held over the next interval, if there is one

    @staticmethod
    def streams(scenario) -> bool:
        """Whether the controller type's metrics can be accumulated tick by tick."""
        return isinstance(scenario.controller_type.metrics, SeriesMetrics)

    def add(self, arrays: Mapping[str, np.ndarray]) -> None:
        """Feed the next consecutive ticks: `pose`, `applied`, `vel`, `saturated` (and a channel's
        `link_delivered`, `link_age`) with one row a tick."""
        rows = len(arrays["pose"])
        if rows == 0:
            return
        self.saturated += np.count_nonzero(arrays["saturated"], axis=0)
        if self._applied_last is not None:
            self.effort.add(self._applied_last)
        self.effort.add(arrays["applied"][:-1])
        self._applied_last = np.array(arrays["applied"][-1])
        self.pairs.add(arrays["pose"])
        if self.links is not None:
            self.links.add(arrays)
        if self.controller is not None:
            for key, value in self.controller.series(self.scenario, arrays).items():
                self._series.setdefault(key, []).append(value)
        self.k += rows

    def entries(self, t: np.ndarray, arrays: Mapping[str, np.ndarray] | None = None) -> dict:
        """The metrics of the ticks fed (`t` their times); `arrays` (every tick) serve a controller
        type whose metrics are not SeriesMetrics."""
        sc, names = self.scenario, list(self.scenario.names)
        per_robot = self.saturated / self.k  # counts of 0/1: exact, as NumPy's mean of each column
        out: dict = {"saturation_fraction": {
            "total": float(self.saturated.sum() / (self.k * self.n)),
            "per_robot": {n: float(per_robot[i]) for i, n in enumerate(names)},
        }}
        # ∫ (v² + w²) dt with the zero-order hold: the command at t_k is held over [t_k, t_{k+1}).
        out["control_effort"] = float(self.effort.total() * sc.control_dt)
        out["min_separation"] = _separation(self.pairs, t, names)
        if self.controller is not None:
            series = {key: np.concatenate(parts) for key, parts in self._series.items()}
            out.update(self.controller.summary(sc, t, series))
        else:
            out.update(sc.controller_type.metrics(sc, arrays))
        if self.links is not None:
            out["communication"] = self.links.entries(names, sc.links.src, sc.links.dst)
        return out


def compute(result, every_tick: TickMetrics | None = None, t: np.ndarray | None = None) -> dict:
    """metrics.json content for a Result (status and provenance are added by results.metrics_of).

    `every_tick`: the run's TickMetrics, fed every tick while it ran, and `t` the times of those
    ticks, where its arrays hold only the recorded ticks (`record_dt`; the loop streams only runs
    whose other metrics are empty). A diverged run's last ticks may hold huge values: their
    overflow to inf is expected here and becomes `null` (json_safe), so NumPy's warnings about it
    would only add noise to the one `error:` line."""
    with np.errstate(all="ignore"):
        return _compute(result, every_tick, t)


def _compute(result, every_tick: TickMetrics | None, t: np.ndarray | None) -> dict:
    sc, a = result.scenario, result.arrays
    t, pose = a["t"] if t is None else t, a["pose"]
    names = list(sc.names)
    if len(t) == 0:
        return {}
    if every_tick is None:
        every_tick = TickMetrics(sc)
        every_tick.add(a)
    out = every_tick.entries(t, a)  # saturation, effort, separation and the controller type's (SPEC §7)
    out.update(physics_metrics(result))
    out.update(obstacle_metrics(result))
    guard = safety_metrics(a, names)
    if guard is not None:
        out["safety"] = guard
    if "measured_pose" in a:  # odometry / noisy sensing: how far the estimate drifted from the truth
        drift = np.hypot(*(a["measured_pose"][:, :, :2] - pose[:, :, :2]).transpose(2, 0, 1))
        out["odometry_drift"] = {"final": {n: float(drift[-1, i]) for i, n in enumerate(names)},
                                 "max": float(drift.max())}
    return out


def _agreement_series(scenario, arrays) -> dict:
    """Per tick, the largest |wrap(θ_f − θ_L)| and |v_f − v_L| over the followers (one compiled
    pass: `np.max(np.abs(wrap(θ_f − θ_L)), axis=1)` to the bit)."""
    pose = np.ascontiguousarray(arrays["pose"], dtype=np.float64)
    vel = np.ascontiguousarray(arrays["vel"], dtype=np.float64)
    if pose.shape[1] < 2:  # a leader alone: nothing to agree with
        return {}
    e_th, e_v = np.empty(len(pose)), np.empty(len(pose))
    agreement_errors(pose, vel, scenario.index(scenario.leader.robot), e_th, e_v)
    return {"heading": e_th, "speed": e_v}


def _agreement_summary(scenario, t, series) -> dict:
    if not series:
        return dict.fromkeys(AGREEMENT_KEYS)
    e_th, e_v = series["heading"], series["speed"]
    return {
        "heading_disagreement": float(e_th[-1]),
        "speed_disagreement": float(e_v[-1]),
        "convergence_time_heading": convergence_time(t, e_th, FLOOR_ANGLE),
        "convergence_time_speed": convergence_time(t, e_v, FLOOR_SPEED),
    }


# How far the followers are from the leader's heading and speed (SPEC §7, the consensus metrics): the
# largest |wrap(θ_f − θ_L)| and |v_f − v_L| over the followers at the end, and when each settled.
# The default metrics of a controller type.
agreement = SeriesMetrics(_agreement_series, _agreement_summary)



def physics_metrics(result) -> dict:
    """Wheel energy, slip and robot–robot contacts, where the backend recorded them."""
    a, sc = result.arrays, result.scenario
    if "wheel_torque" not in a or len(a["t"]) == 0:
        return {}
    out = {
        "wheel_energy": wheel_energy(a),
        "slip_lateral_rms": float(np.sqrt(np.mean(a["slip_lat"] ** 2))),
        "slip_lateral_max": float(np.max(np.abs(a["slip_lat"]))),
        "slip_longitudinal_rms": float(np.sqrt(np.mean(a["slip_long"] ** 2))),
        "slip_longitudinal_max": float(np.max(np.abs(a["slip_long"]))),
    }
    if "contacts" in a:
        contact_ticks = np.flatnonzero(a["contacts"] > 0)
        out["robot_contacts"] = {
            "ticks": int(len(contact_ticks)),
            "first_t": float(a["t"][contact_ticks[0]]) if len(contact_ticks) else None,
            "pairs": contact_pairs(a, list(sc.names)),
        }
    return out


def wheel_energy(a: dict) -> float:
    """Σ over wheels of ∫ |τ ω| dt (J): the recorded per-tick energies (summed at the physics rate)."""
    return float(np.sum(a["wheel_energy"]))


def contact_pairs(a: dict, names: list[str]) -> list[list[str]]:
    """Robot pairs that touched at some tick, from the `contact_with` record (robot index or −1)."""
    if "contact_with" not in a:
        return []
    touch = a["contact_with"]
    pairs = set()
    ks, i = np.nonzero(touch >= 0)
    for r, s in zip(i.tolist(), touch[ks, i].tolist()):
        pairs.add(tuple(sorted((r, int(s)))))
    return [[names[p], names[q]] for p, q in sorted(pairs)]


def json_safe(x):
    """Replace NaN/inf by None everywhere in nested metric data."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return finite(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def flatten(tree: dict, prefix: str = "") -> dict:
    """Nested dicts → {dotted.key: leaf}; lists, None and other leaves are kept as they are."""
    out = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def flatten_metrics(metrics: dict) -> dict:
    """A run's metrics as one table row {dotted.key: scalar}: provenance dropped, lists of names
    joined ("F1-F2", pairs "F1-F2;F1-L"), None kept (an empty cell). Used by sweep.csv and the
    comparison report's metrics table."""
    return {key: _joined(value) if isinstance(value, (list, tuple)) else value
            for key, value in flatten({k: v for k, v in metrics.items() if k != "provenance"}).items()}


def _joined(names: list | tuple) -> str:
    if all(isinstance(x, (list, tuple)) for x in names):
        return ";".join("-".join(map(str, x)) for x in names)
    return "-".join(map(str, names))


def obstacle_metrics(result) -> dict:
    """metrics.json's obstacle entries: `min_clearance` (smallest footprint–obstacle gap: distance,
    robot, obstacle, t) on both backends, and `obstacle_contacts` (ticks, first_t, pairs): MuJoCo's
    chassis–obstacle contacts on physics, footprint overlap (gap 0) on the kinematic backend.

    `pairs` lists every robot–obstacle pair that touched. On physics the record keeps each robot's
    lowest-index obstacle per tick and the number of touching pairs; where a tick counts more pairs
    than robots, the others are the pairs whose footprints are within CONTACT_SLACK of touching."""
    sc, a = result.scenario, result.arrays
    if not sc.obstacles or len(a["t"]) == 0:
        return {}
    obs = ObstacleSet.of(sc.obstacles)
    size = np.array([(r.preset.length, r.preset.width) for r in sc.robots])
    t, names = a["t"], list(sc.names)
    pose = a["pose"]
    ok = np.isfinite(pose).all(axis=(1, 2))
    last = len(t) if ok.all() else int(np.argmin(ok))
    gap, robot, obstacle, touching, pairs = clearance_series(pose[:last], size, obs)
    out: dict = {"min_clearance": None}
    if last and np.isfinite(gap).any():
        k = int(np.argmin(np.where(np.isnan(gap), np.inf, gap)))
        out["min_clearance"] = {"distance": float(gap[k]), "robot": names[robot[k]], "obstacle": obs.names[obstacle[k]],
                                "t": float(t[k])}
    if "obstacle_contact_with" in a:
        touching, counts = a["obstacle_contact_with"], a["obstacle_contacts"]
        ticks = np.flatnonzero(counts > 0)
        ks, i = np.nonzero(touching >= 0)
        found = {(int(r), int(touching[k, r])) for k, r in zip(ks.tolist(), i.tolist())}
        more = np.flatnonzero(counts[:last] > (touching[:last] >= 0).sum(axis=1))
        if len(more):
            slack = clearance_series(pose[more], size, obs, slack=CONTACT_SLACK)[4]
            found |= {(int(r), int(o)) for _, r, o in slack.tolist()}
    else:
        ticks = np.flatnonzero((touching >= 0).any(axis=1))
        found = {(int(r), int(o)) for _, r, o in pairs.tolist()}
    out["obstacle_contacts"] = {"ticks": int(len(ticks)), "first_t": float(t[ticks[0]]) if len(ticks) else None,
                                "pairs": [[names[r], obs.names[o]] for r, o in sorted(found)]}
    return out
