"""Metric functions against brute force (the large-fleet path of min_separation)."""

from __future__ import annotations

import numpy as np
import pytest

from mjformation.metrics import min_separation


@pytest.mark.parametrize("n", [3, 64, 65, 150])
def test_min_separation_equals_the_brute_force_minimum_over_all_pairs_and_ticks(n):
    rng = np.random.default_rng(n)
    pose = rng.uniform(-20, 20, (40, n, 3))
    t = np.arange(40) * 0.1
    got = min_separation(t, pose, [f"R{i}" for i in range(n)])
    iu, ju = np.triu_indices(n, 1)
    d = np.hypot(pose[:, iu, 0] - pose[:, ju, 0], pose[:, iu, 1] - pose[:, ju, 1])
    k, m = np.unravel_index(np.argmin(d), d.shape)
    assert got["distance"] == pytest.approx(d[k, m], rel=1e-12)
    assert got["pair"] == [f"R{iu[m]}", f"R{ju[m]}"] and got["t"] == pytest.approx(t[k])


@pytest.mark.parametrize("case", ["spread", "a-line", "far-apart-pair-closes", "coincident", "non-finite"])
def test_min_separation_of_large_fleets_in_awkward_layouts(case):
    """The grid search agrees with brute force exactly (distance, pair, tick) in layouts that strain
    cells: a huge extent with one close pair, robots on one line, two robots that meet late, two
    robots on one point, a tick that is not finite (nothing after it counts)."""
    rng = np.random.default_rng(7)
    n, T = 120, 30
    pose = rng.uniform(-50, 50, (T, n, 3))
    if case == "spread":
        pose[:, :, :2] *= 1e6
        pose[17, 5, :2] = pose[17, 90, :2] + [3e-3, -1e-3]
    elif case == "a-line":
        pose[:, :, 0] = 1.0
    elif case == "far-apart-pair-closes":
        pose[:] = pose[0]
        pose[:, 3, :2] = pose[:, 40, :2] + np.linspace(5e3, 1e-4, T)[:, None]
    elif case == "coincident":
        pose[9:, 7, :2] = pose[9:, 8, :2]
    elif case == "non-finite":
        pose[12:, 0, :2] = pose[12:, 1, :2]
        pose[11, 2, 0] = np.inf
    got = min_separation(np.arange(T) * 0.1, pose, [f"R{i}" for i in range(n)])
    ok = np.isfinite(pose[:, :, :2]).all(axis=(1, 2))
    last = T if ok.all() else int(np.argmin(ok))
    iu, ju = np.triu_indices(n, 1)
    p = pose[:last]
    d = np.hypot(p[:, iu, 0] - p[:, ju, 0], p[:, iu, 1] - p[:, ju, 1])
    k, m = np.unravel_index(np.argmin(d), d.shape)
    assert got["distance"] == d[k, m] and got["t"] == pytest.approx(k * 0.1)
    assert got["pair"] == [f"R{iu[m]}", f"R{ju[m]}"]
