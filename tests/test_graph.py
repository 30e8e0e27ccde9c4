"""The communication graph (SPEC §4): conventions, validation, and consensus over random graphs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mjformation import api
from mjformation.geometry import wrap
from mjformation.graph import Graph, GraphError, validate
from mjformation.schema import ScenarioError
from mjformation.simulate import simulate

NAMES3 = ["L", "F1", "F2"]


# --- conventions ----------------------------------------------------------------------------------


def test_adjacency_row_is_receiver():
    A = [[0, 0, 0], [2.5, 0, 0], [0, 1, 0]]  # A[1][0] > 0: 0 -> 1 ; A[2][1] > 0: 1 -> 2
    g = Graph.from_adjacency(A)
    assert sorted(zip(g.src.tolist(), g.dst.tolist(), g.weight.tolist())) == [(0, 1, 2.5), (1, 2, 1.0)]
    np.testing.assert_array_equal(g.adjacency(), A)
    validate(g, 0, NAMES3)  # a chain L -> F1 -> F2 rooted at the leader: valid


def test_edges_and_adjacency_agree():
    g = Graph.from_edges(3, [(0, 1, 1.0), (0, 2, 0.5), (1, 2, 2.0)])
    A = g.adjacency()
    assert A[1, 0] == 1.0 and A[2, 0] == 0.5 and A[2, 1] == 2.0 and A.sum() == 3.5
    h = Graph.from_adjacency(A)
    assert sorted(zip(h.src.tolist(), h.dst.tolist(), h.weight.tolist())) == sorted(
        zip(g.src.tolist(), g.dst.tolist(), g.weight.tolist()))
    np.testing.assert_array_equal(g.transpose().adjacency(), A.T)


def reach_bfs(n, edges, root):
    seen, stack = {root}, [root]
    while stack:
        j = stack.pop()
        for s, d in edges:
            if s == j and d not in seen:
                seen.add(d)
                stack.append(d)
    return seen


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 8).flatmap(lambda n: st.tuples(
    st.just(n), st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=3 * n))))
def test_reachability_matches_an_independent_search(case):
    n, edges = case
    g = Graph.from_edges(n, [(s, d, 1.0) for s, d in edges])
    for root in range(n):
        want = reach_bfs(n, edges, root)
        assert set(np.flatnonzero(g.reachable_from(root)).tolist()) == want
        assert g.has_spanning_tree_from(root) == (len(want) == n)


# --- validation -------------------------------------------------------------------------------------


@pytest.mark.parametrize("edges, leader, words", [
    ([(0, 1), (1, 1)], 0, ["self-loop", "F1"]),
    ([(0, 1), (1, 2), (2, 0)], 0, ["into the leader", "F2 -> L"]),
    ([(0, 1)], 0, ["spanning tree", "F2"]),  # F2 never hears from the leader
    ([(1, 0), (1, 2)], 0, ["into the leader"]),
])
def test_validate_refuses(edges, leader, words):
    g = Graph.from_edges(3, [(s, d, 1.0) for s, d in edges])
    with pytest.raises(GraphError) as exc:
        validate(g, leader, NAMES3)
    for w in words:
        assert w in str(exc.value)


def test_paper_matrix_gives_the_transpose_hint():
    """The paper's Example 2 matrix is sender-per-row; read row = receiver it is invalid, and the
    error says that the transpose would be valid."""
    g = Graph.from_adjacency([[0, 1, 0], [0, 0, 1], [0, 0, 0]])
    with pytest.raises(GraphError, match="sender-per-row") as exc:
        validate(g, 0, NAMES3)
    assert "\n" not in str(exc.value)
    validate(g.transpose(), 0, NAMES3)  # the hint is right


def test_tree_rooted_elsewhere_is_named():
    g = Graph.from_edges(3, [(1, 0, 1.0), (1, 2, 1.0)])  # F1 -> L, F1 -> F2: a tree rooted at F1
    with pytest.raises(GraphError) as exc:
        validate(g, 0, NAMES3)
    assert "into the leader" in str(exc.value)
    assert "rooted at F1" in str(exc.value)


@pytest.mark.parametrize("A, words", [
    ([[0, 0], [1, 0], [0, 0]], "square"),
    ([[0, 0], [-1, 0]], "non-negative"),
    ([[0, 0], [math.nan, 0]], "finite"),
    ([[0, 0], [math.inf, 0]], "finite"),
])
def test_bad_adjacency_matrices(A, words):
    with pytest.raises(GraphError, match=words):
        Graph.from_adjacency(A)


@pytest.mark.parametrize("weight", [0.0, -1.0, math.nan, math.inf])
def test_bad_edge_weights(weight):
    with pytest.raises(GraphError):
        Graph.from_edges(2, [(0, 1, weight)])


def test_scenario_graph_without_spanning_tree_is_refused(consensus_data):
    consensus_data["graph"] = {"edges": [["L0", "F1"]]}
    with pytest.raises(ScenarioError) as exc:
        api.load(consensus_data)
    assert exc.value.path == "graph.edges" and "F2" in exc.value.message


def test_lphi_pairs_are_the_graph(lphi_data):
    sc = api.load(lphi_data)
    g = sc.links
    assert sorted(zip(g.src.tolist(), g.dst.tolist())) == [(0, 1), (1, 2)]  # leader -> follower


# --- consensus over random graphs -------------------------------------------------------------------


def random_tree(rng, n):
    """A random recursive tree: robot i's parent is uniform among 0..i-1 (root 0 = the leader)."""
    parent = [None] + [int(rng.integers(0, i)) for i in range(1, n)]
    depth = [0] * n
    for i in range(1, n):
        depth[i] = depth[parent[i]] + 1
    return parent, max(depth)


