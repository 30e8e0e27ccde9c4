"""Reductions fed block by block (`streaming`): each equals, to the last bit, the same reduction of
the whole array at once, whatever the blocks."""

from __future__ import annotations

import numpy as np
import pytest

from mjformation.streaming import ClosestPairs, PairwiseSum


def _blocks(x: np.ndarray, count: int, rng) -> list[np.ndarray]:
    cuts = np.sort(rng.integers(0, len(x) + 1, count - 1))
    return np.split(x, cuts)


@pytest.mark.parametrize("n", [0, 1, 7, 8, 127, 128, 129, 1000, 8193, 100_003])
@pytest.mark.parametrize("count", [1, 2, 17])
def test_pairwise_sum_is_numpys_sum(n, count):
    rng = np.random.default_rng(n + count)
    x = rng.normal(0.0, 1e3, n) * rng.choice([1e-8, 1.0, 1e8], n)  # magnitudes far apart: the order shows
    s, squares = PairwiseSum(n), PairwiseSum(n, square=True)
    for part in _blocks(x, count, rng):
        s.add(part)
        squares.add(part)
    assert s.total() == float(np.sum(x)) and squares.total() == float(np.sum(x**2))


def test_pairwise_sum_of_fewer_elements_sums_them_over_the_tree_of_the_size():
    rng = np.random.default_rng(1)
    x = rng.random(5000) * 1e6
    s = PairwiseSum(5000, square=True)
    s.add(x[:1234])
    padded = np.concatenate([x[:1234], np.zeros(5000 - 1234)])
    assert s.total() == float(np.sum(padded**2))


def _brute_force(pose):
    """(distance, i, j, tick): the first tick of the smallest distance, lowest indices at a tie."""
    best = (np.inf, 0, 0, 0)
    n = pose.shape[1]
    for k in range(len(pose)):
        for i in range(n):
            for j in range(i + 1, n):
                d = float(np.hypot(*(pose[k, i, :2] - pose[k, j, :2])))
                if d < best[0]:
                    best = (d, i, j, k)
    return best


@pytest.mark.parametrize("n,group", [(2, None), (6, None), (6, 7), (70, None)])
def test_closest_pairs_over_blocks_is_the_closest_pair_of_every_tick(n, group):
    """The grid search (more than 64 robots) and all pairs in groups of ticks (a group of 7 ticks
    here, so that blocks cut across groups) find the brute-force pair and tick."""
    rng = np.random.default_rng(n)
    pose = np.cumsum(rng.normal(0.0, 0.05, (60, n, 3)), axis=0) + rng.uniform(0.0, 3.0, (1, n, 3))
    want = _brute_force(pose)
    for count in (1, 5, 60):
        pairs = ClosestPairs(n)
        if group is not None:
            pairs.group = group
        for part in _blocks(pose, count, rng):
            pairs.add(part)
        got = pairs.closest()
        assert got[1:] == want[1:] and got[0] == pytest.approx(want[0], rel=1e-15, abs=0)


def test_closest_pairs_stop_at_the_first_non_finite_tick():
    rng = np.random.default_rng(2)
    pose = rng.uniform(0.0, 10.0, (20, 80, 3))
    pose[12, 5, 0] = np.nan
    pose[15:, :2, :2] = 0.0  # robots 0 and 1 on one point after the non-finite tick: not counted
    pairs = ClosestPairs(80)
    pairs.add(pose[:10])
    pairs.add(pose[10:])
    assert pairs.closest()[1:] == _brute_force(pose[:12])[1:]


def test_the_compiled_agreement_errors_are_numpys():
    """`_kernels.agreement_errors` against the NumPy expression it replaces, on headings far from
    zero, on multiples of π, signed zeros, infinities and NaN."""
    from mjformation._kernels import agreement_errors
    from mjformation.geometry import wrap

    rng = np.random.default_rng(4)
    T, N, lead = 40, 9, 3
    pose = rng.normal(0.0, 1.0, (T, N, 3)) * rng.choice([1e-3, 1.0, 1e3, 1e9], (T, N, 3))
    vel = rng.normal(0.0, 1.0, (T, N, 2))
    pose[:5, :, 2] = np.pi * rng.integers(-8, 8, (5, N))
    pose[5, :, 2], pose[6, :, 2] = -0.0, 0.0
    pose[7, 1, 2], pose[8, 2, 2], pose[9, lead, 2], pose[10, 4, 2] = np.inf, -np.inf, np.nan, np.nan
    vel[11, 1, 0], vel[12, lead, 0], vel[13, 5, 0] = np.inf, np.inf, np.nan
    others = [i for i in range(N) if i != lead]
    with np.errstate(all="ignore"):
        want_h = np.max(np.abs(wrap(pose[:, others, 2] - pose[:, [lead], 2])), axis=1)
        want_v = np.max(np.abs(vel[:, others, 0] - vel[:, [lead], 0]), axis=1)
    got_h, got_v = np.empty(T), np.empty(T)
    agreement_errors(pose, vel, lead, got_h, got_v)
    assert np.array_equal(got_h, want_h, equal_nan=True) and np.array_equal(got_v, want_v, equal_nan=True)


@pytest.mark.parametrize("rows", [1, 100, 129, 3001])
def test_pairwise_sums_of_columns_are_numpys_column_sums(rows):
    rng = np.random.default_rng(rows)
    x = rng.normal(0.0, 1e3, (rows, 5)) * rng.choice([1e-8, 1.0, 1e8], (rows, 5))
    s = PairwiseSum(rows, lanes=5)
    for part in _blocks(x, 4, rng):
        s.add(part)
    want = np.array([x[:, c].sum() for c in range(5)])
    assert np.array_equal(s.total(), want)
