"""The safety filter's QP: a separable least-change problem, solved by components.

In the change δ = u − û of every free robot's command (v, w) the certificate's QP is

    minimise   Σ_i δv_i² + l² δw_i²        subject to   a_k · δ ≤ r_k  (r_k = b_k − a_k · û)

where each row k touches one robot (an obstacle, or a pair with an unfiltered robot) or two. The
Hessian is diagonal, so robots whose rows do not connect are independent problems: the rows of a
working set split into connected components (union–find over the robots), and each is solved on
its own. A component of one row is the projection onto a half-space, of two rows the projection
onto the intersection of two (the active set among {}, {1}, {2}, {1, 2} that satisfies the KKT
conditions), both exact in closed form; a component of three to ENUMERATED_ROWS rows is solved
exactly by searching its active sets (smallest first) for the one that meets the KKT conditions;
one of up to COMPILED_ROWS rows by a compiled dual active set (Lawson–Hanson on the multipliers,
`_dual_active_set`, with the Cholesky factor of the active rows' Gram matrix kept from one iteration
to the next), in the same compiled call and without a solver's set-up. On the hex bench's
components of 93–281 rows it is about 3× faster than DAQP and agrees with it to 1e-14; Clarabel is
faster beyond about 200 rows (a sparse factorisation against a dense one) but stops within its
tolerance (~1e-8 here). Larger components, and those whose rows are dependent, go to a solver:
DAQP (a dual active-set method for dense QPs, exact up to rounding) up to DENSE_ROWS rows, which
on components of 7–10 rows is 2–7× faster than Clarabel and agrees with quadprog (another
active-set solver) to 1e-15 where Clarabel stops within its tolerance (~5e-7), but 5× slower than
Clarabel on the hex bench's component of 657 rows; Clarabel (sparse interior point) beyond, and
for the relaxed problem of an infeasible tick.

The solvers are set up once per `Workspace`: Clarabel's settings, the diagonal Hessians cached by
size, and buffers sized to the largest problem seen and sliced per call. Clarabel's data-update API
(`DefaultSolver.update`) needs a fixed sparsity pattern, which a working set does not have, so each
large component builds its solver. The solvers' problem is scaled: the variables are δ / σ with σ the
largest single-row step |r_k| / |a_k| (at least 1), so that commands of any magnitude (1e20 m/s)
give a problem of order one.
"""

from __future__ import annotations

import math

import clarabel
import daqp
import numba
import numpy as np
from scipy.sparse import csc_matrix

SOLVED, INFEASIBLE, FAILED = 0, 1, 2
DENSE_ROWS = 400  # components up to this many rows go to DAQP (dense dual active set), larger ones to Clarabel
DAQP_TOL = 1e-11  # DAQP's primal and dual feasibility tolerances (the scaled problem is of order one)
TIGHT_TOL = 1e-11  # Clarabel gap and feasibility tolerances of the first attempt
SLACK_WEIGHT = 1e4  # penalty on the squared slack of the relaxed problem (per constraint, (m²/s)⁻²)
CLOSED_FORM_TOL = 1e-12  # relative slack of the KKT tests of the closed forms
ENUMERATED_ROWS = 6  # components of 3 to this many rows: exact KKT search over their active sets
COMPILED_ROWS = DENSE_ROWS  # components of ENUMERATED_ROWS + 1 to this many rows: compiled dual active set (Lawson–Hanson)
_INFEASIBLE_STATUS = ("PrimalInfeasible", "AlmostPrimalInfeasible", "DualInfeasible", "AlmostDualInfeasible")


def _settings(tol: float | None):
    s = clarabel.DefaultSettings()
    s.verbose = False
    if tol is not None:
        s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = tol
    return s


