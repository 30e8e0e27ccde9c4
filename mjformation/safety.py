"""The collision-avoidance safety filter: unicycle barrier certificates (Wang, Ames & Egerstedt).

Between the controller's raw command and the wheel limits of SPEC §2 (controller → safety →
limits → backend), the same code on both backends. Robot i is represented by its projected
(look-ahead) point p̃_i = p_i + l (cos θ_i, sin θ_i), a single integrator for l > 0:

    d/dt p̃_i = J_i u_i,   J_i = [[cos θ_i, −l sin θ_i], [sin θ_i, l cos θ_i]],   u_i = (v_i, w_i).

A disc of radius ρ_i around p̃_i contains the robot's footprint when ρ_i ≥ R_i + l (R_i the
radius of the circle around the axle midpoint that contains the footprint), the default. Barriers:

    robot–robot     h_ij = |p̃_i − p̃_j|² − (ρ_i + ρ_j)²
    robot–obstacle  h_io = (s_io + ρ_i)² − (2 ρ_i)²     s_io ≥ 0: signed distance from p̃_i to obstacle o
                    h_io = 2 ρ_i s_io − 3 ρ_i²           s_io < 0: p̃_i inside the obstacle

(outside, the obstacle meets the robot's disc like a mirror image of it across its surface, so h
depends on the gap exactly as between two robots of radius ρ_i; inside, h continues along its
tangent at the surface, so that h increases with s everywhere and the constraint pushes an
embedded robot out rather than in). Each tick the filter returns the command
closest to the controller's û that keeps every barrier's rate above −α(h),

    minimise   Σ_i (v_i − v̂_i)² + l² (w_i − ŵ_i)²       (= Σ |J_i (u_i − û_i)|²)
    subject to ḣ ≥ −α(h) for every pair and obstacle in range,   α(h) = γ h  or  γ h³,

a strictly convex QP with one linear inequality per pair, with a diagonal Hessian: it splits into
independent components, solved exactly without a solver (closed forms for one or two binding
constraints, active-set search up to six, a compiled dual active set up to 64) or with DAQP and
Clarabel beyond (mjformation.qp). This is the certificate of the Robotarium's `create_unicycle_barrier_certificate`
(rps), which solves the same problem in the projected points' velocities: with α cubic and
ρ_i = (safety_radius_rps + l)/2 the commands agree (tests/test_safety.py).

Cost grows with neighbours, not N²: cell lists find the pairs and obstacles within range; beyond
the default range no command within the robots' speed limits could violate the barrier, so those
constraints cannot bind. If the controller's command already satisfies every constraint it is the
solution and no QP is solved; otherwise the QP is solved over a working set of constraints, grown
from the violated ones until its solution satisfies them all (constraint generation: exact). Only
the rows of the working set are written out; the others are listed and tested in place. The
filter keeps its buffers and solver settings (`qp.Workspace`) from tick to tick.

Infeasible QP (possible only when a barrier is already negative: otherwise u = 0 is feasible):
the filter solves the relaxed problem with one slack per constraint, ḣ ≥ −α(h) − s, s ≥ 0,
penalised by qp.SLACK_WEIGHT · Σ s² (the command that violates the constraints least, then the one
closest to û), and counts the tick as infeasible. A solver that stops without an answer (numerical
trouble, not a proof of infeasibility) is recorded apart, as a failure, and answered by the relaxed
problem too. If the solver fails on that, the robots of the problem get the zero command (stop).
The output is always finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np

from . import cells, qp
from .geometry import circumscribed_radius
from .obstacles import ObstacleSet, point_obstacle
from .schema import ScenarioError, check_range, join, option

ACTIVE_TOL = 1e-6  # m/s: a change of the projected point's velocity below this counts as unchanged
DEFAULT_GAIN = 1.0  # γ of the linear class-K function (1/s): low enough that the p3dx can brake (see README)
DEFAULT_PROJECTION = 0.05  # l (m)
BRUTE_FORCE_ROBOTS = 128  # up to this many robots every pair is checked in one compiled loop, beyond a cell list
BRUTE_FORCE_OBSTACLE_PAIRS = 4096  # up to this many robot × obstacle pairs likewise


# physical ranges of the numbers of `safety:` (lower bounds exclusive): (low, high, unit)
SAFETY_RANGES = {"safety_radius": (0.0, 100.0, "m"), "gain": (1e-6, 1e6, "(1/s; cubic: 1/(s m⁴))"),
                 "projection_distance": (0.0, 10.0, "m"), "range": (0.0, 1e4, "m")}


# --- scenario keys --------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class SafetySpec:
    safety_radius: float | None = option(
        None, "radius ρ of each robot's safety disc around its projected point (m); default: the radius of "
        "the circle around the axle midpoint containing the footprint, plus projection_distance")
    gain: float = option(DEFAULT_GAIN, "γ: barrier rate, ḣ ≥ −γ h (linear) or −γ h³ (cubic)")
    projection_distance: float = option(DEFAULT_PROJECTION, "l: how far ahead of the axle midpoint the projected point is (m)")
    class_k: Literal["linear", "cubic"] = option("linear", "α(h) = γ h, or γ h³ (the Robotarium's choice)")
    range: float | None = option(
        None, "gap between safety discs (m) beyond which a pair or an obstacle is ignored; default: the gap beyond "
        "which no command within the robots' speed limits can violate the barrier")
    robots: tuple[str, ...] | None = option(
        None, "robots whose commands the filter may change (default: all); the others are moving obstacles to them")

    def check(self, path: str) -> None:
        for key, (low, high, unit) in SAFETY_RANGES.items():
            value = getattr(self, key)
            if value is not None:
                check_range(join(path, key), value, low, high, unit, open_low=True)
        if self.robots is not None and len(set(self.robots)) != len(self.robots):
            raise ScenarioError(join(path, "robots"), "names a robot twice")


# --- the certificate as pure functions ------------------------------------------------------------


@dataclass(frozen=True)
class Barrier:
    """The constants of one fleet's certificate.

    radius (N,) ρ_i; projection l; gain γ; cubic (α = γ h³) or linear; reach: the largest gap
    between safety discs at which a pair or an obstacle still interacts; filtered (N,) bool: the
    robots whose command may change.
    """

    radius: np.ndarray
    projection: float
    gain: float
    cubic: bool
    reach: float
    filtered: np.ndarray


def projected_points(pose: np.ndarray, l: float) -> np.ndarray:
    """p̃ = (x + l cos θ, y + l sin θ) for every robot: (N, 3) → (N, 2)."""
    return np.column_stack([pose[:, 0] + l * np.cos(pose[:, 2]), pose[:, 1] + l * np.sin(pose[:, 2])])


def quiet_reach(speed: float, radius: float, gain: float, cubic: bool) -> float:
    """The gap g beyond which a pair of discs (radius ρ each, projected points moving at most
    `speed` each) satisfies ḣ ≥ −α(h) for every such motion: |ḣ| ≤ 2d · 2·speed, so g is the
    root of 2d · 2·speed = α(d² − D²) with d = D + g, D = 2ρ. An obstacle (h of the same form in
    the gap, one moving point) is quiet beyond the same gap."""
    D = 2.0 * radius
    S = 2.0 * speed
    if not cubic:
        return (S + np.sqrt(S * S + gain * gain * D * D)) / gain - D
    lo, hi = D, D + 1.0
    while 2.0 * hi * S > gain * (hi * hi - D * D) ** 3:
        hi = D + 2.0 * (hi - D)
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if 2.0 * mid * S > gain * (mid * mid - D * D) ** 3 else (lo, mid)
    return hi - D


def point_speed(max_speed, track, l: float) -> np.ndarray:
    """Largest speed of the projected point for a command within the wheel speed limit:
    |v| + |w| b/2 ≤ v_max bounds |J u|² = v² + l² w² by max(v_max, 2 l v_max / b)²."""
    max_speed = np.asarray(max_speed, dtype=float)
    return np.maximum(max_speed, 2.0 * l * max_speed / np.asarray(track, dtype=float))


@dataclass
class Constraints:
    """The rows of A u ≤ b over all robots (u = (v_0, w_0, v_1, ...)): row r touches robot
    i[r] with coefficients ai[r] and, for a pair, robot j[r] (−1 for an obstacle) with aj[r]."""

    i: np.ndarray
    j: np.ndarray
    ai: np.ndarray
    aj: np.ndarray
    b: np.ndarray
    h: np.ndarray


def constraints(pose: np.ndarray, barrier: Barrier, obstacles=None) -> Constraints:
    """Every constraint of the certificate at one tick, for pairs and obstacles within range.

    Pair (i, j), e = p̃_i − p̃_j:  ḣ = 2eᵀ(J_i u_i − J_j u_j) ≥ −α(h)
        ⇔  −2eᵀJ_i u_i + 2eᵀJ_j u_j ≤ α(h_ij).
    Obstacle o, signed distance s and outward normal n at p̃_i:  ḣ = h'(s) nᵀJ_i u_i ≥ −α(h)
        ⇔  −h'(s) nᵀJ_i u_i ≤ α(h_io)   (h and h' of `obstacle_barrier`).
    Pairs of two unfiltered robots are left out (nothing may change for them).
    """
    ws = qp.Workspace(len(pose), barrier.projection)
    grid = ObstacleCells.of(obstacles, barrier) if isinstance(obstacles, ObstacleSet) else obstacles
    nominal = np.zeros((len(pose), 2))
    _first_pass(pose, nominal, barrier, grid, ws)
    k = _materialise(nominal, barrier, grid, ws)
    return Constraints(ws.I[:k].copy(), ws.J[:k].copy(), ws.AI[:k].copy(), ws.AJ[:k].copy(), ws.b[:k].copy(),
                       ws.H[:k].copy())


@dataclass(frozen=True)
class ObstacleCells:
    """A fleet's obstacles as the filter's kernels read them: `table` (M, 8) one row per obstacle
    (centre x, y, half sizes x, y, cos and sin of the yaw, bound, kind) and, where robot × obstacle
    pairs are many, a cell list of the obstacle centres. With c = the largest ρ plus the reach, an
    obstacle whose bound is at most c is in range of a point only if its centre is within c plus
    the largest such bound, the cells' side, so it is found in the 3 × 3 cells around the point;
    the few larger ones (`large`) are checked against every robot. `centres` (3, ·): the
    cell-listed obstacles' centres and bounds in cell order (contiguous for the kernels' sweeps)."""

    obstacles: ObstacleSet
    table: np.ndarray
    cell: float
    keys: np.ndarray
    order: np.ndarray
    large: np.ndarray
    centres: np.ndarray

    @classmethod
    def of(cls, obstacles: ObstacleSet | None, barrier: Barrier) -> "ObstacleCells | None":
        if obstacles is None or len(obstacles) == 0:
            return None
        c = float(barrier.radius.max()) + barrier.reach
        small = obstacles.bound <= c
        cell = c + float(obstacles.bound[small].max()) if small.any() else 2.0 * c
        keys, order = cells.cells_of(obstacles.center[small], cell)
        listed = np.flatnonzero(small)[order]
        centres = np.ascontiguousarray(np.vstack([obstacles.center[listed].T, obstacles.bound[listed]]))
        return cls(obstacles, _table(obstacles), cell, keys, listed, np.flatnonzero(~small), centres)


def _table(o: ObstacleSet) -> np.ndarray:
    return np.ascontiguousarray(np.column_stack([o.center, o.half, o.cos_yaw, o.sin_yaw, o.bound,
                                                 o.kind.astype(float)]).reshape(-1, 8))


_NO_OBSTACLES = ObstacleSet.of([])
_NO_CELLS = ObstacleCells(_NO_OBSTACLES, np.zeros((0, 8)), 1.0, np.zeros(0, dtype=np.int64),
                          np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp), np.zeros((3, 0)))


# --- one tick: the rows in range, the violated ones, constraint generation ------------------------
#
# The pairs and obstacles in range are listed (PI, PJ: robot i and robot j, or −1 − o for obstacle
# o), but only the rows that matter are written into the table (I, J, AI, AJ, H, b, r, fi, fj,
# work, key = the row's place in the list, kept in list order): first those the controller's
# command violates, then, each round of constraint generation, those the round's solution
# violates. A row can become violated only through a robot whose command changed, so each round
# looks only at the listed rows of those robots: at N = 500 a tick lists ~13,000 rows, of which
# ~10 enter the table.


def _first_pass(pose, nominal, barrier: Barrier, grid: "ObstacleCells | None", ws: qp.Workspace) -> int:
    """`_tick` with every argument, growing the workspace until the tick's list fits; returns the
    number of components left for the solver (0: the tick is done, ws.out holds the answer)."""
    pose = np.ascontiguousarray(pose, dtype=float)
    while True:
        count, nbig = _tick(pose, nominal, *_tick_arguments(barrier, grid, ws))
        if count <= ws.rows:
            return nbig
        ws.ensure(count)
        ws.round[1] = 0


def _tick_arguments(barrier: Barrier, grid: "ObstacleCells | None", ws: qp.Workspace) -> tuple:
    """`_tick`'s arguments after the pose and the command: the fleet's constants and the
    workspace's buffers, gathered once and kept while none of them changes (gathering them costs
    more than a small fleet's tick)."""
    sizes = (ws.rows, ws.n, MAX_ROUNDS, qp.COMPILED_ROWS, BRUTE_FORCE_ROBOTS, BRUTE_FORCE_OBSTACLE_PAIRS)
    cached = ws.tick_arguments
    if cached is not None and cached[0] is barrier and cached[1] is grid and cached[2] == sizes:
        return cached[3]
    g = grid if grid is not None else _NO_CELLS
    use_grid = grid is not None and ws.n * len(g.table) > BRUTE_FORCE_OBSTACLE_PAIRS
    args = (barrier.radius, barrier.filtered, barrier.projection, barrier.reach, barrier.gain, barrier.cubic,
            ws.n <= BRUTE_FORCE_ROBOTS, g.table, use_grid, g.cell, g.keys, g.order, g.large, g.centres,
            np.empty(len(g.table), dtype=np.intp), MAX_ROUNDS,
            qp.COMPILED_ROWS, VIOLATION_TOL, ACTIVE_TOL, ws.pts, ws.cs, ws.vel, ws.sorted, ws.cand, ws.keys,
            ws.order_n, ws.PI, ws.PJ, ws.key, ws.listed, ws.I, ws.J, ws.AI, ws.AJ, ws.H, ws.b, ws.fi, ws.fj, ws.r,
            ws.work, ws.parent, ws.slot, ws.comp, ws.start, ws.order, ws.delta, ws.big, ws.moved, ws.dirty, ws.redo,
            ws.mult, ws.out, ws.active, ws.correction, ws.counts, ws.round)
    ws.tick_arguments = (barrier, grid, sizes, args)
    return args


