"""Cold numba compile of the metrics' streaming kernels and of the ideal channel, per kernel.

What a process pays before its first streamed run where numba's disk cache is empty (a clean
clone, every pytest-xdist worker that starts before another has written the cache). Run it with an
empty cache directory, or it measures loading from the cache:

    NUMBA_CACHE_DIR=$(mktemp -d) .venv/bin/python bench/bench_compile.py

It prints the CPU seconds of each top-level compile numba reports (its `numba:compile` events,
nested compiles counted in the kernel that asked for them), after a trivial function has paid
numba's own start-up. Runs against any checkout of the package (PYTHONPATH).
"""

from __future__ import annotations

import time
from collections import defaultdict

import numba
import numpy as np
from numba.core import event


class _CompileTimes(event.Listener):
    """CPU seconds of each outermost compile, by the Python function compiled."""

    def __init__(self):
        self.open: list[float] = []
        self.seconds: dict[str, float] = defaultdict(float)

    def on_start(self, ev):
        self.open.append(time.process_time())

    def on_end(self, ev):
        start = self.open.pop()
        if not self.open:
            self.seconds[ev.data["dispatcher"].py_func.__qualname__] += time.process_time() - start


@numba.njit
def _warm(x):
    return x + 1


def main() -> int:
    _warm(1)  # numba's start-up (LLVM, the typing registry), paid once by any first compile
    times = _CompileTimes()
    event.register("numba:compile", times)
    from mjformation.channel import Channel
    from mjformation.streaming import ClosestPairs, PairwiseSum

    rng = np.random.default_rng(0)
    x = rng.random((1000, 3))
    lanes = PairwiseSum(1000, lanes=3)
    lanes.add(x[:500])
    lanes.add(x[500:])
    assert np.array_equal(lanes.total(), [np.ascontiguousarray(x[:, c]).sum() for c in range(3)])
    squares = PairwiseSum(x.size, square=True)
    squares.add(x)
    assert squares.total() == np.sum(x ** 2)
    pairs = ClosestPairs(100)
    pairs.add(rng.random((50, 100, 3)))
    pairs.closest()
    channel = Channel(np.arange(99), np.arange(1, 100), None, dt=0.01, ticks=10, seed=0,
                      names=[f"R{i}" for i in range(100)])
    pose = rng.random((100, 3))
    for payload in (np.zeros((100, 2)), np.zeros((100, 4)), pose[:, 2:3], np.zeros((100, 2), np.float32)):
        channel.exchange(0, payload)  # consensus, l–φ, a user controller's column, another dtype
    for name, seconds in sorted(times.seconds.items()):
        print(f"{name}: {seconds:.2f} s CPU")
    print(f"total: {sum(times.seconds.values()):.2f} s CPU")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
