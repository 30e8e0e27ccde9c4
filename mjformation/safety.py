"""The collision-avoidance safety filter: unicycle barrier certificates (Wang, Ames & Egerstedt).

Between the controller's raw command and the wheel limits of SPEC §2 (controller → safety →
limits → backend), the same code on both backends. Robot i is represented by its projected
(look-ahead) point p̃_i = p_i + l (cos θ_i, sin θ_i), a single integrator for l > 0:

    d/dt p̃_i = J_i u_i,   J_i = [[cos θ_i, −l sin θ_i], [sin θ_i, l cos θ_i]],   u_i = (v_i, w_i).

A disc of radius ρ_i around p̃_i contains the robot's footprint when ρ_i ≥ R_i + l (R_i the
radius of the circle around the axle midpoint that contains the footprint), the default. Barriers:

    robot–robot     h_ij = |p̃_i − p̃_j|² − (ρ_i + ρ_j)²
    robot–obstacle  h_io = (s_io + ρ_i)² − (2 ρ_i)²     s_io: signed distance from p̃_i to obstacle o

(the obstacle meets the robot's disc like a mirror image of it across its surface, so h depends on
the gap exactly as between two robots of radius ρ_i). Each tick the filter returns the command
closest to the controller's û that keeps every barrier's rate above −α(h),

    minimise   Σ_i (v_i − v̂_i)² + l² (w_i − ŵ_i)²       (= Σ |J_i (u_i − û_i)|²)
    subject to ḣ ≥ −α(h) for every pair and obstacle in range,   α(h) = γ h  or  γ h³,

a strictly convex QP with one linear inequality per pair, solved with Clarabel (sparse
interior point). This is the certificate of the Robotarium's `create_unicycle_barrier_certificate`
(rps), which solves the same problem in the projected points' velocities: with α cubic and
ρ_i = (safety_radius_rps + l)/2 the commands agree (tests/test_safety.py).

Cost grows with neighbours, not N²: a k-d tree finds the pairs and obstacles within range; beyond
the default range no command within the robots' speed limits could violate the barrier, so those
constraints cannot bind. If the controller's command already satisfies every constraint it is the
solution and no QP is solved; otherwise Clarabel gets a working set of constraints, grown from
the violated ones until its solution satisfies them all (constraint generation: exact).

Infeasible QP (possible only when a barrier is already negative: otherwise u = 0 is feasible):
the filter solves the relaxed problem with one slack per constraint, ḣ ≥ −α(h) − s, s ≥ 0,
penalised by SLACK_WEIGHT · Σ s² (the command that violates the constraints least, then the one
closest to û), and counts the tick as infeasible. If the solver fails on that too, the robots of
the problem get the zero command (stop). The output is always finite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numba
import numpy as np

from .obstacles import point_obstacle
from .schema import ScenarioError, join, option

ACTIVE_TOL = 1e-6  # m/s: a change of the projected point's velocity below this counts as unchanged
SLACK_WEIGHT = 1e4  # penalty on the squared slack of the relaxed problem (per constraint, (m²/s)⁻²)
DEFAULT_GAIN = 1.0  # γ of the linear class-K function (1/s): low enough that the p3dx can brake (see README)
DEFAULT_PROJECTION = 0.05  # l (m)
TIGHT_TOL = 1e-11  # Clarabel gap and feasibility tolerances of the first attempt
BRUTE_FORCE_ROBOTS = 48  # up to this many robots every pair is checked in one compiled loop, beyond a k-d tree
BRUTE_FORCE_OBSTACLE_PAIRS = 4096  # up to this many robot × obstacle pairs likewise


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
        for key in ("safety_radius", "gain", "projection_distance", "range"):
            value = getattr(self, key)
            if value is not None and not value > 0:
                raise ScenarioError(join(path, key), f"must be positive, got {value:g}")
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


def constraints(pose: np.ndarray, barrier: Barrier, obstacles=None, obstacle_tree=None) -> Constraints:
    """Every constraint of the certificate at one tick, for pairs and obstacles within range.

    Pair (i, j), e = p̃_i − p̃_j:  ḣ = 2eᵀ(J_i u_i − J_j u_j) ≥ −α(h)
        ⇔  −2eᵀJ_i u_i + 2eᵀJ_j u_j ≤ α(h_ij).
    Obstacle o, signed distance s and outward normal n at p̃_i:  ḣ = 2(s + ρ_i) nᵀJ_i u_i ≥ −α(h)
        ⇔  −2(s + ρ_i) nᵀJ_i u_i ≤ α(h_io).
    Pairs of two unfiltered robots are left out (nothing may change for them). Candidates come from
    k-d trees (a small fleet checks every pair in one compiled loop instead); compiled kernels
    write the rows (one call each, whatever N).
    """
    l, rho, filt = barrier.projection, barrier.radius, barrier.filtered
    pose = np.ascontiguousarray(pose, dtype=float)
    theta = np.ascontiguousarray(pose[:, 2])
    pts = projected_points(pose, l)
    n = len(pose)
    m = 0 if obstacles is None else len(obstacles)
    if n <= BRUTE_FORCE_ROBOTS:  # a few robots: every pair, in one compiled loop
        size = n * (n - 1) // 2
        pairs = None
    else:
        from scipy.spatial import cKDTree

        pairs = cKDTree(pts).query_pairs(2.0 * float(rho.max()) + barrier.reach, output_type="ndarray")
        size = len(pairs)
    cand_i = cand_o = None
    if m and n * m > BRUTE_FORCE_OBSTACLE_PAIRS:
        cand_i, cand_o = near_obstacles(pts, filt, float(rho.max()) + barrier.reach, obstacles, obstacle_tree)
        size += len(cand_i)
    elif m:
        size += n * m
    I, J = np.empty(size, dtype=np.intp), np.empty(size, dtype=np.intp)
    AI, AJ, H = np.empty((size, 2)), np.empty((size, 2)), np.empty(size)
    if pairs is None:
        k = _all_pair_rows(pts, theta, rho, filt, l, barrier.reach, I, J, AI, AJ, H)
    else:
        k = _pair_rows(pts, theta, np.ascontiguousarray(pairs, dtype=np.intp), rho, filt, l, barrier.reach, I, J, AI, AJ, H)
    if m:
        o = obstacles
        if cand_i is None:
            k = _all_obstacle_rows(pts, theta, filt, o.kind, o.center, o.half, o.cos_yaw, o.sin_yaw, o.bound, rho, l,
                                   barrier.reach, k, I, J, AI, AJ, H)
        else:
            k = _obstacle_rows(pts, theta, cand_i, cand_o, o.kind, o.center, o.half, o.cos_yaw, o.sin_yaw,
                               rho, l, barrier.reach, k, I, J, AI, AJ, H)
    h = H[:k]
    return Constraints(I[:k], J[:k], AI[:k], AJ[:k], barrier.alpha(h), h)


def near_obstacles(pts: np.ndarray, filt: np.ndarray, radius: float, obstacles, tree=None):
    """(robot, obstacle) candidates: filtered robots whose point is within `radius` + the
    obstacle's bound of its centre. One k-d tree query over the obstacle centres for all robots,
    asking for more neighbours until the last one asked for is out of range (so none is missed)."""
    from scipy.spatial import cKDTree

    tree = tree if tree is not None else cKDTree(obstacles.center)
    idx = np.flatnonzero(filt)
    m = len(obstacles)
    reach = radius + obstacles.bound_max
    k = min(m, 4)
    while True:
        d, o = tree.query(pts[idx], k=np.arange(1, k + 1), distance_upper_bound=reach)
        if k == m or not np.isfinite(d[:, -1]).any():
            break
        k = min(m, 2 * k)
    row, col = np.nonzero(np.isfinite(d))
    return np.ascontiguousarray(idx[row]), np.ascontiguousarray(o[row, col].astype(np.intp))


@numba.njit(cache=True, nogil=True)
def _pair_row(i, j, pts, theta, rho, filt, l, reach, k, I, J, AI, AJ, H):
    """Write the robot–robot constraint of pair (i, j) into row k if it is in range; the next row."""
    if not (filt[i] or filt[j]):
        return k
    ex, ey = pts[i, 0] - pts[j, 0], pts[i, 1] - pts[j, 1]
    D = rho[i] + rho[j]
    if math.sqrt(ex * ex + ey * ey) - D > reach:
        return k
    I[k], J[k], H[k] = i, j, ex * ex + ey * ey - D * D
    c, s = math.cos(theta[i]), math.sin(theta[i])  # gradient −2e for robot i, times J_i
    AI[k, 0], AI[k, 1] = -2.0 * (ex * c + ey * s), -2.0 * l * (ey * c - ex * s)
    c, s = math.cos(theta[j]), math.sin(theta[j])  # +2e for robot j
    AJ[k, 0], AJ[k, 1] = 2.0 * (ex * c + ey * s), 2.0 * l * (ey * c - ex * s)
    return k + 1


@numba.njit(cache=True, nogil=True)
def _pair_rows(pts, theta, pairs, rho, filt, l, reach, I, J, AI, AJ, H):
    """Robot–robot rows of the candidate pairs (from a k-d tree); returns the row count."""
    k = 0
    for p in range(pairs.shape[0]):
        k = _pair_row(pairs[p, 0], pairs[p, 1], pts, theta, rho, filt, l, reach, k, I, J, AI, AJ, H)
    return k


@numba.njit(cache=True, nogil=True)
def _all_pair_rows(pts, theta, rho, filt, l, reach, I, J, AI, AJ, H):
    """Robot–robot rows over every pair (small fleets); returns the row count."""
    k = 0
    for i in range(pts.shape[0]):
        for j in range(i + 1, pts.shape[0]):
            k = _pair_row(i, j, pts, theta, rho, filt, l, reach, k, I, J, AI, AJ, H)
    return k


@numba.njit(cache=True, nogil=True)
def _obstacle_row(i, o, pts, theta, kind, center, half, cyaw, syaw, rho, l, reach, k, I, J, AI, AJ, H):
    """Write the constraint of robot i against obstacle o into row k if it is in range; the next row."""
    sd, nx, ny = point_obstacle(pts[i, 0], pts[i, 1], kind[o], center[o, 0], center[o, 1], half[o, 0],
                                half[o, 1], cyaw[o], syaw[o])
    if sd - rho[i] > reach:
        return k
    radial = sd + rho[i]
    I[k], J[k], H[k] = i, -1, radial * radial - 4.0 * rho[i] * rho[i]
    gx, gy = -2.0 * radial * nx, -2.0 * radial * ny
    c, s = math.cos(theta[i]), math.sin(theta[i])
    AI[k, 0], AI[k, 1] = gx * c + gy * s, l * (gy * c - gx * s)
    AJ[k, 0], AJ[k, 1] = 0.0, 0.0
    return k + 1


@numba.njit(cache=True, nogil=True)
def _obstacle_rows(pts, theta, cand_i, cand_o, kind, center, half, cyaw, syaw, rho, l, reach, k, I, J, AI, AJ, H):
    """Robot–obstacle rows of the candidates (from a k-d tree), appended after row k."""
    for p in range(cand_i.shape[0]):
        k = _obstacle_row(cand_i[p], cand_o[p], pts, theta, kind, center, half, cyaw, syaw, rho, l, reach,
                          k, I, J, AI, AJ, H)
    return k


@numba.njit(cache=True, nogil=True)
def _all_obstacle_rows(pts, theta, filt, kind, center, half, cyaw, syaw, bound, rho, l, reach, k, I, J, AI, AJ, H):
    """Robot–obstacle rows over every filtered robot and obstacle (few of them), appended after row k;
    a pair whose centres are farther apart than the reach plus the obstacle's bound is skipped."""
    for i in range(pts.shape[0]):
        if not filt[i]:
            continue
        for o in range(kind.shape[0]):
            dx, dy = pts[i, 0] - center[o, 0], pts[i, 1] - center[o, 1]
            far = rho[i] + reach + bound[o]
            if dx * dx + dy * dy > far * far:
                continue
            k = _obstacle_row(i, o, pts, theta, kind, center, half, cyaw, syaw, rho, l, reach, k, I, J, AI, AJ, H)
    return k


