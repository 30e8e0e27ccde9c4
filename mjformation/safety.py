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
independent components, solved in closed form (one or two binding constraints) or with Clarabel
(sparse interior point) (mjformation.qp). This is the certificate of the Robotarium's `create_unicycle_barrier_certificate`
(rps), which solves the same problem in the projected points' velocities: with α cubic and
ρ_i = (safety_radius_rps + l)/2 the commands agree (tests/test_safety.py).

Cost grows with neighbours, not N²: cell lists find the pairs and obstacles within range; beyond
the default range no command within the robots' speed limits could violate the barrier, so those
constraints cannot bind. If the controller's command already satisfies every constraint it is the
solution and no QP is solved; otherwise the QP is solved over a working set of constraints, grown
from the violated ones until its solution satisfies them all (constraint generation: exact). The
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
BRUTE_FORCE_ROBOTS = 48  # up to this many robots every pair is checked in one compiled loop, beyond a cell list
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

    def alpha(self, h: np.ndarray) -> np.ndarray:
        return self.gain * (h * h * h if self.cubic else h)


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
    k, _ = _rows(pose, np.zeros((len(pose), 2)), barrier, ObstacleCells.of(obstacles, barrier), ws)
    return Constraints(ws.I[:k].copy(), ws.J[:k].copy(), ws.AI[:k].copy(), ws.AJ[:k].copy(), ws.b[:k].copy(),
                       ws.H[:k].copy())


@dataclass(frozen=True)
class ObstacleCells:
    """A fleet's obstacles as the filter's kernels read them: the ObstacleSet's arrays and, where
    robot × obstacle pairs are many, a cell list of the obstacle centres (cells of side 2 c, c = the
    largest ρ plus the reach): an obstacle whose bound is at most c is found in the 3 × 3 cells
    around a robot's point; the few larger ones (`large`) are checked against every robot."""

    obstacles: ObstacleSet
    cell: float
    keys: np.ndarray
    order: np.ndarray
    large: np.ndarray

    @classmethod
    def of(cls, obstacles: ObstacleSet | None, barrier: Barrier) -> "ObstacleCells | None":
        if obstacles is None or len(obstacles) == 0:
            return None
        c = float(barrier.radius.max()) + barrier.reach
        small = obstacles.bound <= c
        keys, order = cells.cells_of(obstacles.center[small], 2.0 * c)
        return cls(obstacles, 2.0 * c, keys, np.flatnonzero(small)[order], np.flatnonzero(~small))


_NO_OBSTACLES = ObstacleSet.of([])
_NO_CELLS = ObstacleCells(_NO_OBSTACLES, 1.0, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.intp),
                          np.zeros(0, dtype=np.intp))


def _rows(pose: np.ndarray, nominal: np.ndarray, barrier: Barrier, obstacles: ObstacleCells | None,
          ws: qp.Workspace) -> tuple[int, bool]:
    """Write the constraints (`constraints`) into the workspace's rows, and each row's part over
    the free robots: r = b − A û, fi/fj, work = (r < 0). Returns (row count, any row violated).

    One compiled call: every pair of a small fleet (and every robot × obstacle pair when they are
    few), else cell lists; the rows buffers grow when a tick needs more."""
    l, rho, filt = barrier.projection, barrier.radius, barrier.filtered
    pose = np.ascontiguousarray(pose, dtype=float)
    o = obstacles.obstacles if obstacles is not None else _NO_OBSTACLES
    grid = obstacles if obstacles is not None else _NO_CELLS
    use_grid = obstacles is not None and len(pose) * len(o) > BRUTE_FORCE_OBSTACLE_PAIRS
    while True:
        k, violated = _tick_rows(ws.pts, ws.cs, pose, nominal, rho, filt, l, barrier.reach, barrier.gain, barrier.cubic,
                                 len(pose) <= BRUTE_FORCE_ROBOTS, o.kind, o.center, o.half, o.cos_yaw, o.sin_yaw,
                                 o.bound, use_grid, grid.cell, grid.keys, grid.order, grid.large, ws.keys, ws.order_n,
                                 ws.I, ws.J, ws.AI, ws.AJ, ws.H, ws.b, ws.fi, ws.fj, ws.r, ws.work)
        if k <= ws.rows:
            return k, violated
        ws.ensure(k)


