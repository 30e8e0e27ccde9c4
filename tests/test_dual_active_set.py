"""The compiled dual active set (`qp._dual_active_set`) against a reference QP solve.

Each case is one connected component of constraint rows a_k · δ ≤ r_k over the (v, w) changes of
a few robots (pairs of robots and robot–obstacle rows, as the safety filter writes them), solved
through `qp.closed_form_round` as the filter does. The reference is DAQP on the dense primal
problem min Σ δv² + l² δw², and the KKT conditions are checked on the answer itself.
"""

from __future__ import annotations

import daqp
import numpy as np
import pytest
import scipy.linalg

from mjformation import qp

L = 0.05  # projection distance l of the weights diag(1, l²)


def chain(robots: int, rows: int, rng, unfiltered: int = 0):
    """A connected component: a pair row along a chain of the robots, then random pairs and
    robot–obstacle rows up to `rows`; the last `unfiltered` robots are not free (their pair rows
    touch one free robot). Coefficients are random; r is chosen so that a random δ* is feasible
    (A δ* ≤ r) while many rows are violated at δ = 0."""
    I, J, fj = [], [], []
    free = robots - unfiltered
    for i in range(1, robots):
        I.append(int(rng.integers(0, min(i, free)))), J.append(i)
    while len(I) < rows:
        if rng.random() < 0.3:
            I.append(int(rng.integers(0, free))), J.append(-1)
        else:
            i, j = sorted(rng.choice(robots, 2, replace=False).tolist())
            if i >= free:
                continue
            I.append(i), J.append(j)
    I, J = np.array(I[:rows], dtype=np.intp), np.array(J[:rows], dtype=np.intp)
    fi = np.ones(rows, dtype=np.bool_)
    fj = (J >= 0) & (J < free)
    AI = rng.normal(size=(rows, 2)) * [1.0, L]
    AJ = np.where((J >= 0)[:, None], rng.normal(size=(rows, 2)) * [1.0, L], 0.0)
    target = rng.normal(size=(robots, 2)) * [1.0, 1.0 / L]
    target[free:] = 0.0
    lhs = (AI * target[I]).sum(1) + np.where(fj, (AJ * target[np.maximum(J, 0)]).sum(1), 0.0)
    r = lhs + rng.exponential(0.5, rows)
    return table(I, J, AI, AJ, fi, fj, r, robots)


def table(I, J, AI, AJ, fi, fj, r, robots):
    return dict(I=np.asarray(I, dtype=np.intp), J=np.where(np.asarray(J) < 0, 0, J).astype(np.intp),
                AI=np.ascontiguousarray(AI, dtype=float), AJ=np.ascontiguousarray(AJ, dtype=float),
                fi=np.asarray(fi, dtype=np.bool_), fj=np.asarray(fj, dtype=np.bool_),
                r=np.asarray(r, dtype=float), robots=robots)


def solve(t, dual_rows=qp.COMPILED_ROWS, mult=None, work=None):
    """(components, left for the solver, δ) of one closed-form round over the rows of `t` (those in
    `work`, default all). With `mult` (the table rows' multipliers of an earlier round, updated in
    place) the round is a later one of the tick, every robot marked as touched by a joining row."""
    K, n = len(t["r"]), t["robots"]
    delta = np.zeros((n, 2))
    counts = np.zeros(len(qp.STATS), dtype=np.int64)
    fresh = mult is None
    count, nbig = qp.closed_form_round(
        t["I"], t["J"], t["AI"], t["AJ"], t["fi"], t["fj"], t["r"],
        np.ones(K, dtype=np.bool_) if work is None else work,
        np.empty(n, dtype=np.intp), np.full(n, -1, dtype=np.intp), np.empty(K, dtype=np.intp),
        np.empty(K + 1, dtype=np.intp), np.empty(K, dtype=np.intp), L, delta, np.empty(K, dtype=np.intp), counts,
        dual_rows, fresh, np.full(n, not fresh), np.empty(K, dtype=np.bool_), np.zeros(K) if fresh else mult)
    return count, nbig, delta, counts