@dataclass
class Filtered:
    """The filter's answer at one tick: cmd (N, 2) the safe command; active (N,) where it
    differs from the controller's (by more than ACTIVE_TOL in projected-point speed); correction
    (N,) |J_i (u_i − û_i)| (m/s); infeasible: the QP had no solution (relaxed or stopped)."""

    cmd: np.ndarray
    active: np.ndarray
    correction: np.ndarray
    infeasible: bool


def safe_command(pose: np.ndarray, cmd: np.ndarray, barrier: Barrier, obstacles=None, obstacle_tree=None) -> Filtered:
    """The certificate's command for one tick: closest to `cmd` (N, 2) that keeps every barrier."""
    nominal = np.ascontiguousarray(cmd, dtype=float)
    n = len(nominal)
    con = constraints(pose, barrier, obstacles, obstacle_tree)
    K = len(con.i)
    fi, fj = np.empty(K, dtype=np.bool_), np.empty(K, dtype=np.bool_)
    b, slack = np.empty(K), np.empty(K)
    out, infeasible = nominal.copy(), False
    if K and _free_rhs(con.i, con.j, con.ai, con.aj, con.b, barrier.filtered, nominal, fi, fj, b, slack):
        out, infeasible = _solve(con, fi, fj, b, slack < 0, nominal, barrier.projection, n)
    active, correction = np.empty(n, dtype=np.bool_), np.empty(n)
    _finish(out, nominal, barrier.projection ** 2, ACTIVE_TOL, active, correction)
    return Filtered(out, active, correction, infeasible)