class Workspace:
    """Buffers and solver settings of one fleet's filter, reused every tick.

    Buffers grow (doubling) to the largest tick seen and are sliced, so a steady run allocates
    nothing per tick outside the spatial queries. `stats` counts, per tick that needed a QP, how it
    was solved (see `note_tick`)."""

    def __init__(self, n: int, l: float):
        self.n, self.l = n, float(l)
        self.weight = np.array([1.0, self.l * self.l])
        self.delta = np.zeros((n, 2))
        self.parent = np.empty(n, dtype=np.intp)
        self.slot = np.full(n, -1, dtype=np.intp)
        self.robots = np.empty(n, dtype=np.intp)
        self.keys, self.order_n = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.intp)
        self.pts, self.cs, self.vel = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 3))
        # the points' x, y, ρ, projected velocity (x, y), speed bound and filtered flag in cell order
        self.sorted, self.cand = np.empty((7, n)), np.empty(n, dtype=np.intp)
        self.settings = (_settings(TIGHT_TOL), _settings(None))
        self._hessians: dict[tuple[int, int], csc_matrix] = {}
        self._dense: dict[int, np.ndarray] = {}
        self.moved = np.zeros(n, dtype=np.bool_)
        self.dirty = np.zeros(n, dtype=np.bool_)  # robots of rows that joined the working set since the last round
        self.out, self.active, self.correction = np.zeros((n, 2)), np.zeros(n, dtype=np.bool_), np.zeros(n)
        self.counts = np.zeros(len(STATS), dtype=np.int64)
        # the tick in progress: constraint-generation round, rows in the table, rows listed in range,
        # components of the last round
        self.round = np.zeros(4, dtype=np.int64)
        self.tick_arguments = None  # the filter's kernel arguments gathered once (safety._tick_arguments)
        self.rows = 0
        self._grow(64)

    def _grow(self, k: int) -> None:
        self.rows = k
        self.PI, self.PJ = np.empty(k, dtype=np.intp), np.empty(k, dtype=np.intp)
        self.key, self.listed = np.empty(k, dtype=np.intp), np.zeros(k, dtype=np.bool_)
        self.I, self.J = np.empty(k, dtype=np.intp), np.empty(k, dtype=np.intp)
        self.AI, self.AJ, self.H = np.empty((k, 2)), np.empty((k, 2)), np.empty(k)
        self.fi, self.fj = np.empty(k, dtype=np.bool_), np.empty(k, dtype=np.bool_)
        self.b, self.r = np.empty(k), np.empty(k)
        self.work, self.comp = np.empty(k, dtype=np.bool_), np.empty(k, dtype=np.intp)
        self.start, self.order = np.empty(k + 1, dtype=np.intp), np.empty(k, dtype=np.intp)
        self.big, self.redo = np.empty(k, dtype=np.intp), np.empty(k, dtype=np.bool_)
        self.mult = np.zeros(k)  # each table row's multiplier from the dual active set this tick (0: none)
        self.qp_rows = np.empty(k, dtype=np.intp)
        self.indices, self.data = np.empty(6 * k, dtype=np.int64), np.empty(6 * k)
        self.indptr = np.empty(5 * k + 1, dtype=np.int64)

    def ensure(self, k: int) -> None:
        """Room for k constraint rows."""
        if k > self.rows:
            self._grow(max(k, 2 * self.rows))

    def hessian(self, robots: int, slacks: int) -> csc_matrix:
        """diag(1, l², 1, l², …, SLACK_WEIGHT × slacks) in CSC form, built once per size."""
        key = (robots, slacks)
        P = self._hessians.get(key)
        if P is None:
            diag = np.concatenate([np.tile(self.weight, robots), np.full(slacks, SLACK_WEIGHT)])
            idx = np.arange(len(diag) + 1, dtype=np.int64)
            P = csc_matrix((diag, idx[:-1], idx), shape=(len(diag), len(diag)))
            self._hessians[key] = P
        return P

    def dense_hessian(self, robots: int) -> np.ndarray:
        """diag(1, l², …) as a dense matrix, built once per size."""
        H = self._dense.get(robots)
        if H is None:
            H = self._dense[robots] = np.diag(np.tile(self.weight, robots))
        return H

    @property
    def stats(self) -> dict[str, int]:
        """How the ticks were solved: ticks, qp_ticks (ticks that needed a QP), and of those
        closed_form_ticks (no solver call), component_ticks (several components), solver_ticks (a
        solver call); components and solver_calls summed over the ticks; largest_component (rows)
        given to the solver; infeasible_ticks and failed_ticks; dual_components: components solved
        by the compiled dual active set (every round counted)."""
        return dict(zip(STATS, self.counts.tolist()))


STATS = ("ticks", "qp_ticks", "closed_form_ticks", "component_ticks", "solver_ticks", "components", "solver_calls",
         "largest_component", "infeasible_ticks", "failed_ticks", "dual_components")


@numba.njit(cache=True, nogil=True)
def note_tick(counts, qp, components, solver_calls, largest, infeasible, failed):
    """Count one tick in `counts` (the order of STATS): whether it needed a QP, its components, the
    solver calls, the largest component given to the solver, whether it was infeasible or the
    solver failed."""
    counts[0] += 1
    if not qp:
        return
    counts[1] += 1
    counts[2] += solver_calls == 0
    counts[3] += components > 1
    counts[4] += solver_calls > 0
    counts[5] += components
    counts[6] += solver_calls
    counts[7] = max(counts[7], largest)
    counts[8] += infeasible
    counts[9] += failed


# --- components and the closed-form projections ---------------------------------------------------


@numba.njit(cache=True, nogil=True, inline="always")
def _find(parent, a):
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@numba.njit(cache=True, nogil=True)
def components(I, J, fi, fj, work, parent, label, comp, start, order):
    """Connected components of the rows marked in `work` (two rows connect through a free robot
    they share). comp[k] is row k's component (−1 outside the working set); start/order list the
    rows of component c as order[start[c]:start[c + 1]], in increasing row order. `label` (N,) must
    be −1 and is left so. Returns the number of components."""
    K = I.shape[0]
    for k in range(K):  # only the robots of working rows are touched
        if work[k]:
            if fi[k]:
                parent[I[k]] = I[k]
            if fj[k]:
                parent[J[k]] = J[k]
    for k in range(K):
        if work[k] and fi[k] and fj[k]:
            a, b = _find(parent, I[k]), _find(parent, J[k])
            if a != b:
                parent[max(a, b)] = min(a, b)
    for k in range(K):  # each working row's root robot
        comp[k] = _find(parent, I[k] if fi[k] else J[k]) if work[k] else -1
    count = 0
    for k in range(K):  # number the roots in row order (label is −1 at rest and reset below)
        if comp[k] >= 0:
            root = comp[k]
            if label[root] < 0:
                label[root] = count
                count += 1
            comp[k] = label[root]
    for k in range(K):
        if work[k]:
            label[_find(parent, I[k] if fi[k] else J[k])] = -1
    for c in range(count + 1):
        start[c] = 0
    for k in range(K):
        if comp[k] >= 0:
            start[comp[k] + 1] += 1
    for c in range(count):
        start[c + 1] += start[c]
    fill = start[:count].copy()
    for k in range(K):
        if comp[k] >= 0:
            order[fill[comp[k]]] = k
            fill[comp[k]] += 1
    return count


