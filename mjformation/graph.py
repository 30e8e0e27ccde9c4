"""The directed communication graph (SPEC §4).

Edge j → i means robot i receives robot j's state. The weighted adjacency A has A[i, j] > 0 iff
j → i: row = receiver, the paper's own definition. Controllers sum over the edge list
(`src`, `dst`, `weight`), which costs O(edges) rather than O(N²).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class GraphError(ValueError):
    """An invalid graph; the message says what is wrong and, where it can, how to fix it."""


@dataclass(frozen=True)
class Graph:
    """Edges as parallel arrays, in the order the scenario gave them (the summation order)."""

    n: int
    src: np.ndarray  # sender index j
    dst: np.ndarray  # receiver index i
    weight: np.ndarray

    @classmethod
    def from_adjacency(cls, A) -> "Graph":
        """Edges of an adjacency matrix, row = receiver: A[i, j] > 0 gives edge j → i."""
        A = np.asarray(A, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise GraphError(f"adjacency must be a square matrix, got shape {A.shape}")
        if not np.all(np.isfinite(A)):
            raise GraphError("adjacency weights must be finite")
        if np.any(A < 0):
            i, j = np.argwhere(A < 0)[0]
            raise GraphError(f"adjacency weights must be non-negative, A[{i}][{j}] = {A[i, j]:g}")
        dst, src = np.nonzero(A)  # row-major: receivers in order, senders ascending
        return cls(A.shape[0], src.astype(np.intp), dst.astype(np.intp), A[dst, src])

    @classmethod
    def from_edges(cls, n: int, edges) -> "Graph":
        """Edges from (sender, receiver, weight) index triples."""
        e = np.asarray(edges, dtype=float).reshape(-1, 3)
        g = cls(n, e[:, 0].astype(np.intp), e[:, 1].astype(np.intp), e[:, 2].copy())
        if not np.all(np.isfinite(g.weight)) or np.any(g.weight <= 0):
            raise GraphError("edge weights must be finite and positive")
        return g

    def adjacency(self) -> np.ndarray:
        """The dense weighted adjacency matrix, row = receiver."""
        A = np.zeros((self.n, self.n))
        np.add.at(A, (self.dst, self.src), self.weight)
        return A

    def transpose(self) -> "Graph":
        return Graph(self.n, self.dst.copy(), self.src.copy(), self.weight.copy())

    def reachable_from(self, root: int) -> np.ndarray:
        """Boolean (n,): which robots receive, directly or through others, what `root` sends."""
        seen = np.zeros(self.n, dtype=bool)
        seen[root] = True
        frontier = [root]
        out: list[list[int]] = [[] for _ in range(self.n)]
        for j, i in zip(self.src.tolist(), self.dst.tolist()):
            out[j].append(i)
        while frontier:
            nxt = []
            for j in frontier:
                for i in out[j]:
                    if not seen[i]:
                        seen[i] = True
                        nxt.append(i)
            frontier = nxt
        return seen

    def has_spanning_tree_from(self, root: int) -> bool:
        return bool(self.reachable_from(root).all())


def validate(graph: Graph, leader: int, names, require_spanning_tree: bool = True) -> None:
    """SPEC §4 checks, each a GraphError naming the problem and, for a transposed matrix, the fix;
    each link at most once."""
    if graph.n != len(names):
        raise GraphError(f"graph has {graph.n} robots but the scenario has {len(names)}")
    twice = _repeated_edge(graph)
    if twice is not None:
        first, again = twice
        j, i = names[int(graph.src[again])], names[int(graph.dst[again])]
        raise GraphError(
            f"edge {j} -> {i} is given twice (edges {first} and {again}): give each link once, with its weight"
        )
    loops = graph.src == graph.dst
    if loops.any():
        raise GraphError(f"self-loop on {names[int(graph.src[loops][0])]}: a robot does not send to itself")
    into_leader = graph.dst == leader
    hint = _transpose_hint(graph, leader, names)
    if into_leader.any():
        sender = names[int(graph.src[into_leader][0])]
        raise GraphError(
            f"edge {sender} -> {names[leader]} goes into the leader, which listens only to its "
            f"reference or schedule{_other_root(graph, leader, names)}{hint}"
        )
    if require_spanning_tree:
        reached = graph.reachable_from(leader)
        if not reached.all():
            missing = ", ".join(names[i] for i in np.flatnonzero(~reached))
            raise GraphError(
                f"no directed spanning tree rooted at the leader {names[leader]}: "
                f"{missing} never receive(s) its state{_other_root(graph, leader, names)}{hint}"
            )


def _repeated_edge(graph: Graph) -> tuple[int, int] | None:
    """Indices (first, second) of the first edge that repeats an earlier one's sender and
    receiver, else None. Two copies would be summed into one weight, or be two lossy links."""
    first: dict[tuple[int, int], int] = {}
    for e, pair in enumerate(zip(graph.src.tolist(), graph.dst.tolist())):
        if pair in first:
            return first[pair], e
        first[pair] = e
    return None


def _other_root(graph: Graph, leader: int, names) -> str:
    """The error's hint when the graph has a spanning tree rooted at another robot (error path only)."""
    other = next((r for r in range(graph.n) if r != leader and graph.has_spanning_tree_from(r)), None)
    return f"; the graph has a spanning tree rooted at {names[other]} instead" if other is not None else ""


def _transpose_hint(graph: Graph, leader: int, names) -> str:
    t = graph.transpose()
    if not np.any(t.dst == leader) and t.has_spanning_tree_from(leader):
        return (
            "; the transpose would be valid: did you write the matrix sender-per-row? "
            "(mjformation reads A[i][j] > 0 as j -> i, row = receiver)"
        )
    return ""