def _resume(nominal, barrier: Barrier, grid: "ObstacleCells | None", ws: qp.Workspace) -> int:
    """Constraint generation on from the solver's answer: the number of components left for the
    solver in the next round, 0 when the round's answer satisfies every row."""
    g = grid if grid is not None else _NO_CELLS
    return _rounds(True, nominal, barrier.radius, barrier.filtered, barrier.projection, barrier.gain, barrier.cubic,
                   g.table, MAX_ROUNDS, qp.COMPILED_ROWS, VIOLATION_TOL, ws.pts, ws.cs, ws.vel, ws.PI, ws.PJ, ws.key,
                   ws.listed, ws.I, ws.J, ws.AI, ws.AJ, ws.H, ws.b, ws.fi, ws.fj, ws.r, ws.work, ws.parent, ws.slot,
                   ws.comp, ws.start, ws.order, ws.delta, ws.big, ws.moved, ws.dirty, ws.redo, ws.mult, ws.counts,
                   ws.round)


def _materialise(nominal, barrier: Barrier, grid: "ObstacleCells | None", ws: qp.Workspace) -> int:
    """Write every listed row into the table (in list order, all in the working set); returns
    their number."""
    g = grid if grid is not None else _NO_CELLS
    return _write_all(nominal, barrier.radius, barrier.filtered, barrier.projection, barrier.gain, barrier.cubic,
                      g.table, ws.pts, ws.cs, ws.PI, ws.PJ, ws.key, ws.listed, ws.I, ws.J, ws.AI, ws.AJ, ws.H, ws.b,
                      ws.fi, ws.fj, ws.r, ws.work, ws.round)