def fleet(names, headings, ref, edges, duration, dt=0.05):
    return {
        "name": "random-graph", "duration": duration, "control_dt": dt, "limits": "none",
        "robots": [{"name": n, "pose": [float(i), 0.0, float(h)]} for i, (n, h) in enumerate(zip(names, headings))],
        "leader": {"robot": names[0], "reference": {"speed": 1.0, "heading": float(ref)}},
        "graph": {"edges": edges},
        "controller": {"type": "consensus"},
    }


def settle_time(depth, e0=math.pi, tol=1e-4):
    """Linearised, a robot at depth d lags the reference through d+1 unit first-order lags (the
    leader's own, then one per edge), so its error is at most e0 · P(Poisson(t) ≤ d). The smallest
    t where that bound is below `tol` (10× under the 1e-3 asserted) is long enough."""
    t = 0.0
    while True:
        t += 0.5
        p = sum(t**j / math.factorial(j) for j in range(depth + 1)) * math.exp(-t)
        if e0 * p < tol:
            return t


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_tree_of_20_reaches_consensus(seed):
    rng = np.random.default_rng(seed)
    n = 20
    names = [f"R{i}" for i in range(n)]
    parent, depth = random_tree(rng, n)
    headings = rng.uniform(-math.pi, math.pi, n)  # anywhere on the circle: a tree converges anyway
    ref = rng.uniform(-math.pi, math.pi)
    edges = [[names[parent[i]], names[i]] for i in range(1, n)]
    rng.shuffle(edges)
    duration = settle_time(depth)
    res = simulate(api.load(fleet(names, headings, ref, [list(e) for e in edges], duration)), "kinematic")
    a = res.arrays
    assert np.max(np.abs(wrap(a["pose"][-1, :, 2] - ref))) < 1e-3
    assert np.max(np.abs(a["vel"][-1, :, 0] - 1.0)) < 1e-3
    # and it had something to do: the initial disagreement was large
    assert np.max(np.abs(wrap(headings - ref))) > 1.0


def has_cycle(n, edges):
    out = {i: [] for i in range(n)}
    for s, d in edges:
        out[s].append(d)
    color = [0] * n

    def dfs(u):
        color[u] = 1
        for v in out[u]:
            if color[v] == 1 or (color[v] == 0 and dfs(v)):
                return True
        color[u] = 2
        return False

    return any(color[u] == 0 and dfs(u) for u in range(n))




@pytest.mark.parametrize("seed, weighted", [
    (0, False), (1, False), (2, False), pytest.param(0, True, id="0-weighted"),
])
def test_random_digraph_with_cycles_in_a_half_circle_reaches_consensus(seed, weighted):
    rng = np.random.default_rng(100 + seed)
    n = 20
    names = [f"R{i}" for i in range(n)]
    parent, _ = random_tree(rng, n)
    idx = [(parent[i], i) for i in range(1, n)]
    while len(idx) < n - 1 + 20:  # extra edges, never into the leader
        j, i = int(rng.integers(0, n)), int(rng.integers(1, n))
        if i != j and (j, i) not in idx:
            idx.append((j, i))
    assert has_cycle(n, idx)
    centre = rng.uniform(-math.pi, math.pi)
    headings = centre + rng.uniform(-1.5, 1.5, n)  # one open half circle (width 3 < π)
    ref = centre + rng.uniform(-1.5, 1.5)
    edges = [[names[j], names[i], float(rng.uniform(0.5, 2.0)) if weighted else 1.0] for j, i in idx]
    # 60 s: with every robot reached from the leader the slowest mode decays at least like a
    # depth-≤19 cascade; seeds 100–102 settle below 1e-3 by ~25 s (checked), 60 s leaves margin.
    res = simulate(api.load(fleet(names, headings, ref, edges, 60.0)), "kinematic")
    th = res.arrays["pose"][:, :, 2]
    assert np.max(np.abs(wrap(th[-1] - ref))) < 1e-3
    # inside a half circle wrap is the identity: headings stay in the hull of the start and θ_ref
    lo, hi = min(headings.min(), ref), max(headings.max(), ref)
    assert th.min() >= lo - 1e-9 and th.max() <= hi + 1e-9