@numba.njit(cache=True, nogil=True)
def _free_rhs(I, J, AI, AJ, B, filt, nominal, fi, fj, b, slack):
    """The rows over the free robots only: an unfiltered robot's command is a constant moved to the
    right-hand side b; slack = b − A û over the free part. Returns whether any row is violated."""
    violated = False
    for k in range(I.shape[0]):
        i, j = I[k], J[k]
        lhs_i = AI[k, 0] * nominal[i, 0] + AI[k, 1] * nominal[i, 1]
        lhs_j = AJ[k, 0] * nominal[j, 0] + AJ[k, 1] * nominal[j, 1] if j >= 0 else 0.0
        fi[k], fj[k] = filt[i], j >= 0 and filt[j]
        b[k] = B[k] - (0.0 if fi[k] else lhs_i) - (0.0 if fj[k] else lhs_j)
        slack[k] = b[k] - (lhs_i if fi[k] else 0.0) - (lhs_j if fj[k] else 0.0)
        violated |= slack[k] < 0.0
    return violated


@numba.njit(cache=True, nogil=True)
def _finish(out, nominal, l2, tol, active, correction):
    """correction = |J (u − û)| per robot; below `tol` the controller's command is kept exactly."""
    for i in range(out.shape[0]):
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


def _csc(rows, cols, vals, shape):
    """A scipy CSC matrix from (row, column, value) triplets without duplicates."""
    order = np.lexsort((rows, cols))
    indptr = np.zeros(shape[1] + 1, dtype=np.int64)
    np.cumsum(np.bincount(cols, minlength=shape[1]), out=indptr[1:])
    return _csc_of(vals[order], rows[order].astype(np.int64), indptr, shape)


