"""Reductions over every tick of a run, fed block by block of consecutive ticks (compiled).

A run that records only every R-th tick (`record_dt`) still measures every tick: its metrics are
accumulated while it runs, from blocks of ticks that are then dropped. Each reduction here gives
exactly, bit for bit, what the same reduction over the whole array at once gives, whatever the
blocks:
  PairwiseSum    NumPy's `np.sum` of a float64 array, or of each column of one (its pairwise
                 summation, emulated in order);
  ClosestPairs   the closest pair of robots over all ticks (a grid search carried from tick to tick).
"""

from __future__ import annotations

import math

import numba
import numpy as np

_LEAF = 128  # NumPy's PW_BLOCKSIZE: the pairwise sum adds runs of up to 128 elements in 8 lanes
_STACK = 256  # tasks and partial sums pending: twice the depth of the tree (log2(n / 64) + 1)


@numba.njit(cache=True, nogil=True)
def _leaf(x, off, n, square, r, vals, nv):
    """NumPy's pairwise_sum of rows off … off + n − 1 of x (m, L), n ≤ 128, for each of the L
    columns into vals[nv] (squared if `square`): fewer than 8 rows in sequence from 0.0, else
    eight lanes over the multiples of 8, combined as ((0+1)+(2+3))+((4+5)+(6+7)), then the rest in
    sequence. r (8, L) is scratch. The same code for rows in a chunk and for rows gathered into a
    leaf buffer, and `square` a branch rather than a second specialisation: one compile."""
    L = x.shape[1]
    i = 0
    if n < 8:
        for c in range(L):
            vals[nv, c] = 0.0
    else:
        for j in range(8):
            for c in range(L):
                v = x[off + j, c]
                if square:
                    v = v * v
                r[j, c] = v
        i = 8
        while i < n - n % 8:
            for j in range(8):
                for c in range(L):
                    v = x[off + i + j, c]
                    if square:
                        v = v * v
                    r[j, c] += v
            i += 8
        for c in range(L):
            vals[nv, c] = ((r[0, c] + r[1, c]) + (r[2, c] + r[3, c])) + ((r[4, c] + r[5, c]) + (r[6, c] + r[7, c]))
    while i < n:
        for c in range(L):
            v = x[off + i, c]
            if square:
                v = v * v
            vals[nv, c] += v
        i += 1


@numba.njit(cache=True, nogil=True)
def _pairwise_feed(chunk, square, final, tasks, vals, carry, leaf, r, state):
    """Advance the pairwise sums of the L columns by the rows of `chunk` (m, L) (squared if
    `square`); with `final`, every row not fed yet is 0. vals (STACK, L) holds the partial sums,
    carry (128, L) the rows a leaf waits for, leaf (128, L) and r (8, L) are scratch, state =
    [tasks pending, sums pending, carry start, carry count].

    The tree is NumPy's, the same for every column: a node of n > 128 rows is the sum of its first
    n2 = ⌊n/2⌋ − (⌊n/2⌋ mod 8) and of the rest. It is walked depth first, left to right, with an
    explicit stack of tasks (kind 0: sum a node (off, n); kind 1: add the two partial sums on top);
    a leaf waits until its rows have arrived, which are kept (fewer than 128) from one chunk to the
    next. Written as scalar loops only (no slice assignments), which keeps numba's compile short."""
    nt, nv, carry_start, carry_count = state[0], state[1], state[2], state[3]
    L = chunk.shape[1]
    chunk_start = carry_start + carry_count
    have = chunk_start + chunk.shape[0]
    while nt > 0:
        kind, off, n = tasks[nt - 1, 0], tasks[nt - 1, 1], tasks[nt - 1, 2]
        if kind == 1:
            nt -= 1
            nv -= 1
            for c in range(L):
                vals[nv - 1, c] = vals[nv - 1, c] + vals[nv, c]
        elif final and off >= have:  # beyond the data: a sum of zeros
            nt -= 1
            for c in range(L):
                vals[nv, c] = 0.0
            nv += 1
        elif n > _LEAF:
            n2 = n // 2
            n2 -= n2 % 8
            tasks[nt - 1, 0], tasks[nt - 1, 1], tasks[nt - 1, 2] = 1, 0, 0
            tasks[nt, 0], tasks[nt, 1], tasks[nt, 2] = 0, off + n2, n - n2
            tasks[nt + 1, 0], tasks[nt + 1, 1], tasks[nt + 1, 2] = 0, off, n2
            nt += 2
        elif final or off + n <= have:  # a leaf: its rows are in the chunk, or gathered into `leaf`
            nt -= 1
            src, at = chunk, off - chunk_start
            if off < chunk_start or off + n > have:  # across the carried rows, the chunk and the end
                src, at = leaf, 0
                for p in range(off, off + n):
                    for c in range(L):
                        if p >= have:
                            leaf[p - off, c] = 0.0
                        elif p < chunk_start:
                            leaf[p - off, c] = carry[p - carry_start, c]
                        else:
                            leaf[p - off, c] = chunk[p - chunk_start, c]
            _leaf(src, at, n, square, r, vals, nv)
            nv += 1
        else:
            break
    if nt > 0:  # keep the rows of the leaf waiting, from its first one (moved down, in order)
        off = tasks[nt - 1, 1]
        for p in range(off, have):
            for c in range(L):
                carry[p - off, c] = carry[p - carry_start, c] if p < chunk_start else chunk[p - chunk_start, c]
        carry_start, carry_count = off, have - off
    else:
        carry_start, carry_count = have, 0
    state[0], state[1], state[2], state[3] = nt, nv, carry_start, carry_count