@numba.njit(cache=True, nogil=True, inline="always")
def _dot(k1, k2, I, J, AI, AJ, fi, fj, il2):
    """a_k1 W⁻¹ a_k2 over the free robots the two rows share (W = diag(1, l²) per robot)."""
    g = 0.0
    for s1 in range(2):
        if s1 == 0:
            if not fi[k1]:
                continue
            r1, c1 = I[k1], AI
        else:
            if not fj[k1]:
                continue
            r1, c1 = J[k1], AJ
        for s2 in range(2):
            if s2 == 0:
                if not fi[k2]:
                    continue
                r2, c2 = I[k2], AI
            else:
                if not fj[k2]:
                    continue
                r2, c2 = J[k2], AJ
            if r1 == r2:
                g += c1[k1, 0] * c2[k2, 0] + c1[k1, 1] * c2[k2, 1] * il2
    return g


@numba.njit(cache=True, nogil=True)
def _order_by(key, n, perm):
    """perm[:n]: the positions of key[:n] in increasing key, equal keys in position order (a stable
    sort): by insertion for the few entries of a small component, else numpy's merge sort."""
    if n > 32:
        perm[:n] = np.argsort(key[:n], kind="mergesort")
        return
    for p in range(n):
        v, q = key[p], p - 1
        while q >= 0 and key[perm[q]] > v:
            perm[q + 1] = perm[q]
            q -= 1
        perm[q + 1] = p


@numba.njit(cache=True, nogil=True)
def _gram(rows, I, J, AI, AJ, fi, fj, il2, G, scratch):
    """G = A W⁻¹ Aᵀ over `rows` (G[:m, :m]), each entry as `_dot` computes it (the same
    rounding), from the rows that share a robot only: the rows' (robot, row) entries sorted by robot,
    O(m log m + m × rows per robot) where every pair would cost O(m²) `_dot`s. `scratch`: (3, ≥ 2m)
    integers, the entries' robots, the entries and their order."""
    m = rows.shape[0]
    G[:m, :m] = 0.0
    robot, entry, perm = scratch[0], scratch[1], scratch[2]  # entry: 2 × row position a, + 1 for its j side
    n = 0
    for a in range(m):
        k = rows[a]
        g = 0.0  # the diagonal, its i side first as in `_dot`
        if fi[k]:
            g += AI[k, 0] * AI[k, 0] + AI[k, 1] * AI[k, 1] * il2
            robot[n], entry[n] = I[k], 2 * a
            n += 1
        if fj[k]:
            g += AJ[k, 0] * AJ[k, 0] + AJ[k, 1] * AJ[k, 1] * il2
            robot[n], entry[n] = J[k], 2 * a + 1
            n += 1
        G[a, a] = g
    _order_by(robot, n, perm)
    lo = 0
    while lo < n:
        hi = lo + 1
        while hi < n and robot[perm[hi]] == robot[perm[lo]]:
            hi += 1
        for p in range(lo, hi):
            e1 = entry[perm[p]]
            a, c1 = e1 >> 1, AJ if e1 & 1 else AI
            for q in range(p + 1, hi):
                e2 = entry[perm[q]]
                b, c2 = e2 >> 1, AJ if e2 & 1 else AI
                k1, k2 = rows[a], rows[b]
                G[a, b] += c1[k1, 0] * c2[k2, 0] + c1[k1, 1] * c2[k2, 1] * il2
                G[b, a] = G[a, b]
        lo = hi


@numba.njit(cache=True, nogil=True, inline="always")
def _step(k, lam, I, J, AI, AJ, fi, fj, il2, delta):
    """δ −= λ W⁻¹ a_k on the robots of row k."""
    if fi[k]:
        delta[I[k], 0] -= lam * AI[k, 0]
        delta[I[k], 1] -= lam * AI[k, 1] * il2
    if fj[k]:
        delta[J[k], 0] -= lam * AJ[k, 0]
        delta[J[k], 1] -= lam * AJ[k, 1] * il2


