"""Metrics and results writing of large kinematic fleets: a benchmark, not a test.

One case per process (its peak RSS its own): N robots on the kinematic backend, consensus over a
random spanning tree, on a grid 2 m apart with random headings, for D simulated seconds at 100 Hz,
optionally recorded every R-th tick (`--record-dt`); `--controller lphi` makes the tree's edges
l–φ pairs instead, `--communication` adds a lossy, delayed radio. Prints one JSON line: wall time
of the simulation (every tick computed), of the metrics (`results.metrics_of`), of writing the run
directory, the real-time factor of the whole, the peak RSS, and the CPU time (user + system) of the
process. With record_dt the metrics of every tick are accumulated during the simulation where every
metric streams (`streamed`: true), else computed from every tick kept in temporary files at its
end, in `finish_s` (the end of the simulation: those metrics and the recorded rows kept).

    .venv/bin/python bench/bench_metrics.py --robots 1000 --duration 20
    .venv/bin/python bench/bench_metrics.py --robots 10000 --duration 20 --record-dt 0.1
    .venv/bin/python bench/bench_metrics.py --robots 10000 --duration 5 --controller lphi --communication
    /usr/bin/time -v .venv/bin/python bench/bench_metrics.py --robots 10000 --duration 20 --record-dt 0.1

Runs against any checkout of the package (PYTHONPATH): the scenario key record_dt is only passed
when given.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_long_runs import fleet_data  # noqa: E402  (the benchmarks' large fleet, one definition)


def scenario_data(n: int, duration: float, record_dt: float | None, controller: str = "consensus",
                  communication: bool = False) -> dict:
    data = fleet_data(n, duration)
    if record_dt is not None:
        data["record_dt"] = record_dt
    if controller == "lphi":  # each edge of the tree a pair: the follower 2 m behind its leader
        pairs = [{"leader": a, "follower": b, "distance": 2.0, "angle": 0.0} for a, b in data.pop("graph")["edges"]]
        data["controller"] = {"type": "lphi", "pairs": pairs}
    if communication:
        data["communication"] = {"delay": 0.02, "loss": 0.1}
    return data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--record-dt", type=float, default=None)
    ap.add_argument("--controller", choices=["consensus", "lphi"], default="consensus")
    ap.add_argument("--communication", action="store_true", help="a radio with 20 ms delay and 10 %% loss")
    args = ap.parse_args(argv)

    from mjformation import results
    from mjformation.scenario import from_dict
    from mjformation.simulate import Loop

    sc = from_dict(scenario_data(args.robots, args.duration, args.record_dt, args.controller, args.communication))
    t0 = time.perf_counter()
    loop = Loop(sc, "kinematic")
    while loop.run(100):
        pass
    loop.close()
    ts = time.perf_counter()
    result = loop.finish(ts - t0)  # with record_dt: the metrics of every tick, then the recorded rows
    t1 = time.perf_counter()
    m = results.metrics_of(result)
    t2 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        results.write(result, results.plan(sc.name, "kinematic", Path(tmp) / "run"), m)
        t3 = time.perf_counter()
        size = sum(f.stat().st_size for f in (Path(tmp) / "run").iterdir())
    total = t3 - t0
    usage = resource.getrusage(resource.RUSAGE_SELF)
    print(json.dumps({
        "robots": args.robots, "duration_s": args.duration, "record_dt": args.record_dt,
        "controller": args.controller, "communication": args.communication,
        "streamed": bool(getattr(loop, "_streamed", False)),
        "ticks": sc.ticks + 1, "rows": int(len(result.arrays["t"])),
        "simulate_s": round(ts - t0, 3), "finish_s": round(t1 - ts, 3), "metrics_s": round(t2 - t1, 3),
        "write_s": round(t3 - t2, 3),
        "total_s": round(total, 3), "real_time_factor": round(args.duration / total, 3),
        "run_dir_MB": round(size / 1e6, 1),
        "peak_rss_MB": round(usage.ru_maxrss / 1024, 1),
        "cpu_user_s": round(usage.ru_utime, 2), "cpu_system_s": round(usage.ru_stime, 2),
        "min_separation": m.get("min_separation"),
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