@numba.njit(cache=True, nogil=True, inline="always")
def _pair_coefficients(i, j, pts, cs, nominal, rho, l, gain, cubic):
    """Pair (i, j)'s row: (h, gradient for robot i (−2e times J_i), for robot j (+2e times J_j),
    b = α(h), r = b − A û, the row in δ = u − û)."""
    ex, ey = pts[i, 0] - pts[j, 0], pts[i, 1] - pts[j, 1]
    D = rho[i] + rho[j]
    h = ex * ex + ey * ey - D * D
    c, s = cs[i, 0], cs[i, 1]
    ai0, ai1 = -2.0 * (ex * c + ey * s), -2.0 * l * (ey * c - ex * s)
    c, s = cs[j, 0], cs[j, 1]
    aj0, aj1 = 2.0 * (ex * c + ey * s), 2.0 * l * (ey * c - ex * s)
    b = gain * (h * h * h if cubic else h)
    lhs = ai0 * nominal[i, 0] + ai1 * nominal[i, 1]
    lhs += aj0 * nominal[j, 0] + aj1 * nominal[j, 1]
    return h, ai0, ai1, aj0, aj1, b, b - lhs


@numba.njit(cache=True, nogil=True, inline="always")
def _clearly_kept(b, ex, ey, dvx, dvy, bound):
    """Whether a pair's slack α(h) + 2eᵀ(J_i u_i − J_j u_j) = b + 2 eᵀ dv is positive by a margin far
    above the rounding of the row's own slack (`bound`: |v| + l|w| summed over the pair's robots,
    which bounds every term)."""
    return b + 2.0 * (ex * dvx + ey * dvy) > 1e-9 * (abs(b) + 4.0 * (abs(ex) + abs(ey)) * bound)