@numba.njit(cache=True, nogil=True)
def _active_set_search(rows, I, J, AI, AJ, fi, fj, r, il2, delta, G, M, lam, scratch):
    """The exact solution of a small component by its active set: the first set S (smallest
    first) whose rows' Gram matrix G_SS = A_S W⁻¹ A_Sᵀ is regular, whose multipliers λ_S (from
    G_SS λ = −r_S) are non-negative and whose δ = −W⁻¹ A_Sᵀ λ satisfies every other row satisfies
    the KKT conditions, so δ is the optimum (a strictly convex QP's optimum has multipliers on an
    independent set of rows). Writes δ and returns True, or False if no set qualifies (infeasible,
    or degenerate to rounding: the solver decides)."""
    m = rows.shape[0]
    _gram(rows, I, J, AI, AJ, fi, fj, il2, G, scratch)
    scale = 0.0
    for a in range(m):
        scale = max(scale, abs(r[rows[a]]))
    tol = CLOSED_FORM_TOL * scale
    idx = np.empty(m, dtype=np.intp)
    for size in range(1, m + 1):
        for mask in range(1, 1 << m):
            n = 0
            for a in range(m):
                if mask >> a & 1:
                    idx[n] = a
                    n += 1
            if n != size:
                continue
            for p in range(n):  # G_SS λ = −r_S, Gaussian elimination with partial pivoting
                for q in range(n):
                    M[p, q] = G[idx[p], idx[q]]
                lam[p] = -r[rows[idx[p]]]
            regular = True
            for p in range(n):
                piv = p
                for q in range(p + 1, n):
                    if abs(M[q, p]) > abs(M[piv, p]):
                        piv = q
                if not abs(M[piv, p]) > 1e-12 * G[idx[p], idx[p]]:
                    regular = False
                    break
                if piv != p:
                    for q in range(n):
                        M[p, q], M[piv, q] = M[piv, q], M[p, q]
                    lam[p], lam[piv] = lam[piv], lam[p]
                for q in range(p + 1, n):
                    f = M[q, p] / M[p, p]
                    for c in range(p, n):
                        M[q, c] -= f * M[p, c]
                    lam[q] -= f * lam[p]
            if not regular:
                continue
            for p in range(n - 1, -1, -1):
                v = lam[p]
                for q in range(p + 1, n):
                    v -= M[p, q] * lam[q]
                lam[p] = v / M[p, p]
            ok = True
            for p in range(n):
                ok &= lam[p] >= 0.0
            for a in range(m):  # every row: a_a δ = −Σ G[a, s] λ_s ≤ r_a
                if not ok:
                    break
                v = 0.0
                for p in range(n):
                    v -= G[a, idx[p]] * lam[p]
                ok = v <= r[rows[a]] + tol
            if ok:
                for p in range(n):
                    _step(rows[idx[p]], lam[p], I, J, AI, AJ, fi, fj, il2, delta)
                return True
    return False


@numba.njit(cache=True, nogil=True)
def _cholesky_add(L, s, G, idx, k):
    """Grow the Cholesky factor L (G_SS = L Lᵀ over the rows idx[:s], in L[:s, :s]) by row k:
    solve L l = G_Sk, d = G_kk − l·l. The forward substitution takes four rows of L at a time, so
    that four sums proceed together instead of each addition waiting for the one before; each sum
    still adds its terms in the same order, so l is the same to the last bit. Returns False (idx
    and L[:s, :s] unchanged) if d is not above 1e-12 G_kk, row k depending on S to rounding."""
    new = L[s]
    p = 0
    while p + 4 <= s:  # four rows at a time: four independent sums, each in `q` order as one alone
        r0, r1, r2, r3 = L[p], L[p + 1], L[p + 2], L[p + 3]
        v0, v1, v2, v3 = G[idx[p], k], G[idx[p + 1], k], G[idx[p + 2], k], G[idx[p + 3], k]
        for q in range(p):
            x = new[q]
            v0 -= r0[q] * x
            v1 -= r1[q] * x
            v2 -= r2[q] * x
            v3 -= r3[q] * x
        new[p] = v0 / r0[p]
        v1 -= r1[p] * new[p]
        v2 -= r2[p] * new[p]
        v3 -= r3[p] * new[p]
        new[p + 1] = v1 / r1[p + 1]
        v2 -= r2[p + 1] * new[p + 1]
        v3 -= r3[p + 1] * new[p + 1]
        new[p + 2] = v2 / r2[p + 2]
        v3 -= r3[p + 2] * new[p + 2]
        new[p + 3] = v3 / r3[p + 3]
        p += 4
    while p < s:
        v = G[idx[p], k]
        row = L[p]
        for q in range(p):
            v -= row[q] * new[q]
        new[p] = v / row[p]
        p += 1
    d = G[k, k]
    for q in range(s):
        d -= new[q] * new[q]
    if not d > 1e-12 * G[k, k]:
        return False
    L[s, s] = math.sqrt(d)
    idx[s] = k
    return True


@numba.njit(cache=True, nogil=True)
def _cholesky_remove(L, s, idx, p):
    """Remove position p from the Cholesky factor L[:s, :s] and from idx[:s]: the rows below p
    move up one, which leaves one entry above the diagonal in each; Givens rotations of columns
    (j, j + 1) clear them (an orthogonal factor on the right leaves L Lᵀ unchanged)."""
    for i in range(p, s - 1):
        idx[i] = idx[i + 1]
        for q in range(i + 2):
            L[i, q] = L[i + 1, q]
    for j in range(p, s - 1):
        a, b = L[j, j], L[j, j + 1]
        h = math.hypot(a, b)
        c, t = a / h, b / h
        for i in range(j, s - 1):
            x, y = L[i, j], L[i, j + 1]
            L[i, j], L[i, j + 1] = c * x + t * y, c * y - t * x


