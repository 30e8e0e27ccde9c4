"""Cost of the safety filter per tick: the same run with and without it, on both backends.

    .venv/bin/python bench/bench_safety.py [--n 5 50 500] [--seconds 2] [--backend kinematic physics]
                                           [--layout grid hex] [--repeat 1] [--obstacles 10000]

Two dense layouts of N p3dx robots with random headings, first-order consensus behind a leader at
1 m/s (the robots turn into each other while their headings converge):

- grid: a jittered square grid 1.2 m apart (safety discs 0.695 m across) and N/10 posts among them;
- hex:  a hexagonal lattice 0.8 m apart (0.1 m between safety discs), no posts: most robots touch
        the barrier of several neighbours, so components are larger and go to the solver.

Each run is timed as CPU time of this process (other jobs on a shared machine count less) over the
whole loop, after a warm-up that loads every compiled kernel and the solver. Reported per completed
tick (µs): without and with the filter, their ratio, the time inside the filter (its calls and
records: `filter`, µs/tick) and that over the run without it (`share`: what the filter adds, read
without the backend's own change of cost, e.g. the contacts of a fleet that collides without the
filter), the share of ticks that needed a QP, and of those the share solved without a solver call
(closed forms, active-set search, the compiled dual active set), split into several components,
and given (in part) to the solver. A run whose physics
diverges (without the filter the hex fleet drives into itself and a robot tips over) is timed up to
there and its row says why it stopped. `--repeat K` runs the pair K times, alternating, and
reports the fastest run of each (on a shared or busy machine the same run scatters by up to 1.5×
from one process state to the next; the fastest is the least disturbed). `--obstacles M` also
times the obstacle metrics (`obstacle_metrics`) of a run among M posts.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mjformation import api, safety
from mjformation.backends.base import Diverged
from mjformation.simulate import Loop


def dense_scenario(n: int, seconds: float, layout: str = "grid", seed: int = 0, safe: bool = True) -> dict:
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    cells = [(i % side, i // side) for i in range(n)]
    if layout == "grid":
        xy = [(1.2 * x + rng.uniform(-0.1, 0.1), 1.2 * y + rng.uniform(-0.1, 0.1)) for x, y in cells]
        posts = [{"shape": "cylinder", "center": [1.2 * (x + 0.5), 1.2 * (y + 0.5)], "radius": 0.1}
                 for x, y in (cells[int(k)] for k in rng.choice(n, size=max(1, n // 10), replace=False))]
    else:
        xy = [(0.8 * (x + 0.5 * (y % 2)), 0.8 * np.sqrt(0.75) * y) for x, y in cells]
        posts = []
    robots = [{"name": f"R{i}", "pose": [float(x), float(y), float(rng.uniform(-np.pi, np.pi))]}
              for i, (x, y) in enumerate(xy)]
    edges = [[f"R{int(rng.integers(0, i))}", f"R{i}"] for i in range(1, n)]
    out = {"name": f"bench-safety-{layout}-{n}", "duration": seconds, "control_dt": 0.01, "robots": robots,
           "leader": {"robot": "R0", "reference": {"speed": 1.0, "heading": 0.0}},
           "graph": {"edges": edges}, "controller": {"type": "consensus"}}
    if posts:
        out["obstacles"] = posts
    if safe:
        out["safety"] = {}
    return out


class _TimedFilter:
    """The run's safety filter, with the CPU time spent in its calls and records summed."""

    def __init__(self, inner):
        self.inner, self.workspace, self.seconds = inner, inner.workspace, 0.0

    def __call__(self, k, state, raw):
        start = time.process_time()
        out = self.inner(k, state, raw)
        self.seconds += time.process_time() - start
        return out

    def record(self, k, out):
        start = time.process_time()
        self.inner.record(k, out)
        self.seconds += time.process_time() - start


def timed_run(data: dict, backend: str):
    """(CPU µs per completed tick, of which in the filter, the filter's solve counts or None, why
    the run stopped early or None) of one run through the run loop. A run whose backend diverges is
    timed up to there."""
    sc = api.load(data)
    loop = Loop(sc, backend)
    if loop.safety is not None:
        loop.safety = _TimedFilter(loop.safety)
    stopped = None
    try:
        start = time.process_time()
        try:
            while loop.run(100):
                pass
        except Diverged as exc:
            stopped = str(exc)
        took = time.process_time() - start
        stats = dict(loop.safety.workspace.stats) if loop.safety is not None else None
        inside = loop.safety.seconds if loop.safety is not None else 0.0
    finally:
        loop.close()
    ticks = max(loop.k, 1)
    return 1e6 * took / ticks, 1e6 * inside / ticks, stats, stopped