def _csc_of(data, indices, indptr, shape):
    from scipy.sparse import csc_matrix

    return csc_matrix((data, indices, indptr), shape=shape)


def _diagonal(weight):
    idx = np.arange(len(weight) + 1, dtype=np.int64)
    return _csc_of(np.asarray(weight, dtype=float), idx[:-1], idx, (len(weight), len(weight)))


@numba.njit(cache=True, nogil=True)
def _assemble(I, J, AI, AJ, fi, fj, slot, rows, indptr, indices, data):
    """The QP's constraint matrix in CSC form, columns (v, w) of each free robot in slot order:
    the constraint rows that touch a robot with a slot, numbered in order (their indices into the
    constraint list go to `rows`). Returns the number of QP rows; nnz is indptr[-1]."""
    nv = indptr.shape[0] - 1
    count = np.zeros(nv, dtype=np.int64)
    m = 0
    for k in range(I.shape[0]):
        a = slot[I[k]] if fi[k] else -1
        c = slot[J[k]] if fj[k] else -1
        if a < 0 and c < 0:
            continue
        rows[m] = k
        m += 1
        if a >= 0:
            count[2 * a] += 1
            count[2 * a + 1] += 1
        if c >= 0:
            count[2 * c] += 1
            count[2 * c + 1] += 1
    indptr[0] = 0
    for col in range(nv):
        indptr[col + 1] = indptr[col] + count[col]
    fill = indptr[:-1].copy()
    for r in range(m):  # rows in increasing order: sorted indices within every column
        k = rows[r]
        a = slot[I[k]] if fi[k] else -1
        c = slot[J[k]] if fj[k] else -1
        for robot, coef in ((a, AI), (c, AJ)):
            if robot >= 0:
                for d in range(2):
                    col = 2 * robot + d
                    indices[fill[col]] = r
                    data[fill[col]] = coef[k, d]
                    fill[col] += 1
    return m