@numba.njit(cache=True, nogil=True, inline="always")
def _forward(L, p, idx, rr, y):
    """y[p] of L y = −r_S, given y[:p]."""
    v = -rr[idx[p]]
    for q in range(p):
        v -= L[p, q] * y[q]
    y[p] = v / L[p, p]


@numba.njit(cache=True, nogil=True)
def _back(L, s, y, z):
    """z[:s] from Lᵀ z = y (L's rows read in order)."""
    for p in range(s):
        z[p] = y[p]
    for p in range(s - 1, -1, -1):
        row = L[p]  # a row view: the loop below then compiles to vector instructions
        zp = z[p] / row[p]
        z[p] = zp
        for q in range(p):
            z[q] -= row[q] * zp


@numba.njit(cache=True, nogil=True)
def _compact(rows, I, J, AI, AJ, fi, fj, robot, coef):
    """Each row of the component as two robots and four coefficients, zero on a side that is not
    free (its robot then repeats the other), so that `_slack` reads them without a branch."""
    for a in range(rows.shape[0]):
        k = rows[a]
        robot[a, 0] = I[k] if fi[k] else J[k]
        robot[a, 1] = J[k] if fj[k] else robot[a, 0]
        coef[a, 0], coef[a, 1] = (AI[k, 0], AI[k, 1]) if fi[k] else (0.0, 0.0)
        coef[a, 2], coef[a, 3] = (AJ[k, 0], AJ[k, 1]) if fj[k] else (0.0, 0.0)


@numba.njit(cache=True, nogil=True, inline="always")
def _slack(a, robot, coef, rr, delta):
    """r_a − a_a δ: the component's row a's slack at δ (negative: violated)."""
    i, j = robot[a, 0], robot[a, 1]
    return (rr[a] - (coef[a, 0] * delta[i, 0] + coef[a, 1] * delta[i, 1])
            - (coef[a, 2] * delta[j, 0] + coef[a, 3] * delta[j, 1]))


@numba.njit(cache=True, nogil=True)
def _clear(rows, I, J, fi, fj, delta):
    """δ = 0 on the robots of `rows`."""
    for k in rows:
        if fi[k]:
            delta[I[k], 0] = delta[I[k], 1] = 0.0
        if fj[k]:
            delta[J[k], 0] = delta[J[k], 1] = 0.0


@numba.njit(cache=True, nogil=True)
def _warm_start(rows, I, J, AI, AJ, fi, fj, il2, delta, L, G, lam, y, z, rr, S, idx, mult):
    """Lawson–Hanson's state from the multipliers an earlier round of the tick found (`mult`, by
    table row): rows only join a component, so the rows that were active, from one or several
    earlier components (whose Gram blocks are independent), solve the restricted problem again,
    and each then costs one row of a factorisation instead of an iteration (a search, a forward
    and a back substitution). Their factor is built in row order (a row dependent on those before
    it is left out), z = G_SS⁻¹(−r_S) is solved, and a row whose z is not positive (possible only
    to rounding) leaves until all are: then λ_S = z > 0, λ = 0 elsewhere, δ = −W⁻¹ Aᵀ λ and
    y = L⁻¹(−r_S), the state each iteration starts from. Returns |S| (0 on a component new to the
    dual: the cold start, λ = 0)."""
    m = rows.shape[0]
    s = 0
    for a in range(m):
        if mult[rows[a]] > 0.0 and _cholesky_add(L, s, G, idx, a):
            S[a] = True
            s += 1
    while s:
        for p in range(s):
            _forward(L, p, idx, rr, y)
        _back(L, s, y, z)
        dropped = False
        for p in range(s - 1, -1, -1):  # from the end, so that the positions still to test stay
            if not z[p] > 0.0:
                S[idx[p]] = False
                _cholesky_remove(L, s, idx, p)
                s -= 1
                dropped = True
        if not dropped:
            break
    for p in range(s):
        lam[idx[p]] = z[p]
        _step(rows[idx[p]], z[p], I, J, AI, AJ, fi, fj, il2, delta)
    return s