@numba.njit(cache=True, nogil=True, inline="always")
def _obstacle_coefficients(i, sd, nx, ny, cs, nominal, rho, l, gain, cubic):
    """The row of robot i and an obstacle at signed distance sd, normal n: (h, gradient −h'(s) n
    times J_i, 0, 0, b = α(h), r = b − A û)."""
    h, slope = obstacle_barrier(sd, rho[i])
    gx, gy = -slope * nx, -slope * ny
    c, s = cs[i, 0], cs[i, 1]
    ai0, ai1 = gx * c + gy * s, l * (gy * c - gx * s)
    b = gain * (h * h * h if cubic else h)
    lhs = ai0 * nominal[i, 0] + ai1 * nominal[i, 1]
    return h, ai0, ai1, 0.0, 0.0, b, b - lhs


@numba.njit(cache=True, nogil=True, inline="always")
def _store(q, i, j, h, ai0, ai1, aj0, aj1, b, rq, fiq, fjq, I, J, AI, AJ, H, B, fi, fj, r):
    """Write one row into table slot q."""
    I[q], J[q], H[q], B[q], r[q] = i, j, h, b, rq
    AI[q, 0], AI[q, 1], AJ[q, 0], AJ[q, 1] = ai0, ai1, aj0, aj1
    fi[q], fj[q] = fiq, fjq


@numba.njit(cache=True, nogil=True)
def _sort_indices(a, n):
    """Sort a[:n] in place: by insertion for the few obstacles a robot has near it (a library
    sort's set-up costs more than that), else numpy's."""
    if n > 32:
        a[:n].sort()
        return
    for p in range(1, n):
        v, q = a[p], p - 1
        while q >= 0 and a[q] > v:
            a[q + 1] = a[q]
            q -= 1
        a[q + 1] = v


@numba.njit(cache=True, nogil=True, inline="always")
def _centres_near(i, o, pts, rho, reach, obs):
    """Whether robot i's projected point is near enough obstacle o's centre for the shape to be in
    range: within ρ_i + reach + the obstacle's bound."""
    dx, dy = pts[i, 0] - obs[o, 0], pts[i, 1] - obs[o, 1]
    far = rho[i] + reach + obs[o, 6]
    return dx * dx + dy * dy <= far * far


@numba.njit(cache=True, nogil=True, inline="always")
def _signed_distance(x, y, obs, o):
    return point_obstacle(x, y, int(obs[o, 7]), obs[o, 0], obs[o, 1], obs[o, 2], obs[o, 3], obs[o, 4], obs[o, 5])


@numba.njit(cache=True, nogil=True)
def _listed_row(p, PI, PJ, pts, cs, nominal, rho, filt, l, gain, cubic, obs):
    """List entry p's row: (i, j (−1 for an obstacle), h, a_i, a_j, b, r, fi, fj). Its
    arguments are read-only and it is called once per row outside the hot loops."""
    i, j = PI[p], PJ[p]
    if j >= 0:
        h, ai0, ai1, aj0, aj1, b, rq = _pair_coefficients(i, j, pts, cs, nominal, rho, l, gain, cubic)
        return i, j, h, ai0, ai1, aj0, aj1, b, rq, filt[i], filt[j]
    x, y = pts[i, 0], pts[i, 1]
    o = -1 - j
    sd, nx, ny = point_obstacle(x, y, int(obs[o, 7]), obs[o, 0], obs[o, 1], obs[o, 2], obs[o, 3], obs[o, 4], obs[o, 5])
    h, ai0, ai1, aj0, aj1, b, rq = _obstacle_coefficients(i, sd, nx, ny, cs, nominal, rho, l, gain, cubic)
    return i, -1, h, ai0, ai1, aj0, aj1, b, rq, True, False


@numba.njit(cache=True, nogil=True)
def _write_all(nominal, rho, filt, l, gain, cubic, obs, pts, cs, PI, PJ, key, listed, I, J, AI, AJ, H, B, fi, fj, r,
               work, state):
    """Every listed row into the table, in list order, all in the working set (see `_materialise`)."""
    P = state[2]
    for p in range(P):
        i, j, h, ai0, ai1, aj0, aj1, b, rq, fiq, fjq = _listed_row(p, PI, PJ, pts, cs, nominal, rho, filt, l, gain,
                                                                    cubic, obs)
        _store(p, i, j, h, ai0, ai1, aj0, aj1, b, rq, fiq, fjq, I, J, AI, AJ, H, B, fi, fj, r)
        key[p], listed[p], work[p] = p, True, True
    state[1] = P
    return P