@numba.njit(cache=True, nogil=True)
def _tick_rows(pts, cs, pose, nominal, rho, filt, l, reach, gain, cubic, brute, kind, center, half, cyaw, syaw, bound,
               use_grid, ocell, okeys, oorder, olarge, keys, order, I, J, AI, AJ, H, B, fi, fj, r, work):
    """The rows of one tick (see `_rows`); returns (count, violated). Rows are written only while
    they fit the buffers: a count beyond them asks for larger ones. pts and cs (N, 2) receive the
    projected points and (cos θ, sin θ).

    The pairs and obstacles in range are listed first (I, J; an obstacle's row keeps its signed
    distance and normal in H and AJ), then every row is written in one flat loop: the loops stay
    free of calls, which cost more than the arithmetic here."""
    n, cap = pose.shape[0], I.shape[0]
    for i in range(n):
        cs[i, 0], cs[i, 1] = math.cos(pose[i, 2]), math.sin(pose[i, 2])
        pts[i, 0], pts[i, 1] = pose[i, 0] + l * cs[i, 0], pose[i, 1] + l * cs[i, 1]
    k = 0
    if brute:
        for i in range(n):
            for j in range(i + 1, n):
                ex, ey = pts[i, 0] - pts[j, 0], pts[i, 1] - pts[j, 1]
                if (filt[i] or filt[j]) and math.sqrt(ex * ex + ey * ey) - (rho[i] + rho[j]) <= reach:
                    if k < cap:
                        I[k], J[k] = i, j
                    k += 1
    else:  # cell list of the projected points, cells as wide as the largest pair cut-off
        cell = 2.0 * rho.max() + reach
        cells.sort_into_cells(pts, cell, keys[:n], order[:n])
        for i in range(n):
            cx, cy = cells.coords(pts[i, 0], pts[i, 1], cell)
            for dx in range(-1, 2):
                for dy in range(-1, 2):
                    lo, hi = cells.cell_range(keys[:n], cx + dx, cy + dy)
                    for q in range(lo, hi):
                        j = order[q]
                        if j <= i:
                            continue
                        ex, ey = pts[i, 0] - pts[j, 0], pts[i, 1] - pts[j, 1]
                        if (filt[i] or filt[j]) and math.sqrt(ex * ex + ey * ey) - (rho[i] + rho[j]) <= reach:
                            if k < cap:
                                I[k], J[k] = i, j
                            k += 1
    m = kind.shape[0]
    for i in range(n if m else 0):
        if not filt[i]:
            continue
        if use_grid:
            cx, cy = cells.coords(pts[i, 0], pts[i, 1], ocell)
        for c in range(10 if use_grid else m):  # every obstacle in index order, or the 3 × 3 cells and the large ones
            if use_grid:
                if c < 9:
                    lo, hi = cells.cell_range(okeys, cx + c // 3 - 1, cy + c % 3 - 1)
                else:
                    lo, hi = 0, olarge.shape[0]
            else:
                lo, hi = c, c + 1
            for q in range(lo, hi):
                o = q if not use_grid else (oorder[q] if c < 9 else olarge[q])
                dx, dy = pts[i, 0] - center[o, 0], pts[i, 1] - center[o, 1]
                far = rho[i] + reach + bound[o]
                if not dx * dx + dy * dy <= far * far:  # centres too far apart for the shape to be in range
                    continue
                sd, nx, ny = point_obstacle(pts[i, 0], pts[i, 1], kind[o], center[o, 0], center[o, 1], half[o, 0],
                                            half[o, 1], cyaw[o], syaw[o])
                if sd - rho[i] > reach:
                    continue
                if k < cap:
                    I[k], J[k], H[k], AJ[k, 0], AJ[k, 1] = i, -1, sd, nx, ny
                k += 1
    if k > cap:
        return k, False
    violated = False
    for q in range(k):
        i, j = I[q], J[q]
        if j >= 0:  # pair: gradient −2e for robot i, +2e for robot j, times J_i and J_j
            ex, ey = pts[i, 0] - pts[j, 0], pts[i, 1] - pts[j, 1]
            D = rho[i] + rho[j]
            H[q] = ex * ex + ey * ey - D * D
            c, s = cs[i, 0], cs[i, 1]
            AI[q, 0], AI[q, 1] = -2.0 * (ex * c + ey * s), -2.0 * l * (ey * c - ex * s)
            c, s = cs[j, 0], cs[j, 1]
            AJ[q, 0], AJ[q, 1] = 2.0 * (ex * c + ey * s), 2.0 * l * (ey * c - ex * s)
        else:  # obstacle: gradient −h'(s) n
            h, slope = obstacle_barrier(H[q], rho[i])
            gx, gy = -slope * AJ[q, 0], -slope * AJ[q, 1]
            H[q] = h
            c, s = cs[i, 0], cs[i, 1]
            AI[q, 0], AI[q, 1] = gx * c + gy * s, l * (gy * c - gx * s)
            AJ[q, 0], AJ[q, 1] = 0.0, 0.0
        h = H[q]
        B[q] = gain * (h * h * h if cubic else h)
        lhs = AI[q, 0] * nominal[i, 0] + AI[q, 1] * nominal[i, 1]  # r = b − A û: the row in δ = u − û
        if j >= 0:
            lhs += AJ[q, 0] * nominal[j, 0] + AJ[q, 1] * nominal[j, 1]
        fi[q], fj[q] = filt[i], j >= 0 and filt[j]
        r[q] = B[q] - lhs
        work[q] = r[q] < 0.0
        violated |= work[q]
    return k, violated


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
    n = len(nominal)
    ws = workspace if workspace is not None else qp.Workspace(n, barrier.projection)
    if isinstance(obstacles, ObstacleSet):
        obstacles = ObstacleCells.of(obstacles, barrier)
    K, violated = _rows(pose, nominal, barrier, obstacles, ws)
    if not violated:
        ws.note_tick(False, 0, 0, 0, False, False)
        return Filtered(nominal.copy(), np.zeros(n, dtype=bool), np.zeros(n), False, False)
    infeasible, failed = _solve(ws, K, nominal)
    out, active, correction = np.empty((n, 2)), np.empty(n, dtype=np.bool_), np.empty(n)
    _finish(nominal, ws.delta, barrier.projection ** 2, ACTIVE_TOL, out, active, correction)
    return Filtered(out, active, correction, infeasible, failed)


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


def _solve(ws: qp.Workspace, K: int, nominal: np.ndarray) -> tuple[bool, bool]:
    """Solve the QP by constraint generation, leaving the change of command δ in ws.delta; returns
    (infeasible: the solver proved the QP has no solution, failed: the solver stopped without an
    answer).

    Far more constraints are in range than bind, so each round solves only a working set: first
    the constraints the controller's command violates, then, each round, those the last solution
    violates. A solution that satisfies every constraint is optimal for the whole problem (its
    feasible set lies inside the working set's), and the working set only grows, so this ends;
    after MAX_ROUNDS the whole set is solved. The working set is solved by components (mjformation.qp).
    No solution for a working set means none for the whole problem: then the relaxed problem over
    every constraint of the robots involved (also where the solver failed); if the solver fails on
    that too, those robots stop.
    """
    I, J, AI, AJ, fi, fj, r = ws.I[:K], ws.J[:K], ws.AI[:K], ws.AJ[:K], ws.fi[:K], ws.fj[:K], ws.r[:K]
    work = ws.work[:K]
    status, count, calls, largest = qp.SOLVED, 0, 0, 0
    for round_ in range(MAX_ROUNDS + 1):
        if round_ == MAX_ROUNDS:
            work[:] = True
        count, nbig = qp.closed_form_round(I, J, AI, AJ, fi, fj, r, work, ws.parent, ws.slot, ws.comp, ws.start,
                                           ws.order, ws.l, ws.delta, ws.big)
        if nbig:
            sizes = ws.start[ws.big[:nbig] + 1] - ws.start[ws.big[:nbig]]
            largest = max(largest, int(sizes.max()))
            for rows in _batches(ws.order, ws.start, ws.big[:nbig], sizes):
                calls += 1
                status = max(status, qp.solve_rows(ws, rows, relaxed=False))
        if status != qp.SOLVED or not qp.grow(I, J, AI, AJ, fi, fj, r, ws.delta, work, VIOLATION_TOL):
            break
    infeasible, failed = status == qp.INFEASIBLE, status == qp.FAILED
    if status != qp.SOLVED:  # relax every constraint of the robots involved
        touched = np.zeros(ws.n, dtype=bool)
        touched[I[work & fi]] = True
        touched[J[work & fj]] = True
        rows = np.flatnonzero((fi & touched[I]) | (fj & touched[np.maximum(J, 0)]))
        ws.delta[:] = 0.0
        calls += 1
        if qp.solve_rows(ws, rows, relaxed=True) != qp.SOLVED:  # no answer even relaxed: stop them
            ws.delta[touched] = -nominal[touched]
            failed = True
    ws.note_tick(True, count, calls, largest, infeasible, failed)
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
        self.last: Filtered | None = None

    def series(self) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
        from .arrays import series

        return series("safety", {"N": self.n})

    def __call__(self, k: int, state, raw: np.ndarray) -> np.ndarray:
        self.last = safe_command(state.pose, raw, self.barrier, self.cells, self.workspace)
        return self.last.cmd

    def record(self, k: int, out: dict[str, np.ndarray]) -> None:
        f = self.last
        out["safe_cmd"][k] = f.cmd
        out["safety_active"][k] = f.active
        out["safety_correction"][k] = f.correction
        out["safety_infeasible"][k] = f.infeasible
        out["safety_failed"][k] = f.failed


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