@numba.njit(cache=True, nogil=True)
def _dual_active_set(rows, I, J, AI, AJ, fi, fj, r, il2, delta, G, L, lam, y, z, rr, S, idx, scratch, mult):
    """The exact solution of a mid-size component through its dual: with G = A W⁻¹ Aᵀ over the
    component's rows, the multipliers λ minimise ½ λᵀGλ + rᵀλ over λ ≥ 0 and δ = −W⁻¹ Aᵀ λ.
    Lawson–Hanson's active-set method: add the row most violated at the current λ (its slack
    r − A δ = r + Gλ most negative), solve G_SS λ_S = −r_S, and step back onto λ ≥ 0 where a
    multiplier turns negative. G_SS's Cholesky factor L is kept from one iteration to the next
    (grown by a row as it enters, rotated as one leaves), with y = L⁻¹(−r_S), and δ is kept with
    λ (a row's slack costs O(1): it touches two robots), so an iteration costs O(m + |S|²) where
    a factorisation would cost O(|S|³). A component that grew from components of earlier rounds
    starts from the rows active there (`_warm_start`). Finite; at the end every row holds (to CLOSED_FORM_TOL
    relative) and λ ≥ 0, the KKT conditions. Writes δ (recomputed from λ) and the rows' multipliers
    into `mult` and returns True, or False with δ = 0 on the component (and its `mult` cleared) if a
    row that enters depends on the active ones to rounding, or the iterations run out: the solver
    decides. δ must be zero on the component's robots."""
    m = rows.shape[0]
    scale = 0.0
    for a in range(m):
        rr[a] = r[rows[a]]
        scale = max(scale, abs(rr[a]))
        lam[a], S[a] = 0.0, False
    _gram(rows, I, J, AI, AJ, fi, fj, il2, G, scratch)
    robot, coef = np.empty((m, 2), dtype=np.intp), np.empty((m, 4))
    _compact(rows, I, J, AI, AJ, fi, fj, robot, coef)
    tol = CLOSED_FORM_TOL * scale
    # active rows idx[:s], G_SS = L[:s, :s] L[:s, :s]ᵀ, y[:s] = L⁻¹(−r_S), next multipliers z[:s]
    s = _warm_start(rows, I, J, AI, AJ, fi, fj, il2, delta, L, G, lam, y, z, rr, S, idx, mult)
    for _ in range(3 * m + 10):
        worst, k = -tol, -1
        for a in range(m):  # the most violated row outside the active set
            if not S[a]:
                w = _slack(a, robot, coef, rr, delta)
                if w < worst:
                    worst, k = w, a
        if k < 0:
            _clear(rows, I, J, fi, fj, delta)
            for p in range(s):
                _step(rows[idx[p]], lam[idx[p]], I, J, AI, AJ, fi, fj, il2, delta)
            for a in range(m):
                mult[rows[a]] = lam[a]
            return True
        if not _cholesky_add(L, s, G, idx, k):
            break
        S[k] = True
        _forward(L, s, idx, rr, y)
        s += 1
        for _inner in range(m + 1):
            _back(L, s, y, z)
            step, block = 1.0, -1
            for p in range(s):  # the longest step from λ towards z that keeps λ ≥ 0, and the row that stops it
                a = idx[p]
                if z[p] <= 0.0:
                    t = lam[a] / (lam[a] - z[p]) if lam[a] - z[p] > 0.0 else 0.0
                    if t < step:
                        step, block = t, a
            for p in range(s):  # λ and δ = −W⁻¹ Aᵀ λ move on together
                a = idx[p]
                new = 0.0 if a == block else lam[a] + step * (z[p] - lam[a])
                _step(rows[a], new - lam[a], I, J, AI, AJ, fi, fj, il2, delta)
                lam[a] = new
            if block < 0:
                break
            p = s - 1
            while p >= 0:  # multipliers that reached zero leave the active set
                a = idx[p]
                if lam[a] <= 0.0:
                    _step(rows[a], -lam[a], I, J, AI, AJ, fi, fj, il2, delta)
                    S[a], lam[a] = False, 0.0
                    _cholesky_remove(L, s, idx, p)
                    s -= 1
                p -= 1
            for p in range(s):
                _forward(L, p, idx, rr, y)
    _clear(rows, I, J, fi, fj, delta)
    for a in range(m):
        mult[rows[a]] = 0.0
    return False


@numba.njit(cache=True, nogil=True)
def closed_form(I, J, AI, AJ, fi, fj, r, start, order, count, l, delta, big, counts, dual_rows, redo, mult):
    """Solve every component of one or two rows exactly in closed form, and of up to
    ENUMERATED_ROWS rows by their active set, writing δ; the others (and any that is degenerate:
    parallel rows, a row without a free coefficient) are listed in `big` for the solver. Only the
    components c with redo[c] are solved (δ must be zero on their robots); the others keep their δ.
    Returns the number listed in `big`."""
    il2 = 1.0 / (l * l)
    nbig = 0
    most = ENUMERATED_ROWS
    for c in range(count):
        size = start[c + 1] - start[c]
        if size <= dual_rows:
            most = max(most, size)
    G, M = np.empty((most, most)), np.empty((most, most + 1))  # M: the search's elimination, the dual's factor
    lam_s, y, z, rr = np.empty(most), np.empty(most), np.empty(most), np.empty(most)
    S, idx = np.empty(most, dtype=np.bool_), np.empty(most, dtype=np.intp)
    scratch = np.empty((3, 2 * most), dtype=np.intp)
    for c in range(count):
        if not redo[c]:
            continue
        size = start[c + 1] - start[c]
        if size > 2:
            rows = order[start[c]:start[c + 1]]
            if size <= ENUMERATED_ROWS:
                solved = _active_set_search(rows, I, J, AI, AJ, fi, fj, r, il2, delta, G, M, lam_s, scratch)
            elif size <= dual_rows:
                solved = _dual_active_set(rows, I, J, AI, AJ, fi, fj, r, il2, delta, G, M, lam_s, y, z, rr, S, idx,
                                          scratch, mult)
                counts[10] += solved
            else:
                solved = False
            if not solved:
                big[nbig] = c
                nbig += 1
            continue
        k1 = order[start[c]]
        g11 = _dot(k1, k1, I, J, AI, AJ, fi, fj, il2)
        if size == 1:
            if r[k1] >= 0.0:
                continue
            if not g11 > 0.0:
                big[nbig] = c
                nbig += 1
                continue
            _step(k1, -r[k1] / g11, I, J, AI, AJ, fi, fj, il2, delta)
            continue
        k2 = order[start[c] + 1]
        g22 = _dot(k2, k2, I, J, AI, AJ, fi, fj, il2)
        g12 = _dot(k1, k2, I, J, AI, AJ, fi, fj, il2)
        r1, r2 = r[k1], r[k2]
        tol = CLOSED_FORM_TOL * max(abs(r1), abs(r2))
        # KKT: δ = −W⁻¹(λ1 a1 + λ2 a2), λ ≥ 0, a_k δ = −(G λ)_k ≤ r_k, equality where λ_k > 0
        if r1 >= 0.0 and r2 >= 0.0:
            continue
        if g11 > 0.0 and r1 < 0.0:
            lam = -r1 / g11
            if -g12 * lam <= r2 + tol:
                _step(k1, lam, I, J, AI, AJ, fi, fj, il2, delta)
                continue
        if g22 > 0.0 and r2 < 0.0:
            lam = -r2 / g22
            if -g12 * lam <= r1 + tol:
                _step(k2, lam, I, J, AI, AJ, fi, fj, il2, delta)
                continue
        det = g11 * g22 - g12 * g12
        if det > 1e-12 * g11 * g22:
            lam1 = (-r1 * g22 + r2 * g12) / det
            lam2 = (-r2 * g11 + r1 * g12) / det
            if lam1 >= 0.0 and lam2 >= 0.0:
                _step(k1, lam1, I, J, AI, AJ, fi, fj, il2, delta)
                _step(k2, lam2, I, J, AI, AJ, fi, fj, il2, delta)
                continue
        big[nbig] = c
        nbig += 1
    return nbig