def dense(t):
    """The component's constraint matrix over (v_0, w_0, v_1, …)."""
    K, n = len(t["r"]), t["robots"]
    A = np.zeros((K, 2 * n))
    for k in range(K):
        if t["fi"][k]:
            A[k, 2 * t["I"][k]:2 * t["I"][k] + 2] += t["AI"][k]
        if t["fj"][k]:
            A[k, 2 * t["J"][k]:2 * t["J"][k] + 2] += t["AJ"][k]
    return A


def reference(t):
    """DAQP's δ of the primal problem, (robots, 2)."""
    A, n = dense(t), t["robots"]
    H = np.diag(np.tile([1.0, L * L], n))
    x, _, flag, _ = daqp.solve(H, np.zeros(2 * n), A, t["r"], np.full(len(t["r"]), -1e30),
                               np.zeros(len(t["r"]), dtype=np.intc), primal_tol=1e-13, dual_tol=1e-13)
    assert flag == 1
    return np.asarray(x).reshape(n, 2)


def assert_kkt(t, delta):
    """δ is feasible and is the projection: with the multipliers of its tight rows (least squares
    on δ = −W⁻¹ Aᵀ λ) λ ≥ 0 and the stationarity residual vanishes."""
    A, scale = dense(t), np.abs(t["r"]).max()
    slack = t["r"] - A @ delta.ravel()
    assert slack.min() >= -1e-9 * scale
    tight = slack <= 1e-8 * scale
    if not tight.any():  # no row binds: the projection is δ = 0
        assert not delta.any()
        return
    W = np.tile([1.0, L * L], t["robots"])
    lam = scipy.linalg.lstsq(A[tight].T, -W * delta.ravel(), lapack_driver="gelsy")[0]
    assert lam.min() >= -1e-7 * max(1.0, lam.max())
    assert np.abs(A[tight].T @ lam + W * delta.ravel()).max() <= 1e-8 * max(1.0, np.abs(W * delta.ravel()).max())