def _solve(con: Constraints, fi, fj, b, violated, nominal, l: float, n: int):
    """Solve the QP by constraint generation; returns (cmd, infeasible).

    Far more constraints are in range than bind, so Clarabel is given only a working set: first
    the constraints the controller's command violates, then, each round, those the last solution
    violates. A solution that satisfies every constraint is optimal for the whole problem (its
    feasible set lies inside the working set's), and the working set only grows, so this ends;
    after MAX_ROUNDS the whole set is solved. No solution for a working set means none for the
    whole problem: then the relaxed problem over every constraint of the robots involved.
    """
    work = violated.copy()
    for _ in range(MAX_ROUNDS):
        out = _solve_rows(con, fi, fj, b, work, nominal, l, n, relaxed=False)
        if out is None:
            break
        residual = np.empty(len(b))
        _residual(con.i, con.j, con.ai, con.aj, fi, fj, b, out, residual)
        new = (residual < -VIOLATION_TOL) & ~work
        if not new.any():
            return out, False
        work |= new
    else:
        out = _solve_rows(con, fi, fj, b, np.ones(len(b), dtype=bool), nominal, l, n, relaxed=False)
        if out is not None:
            return out, False
    touched = np.zeros(n, dtype=bool)  # infeasible: relax every constraint of the robots involved
    touched[con.i[work & fi]] = True
    touched[con.j[work & fj]] = True
    rows = (fi & touched[con.i]) | (fj & touched[np.maximum(con.j, 0)])
    out = _solve_rows(con, fi, fj, b, rows, nominal, l, n, relaxed=True)
    if out is None:  # the solver failed on the relaxed problem too: stop the robots involved
        out = nominal.copy()
        out[touched] = 0.0
    return out, True


def _solve_rows(con: Constraints, fi, fj, b, use, nominal, l: float, n: int, relaxed: bool):
    """The QP over the constraints marked in `use` and the free robots they touch (the others keep
    the controller's command): the full command array, or None if Clarabel finds no solution.
    relaxed: one slack s ≥ 0 per constraint, A u − s ≤ b, SLACK_WEIGHT Σ s² added to the objective."""
    free = np.zeros(n, dtype=bool)
    free[con.i[use & fi]] = True
    free[con.j[use & fj]] = True
    robots = np.flatnonzero(free)
    slot = np.full(n, -1, dtype=np.intp)
    slot[robots] = np.arange(len(robots))
    nv = 2 * len(robots)
    rows = np.empty(len(con.i), dtype=np.intp)
    indptr, indices, data = np.empty(nv + 1, dtype=np.int64), np.empty(4 * len(con.i), dtype=np.int64), np.empty(4 * len(con.i))
    m = _assemble(con.i, con.j, con.ai, con.aj, fi & use, fj & use, slot, rows, indptr, indices, data)
    rows = rows[:m]
    A = _csc_of(data[:indptr[-1]], indices[:indptr[-1]], indptr, (m, nv))
    weight = np.tile([1.0, l * l], len(robots))
    q = -weight * nominal[robots].ravel()
    if not relaxed:
        x = _clarabel(_diagonal(weight), q, A, b[rows])
    else:
        ext, r_idx = np.arange(nv, nv + m, dtype=np.int64), np.arange(m)
        Ac = A.tocoo()
        A2 = _csc(np.concatenate([Ac.row, r_idx, m + r_idx]).astype(np.int64),
                  np.concatenate([Ac.col, ext, ext]).astype(np.int64),
                  np.concatenate([Ac.data, -np.ones(2 * m)]), (2 * m, nv + m))
        x = _clarabel(_diagonal(np.concatenate([weight, np.full(m, SLACK_WEIGHT)])), np.concatenate([q, np.zeros(m)]),
                      A2, np.concatenate([b[rows], np.zeros(m)]))
    if x is None:
        return None
    out = nominal.copy()
    out[robots] = x[:nv].reshape(-1, 2)
    return out