@numba.njit(cache=True, nogil=True)
def closed_form_round(I, J, AI, AJ, fi, fj, r, work, parent, label, comp, start, order, l, delta, big, counts,
                      dual_rows, fresh, dirty, redo, mult):
    """One round of constraint generation up to the solver: the working set's components, and the
    closed-form ones solved. Rows only join the working set, so a component none of whose robots
    is marked in `dirty` (the free robots of the rows that joined since the last round) is one of
    the last round's components unchanged, and its δ (closed form or solver) stands. The others are
    cleared and solved: on the tick's first round (`fresh`) every component, from δ = 0. `dirty` is
    left cleared. Returns (components, how many are left in `big` for the solver)."""
    if fresh:
        delta[:] = 0.0
        mult[:] = 0.0
    count = components(I, J, fi, fj, work, parent, label, comp, start, order)
    for c in range(count):
        rows = order[start[c]:start[c + 1]]
        redo[c] = fresh
        if not fresh:
            for k in rows:
                if (fi[k] and dirty[I[k]]) or (fj[k] and dirty[J[k]]):
                    redo[c] = True
                    break
        if redo[c]:  # every marked robot is in such a component: clearing them here clears them all
            for k in rows:
                if fi[k]:
                    delta[I[k], 0] = delta[I[k], 1] = 0.0
                    dirty[I[k]] = False
                if fj[k]:
                    delta[J[k], 0] = delta[J[k], 1] = 0.0
                    dirty[J[k]] = False
    return count, closed_form(I, J, AI, AJ, fi, fj, r, start, order, count, l, delta, big, counts, dual_rows, redo,
                              mult)


@numba.njit(cache=True, nogil=True)
def grow(I, J, AI, AJ, fi, fj, r, delta, work, tol):
    """Add to the working set every row that δ violates by more than `tol` (r − A δ < −tol);
    returns whether any was added."""
    added = False
    for k in range(I.shape[0]):
        if work[k]:
            continue
        v = r[k]
        if fi[k]:
            v -= AI[k, 0] * delta[I[k], 0] + AI[k, 1] * delta[I[k], 1]
        if fj[k]:
            v -= AJ[k, 0] * delta[J[k], 0] + AJ[k, 1] * delta[J[k], 1]
        if v < -tol:
            work[k] = True
            added = True
    return added