@numba.njit(cache=True, nogil=True)
def _tick(pose, nominal, rho, filt, l, reach, gain, cubic, brute, obs, use_grid, ocell, okeys, oorder, olarge, ocentres,
          ocand,
          max_rounds, dual_rows, violation_tol, active_tol, pts, cs, vel, srt, cand, keys, order, PI, PJ, key,
          listed, I, J, AI, AJ, H, B, fi, fj, r, work, parent, label, comp, start, qorder, delta, big, moved, dirty,
          redo, mult, out, active, correction, counts, state):
    """One tick up to the solver: list the rows in range, write the violated ones, and run
    constraint generation while every component has a closed form. Returns (list length,
    components left for the solver): a length beyond the buffers asks for larger ones (nothing
    else is done); 0 components: the tick is done, out/active/correction hold the answer.

    state: (round, table rows, list length, components of the last round). pts and cs (N, 2)
    receive the projected points and (cos θ, sin θ)."""
    n, cap = pose.shape[0], PI.shape[0]
    for q in range(state[1]):  # the last tick's table leaves the list
        listed[key[q]] = False
    state[0], state[1], state[3] = 0, 0, 0
    for i in range(n):
        co, si = math.cos(pose[i, 2]), math.sin(pose[i, 2])
        cs[i, 0], cs[i, 1] = co, si
        pts[i, 0], pts[i, 1] = pose[i, 0] + l * co, pose[i, 1] + l * si
        v, w = nominal[i, 0], nominal[i, 1]
        vel[i, 0], vel[i, 1], vel[i, 2] = co * v - l * si * w, si * v + l * co * w, abs(v) + l * abs(w)
    # A pair listed in range gets its row written only if the controller's command may violate
    # it: r = α(h) + 2eᵀ(J_i û_i − J_j û_j) from the projected velocities `vel` (J û, and |v| + l|w|
    # which bounds every term) clears most pairs in a few operations; the margin is far above the
    # rounding by which this r and the row's own (`_pair_coefficients`) can differ.
    P, K = 0, 0
    if brute:
        for i in range(n):
            xi, yi, ri, fi_ = pts[i, 0], pts[i, 1], rho[i] + reach, filt[i]
            for j in range(i + 1, n):
                ex, ey = xi - pts[j, 0], yi - pts[j, 1]
                cut = ri + rho[j]  # |e| − (ρ_i + ρ_j) ≤ reach, squared
                if ex * ex + ey * ey <= cut * cut and (fi_ or filt[j]):
                    if P < cap:
                        PI[P], PJ[P] = i, j
                        D = rho[i] + rho[j]
                        h = ex * ex + ey * ey - D * D
                        b = gain * (h * h * h if cubic else h)
                        dvx, dvy = vel[i, 0] - vel[j, 0], vel[i, 1] - vel[j, 1]
                        if _clearly_kept(b, ex, ey, dvx, dvy, vel[i, 2] + vel[j, 2]):
                            P += 1
                            continue
                        h, ai0, ai1, aj0, aj1, b, rq = _pair_coefficients(i, j, pts, cs, nominal, rho, l, gain, cubic)
                        if rq < 0.0:  # violated by the controller's command: into the table
                            _store(K, i, j, h, ai0, ai1, aj0, aj1, b, rq, filt[i], filt[j], I, J, AI, AJ, H, B, fi, fj,
                                   r)
                            key[K], listed[P] = P, True
                            K += 1
                    P += 1
    else:  # cell list of the projected points, cells as wide as the largest pair cut-off
        cell = 2.0 * rho.max() + reach
        cells.sort_into_cells(pts, cell, keys[:n], order[:n])
        xs, ys, rs, vx, vy, bs, fs = srt[0], srt[1], srt[2], srt[3], srt[4], srt[5], srt[6]
        for u in range(n):  # each point's data in cell order, contiguous for the sweeps below
            p = order[u]
            xs[u], ys[u], rs[u], fs[u] = pts[p, 0], pts[p, 1], rho[p], 1.0 if filt[p] else 0.0
            vx[u], vy[u], bs[u] = vel[p, 0], vel[p, 1], vel[p, 2]
        lo = 0
        while lo < n:  # cell by cell: its own pairs and those with 4 of its 8 neighbours (each pair once)
            hi = lo + 1
            while hi < n and keys[hi] == keys[lo]:
                hi += 1
            cx, cy = cells.coords(xs[lo], ys[lo], cell)
            for part in range(2):  # the cell itself and the one above it, then the column to the right
                if part == 0:
                    a, z = lo, cells.column_range(keys[:n], cx, cy, cy + 1)[1]
                else:
                    a, z = cells.column_range(keys[:n], cx + 1, cy - 1, cy + 1)
                for u in range(lo, hi):
                    xu, yu, ru, fu = xs[u], ys[u], rs[u], fs[u]
                    near = 0
                    for q in range(u + 1 if part == 0 else a, z):  # branch-free: the pairs in range
                        dx, dy = xu - xs[q], yu - ys[q]
                        cut = reach + ru + rs[q]  # |e| − (ρ_i + ρ_j) ≤ reach, squared
                        cand[near] = q
                        near += (dx * dx + dy * dy <= cut * cut) & (fu + fs[q] > 0.0)
                    for t in range(near):
                        q = cand[t]
                        if P < cap:
                            i0, j0 = order[u], order[q]
                            i, j = min(i0, j0), max(i0, j0)
                            PI[P], PJ[P] = i, j
                            # the test of `_clearly_kept` in cell order: e and the velocity difference
                            # both change sign with the pair's order, so their product does not
                            ex, ey = xu - xs[q], yu - ys[q]
                            D = ru + rs[q]
                            h = ex * ex + ey * ey - D * D
                            b = gain * (h * h * h if cubic else h)
                            if not _clearly_kept(b, ex, ey, vx[u] - vx[q], vy[u] - vy[q], bs[u] + bs[q]):
                                h, ai0, ai1, aj0, aj1, b, rq = _pair_coefficients(i, j, pts, cs, nominal, rho, l, gain,
                                                                                  cubic)
                                if rq < 0.0:
                                    _store(K, i, j, h, ai0, ai1, aj0, aj1, b, rq, filt[i], filt[j], I, J, AI, AJ, H, B,
                                           fi, fj, r)
                                    key[K], listed[P] = P, True
                                    K += 1
                        P += 1
            lo = hi
    m = obs.shape[0]
    for i in range(n if m else 0):
        if not filt[i]:
            continue
        if use_grid:  # the obstacles whose centres are close enough: from the 3 × 3 cells, and the large ones
            cx, cy = cells.coords(pts[i, 0], pts[i, 1], ocell)
            near = 0
            for c in range(3):  # a column of cells at a time, branch-free from contiguous centres and bounds
                a, z = cells.column_range(okeys, cx + c - 1, cy - 1, cy + 1)
                for q in range(a, z):
                    dx, dy = pts[i, 0] - ocentres[0, q], pts[i, 1] - ocentres[1, q]
                    far = rho[i] + reach + ocentres[2, q]
                    ocand[near] = oorder[q]
                    near += dx * dx + dy * dy <= far * far
            for q in range(olarge.shape[0]):
                ocand[near] = olarge[q]
                near += _centres_near(i, olarge[q], pts, rho, reach, obs)
            _sort_indices(ocand, near)  # in index order, as without the cell list: the same list, the same answer
        else:
            near = m
        for q in range(near):
            o = ocand[q] if use_grid else q
            if not use_grid and not _centres_near(i, o, pts, rho, reach, obs):  # (the cell list's passed as gathered)
                continue
            sd, nx, ny = _signed_distance(pts[i, 0], pts[i, 1], obs, o)
            if sd - rho[i] > reach:
                continue
            if P < cap:
                h, ai0, ai1, aj0, aj1, b, rq = _obstacle_coefficients(i, sd, nx, ny, cs, nominal, rho, l, gain, cubic)
                PI[P], PJ[P] = i, -1 - o
                if rq < 0.0:
                    _store(K, i, -1, h, ai0, ai1, aj0, aj1, b, rq, True, False, I, J, AI, AJ, H, B, fi, fj, r)
                    key[K], listed[P] = P, True
                    K += 1
            P += 1
    if P > cap:
        for q in range(K):
            listed[key[q]] = False
        return P, 0
    state[1], state[2] = K, P
    if K == 0:  # the controller's command satisfies every row: it is the answer
        for i in range(n):
            out[i, 0], out[i, 1] = nominal[i, 0], nominal[i, 1]
            active[i], correction[i] = False, 0.0
        qp.note_tick(counts, False, 0, 0, 0, False, False)
        return P, 0
    for q in range(K):
        work[q] = True
    if max_rounds == 0:
        _write_all(nominal, rho, filt, l, gain, cubic, obs, pts, cs, PI, PJ, key, listed, I, J, AI, AJ, H, B, fi, fj, r,
                   work, state)
    nbig = _rounds(False, nominal, rho, filt, l, gain, cubic, obs, max_rounds, dual_rows, violation_tol, pts, cs, vel,
                   PI, PJ, key, listed, I, J, AI, AJ, H, B, fi, fj, r, work, parent, label, comp, start, qorder, delta,
                   big, moved, dirty, redo, mult, counts, state)
    if nbig == 0:
        _finish(nominal, delta, l * l, active_tol, out, active, correction)
        qp.note_tick(counts, True, state[3], 0, 0, False, False)
    return P, nbig