class PairwiseSum:
    """np.sum(x) (or np.sum(x**2) with `square`) of a float64 array of `size` elements given in
    order, in chunks of any lengths: the same value to the last bit, computed as the elements arrive
    (NumPy sums an array pairwise, over a tree fixed by its size). With `lanes` = L, L such sums at
    once, of the columns of rows (m, L) fed in order: x[:, c].sum() for each column c. Fewer
    elements (rows) than `size` sum as if the rest were zeros: the sum of what arrived, over the
    tree of `size`."""

    def __init__(self, size: int, square: bool = False, lanes: int | None = None):
        self.size, self.square, self.lanes = int(size), bool(square), lanes
        width = 1 if lanes is None else int(lanes)
        self._tasks = np.zeros((_STACK, 3), dtype=np.int64)
        self._tasks[0] = (0, 0, self.size)
        self._vals = np.zeros((_STACK, width))
        self._carry = np.zeros((_LEAF, width))
        self._leaf, self._r = np.zeros((_LEAF, width)), np.zeros((8, width))  # scratch of a leaf
        self._state = np.array([1, 0, 0, 0], dtype=np.int64)
        self.fed = 0

    def add(self, values: np.ndarray) -> None:
        """Feed the next elements: any shape, read in C order (float64); with `lanes`, rows (m, L)."""
        rows = np.ascontiguousarray(values, dtype=np.float64)
        rows = rows.reshape(-1, 1) if self.lanes is None else rows.reshape(len(rows), self.lanes)
        take = min(len(rows), self.size - self.fed)
        if take > 0:
            _pairwise_feed(rows[:take], self.square, False, self._tasks, self._vals, self._carry, self._leaf, self._r, self._state)
            self.fed += take

    def total(self):
        """The sum (with `lanes`, the (L,) sums): np.sum of the elements fed followed by zeros up to
        `size` (call once, at the end)."""
        _pairwise_feed(np.zeros((0, self._vals.shape[1])), self.square, True, self._tasks, self._vals, self._carry,
                       self._leaf, self._r, self._state)
        sums = 0.0 + self._vals[0]
        return float(sums[0]) if self.lanes is None else sums


@numba.njit(cache=True, nogil=True)
def _cell_keys(x, y, x0, y0, size, extent, key):
    """Write each robot's cell (column-major) into key (N,), for cells of side `size`, at least 2⁻²⁰
    of the fleet's `extent` (1 where every robot is on one point); return the cells a column
    holds."""
    cell = max(size, extent * 2.0**-20)
    if cell <= 0.0:
        cell = 1.0
    ny = np.int64((y.max() - y0) / cell) + 3
    for i in range(len(x)):
        key[i] = (np.int64((x[i] - x0) / cell) + 1) * ny + np.int64((y[i] - y0) / cell) + 1
    return ny


@numba.njit(cache=True, nogil=True)
def _cell_order(key):
    """The robots in cell order (a stable sort of their keys)."""
    return np.argsort(key, kind="mergesort")