# --- larger components: Clarabel ------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def assemble(rows, I, J, AI, AJ, fi, fj, r, slot, robots, relaxed, indptr, indices, data, rhs):
    """The constraint matrix of the QP over `rows` in CSC form, its columns (v, w) of each free robot
    the rows touch, numbered in order of first appearance (written to `robots`; `slot` must be −1 on
    them and is reset). relaxed: a slack column per row s_k ≥ 0, rows [A −I; 0 −I], rhs [r; 0].
    Returns (robot count, QP rows); nnz is indptr[ncols]."""
    m = rows.shape[0]
    nr = 0
    for q in range(m):
        k = rows[q]
        for side in range(2):
            free = fi[k] if side == 0 else fj[k]
            robot = I[k] if side == 0 else J[k]
            if free and slot[robot] < 0:
                slot[robot] = nr
                robots[nr] = robot
                nr += 1
    nv = 2 * nr
    ncols = nv + (m if relaxed else 0)
    for col in range(ncols + 1):
        indptr[col] = 0
    for q in range(m):
        k = rows[q]
        if fi[k]:
            indptr[2 * slot[I[k]] + 1] += 1
            indptr[2 * slot[I[k]] + 2] += 1
        if fj[k]:
            indptr[2 * slot[J[k]] + 1] += 1
            indptr[2 * slot[J[k]] + 2] += 1
    if relaxed:
        for q in range(m):
            indptr[nv + q + 1] = 2
    for col in range(ncols):
        indptr[col + 1] += indptr[col]
    fill = indptr[:ncols].copy()
    for q in range(m):  # rows in increasing order: sorted indices within every column
        k = rows[q]
        for side in range(2):
            free = fi[k] if side == 0 else fj[k]
            if not free:
                continue
            robot = I[k] if side == 0 else J[k]
            for d in range(2):
                col = 2 * slot[robot] + d
                indices[fill[col]] = q
                data[fill[col]] = AI[k, d] if side == 0 else AJ[k, d]
                fill[col] += 1
        rhs[q] = r[k]
    if relaxed:
        for q in range(m):
            col = nv + q
            indices[fill[col]], data[fill[col]] = q, -1.0
            indices[fill[col] + 1], data[fill[col] + 1] = m + q, -1.0
            rhs[m + q] = 0.0
    for q in range(nr):
        slot[robots[q]] = -1
    return nr, m


@numba.njit(cache=True, nogil=True)
def step_scale(rows, AI, AJ, fi, fj, r):
    """σ = max(1, max_k |r_k| / |a_k|): the largest single-row step, the solver's variable scale."""
    s = 1.0
    for q in range(rows.shape[0]):
        k = rows[q]
        n2 = 0.0
        if fi[k]:
            n2 += AI[k, 0] * AI[k, 0] + AI[k, 1] * AI[k, 1]
        if fj[k]:
            n2 += AJ[k, 0] * AJ[k, 0] + AJ[k, 1] * AJ[k, 1]
        if n2 > 0.0:
            s = max(s, abs(r[k]) / math.sqrt(n2))
    return s


def solve_rows(ws: Workspace, rows: np.ndarray, relaxed: bool) -> int:
    """The QP over `rows` (their free robots) with Clarabel, adding its δ to ws.delta.

    Returns SOLVED, INFEASIBLE (the solver proved it; never for `relaxed`) or FAILED (it stopped
    without an answer at its tight and at its default tolerances)."""
    m = len(rows)
    robots = ws.robots
    rhs = np.empty(2 * m) if relaxed else np.empty(m)
    if len(ws.indptr) < 5 * m + 1 or len(ws.data) < 6 * m:
        ws.ensure(m)
    nr, _ = assemble(rows, ws.I, ws.J, ws.AI, ws.AJ, ws.fi, ws.fj, ws.r, ws.slot, robots, relaxed,
                     ws.indptr, ws.indices, ws.data, rhs)
    nv = 2 * nr
    ncols = nv + (m if relaxed else 0)
    nnz = int(ws.indptr[ncols])
    sigma = step_scale(rows, ws.AI, ws.AJ, ws.fi, ws.fj, ws.r)
    rhs /= sigma
    if not relaxed and m <= DENSE_ROWS:
        return _daqp(ws, m, nr, nnz, rhs, sigma, robots)
    A = csc_matrix((ws.data[:nnz].copy(), ws.indices[:nnz].copy(), ws.indptr[:ncols + 1].copy()),
                   shape=(len(rhs), ncols))
    P = ws.hessian(nr, m if relaxed else 0)
    q = np.zeros(ncols)
    cones = [clarabel.NonnegativeConeT(len(rhs))]
    for settings in ws.settings:
        try:
            sol = clarabel.DefaultSolver(P, q, A, rhs, cones, settings).solve()
        except Exception:  # noqa: BLE001 — a solver failure is answered by the caller, never a crash
            continue
        status = str(sol.status)
        if status in _INFEASIBLE_STATUS:
            return INFEASIBLE
        x = np.asarray(sol.x, dtype=float)
        if status in ("Solved", "AlmostSolved") and np.isfinite(x).all():
            ws.delta[robots[:nr]] += sigma * x[:nv].reshape(-1, 2)
            return SOLVED
    return FAILED


def _daqp(ws: Workspace, m: int, nr: int, nnz: int, rhs: np.ndarray, sigma: float, robots: np.ndarray) -> int:
    """The strict QP of `solve_rows` (its CSC matrix in the workspace) with DAQP, dense."""
    nv = 2 * nr
    A = np.zeros((m, nv))
    A[ws.indices[:nnz], np.repeat(np.arange(nv), np.diff(ws.indptr[:nv + 1]))] = ws.data[:nnz]
    H = ws.dense_hessian(nr)
    try:
        x, _, flag, _ = daqp.solve(H, np.zeros(nv), A, rhs, np.full(m, -1e30), np.zeros(m, dtype=np.intc),
                                   primal_tol=DAQP_TOL, dual_tol=DAQP_TOL)
    except Exception:  # noqa: BLE001 — a solver failure is answered by the caller, never a crash
        return FAILED
    if flag == -1:
        return INFEASIBLE
    x = np.asarray(x, dtype=float)
    if flag not in (1, 2) or not np.isfinite(x).all():
        return FAILED
    ws.delta[robots[:nr]] += sigma * x.reshape(-1, 2)
    return SOLVED