@pytest.mark.parametrize("rows", [7, 12, 30, 64, 150, qp.COMPILED_ROWS])
def test_random_components_equal_the_reference(rows):
    rng = np.random.default_rng(rows)
    solved, trials = 0, 8 if rows <= 64 else 2
    for trial in range(trials):
        t = chain(max(3, rows // 3 + int(rng.integers(0, 4))), rows, rng, unfiltered=trial % 3)
        count, nbig, delta, counts = solve(t)
        assert count == 1
        if nbig:  # left to the solver (dependent to rounding): nothing written
            assert not delta.any()
            continue
        solved += 1
        assert counts[qp.STATS.index("dual_components")] == 1
        assert_kkt(t, delta)
        ref = reference(t)
        assert np.abs(delta - ref).max() <= 1e-8 * max(1.0, np.abs(ref).max())
    assert solved >= trials - 2 if trials > 2 else solved == trials


def padded(rows_of_robot0, r0, robots=5):
    """Rows on robot 0 (obstacle rows (AI, r)) and a chain of pair rows with a wide margin, so the
    component has at least 7 rows and only robot 0's rows bind."""
    AI = list(rows_of_robot0) + [[1.0, 0.0]] * (robots - 1)
    AJ = [[0.0, 0.0]] * len(rows_of_robot0) + [[-1.0, 0.0]] * (robots - 1)
    I = [0] * len(rows_of_robot0) + list(range(robots - 1))
    J = [-1] * len(rows_of_robot0) + list(range(1, robots))
    r = list(r0) + [100.0] * (robots - 1)
    fj = [False] * len(rows_of_robot0) + [True] * (robots - 1)
    return table(I, J, AI, AJ, [True] * len(I), fj, r, robots)


def test_dependent_rows_go_to_the_solver():
    """Robot 0's rows A = (1, 0), B = (0, 1), C = A + B (in units of W): C is the most violated
    and enters first, then A; B is still violated but depends on C and A. No answer is guessed:
    the component is left for the solver with δ untouched."""
    t = padded([[1.0, 0.0], [0.0, L], [1.0, L]], [-1.0, -1.0, -1.5])
    count, nbig, delta, _ = solve(t)
    assert (count, nbig) == (1, 1)
    assert not delta.any()


def test_infeasible_component_goes_to_the_solver():
    t = padded([[1.0, 0.0], [-1.0, 0.0], [0.0, L]], [-1.0, -1.0, 0.5], robots=6)
    count, nbig, delta, _ = solve(t)
    assert (count, nbig) == (1, 1)
    assert not delta.any()


def test_ill_conditioned_active_set_is_exact():
    """Two rows of robot 0 at 1e-4 rad, both binding at the optimum (built from its KKT
    conditions: λ = (1, 1), equality in both): G_SS's condition number is about 1e8, the answer is
    exact to rounding."""
    angle = 1e-4
    a1, a2 = np.array([1.0, 0.0]), np.array([np.cos(angle), L * np.sin(angle)])
    opt = -np.array([1.0, 1.0 / (L * L)]) * (a1 + a2)
    t = padded([a1, a2, [0.0, L]], [a1 @ opt, a2 @ opt, 1e3])
    count, nbig, delta, _ = solve(t)
    assert (count, nbig) == (1, 0)
    assert np.abs(delta[0] - opt).max() <= 1e-9 * np.abs(opt).max()
    assert not delta[1:].any()


@pytest.mark.parametrize("angle, solved", [(1e-4, True), (1e-9, False)])
def test_nearly_parallel_row_leaves_again(angle, solved):
    """Row 2 (10 × (cos, sin) of a small angle in units of W, r = −15) is the most violated and
    enters first, row 1 = (1, 0), r = −2 is then violated and enters; the optimum keeps row 1 alone
    (δ = (−2, 0)), so row 2 must leave again (its multiplier turns negative). At 1e-9 rad row 1
    depends on row 2 to rounding when it enters: the component goes to the solver."""
    t = padded([[1.0, 0.0], 10.0 * np.array([np.cos(angle), L * np.sin(angle)]), [0.0, L]], [-2.0, -15.0, 1e3])
    count, nbig, delta, _ = solve(t)
    assert count == 1
    if solved:
        assert nbig == 0
        np.testing.assert_allclose(delta[0], [-2.0, 0.0], rtol=0, atol=1e-12)
        assert np.abs(delta - reference(t)).max() <= 1e-9
    else:
        assert nbig == 1 and not delta.any()


def test_components_beyond_the_compiled_size_go_to_the_solver():
    rng = np.random.default_rng(3)
    t = chain(30, qp.COMPILED_ROWS + 1, rng)
    count, nbig, delta, counts = solve(t)
    assert (count, nbig) == (1, 1)
    assert not delta.any() and counts[qp.STATS.index("dual_components")] == 0


def scalar_cholesky_row(L, s, G, idx, k):
    """Row s of the factor by the textbook forward substitution, one sum at a time in Python floats
    (IEEE doubles, each operation rounded as written): the reference for the compiled kernel."""
    new = [0.0] * s
    for p in range(s):
        v = G[idx[p], k]
        for q in range(p):
            v -= L[p, q] * new[q]
        new[p] = v / L[p, p]
    d = G[k, k]
    for q in range(s):
        d -= new[q] * new[q]
    return new, d


@pytest.mark.parametrize("m", [1, 4, 5, 11, 18])
def test_the_interleaved_factor_is_the_textbook_factor_bit_for_bit(m):
    """`_cholesky_add` takes four rows at a time (and the rest one by one); every entry must be the
    one the one-sum-at-a-time substitution gives, for every size modulo four, and L Lᵀ = G."""
    rng = np.random.default_rng(m)
    B = rng.normal(size=(m, m + 3))
    G = np.ascontiguousarray(B @ B.T)
    F = np.zeros((m, m + 1))
    idx = np.zeros(m, dtype=np.intp)
    for s in range(m):
        expect, d = scalar_cholesky_row(F, s, G, idx, s)
        assert qp._cholesky_add(F, s, G, idx, s)
        assert F[s, :s].tolist() == expect and F[s, s] == np.sqrt(d)
    np.testing.assert_allclose(F[:, :m] @ F[:, :m].T, G, rtol=0, atol=1e-12 * np.abs(G).max())


def test_the_back_substitution_is_the_textbook_one_bit_for_bit():
    """`_back` (vectorised along each row of L) against Lᵀ z = y solved entry by entry in Python."""
    rng = np.random.default_rng(3)
    m = 13
    F = np.zeros((m, m + 1))
    F[:, :m] = np.tril(rng.normal(size=(m, m))) + 4.0 * np.eye(m)
    y, z = rng.normal(size=m), np.empty(m)
    qp._back(F, m, y, z)
    ref = y.tolist()
    for p in range(m - 1, -1, -1):
        ref[p] /= F[p, p]
        for q in range(p):
            ref[q] -= F[p, q] * ref[p]
    assert z.tolist() == ref
    np.testing.assert_allclose(F[:, :m].T @ z, y, atol=1e-12)


@pytest.mark.parametrize("n", [0, 1, 7, 32, 33, 200])
def test_the_gram_entry_order_is_a_stable_sort(n):
    """`_order_by` (insertion up to 32 entries, merge sort above) is numpy's stable argsort: equal
    robots keep their rows' order, so the Gram matrix adds its terms in the same order either way."""
    key = np.random.default_rng(n).integers(0, max(n // 3, 1), size=n).astype(np.intp)
    perm = np.full(n, -1, dtype=np.intp)
    qp._order_by(key, n, perm)
    assert np.array_equal(perm, np.argsort(key, kind="mergesort"))


@pytest.mark.parametrize("rows", [12, 40, 150])
def test_a_component_that_grew_starts_from_the_last_rounds_multipliers(rows):
    """A later round warm-starts the dual from the multipliers the earlier round found for its rows
    (`qp._warm_start`): solved first over 70 % of the rows, then over all of them, the component
    gets the reference's answer; started from the full problem's own multipliers, the warm start
    alone is that answer (its active rows solve the restricted problem again)."""
    rng = np.random.default_rng(rows + 1)
    t = chain(rows // 3 + 2, rows, rng)
    K, n = len(t["r"]), t["robots"]
    ref = reference(t)
    mult = np.zeros(K)
    first = np.zeros(K, dtype=np.bool_)
    first[: int(0.7 * K)] = True
    first[: t["robots"] - 1] = True  # keep the chain's pair rows: one component
    _, nbig, _, _ = solve(t, mult=mult, work=first)
    assert nbig == 0 and (mult[first] > 0).any() and not mult[~first].any()
    count, nbig, delta, counts = solve(t, mult=mult)
    assert (count, nbig) == (1, 0) and counts[qp.STATS.index("dual_components")] == 1
    assert_kkt(t, delta)
    assert np.abs(delta - ref).max() <= 1e-8 * max(1.0, np.abs(ref).max())
    rows_, il2, m = np.arange(K), 1.0 / (L * L), K
    G, F = np.empty((m, m)), np.empty((m, m + 1))
    lam, y, z, rr = np.zeros(m), np.empty(m), np.empty(m), t["r"].copy()
    S, idx, warm = np.zeros(m, dtype=np.bool_), np.empty(m, dtype=np.intp), np.zeros((n, 2))
    qp._gram(rows_, t["I"], t["J"], t["AI"], t["AJ"], t["fi"], t["fj"], il2, G, np.empty((3, 2 * m), dtype=np.intp))
    s = qp._warm_start(rows_, t["I"], t["J"], t["AI"], t["AJ"], t["fi"], t["fj"], il2, warm, F, G, lam, y, z, rr, S,
                       idx, mult)
    assert s == np.count_nonzero(mult) and np.array_equal(S, mult > 0)
    assert np.abs(warm - delta).max() <= 1e-10 * max(1.0, np.abs(ref).max())