@numba.njit(cache=True, nogil=True)
def _closest_pairs(pose, k0, order, best, who):
    """Carry the closest pair (best[0] = distance, who = i, j, tick) over the ticks k0, k0 + 1, …
    of `pose` (T, N, ≥2), N ≥ 2; `order` (N,) is the robots' cell order of the last tick, updated.

    Tick 0 starts from an upper bound, the closest of the pairs adjacent in the order of a grid of
    about one robot a cell; every later tick from the closest distance so far. A pair at most that
    far apart lies in the same or adjacent cells of a grid of cells of that size, so only those
    pairs are compared, each once: with the robots sorted by cell (column-major keys), a robot's
    own cell and the one above it follow it in that order, and the three cells of the next column
    are found by a pointer that only moves forward. The order of the
    previous tick is re-sorted by insertion (robots change cells rarely: O(N) a tick), by a full
    sort where that would cost more. Cells are at least 2⁻²⁰ of the fleet's extent, so that cell
    keys fit in 64 bits. Of equal distances, the first tick and then the lowest indices win."""
    T, N = pose.shape[0], pose.shape[1]
    key = np.empty(N, np.int64)
    sk = np.empty(N, np.int64)
    for k in range(T):
        x, y = pose[k, :, 0], pose[k, :, 1]
        x0, y0 = x.min(), y.min()
        extent = max(x.max() - x0, y.max() - y0)
        limit = best[0]
        if k0 + k == 0:  # the closest of the pairs adjacent in cell order, cells for about one robot each
            ny = _cell_keys(x, y, x0, y0, extent / math.sqrt(N), extent, key)
            o = _cell_order(key)
            for m in range(N - 1):
                limit = min(limit, math.hypot(x[o[m]] - x[o[m + 1]], y[o[m]] - y[o[m + 1]]))
        elif limit <= 0.0:
            break  # two robots on one point: nothing can be closer
        ny = _cell_keys(x, y, x0, y0, limit, extent, key)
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
            order[:] = _cell_order(key)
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
        if fd < best[0]:
            best[0] = fd
            who[0], who[1], who[2] = fi, fj, k0 + k


class ClosestPairs:
    """The smallest centre distance between two robots over the ticks fed, with the pair (lowest
    indices first) and the first tick at which it occurs.

    All pairs at once for fleets of up to 64 robots, in groups of ticks aligned to tick 0 (NumPy's
    argmin over each group: a group holding a NaN distance counts no pair); for larger ones the
    grid search of `_closest_pairs`, which stops at the first tick with a non-finite position (a
    diverged run): O(N) a tick where robots move less than a cell a tick, O(N log N) at worst,
    whatever the fleet's extent, instead of O(N²)."""

    ALL_PAIRS = 64

    def __init__(self, n: int):
        self.n = n
        self.k = 0  # ticks fed
        self.stopped = n < 2
        self.best, self.who = np.array([np.inf]), np.zeros(3, dtype=np.int64)
        if n <= self.ALL_PAIRS:
            self.iu, self.ju = np.triu_indices(n, 1)
            self.group = max(1, 2_000_000 // max(1, len(self.iu)))
            self._pending: list[np.ndarray] = []
            self._pending_start = 0
        else:
            self.order = np.arange(n)

    def add(self, pose: np.ndarray) -> None:
        """Feed the next ticks' poses (rows, N, ≥2)."""
        rows = len(pose)
        if self.stopped or rows == 0:
            self.k += rows
            return
        if self.n > self.ALL_PAIRS:
            finite = np.isfinite(pose[:, :, :2]).all(axis=(1, 2))
            last = rows if finite.all() else int(np.argmin(finite))  # stop at the first non-finite tick
            if last:
                _closest_pairs(pose[:last], self.k, self.order, self.best, self.who)
            self.stopped = last < rows
        else:
            self._add_grouped(pose[:, :, :2])
        self.k += rows

    def _add_grouped(self, xy: np.ndarray) -> None:
        pos = 0
        while pos < len(xy):
            k = self.k + pos  # the tick of xy[pos]
            start = k - k % self.group
            take = min(start + self.group - k, len(xy) - pos)
            if k == start and take == self.group:
                self._all_pairs(xy[pos: pos + take], k)
            else:
                if not self._pending:
                    self._pending_start = start
                self._pending.append(np.array(xy[pos: pos + take]))
                if k + take == start + self.group:
                    self._flush()
            pos += take

    def _flush(self) -> None:
        if self._pending:
            p = np.concatenate(self._pending)
            self._pending = []
            self._all_pairs(p, self._pending_start)

    def _all_pairs(self, p: np.ndarray, k0: int) -> None:
        iu, ju = self.iu, self.ju
        d = np.hypot(p[:, iu, 0] - p[:, ju, 0], p[:, iu, 1] - p[:, ju, 1])
        k, m = np.unravel_index(np.argmin(d), d.shape)
        if d[k, m] < self.best[0]:
            self.best[0] = float(d[k, m])
            self.who[:] = (int(iu[m]), int(ju[m]), k0 + int(k))

    def closest(self) -> tuple[float, int, int, int] | None:
        """(distance, i, j, tick) over every tick fed, or None where no finite distance was seen."""
        if self.n <= self.ALL_PAIRS and not self.stopped:
            self._flush()
        dist = float(self.best[0])
        if not math.isfinite(dist):
            return None
        return dist, int(self.who[0]), int(self.who[1]), int(self.who[2])
