"""Sweep benchmarks.

    .venv/bin/python bench/bench_sweep.py [scaling] [--runs 12] [--workers 2] [--duration 30] [--backend physics]
    .venv/bin/python bench/bench_sweep.py friction          # the 6-point friction trend

scaling: N independent runs of Example 2 l–φ apart (seeds 0..N-1, no deviation run) one after
another in this process (`run_point`, the sweep's own task function) vs a sweep on a local spawn
pool of W workers. Reports both wall times, their ratio (goal ≤ 0.85 for 12 physics runs on 2
workers), the sum of the runs' own wall times inside the workers, and the per-run pool overhead
(pool wall × W − Σ worker run time) / N: worker start-up (spawn + imports), pickling, the result
queue and the row/CSV writes. The load average is printed: on a shared machine it dominates.

friction: Example 2 l–φ apart on physics at μ = 1, 0.5, 0.2, 0.1, 0.05, 0.02 (30 s each): RMS
deviation from the kinematic run (worst robot and each robot) and slip, as a table.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mjformation import api, sweep as sw  # noqa: E402
from mjformation.resources import find_scenario  # noqa: E402

SCEN = find_scenario("paper_example2_lphi_apart")


def scaling(args) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="bench-sweep-"))
    try:
        base = api.load(SCEN, [f"duration={args.duration}"]).to_dict()
        load0 = os.getloadavg()
        t0 = time.perf_counter()
        serial_runs = []
        for i in range(args.runs):
            task = {"id": f"s{i}", "values": {}, "seed": i, "overrides": [f"seed={i}"], "base": base,
                    "backend": args.backend, "out": str(tmp / "serial" / f"s{i}"), "deviation": False}
            row = sw.run_point(task)
            assert row["status"] == "complete", row
            serial_runs.append(row["_timing"]["wall_s"])
        serial = time.perf_counter() - t0
        t0, epoch0 = time.perf_counter(), time.time()
        out = sw.sweep(SCEN, [], tmp / "pool", seeds=args.runs, backend=args.backend, workers=args.workers,
                       progress=False, overrides=[f"duration={args.duration}"], deviation=False)
        pool = time.perf_counter() - t0
        timings = sw.read_csv(out / "timings.csv")
        inside = sum(float(t["wall_s"]) for t in timings)
        first = min(float(t["start"]) for t in timings)
        rows = sw.read_csv(out / "sweep.csv")
        assert len(rows) == args.runs and all(r["status"] == "complete" for r in rows)
        load1 = os.getloadavg()
        print(f"{args.runs} {args.backend} runs of Example 2 l-phi apart, {args.duration:g} s simulated each; "
              f"{os.cpu_count()} CPUs; load average before/after {load0[0]:.2f}/{load1[0]:.2f}")
        print(f"serial (one process, one after another): {serial:7.2f} s  "
              f"(per run {serial / args.runs:.2f} s; run_point wall sum {sum(serial_runs):.2f} s)")
        print(f"pool   ({args.workers} spawn workers, sweep()):       {pool:7.2f} s  "
              f"(Σ run wall inside workers {inside:.2f} s)")
        print(f"ratio pool / serial: {pool / serial:.3f}   (goal <= 0.85)   speed-up {serial / pool:.2f}x "
              f"of {args.workers} ideal")
        print(f"pool overhead per run: {(pool * args.workers - inside) / args.runs:.3f} s "
              f"(first run started {first - epoch0:.2f} s after sweep() was called; "
              f"worker run time inflation {inside / sum(serial_runs):.2f}x vs serial)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def friction(args) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="bench-friction-"))
    try:
        mus = "1.0,0.5,0.2,0.1,0.05,0.02"
        t0 = time.perf_counter()
        out = sw.sweep(SCEN, [f"physics.friction={mus}"], tmp / "mu", backend="physics", workers=args.workers,
                       progress=False)
        wall = time.perf_counter() - t0
        rows = sw.read_csv(out / "sweep.csv")
        print(f"6 physics runs of 30 s (+ a kinematic reference each) on {args.workers} workers: {wall:.1f} s")
        print("| μ | status | deviation RMS worst (m) | L | F1 | F2 | lateral slip RMS (m/s) | longitudinal slip RMS (m/s) |")
        print("|---|---|---|---|---|---|---|---|")
        for r in rows:
            g = lambda k: f"{float(r[k]):.4g}"  # noqa: E731
            print(f"| {r['physics.friction']} | {r['status']} | {g('deviation.position_deviation_rms_max')} | "
                  f"{g('deviation.L.position_deviation_rms')} | {g('deviation.F1.position_deviation_rms')} | "
                  f"{g('deviation.F2.position_deviation_rms')} | {g('slip_lateral_rms')} | {g('slip_longitudinal_rms')} |")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("what", nargs="?", default="scaling", choices=("scaling", "friction"))
    p.add_argument("--runs", type=int, default=12)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--duration", type=float, default=30.0)
    p.add_argument("--backend", default="physics", choices=("physics", "kinematic"))
    args = p.parse_args()
    (scaling if args.what == "scaling" else friction)(args)


if __name__ == "__main__":
    main()
