"""Kinematic backend speed: the whole run loop against a bare vectorised NumPy floor, in one run.

    .venv/bin/python bench/bench_kinematic.py [--n 5 50 500] [--duration 20]

Consensus on a random spanning tree rooted at the leader, 20 s at 100 Hz. The floor is a minimal
NumPy loop doing the same exact arc integration of a held command for N robots (no controller, no
limits, no logging). Reported: wall seconds per simulated second for both, and their ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mjformation import api
from mjformation.simulate import simulate


def tree_scenario(n: int, duration: float, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    robots = [{"name": f"R{i}", "pose": [float(x) for x in (*rng.uniform(-10, 10, 2), rng.uniform(-1.5, 1.5))]}
              for i in range(n)]
    edges = [[f"R{int(rng.integers(0, i))}", f"R{i}"] for i in range(1, n)]
    return {
        "name": f"bench-tree-{n}", "duration": duration, "control_dt": 0.01,
        "robots": robots, "leader": {"robot": "R0", "reference": {"speed": 1.0, "heading": 0.5}},
        "graph": {"edges": edges}, "controller": {"type": "consensus"},
    }


def floor(n: int, ticks: int, dt: float = 0.01) -> float:
    """A bare vectorised loop: exact arc integration of fixed commands for n unicycles."""
    pose = np.zeros((n, 3))
    v, w = np.ones(n), np.full(n, 0.3)
    start = time.perf_counter()
    for _ in range(ticks):
        half = w * dt / 2
        chord = v * dt * np.sinc(half / np.pi)
        mid = pose[:, 2] + half
        pose[:, 0] += chord * np.cos(mid)
        pose[:, 1] += chord * np.sin(mid)
        pose[:, 2] += w * dt
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[5, 50, 500])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=3, help="best of R")
    args = ap.parse_args()
    print(f"{'N':>6} {'loop s/sim-s':>13} {'floor s/sim-s':>14} {'ratio':>7}")
    for n in args.n:
        sc = api.load(tree_scenario(n, args.duration))
        ticks = sc.ticks
        simulate(api.load(tree_scenario(n, 0.02)))  # warm-up: loads the compiled kernels
        loop = min(simulate(sc).wall_time for _ in range(args.repeat))
        bare = min(floor(n, ticks) for _ in range(args.repeat))
        print(f"{n:>6} {loop / args.duration:>13.5f} {bare / args.duration:>14.5f} {loop / bare:>7.2f}")


if __name__ == "__main__":
    main()