def _warm_up(backend: str) -> None:
    """Load every compiled kernel and the solver once (numba reads its cache at a function's first
    call, far slower than a call): short runs of both layouts above the all-pairs size, and the
    filter's solver and relaxed paths on a ring of robots driving at its centre."""
    for layout in ("grid", "hex"):
        timed_run(dense_scenario(safety.BRUTE_FORCE_ROBOTS + 10, 0.1, layout), backend)
    angles = 2 * np.pi * np.arange(8) / 8
    pose = np.column_stack([np.cos(angles), np.sin(angles), angles + np.pi])
    filtered = np.ones(8, dtype=bool)
    barrier = safety.Barrier(np.full(8, 0.35), 0.05, 1.0, False, 4.0, filtered)
    safety.safe_command(pose, np.tile([1.0, 0.0], (8, 1)), barrier)  # one component for the solver
    pose[1, :2] = pose[0, :2] + 0.1  # overlapping discs of two unfiltered robots: infeasible, relaxed
    filtered[1:] = False
    safety.safe_command(pose, np.tile([1.0, 0.0], (8, 1)), barrier)


def fastest_pair(n: int, seconds: float, layout: str, backend: str, repeat: int) -> tuple:
    """`timed_run` without and with the filter, `repeat` times alternating: the fastest of each."""
    runs = [(timed_run(dense_scenario(n, seconds, layout, safe=False), backend),
             timed_run(dense_scenario(n, seconds, layout), backend)) for _ in range(repeat)]
    return tuple(min((run[side] for run in runs), key=lambda timed: timed[0]) for side in (0, 1))


def metrics_cost(m: int, seconds: float) -> float:
    """Seconds of `obstacle_metrics` for a kinematic run of 20 robots among m posts."""
    from mjformation.metrics import obstacle_metrics

    rng = np.random.default_rng(1)
    data = dense_scenario(20, seconds, "grid", safe=False)
    data["obstacles"] = [{"shape": "cylinder", "center": [float(x), float(y)], "radius": 0.05}
                         for x, y in rng.uniform(-100, 100, (m, 2)) if np.hypot(x, y) > 20]
    result = api.run(api.load(data), "kinematic", write=False).result
    start = time.process_time()
    obstacle_metrics(result)
    return time.process_time() - start


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[5, 50, 500])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per run")
    ap.add_argument("--backend", nargs="+", default=["kinematic", "physics"], choices=["kinematic", "physics"])
    ap.add_argument("--layout", nargs="+", default=["grid", "hex"], choices=["grid", "hex"])
    ap.add_argument("--repeat", type=int, default=1, help="runs of each, alternating; the fastest is reported")
    ap.add_argument("--obstacles", type=int, default=0, help="also time the obstacle metrics among this many posts")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1 (got {args.repeat})")
    print(f"{'backend':>9} {'layout':>6} {'N':>5} {'µs/tick':>9} {'+filter':>9} {'ratio':>6} {'filter':>7} "
          f"{'share':>6} {'QP ticks':>9} "
          f"{'closed':>7} {'split':>6} {'solver':>7} {'largest':>8}")
    for backend in args.backend:
        _warm_up(backend)
        for layout in args.layout:
            for n in args.n:
                plain, guarded = fastest_pair(n, args.seconds, layout, backend, args.repeat)
                plain, _, _, plain_stop = plain
                guarded, inside, st, guarded_stop = guarded
                qp = max(st["qp_ticks"], 1)
                ticks = max(st["ticks"], 1)
                notes = [f"{label}: {why}" for label, why in (("without", plain_stop), ("with", guarded_stop)) if why]
                print(f"{backend:>9} {layout:>6} {n:>5} {plain:>9.0f} {guarded:>9.0f} {guarded / plain:>6.2f} "
                      f"{inside:>7.0f} {inside / plain:>6.3f} "
                      f"{st['qp_ticks'] / ticks:>9.2f} {st['closed_form_ticks'] / qp:>7.2f} "
                      f"{st['component_ticks'] / qp:>6.2f} {st['solver_ticks'] / qp:>7.2f} {st['largest_component']:>8}"
                      + (f"  stopped early ({'; '.join(notes)})" if notes else ""), flush=True)
    if args.obstacles:
        print(f"obstacle_metrics, 20 robots, {args.obstacles} posts, {args.seconds:g} s: "
              f"{metrics_cost(args.obstacles, args.seconds):.2f} s CPU")


if __name__ == "__main__":
    main()
