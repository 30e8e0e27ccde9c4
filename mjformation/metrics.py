"""Scalar metrics of a run (SPEC §7): pure functions of the Result arrays.

Every value is JSON-safe: no NaN or inf (undefined values are None → `null`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .channel import link_metrics
from .geometry import wrap
from .obstacles import ObstacleSet, clearance_series
from .safety import safety_metrics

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
    (the first tick at which it occurs; of equal pairs at that tick, the one of the lowest indices).

    All pairs at once for small fleets; for large ones a grid search (`_closest_pairs`, compiled):
    O(N) a tick where robots move less than a cell a tick, O(N log N) at worst, whatever the
    fleet's extent, instead of O(N²).
    """
    n = pose.shape[1]
    if n < 2 or len(t) == 0:
        return None
    best = (math.inf, 0, 0, 0)
    if n > 64:
        finite = np.isfinite(pose[:, :, :2]).all(axis=(1, 2))
        last = len(t) if finite.all() else int(np.argmin(finite))  # stop at the first non-finite tick
        if last:
            best = _closest_pairs(pose[:last])
    else:
        iu, ju = np.triu_indices(n, 1)
        chunk = max(1, 2_000_000 // max(1, len(iu)))
        for a in range(0, len(t), chunk):
            p = pose[a : a + chunk, :, :2]
            d = np.hypot(p[:, iu, 0] - p[:, ju, 0], p[:, iu, 1] - p[:, ju, 1])
            k, m = np.unravel_index(np.argmin(d), d.shape)
            if d[k, m] < best[0]:
                best = (float(d[k, m]), int(iu[m]), int(ju[m]), a + int(k))
    dist, i, j, k = best
    if not math.isfinite(dist):
        return None
    return {"distance": dist, "pair": [str(names[i]), str(names[j])], "t": float(t[k])}


@numba.njit(cache=True, nogil=True)
def _closest_pairs(pose):
    """(distance, i, j, tick) of the closest pair over all ticks of `pose` (T, N, ≥2), N ≥ 2.

    Tick 0 starts from an upper bound, the closest of the pairs adjacent in x order or in y order;
    every later tick from the closest distance so far. A pair at most that far apart lies in the
    same or adjacent cells of a grid of cells of that size, so only those pairs are compared, each
    once: with the robots sorted by cell (column-major keys), a robot's own cell and the one above
    it follow it in that order, and the three cells of the next column are found by a pointer that
    only moves forward. The order of the previous tick is re-sorted by insertion (robots change
    cells rarely: O(N) a tick), by a full sort where that would cost more. Cells are at least 2⁻²⁰
    of the fleet's extent, so that cell keys fit in 64 bits."""
    T, N = pose.shape[0], pose.shape[1]
    x, y = pose[0, :, 0], pose[0, :, 1]
    bound = np.inf
    for c in (x, y):
        o = np.argsort(c)
        for m in range(N - 1):
            bound = min(bound, math.hypot(x[o[m]] - x[o[m + 1]], y[o[m]] - y[o[m + 1]]))
    best, a, b, tick = np.inf, 0, 0, 0
    key = np.empty(N, np.int64)
    order = np.arange(N)
    sk = np.empty(N, np.int64)
    for k in range(T):
        limit = bound if k == 0 else best
        if limit <= 0.0 and k > 0:
            break  # two robots on one point: nothing can be closer
        x, y = pose[k, :, 0], pose[k, :, 1]
        x0, y0, x1, y1 = x.min(), y.min(), x.max(), y.max()
        cell = max(limit, max(x1 - x0, y1 - y0) * 2.0**-20)
        if cell <= 0.0:
            cell = 1.0  # every robot on one point
        ny = np.int64((y1 - y0) / cell) + 3
        for i in range(N):
            key[i] = (np.int64((x[i] - x0) / cell) + 1) * ny + np.int64((y[i] - y0) / cell) + 1
        moves, budget = 0, 16 * N
        for q in range(1, N):  # insertion sort of last tick's order
            r, kr, p = order[q], key[order[q]], q - 1
            while p >= 0 and key[order[p]] > kr:
                order[p + 1] = order[p]
                p -= 1
                moves += 1
            order[p + 1] = r
            if moves > budget:
                break
        if moves > budget:
            order = np.argsort(key, kind="mergesort")
        for q in range(N):
            sk[q] = key[order[q]]
        fd, fi, fj = np.inf, 0, 0
        nxt = 0
        for q in range(N):
            i, kq = order[q], sk[q]
            for stop, start in ((kq + 1, q + 1), (kq + ny + 1, -1)):
                if start < 0:  # the next column: cells kq + ny − 1 … kq + ny + 1
                    while nxt < N and sk[nxt] < kq + ny - 1:
                        nxt += 1
                    start = nxt
                r = start
                while r < N and sk[r] <= stop:
                    j = order[r]
                    r += 1
                    d = math.hypot(x[i] - x[j], y[i] - y[j])
                    lo, hi = min(i, j), max(i, j)
                    if d < fd or (d == fd and (lo < fi or (lo == fi and hi < fj))):
                        fd, fi, fj = d, lo, hi
        if fd < best:
            best, a, b, tick = fd, fi, fj, k
    return best, a, b, tick


def compute(result) -> dict:
    """metrics.json content for a Result (status and provenance are added by results.metrics_of).

    A diverged run's last ticks may hold huge values: their overflow to inf is expected here and
    becomes `null` (json_safe), so NumPy's warnings about it would only add noise to the one
    `error:` line."""
    with np.errstate(all="ignore"):
        return _compute(result)


def _compute(result) -> dict:
    sc, a = result.scenario, result.arrays
    t, pose, applied = a["t"], a["pose"], a["applied"]
    names = list(sc.names)
    out: dict = {}
    if len(t) == 0:
        return out
    dt = sc.control_dt
    sat = a["saturated"]
    per_robot = sat.mean(axis=0)  # counts of 0/1 over the same ticks: exact, as each column's mean
    out["saturation_fraction"] = {
        "total": float(sat.mean()),
        "per_robot": {n: float(per_robot[i]) for i, n in enumerate(names)},
    }
    # ∫ (v² + w²) dt with the zero-order hold: the command at t_k is held over [t_k, t_{k+1}).
    held = applied[:-1] if len(t) > 1 else applied[:0]
    out["control_effort"] = float(np.sum(held**2) * dt)
    out["min_separation"] = min_separation(t, pose, names)

    out.update(sc.controller_type.metrics(sc, a))  # what the controller type measures (SPEC §7)
    links = link_metrics(a, names, sc.links.src, sc.links.dst)
    if links is not None:
        out["communication"] = links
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


def agreement(scenario, arrays) -> dict:
    """How far the followers are from the leader's heading and speed (SPEC §7, the consensus
    metrics): the largest |wrap(θ_f − θ_L)| and |v_f − v_L| over the followers at the end, and when
    each settled. The default metrics of a controller type."""
    t, pose, vel = arrays["t"], arrays["pose"], arrays["vel"]
    lead = scenario.index(scenario.leader.robot)
    others = [i for i in range(len(scenario.robots)) if i != lead]
    if not others:  # a leader alone: nothing to agree with
        return dict.fromkeys(AGREEMENT_KEYS)
    e_th = np.max(np.abs(wrap(pose[:, others, 2] - pose[:, [lead], 2])), axis=1)
    e_v = np.max(np.abs(vel[:, others, 0] - vel[:, [lead], 0]), axis=1)
    return {
        "heading_disagreement": float(e_th[-1]),
        "speed_disagreement": float(e_v[-1]),
        "convergence_time_heading": convergence_time(t, e_th, FLOOR_ANGLE),
        "convergence_time_speed": convergence_time(t, e_v, FLOOR_SPEED),
    }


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
