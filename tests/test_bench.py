"""The benchmark helpers that mirror library internals still do what the library does."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from bench_physics import fleet  # noqa: E402
from profile_tick import PARTS, profile  # noqa: E402

from mjformation.simulate import simulate  # noqa: E402


def test_the_profiled_tick_is_the_run_loops_tick():
    """bench/profile_tick.py writes out Loop.run's body with clocks between the parts: its arrays
    must equal a real run's, or the breakdown it prints describes some other loop."""
    parts, arrays = profile(3, 0.3, 0.002)
    assert set(parts) == set(PARTS) and all(us > 0 for us in parts.values())
    real = simulate(fleet(3, 0.002, 0.3), "physics").arrays
    T = len(arrays["t"])
    for key, value in arrays.items():
        np.testing.assert_array_equal(value, real[key][:T], err_msg=key)
