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