@numba.njit(cache=True, nogil=True)
def _rounds(resume, nominal, rho, filt, l, gain, cubic, obs, max_rounds, dual_rows, tol, pts, cs, vel, PI, PJ, key,
            listed, I, J, AI, AJ, H, B, fi, fj, r, work, parent, label, comp, start, qorder, delta, big, moved, dirty,
            redo, mult, counts, state):
    """Rounds of constraint generation over the table (see `_solve`): each round the working set's
    components, those that rows joined solved again (all on the tick's first round, or once every
    listed row joined), the closed-form ones here; a round with components for the solver returns
    their number (listed in `big`); `resume` goes on from the solver's answer to such a round.
    Then the listed rows the answer violates by more than `tol` join the table; none: returns 0.
    After max_rounds rounds every listed row joins."""
    n = moved.shape[0]
    while True:
        K = state[1]
        if not resume:
            fresh = state[0] == 0 or state[0] == max_rounds  # the tick's first round, or every row joined
            count, nbig = qp.closed_form_round(I[:K], J[:K], AI[:K], AJ[:K], fi[:K], fj[:K], r[:K], work[:K], parent,
                                               label, comp, start, qorder, l, delta, big, counts, dual_rows, fresh,
                                               dirty, redo, mult[:K])
            state[3] = count
            if nbig:
                return nbig
        resume = False
        if K == state[2]:  # every listed row is in the table already
            return 0
        for i in range(n):  # projected velocities at u = û + δ, and a bound of every term, as in `_tick`
            dv, dw = delta[i, 0], delta[i, 1]
            moved[i] = dv != 0.0 or dw != 0.0
            v, w = nominal[i, 0] + dv, nominal[i, 1] + dw
            co, si = cs[i, 0], cs[i, 1]
            vel[i, 0], vel[i, 1] = co * v - l * si * w, si * v + l * co * w
            vel[i, 2] = abs(nominal[i, 0]) + abs(dv) + l * (abs(nominal[i, 1]) + abs(dw))
        added = K
        for p in range(state[2]):  # a row changes only through a robot whose command changed
            i, j = PI[p], PJ[p]
            if listed[p] or not (moved[i] or (j >= 0 and moved[j])):
                continue
            if j >= 0:  # a pair the answer certainly keeps: r − A δ = α(h) + 2eᵀ(J_i u_i − J_j u_j) > 0
                ex, ey = pts[i, 0] - pts[j, 0], pts[i, 1] - pts[j, 1]
                D = rho[i] + rho[j]
                h = ex * ex + ey * ey - D * D
                b = gain * (h * h * h if cubic else h)
                dvx, dvy = vel[i, 0] - vel[j, 0], vel[i, 1] - vel[j, 1]
                if _clearly_kept(b, ex, ey, dvx, dvy, vel[i, 2] + vel[j, 2]):
                    continue
            i, j, h, ai0, ai1, aj0, aj1, b, rq, fiq, fjq = _listed_row(p, PI, PJ, pts, cs, nominal, rho, filt, l, gain,
                                                                        cubic, obs)
            v = rq  # r − A δ, over the free robots of the row
            if fiq:
                v -= ai0 * delta[i, 0] + ai1 * delta[i, 1]
            if fjq:
                v -= aj0 * delta[j, 0] + aj1 * delta[j, 1]
            if v < -tol:
                _store(added, i, j, h, ai0, ai1, aj0, aj1, b, rq, fiq, fjq, I, J, AI, AJ, H, B, fi, fj, r)
                key[added], listed[p], work[added], mult[added] = p, True, True, 0.0
                dirty[i] |= fiq
                if j >= 0:
                    dirty[j] |= fjq
                added += 1
        if added == K:
            return 0
        _sort_table(added, key, I, J, AI, AJ, H, B, fi, fj, r, mult)
        state[1] = added
        state[0] += 1
        if state[0] == max_rounds:
            _write_all(nominal, rho, filt, l, gain, cubic, obs, pts, cs, PI, PJ, key, listed, I, J, AI, AJ, H, B, fi,
                       fj, r, work, state)