@numba.njit(cache=True, nogil=True)
def _residual(I, J, AI, AJ, fi, fj, b, u, out):
    """out = b − A u over the free part of every constraint (negative: violated)."""
    for k in range(I.shape[0]):
        r = b[k]
        if fi[k]:
            r -= AI[k, 0] * u[I[k], 0] + AI[k, 1] * u[I[k], 1]
        if fj[k]:
            r -= AJ[k, 0] * u[J[k], 0] + AJ[k, 1] * u[J[k], 1]
        out[k] = r


def _clarabel(P, q, A, b) -> np.ndarray | None:
    """Clarabel's solution of min ½xᵀPx + qᵀx s.t. Ax ≤ b, or None if it has none (or fails).

    Solved to TIGHT_TOL first (the interior point's solution is then within about 1e-7 of the
    exact one in v and w); where the solver stalls at that precision (it reports insufficient
    progress or runs out of iterations), again at Clarabel's default tolerances (1e-8).
    """
    for tol in (TIGHT_TOL, None):
        status, x = _clarabel_once(P, q, A, b, tol)
        if status in ("Solved", "AlmostSolved") and x is not None:
            return x
        if status in ("PrimalInfeasible", "AlmostPrimalInfeasible", "DualInfeasible", "AlmostDualInfeasible"):
            return None
    return None


def _clarabel_once(P, q, A, b, tol):
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    if tol is not None:
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tol
    try:
        sol = clarabel.DefaultSolver(P, q, A, b, [clarabel.NonnegativeConeT(len(b))], settings).solve()
    except Exception:  # noqa: BLE001 — a solver failure is answered by the fallback, never a crash
        return "Error", None
    x = np.asarray(sol.x, dtype=float)
    return str(sol.status), (x if np.isfinite(x).all() else None)


# --- the filter in the run loop -------------------------------------------------------------------


def barrier_of(scenario) -> Barrier:
    """The certificate's constants for a scenario with a `safety:` key."""
    from .obstacles import footprint_radius

    spec = scenario.safety
    l = float(spec.projection_distance)
    presets = [r.preset for r in scenario.robots]
    if spec.safety_radius is not None:
        radius = np.full(len(presets), float(spec.safety_radius))
    else:
        radius = footprint_radius([p.length for p in presets], [p.width for p in presets]) + l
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

    It reads the fleet state the controller reads (measured pose).
    """

    def __init__(self, scenario):
        from scipy.spatial import cKDTree

        from .obstacles import ObstacleSet

        self.barrier = barrier_of(scenario)
        self.n = len(scenario.robots)
        obstacles = scenario.obstacles or ()
        self.obstacles = ObstacleSet.of(obstacles) if obstacles else None
        self.tree = cKDTree(self.obstacles.center) if self.obstacles is not None else None
        self.last: Filtered | None = None

    def series(self) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
        from .arrays import series

        return series("safety", {"N": self.n})

    def __call__(self, k: int, state, raw: np.ndarray) -> np.ndarray:
        self.last = safe_command(state.pose, raw, self.barrier, self.obstacles, self.tree)
        return self.last.cmd

    def record(self, k: int, out: dict[str, np.ndarray]) -> None:
        f = self.last
        out["safe_cmd"][k] = f.cmd
        out["safety_active"][k] = f.active
        out["safety_correction"][k] = f.correction
        out["safety_infeasible"][k] = f.infeasible


def make_safety(scenario) -> SafetyFilter | None:
    """The scenario's safety filter, or None without a `safety:` key (the loop is then unchanged)."""
    return SafetyFilter(scenario) if scenario.safety is not None else None


def safety_metrics(arrays: dict, names) -> dict | None:
    """metrics.json's `safety`: share of ticks the filter changed each robot's command, the largest
    correction (m/s of the projected point, with robot and time), and the infeasible ticks."""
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
    }
