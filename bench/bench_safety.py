"""Cost of the safety filter per tick against the rest of the tick, at N = 5, 50, 500.

    .venv/bin/python bench/bench_safety.py [--n 5 50 500] [--seconds 5] [--backend kinematic]

A dense fleet: N p3dx robots on a jittered grid 1.2 m apart (safety discs 0.695 m across), random
headings, first-order consensus behind a leader at 1 m/s (the robots turn into each other while
their headings converge), and N/10 posts among them. The run loop (`simulate.Loop`) runs with
`safety: {}`; the filter's own calls are timed in place (CPU time of this process around each call,
so that other jobs on a shared machine count less), the rest of the tick is the loop's CPU time
minus the filter's. Reported per tick (µs): the filter, the rest,
and how often the filter changed a command and solved a QP.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mjformation import api, safety
from mjformation.simulate import Loop


def dense_scenario(n: int, seconds: float, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    cells = [(i % side, i // side) for i in range(n)]
    robots = [{"name": f"R{i}", "pose": [1.2 * x + rng.uniform(-0.1, 0.1), 1.2 * y + rng.uniform(-0.1, 0.1),
                                         float(rng.uniform(-np.pi, np.pi))]} for i, (x, y) in enumerate(cells)]
    edges = [[f"R{int(rng.integers(0, i))}", f"R{i}"] for i in range(1, n)]
    posts = [{"shape": "cylinder", "center": [1.2 * (x + 0.5), 1.2 * (y + 0.5)], "radius": 0.1}
             for x, y in (cells[int(k)] for k in rng.choice(n, size=max(1, n // 10), replace=False))]
    return {"name": f"bench-safety-{n}", "duration": seconds, "control_dt": 0.01, "robots": robots,
            "leader": {"robot": "R0", "reference": {"speed": 1.0, "heading": 0.0}},
            "graph": {"edges": edges}, "controller": {"type": "consensus"},
            "obstacles": posts, "safety": {}}


def measure(n: int, seconds: float, backend: str) -> dict:
    sc = api.load(dense_scenario(n, seconds))
    loop = Loop(sc, backend)
    spent = [0.0, 0, 0]  # filter CPU seconds, ticks with a QP, filter calls
    inner = loop.safety.__call__
    solve = safety._solve

    def counted_solve(*a):
        spent[1] += 1
        return solve(*a)

    def timed(k, state, raw):
        start = time.process_time()
        out = inner(k, state, raw)
        spent[0] += time.process_time() - start
        spent[2] += 1
        return out

    loop.safety = _Call(loop.safety, timed)
    safety._solve = counted_solve
    try:
        start = time.process_time()
        while loop.run(100):
            pass
        total = time.process_time() - start
    finally:
        safety._solve = solve
        loop.close()
    ticks = sc.ticks + 1
    a = loop.arrays
    return {"n": n, "filter_us": 1e6 * spent[0] / ticks, "rest_us": 1e6 * (total - spent[0]) / ticks,
            "active": float(a["safety_active"].mean()), "qp_ticks": spent[1] / ticks,
            "contacts": int(a["contacts"].sum()) if "contacts" in a else None}


class _Call:
    """The filter with a timed __call__ (a plain attribute would not be used by `obj(...)`)."""

    def __init__(self, inner, call):
        self._inner, self._call = inner, call

    def __call__(self, k, state, raw):
        return self._call(k, state, raw)

    def __getattr__(self, name):
        return getattr(self._inner, name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[5, 50, 500])
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per fleet")
    ap.add_argument("--backend", default="kinematic", choices=["kinematic", "physics"])
    args = ap.parse_args()
    api.run(api.load(dense_scenario(5, 0.05)), args.backend, write=False)  # warm-up: compiled kernels, imports
    print(f"{'N':>5} {'filter µs/tick':>15} {'rest µs/tick':>13} {'filter/rest':>12} {'active':>7} {'QP ticks':>9}")
    for n in args.n:
        r = measure(n, args.seconds, args.backend)
        print(f"{n:>5} {r['filter_us']:>15.0f} {r['rest_us']:>13.0f} {r['filter_us'] / r['rest_us']:>12.2f} "
              f"{r['active']:>7.3f} {r['qp_ticks']:>9.2f}")


if __name__ == "__main__":
    main()