@numba.njit(cache=True, nogil=True)
def _sort_table(K, key, I, J, AI, AJ, H, B, fi, fj, r, mult):
    """Put the table's first K rows in list order (all are in the working set)."""
    perm = np.argsort(key[:K], kind="mergesort")
    mult[:K] = mult[:K][perm]
    key[:K], I[:K], J[:K], H[:K], B[:K] = key[:K][perm], I[:K][perm], J[:K][perm], H[:K][perm], B[:K][perm]
    AI[:K], AJ[:K], fi[:K], fj[:K], r[:K] = AI[:K][perm], AJ[:K][perm], fi[:K][perm], fj[:K][perm], r[:K][perm]


@numba.njit(cache=True, nogil=True)
def obstacle_barrier(s, rho):
    """The obstacle barrier h(s) and its slope dh/ds at signed distance s of the projected point:
    (s + ρ)² − (2ρ)² outside the obstacle (s ≥ 0), its tangent at the surface, −3ρ² + 2ρ s, inside.
    Increasing in s everywhere (slope ≥ 2ρ), so for a point inside the obstacle the constraint
    still pushes it out, and a deeper point has a more negative barrier."""
    if s >= 0.0:
        return (s + rho) * (s + rho) - 4.0 * rho * rho, 2.0 * (s + rho)
    return 2.0 * rho * s - 3.0 * rho * rho, 2.0 * rho



@dataclass
class Filtered:
    """The filter's answer at one tick: cmd (N, 2) the safe command; active (N,) where it
    differs from the controller's (by more than ACTIVE_TOL in projected-point speed); correction
    (N,) |J_i (u_i − û_i)| (m/s); infeasible: the QP had no solution (relaxed or stopped); failed:
    the solver stopped without an answer (the relaxed answer, or a stop, was used instead)."""

    cmd: np.ndarray
    active: np.ndarray
    correction: np.ndarray
    infeasible: bool
    failed: bool = False



def safe_command(pose: np.ndarray, cmd: np.ndarray, barrier: Barrier, obstacles=None,
                 workspace: qp.Workspace | None = None) -> Filtered:
    """The certificate's command for one tick: closest to `cmd` (N, 2) that keeps every barrier.
    `obstacles`: an ObstacleSet, or its ObstacleCells (the filter's, built once); `workspace` (the
    filter's, reused every tick) defaults to a fresh one."""
    nominal = np.ascontiguousarray(cmd, dtype=float)
    ws = workspace if workspace is not None else qp.Workspace(len(nominal), barrier.projection)
    if isinstance(obstacles, ObstacleSet):
        obstacles = ObstacleCells.of(obstacles, barrier)
    infeasible, failed = _filter(pose, nominal, barrier, obstacles, ws)
    return Filtered(ws.out.copy(), ws.active.copy(), ws.correction.copy(), infeasible, failed)


def _filter(pose, nominal, barrier: Barrier, grid: "ObstacleCells | None", ws: qp.Workspace) -> tuple[bool, bool]:
    """One tick into ws.out, ws.active, ws.correction; returns (infeasible, failed). The common
    tick (no row violated, or every component in closed form) is one compiled call."""
    nbig = _first_pass(pose, nominal, barrier, grid, ws)
    if nbig == 0:
        return False, False
    return _solve(ws, nbig, nominal, barrier, grid)


@numba.njit(cache=True, nogil=True)
def _finish(nominal, delta, l2, tol, out, active, correction):
    """out = û + δ, correction = |J (u − û)| per robot; below `tol` the controller's command is
    kept exactly."""
    for i in range(out.shape[0]):
        out[i, 0], out[i, 1] = nominal[i, 0] + delta[i, 0], nominal[i, 1] + delta[i, 1]
        dv, dw = out[i, 0] - nominal[i, 0], out[i, 1] - nominal[i, 1]
        c = math.sqrt(dv * dv + l2 * dw * dw)
        active[i] = c > tol
        if active[i]:
            correction[i] = c
        else:
            correction[i] = 0.0
            out[i, 0], out[i, 1] = nominal[i, 0], nominal[i, 1]


MAX_ROUNDS = 50  # constraint-generation rounds before the whole set is solved
VIOLATION_TOL = 1e-10  # (m²/s) a constraint violated by less than this at a round's solution is not added


def _solve(ws: qp.Workspace, nbig: int, nominal: np.ndarray, barrier: Barrier, grid) -> tuple[bool, bool]:
    """Finish a tick whose round left `nbig` components for the solver; returns (infeasible: the
    solver proved the QP has no solution, failed: the solver stopped without an answer).

    Constraint generation: far more constraints are in range than bind, so each round solves only
    a working set: first the constraints the controller's command violates, then, each round,
    those the last solution violates. A solution that satisfies every constraint is optimal for
    the whole problem (its feasible set lies inside the working set's), and the working set only
    grows, so this ends; after MAX_ROUNDS the whole set is solved. The working set is solved by
    components (mjformation.qp), the closed forms in `_rounds`, the rest here; a component that no
    row joined since the last round keeps that round's answer. No solution for a
    working set means none for the whole problem: then the relaxed problem over every constraint
    of the robots involved (also where the solver failed); if the solver fails on that too, those
    robots stop.
    """
    status, calls, largest = qp.SOLVED, 0, 0
    while nbig:
        big = ws.big[:nbig]
        sizes = ws.start[big + 1] - ws.start[big]
        largest = max(largest, int(sizes.max()))
        for rows in _batches(ws.order, ws.start, big, sizes):
            calls += 1
            status = max(status, qp.solve_rows(ws, rows, relaxed=False))
        if status != qp.SOLVED:
            break
        nbig = _resume(nominal, barrier, grid, ws)
    infeasible, failed = status == qp.INFEASIBLE, status == qp.FAILED
    if status != qp.SOLVED:  # relax every constraint of the robots involved
        K = int(ws.round[1])
        I, J, fi, fj, work = ws.I[:K], ws.J[:K], ws.fi[:K], ws.fj[:K], ws.work[:K]
        touched = np.zeros(ws.n, dtype=bool)
        touched[I[work & fi]] = True
        touched[J[work & fj]] = True
        K = _materialise(nominal, barrier, grid, ws)
        I, J, fi, fj = ws.I[:K], ws.J[:K], ws.fi[:K], ws.fj[:K]
        rows = np.flatnonzero((fi & touched[I]) | (fj & touched[np.maximum(J, 0)]))
        ws.delta[:] = 0.0
        calls += 1
        if qp.solve_rows(ws, rows, relaxed=True) != qp.SOLVED:  # no answer even relaxed: stop them
            ws.delta[touched] = -nominal[touched]
            failed = True
    _finish(nominal, ws.delta, barrier.projection ** 2, ACTIVE_TOL, ws.out, ws.active, ws.correction)
    qp.note_tick(ws.counts, True, int(ws.round[3]), calls, largest, infeasible, failed)
    return infeasible, failed


