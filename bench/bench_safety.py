"""Cost of the safety filter per tick against the rest of the tick, at N = 5, 50, 500.

    .venv/bin/python bench/bench_safety.py [--n 5 50 500] [--seconds 5] [--backend kinematic]

A dense fleet: N p3dx robots on a jittered grid 1.2 m apart (safety discs 0.695 m across), random
headings, first-order consensus behind a leader at 1 m/s (the robots turn into each other while
their headings converge), and N/10 posts among them. The run loop (`simulate.Loop`) runs with
`safety: {}`; the filter's own calls are timed in place (CPU time of this process around each call,
so that other jobs on a shared machine count less), the rest of the tick is the loop's CPU time
minus the filter's. Reported per tick (µs): the filter, the rest, how often the filter changed a
command (robot-ticks) and solved a QP (ticks), and the filter's cost on ticks without and with a QP.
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
    spent = [0.0, 0, 0, 0.0]  # filter CPU seconds, ticks with a QP, filter calls, CPU seconds of QP ticks
    inner = loop.safety.__call__
    solve = safety._solve

    def counted_solve(*a):
        spent[1] += 1
        return solve(*a)

    def timed(k, state, raw):
        start, solves = time.process_time(), spent[1]
        out = inner(k, state, raw)
        took = time.process_time() - start
        spent[0] += took
        spent[2] += 1
        if spent[1] > solves:
            spent[3] += took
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
    quiet = ticks - spent[1]
    return {"n": n, "filter_us": 1e6 * spent[0] / ticks, "rest_us": 1e6 * (total - spent[0]) / ticks,
            "no_qp_us": 1e6 * (spent[0] - spent[3]) / max(quiet, 1), "qp_us": 1e6 * spent[3] / max(spent[1], 1),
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


def _warm_up(backend: str) -> None:
    """Load every compiled kernel and the solver once (numba reads its cache at a function's first
    call, which takes far longer than a call): a short run, then a head-on pair that needs a QP."""
    api.run(api.load(dense_scenario(5, 0.05)), backend, write=False)
    sc = api.load({**dense_scenario(2, 0.05), "robots": [{"name": "R0", "pose": [0, 0, 0]}, {"name": "R1", "pose": [1, 0, 3.14]}]})
    filt = safety.SafetyFilter(sc)
    out = safety.safe_command(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, np.pi]]), np.array([[1.0, 0.0], [1.0, 0.0]]),
                              filt.barrier, filt.obstacles, filt.tree)
    assert out.active.all()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[5, 50, 500])
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per fleet")
    ap.add_argument("--backend", default="kinematic", choices=["kinematic", "physics"])
    args = ap.parse_args()
    _warm_up(args.backend)
    print(f"{'N':>5} {'filter µs/tick':>15} {'rest µs/tick':>13} {'filter/rest':>12} {'active':>7} {'QP ticks':>9} "
          f"{'µs no QP':>9} {'µs QP':>7}")
    for n in args.n:
        r = measure(n, args.seconds, args.backend)
        print(f"{n:>5} {r['filter_us']:>15.0f} {r['rest_us']:>13.0f} {r['filter_us'] / r['rest_us']:>12.2f} "
              f"{r['active']:>7.3f} {r['qp_ticks']:>9.2f} {r['no_qp_us']:>9.0f} {r['qp_us']:>7.0f}")


if __name__ == "__main__":
    main()