def _batches(order, start, big, sizes):
    """The rows of the components `big`, gathered into batches of up to qp.DENSE_ROWS rows (a
    component larger than that alone): one solver call per batch solves its independent blocks."""
    batch, count = [], 0
    for c, size in zip(big.tolist(), sizes.tolist()):
        if batch and count + size > qp.DENSE_ROWS:
            yield np.concatenate(batch)
            batch, count = [], 0
        batch.append(order[start[c]:start[c + 1]])
        count += size
    if batch:
        yield np.concatenate(batch) if len(batch) > 1 else batch[0]


# --- the filter in the run loop -------------------------------------------------------------------


def barrier_of(scenario) -> Barrier:
    """The certificate's constants for a scenario with a `safety:` key."""
    spec = scenario.safety
    l = float(spec.projection_distance)
    presets = [r.preset for r in scenario.robots]
    if spec.safety_radius is not None:
        radius = np.full(len(presets), float(spec.safety_radius))
    else:
        radius = circumscribed_radius([p.length for p in presets], [p.width for p in presets]) + l
    cubic = spec.class_k == "cubic"
    if spec.range is not None:
        reach = float(spec.range)
    else:  # the preset's speeds bound the command even under `limits: none` (see the README)
        speed = float(point_speed([p.max_speed for p in presets], [p.track for p in presets], l).max())
        reach = max(quiet_reach(speed, float(rho), float(spec.gain), cubic) for rho in (radius.min(), radius.max()))
    names = scenario.names if spec.robots is None else spec.robots
    filtered = np.isin(np.array(scenario.names), np.array(names))
    return Barrier(radius, l, float(spec.gain), cubic, reach, filtered)


class SafetyFilter:
    """The certificate between the controller and the limits, with its per-tick records:

      safe_cmd (N, 2)         the filter's command (what the limits receive)
      safety_active (N,)      where it differs from the controller's raw command
      safety_correction (N,)  by how much: |J_i (u_i − û_i)|, the projected point's velocity change (m/s)
      safety_infeasible ()    the QP had no solution at this tick (relaxed, or stopped)
      safety_failed ()        the solver stopped without an answer at this tick (relaxed, or stopped)

    It reads the fleet state the controller reads (measured pose). `workspace.stats` counts how the
    ticks were solved.
    """

    def __init__(self, scenario):
        self.barrier = barrier_of(scenario)
        self.n = len(scenario.robots)
        obstacles = scenario.obstacles or ()
        self.obstacles = ObstacleSet.of(obstacles) if obstacles else None
        self.cells = ObstacleCells.of(self.obstacles, self.barrier)
        self.workspace = qp.Workspace(self.n, self.barrier.projection)
        self.flags = (False, False)  # (infeasible, failed) of the last tick

    def series(self) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
        from .arrays import series

        return series("safety", {"N": self.n})

    def __call__(self, k: int, state, raw: np.ndarray) -> np.ndarray:
        """The safe command of tick k (the workspace's buffer, valid until the next call)."""
        self.flags = _filter(state.pose, np.ascontiguousarray(raw, dtype=float), self.barrier, self.cells,
                             self.workspace)
        return self.workspace.out

    @property
    def last(self) -> Filtered:
        """The last tick's answer (copies)."""
        ws = self.workspace
        return Filtered(ws.out.copy(), ws.active.copy(), ws.correction.copy(), *self.flags)

    def record(self, k: int, out: dict[str, np.ndarray]) -> None:
        ws = self.workspace
        out["safe_cmd"][k] = ws.out
        out["safety_active"][k] = ws.active
        out["safety_correction"][k] = ws.correction
        out["safety_infeasible"][k], out["safety_failed"][k] = self.flags


def make_safety(scenario) -> SafetyFilter | None:
    """The scenario's safety filter, or None without a `safety:` key (the loop is then unchanged)."""
    return SafetyFilter(scenario) if scenario.safety is not None else None


def safety_metrics(arrays: dict, names) -> dict | None:
    """metrics.json's `safety`: share of ticks the filter changed each robot's command, the largest
    correction (m/s of the projected point, with robot and time), the infeasible ticks, and the
    ticks where the solver failed (`solver_failed_ticks`; absent from runs that do not record it)."""
    if "safety_active" not in arrays or len(arrays["t"]) == 0:
        return None
    active, corr, t = arrays["safety_active"], arrays["safety_correction"], arrays["t"]
    k, i = np.unravel_index(int(np.argmax(corr)), corr.shape)
    infeasible = np.flatnonzero(arrays["safety_infeasible"])
    return {
        "active_fraction": {"total": float(active.mean()), "per_robot": {str(n): float(active[:, j].mean()) for j, n in enumerate(names)}},
        "largest_correction": {"value": float(corr[k, i]), "robot": str(names[i]), "t": float(t[k])},
        "infeasible_ticks": int(len(infeasible)),
        "first_infeasible_t": float(t[infeasible[0]]) if len(infeasible) else None,
    } | ({"solver_failed_ticks": int(np.count_nonzero(arrays["safety_failed"]))} if "safety_failed" in arrays else {})
