"""Long and large runs: a benchmark, not a test.

Cases (each in its own process, so that its peak RSS is its own):
  physics-1h   paper Example 1 (5 robots, consensus) on MuJoCo physics, one hour of simulated time
               at 100 Hz (360,001 ticks);
  kin-1000     1,000 robots on the kinematic backend (consensus on a random spanning tree), 60 s at
               100 Hz (6,001 ticks).
For each: wall time of the simulation, of the metrics and of writing the run directory; peak
memory by tracemalloc (Python + NumPy buffers) and peak RSS (getrusage, and `/usr/bin/time -v`
when present); and the bytes of the result arrays, computed from their shapes before the run —
memory is bounded by the result arrays when peak ≈ arrays + a constant (interpreter, MuJoCo model).

    .venv/bin/python bench/bench_long_runs.py               # both cases, JSON lines + a table
    .venv/bin/python bench/bench_long_runs.py --case kin-1000 --duration 10
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CASES = {
    "physics-1h": {"backend": "physics", "duration": 3600.0, "n": 5},
    "kin-1000": {"backend": "kinematic", "duration": 60.0, "n": 1000},
}


def fleet_data(n: int, duration: float) -> dict:
    """A consensus fleet of `n` robots on a 2 m grid, random headings, over a random tree (seed 0),
    at control_dt 0.01 s: the large-fleet scenario of the benchmarks, as plain data."""
    rng = np.random.default_rng(0)
    side = int(np.ceil(np.sqrt(n)))
    robots = [{"name": f"R{i}", "pose": [float(2.0 * (i % side)), float(2.0 * (i // side)),
                                          float(rng.uniform(-1.5, 1.5))]} for i in range(n)]
    edges = [[f"R{int(rng.integers(0, i))}", f"R{i}"] for i in range(1, n)]
    return {"schema": 1, "name": f"bench-{n}", "duration": duration, "control_dt": 0.01, "robots": robots,
            "leader": {"robot": "R0", "reference": {"speed": 1.0, "heading": 0.5}}, "graph": {"edges": edges},
            "controller": {"type": "consensus"}}


def scenario_for(case: str, duration: float):
    import yaml

    from mjformation import api
    from mjformation.resources import find_scenario

    if case == "physics-1h":
        return api.load(find_scenario("paper_example1_consensus"), [f"duration={duration}"])
    data = fleet_data(CASES[case]["n"], duration)
    return api.load(yaml.safe_load(yaml.safe_dump(data)))


def expected_array_bytes(sc, backend: str) -> int:
    """Bytes of the preallocated result arrays, from the shapes the run loop will use (SPEC §8.3)."""
    from mjformation.backends import make_backend
    from mjformation.channel import make_channel

    T1, n = sc.ticks + 1, len(sc.robots)
    total = T1 * 8 + T1 * n * 8 * (3 + 2 + 2 + 2) + T1 * n  # t, pose, cmd, applied, vel, saturated
    extra = {}
    if backend == "physics":
        sim = make_backend(backend, sc)
        extra.update(sim.series())
        sim.close()
    extra.update(make_channel(sc).series())
    for shape, dtype in extra.values():
        total += T1 * int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
    return int(total)


def run_case(case: str, duration: float) -> dict:
    from mjformation import results
    from mjformation.simulate import simulate

    backend = CASES[case]["backend"]
    sc = scenario_for(case, duration)
    expected = expected_array_bytes(sc, backend)
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    tracemalloc.start()
    t0 = time.perf_counter()
    result = simulate(sc, backend)
    t1 = time.perf_counter()
    _, peak_sim = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    m = results.metrics_of(result)
    t2 = time.perf_counter()
    _, peak_metrics = tracemalloc.get_traced_memory()
    tmp = Path(tempfile.mkdtemp(prefix="bench-long-"))
    try:
        tracemalloc.reset_peak()
        path = results.write(result, results.plan(sc.name, backend, tmp / "run"))
        t3 = time.perf_counter()
        _, peak_write = tracemalloc.get_traced_memory()
        npz_bytes = (path / "results.npz").stat().st_size
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    tracemalloc.stop()
    actual = sum(a.nbytes for a in result.arrays.values())
    return {
        "case": case, "backend": backend, "robots": len(sc.robots), "duration_s": duration,
        "ticks": sc.ticks + 1, "status": result.status, "ticks_completed": result.ticks_completed,
        "wall_sim_s": round(t1 - t0, 2), "wall_metrics_s": round(t2 - t1, 2), "wall_write_s": round(t3 - t2, 2),
        "sim_s_per_simulated_s": round((t1 - t0) / duration, 5),
        "realtime_factor": round(duration / (t1 - t0), 1),
        "arrays_expected_MB": round(expected / 2**20, 1), "arrays_actual_MB": round(actual / 2**20, 1),
        "npz_MB": round(npz_bytes / 2**20, 1),
        "tracemalloc_peak_sim_MB": round(peak_sim / 2**20, 1),
        "tracemalloc_peak_metrics_MB": round(peak_metrics / 2**20, 1),
        "tracemalloc_peak_write_MB": round(peak_write / 2**20, 1),
        "rss_before_run_MB": round(rss_before / 2**20, 1),
        "peak_rss_MB": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "heading_disagreement": m.get("heading_disagreement"),
    }


def child(case: str, duration: float) -> dict:
    """Run one case in a fresh process (under /usr/bin/time -v when present)."""
    cmd = [sys.executable, __file__, "--child", case, "--duration", str(duration)]
    timer = shutil.which("time") and Path("/usr/bin/time").exists()
    if timer:
        cmd = ["/usr/bin/time", "-v", *cmd]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"{case} failed:\n{proc.stderr[-3000:]}")
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    if timer:
        for line in proc.stderr.splitlines():
            if "Maximum resident set size" in line:
                row["time_v_max_rss_MB"] = round(int(line.split(":")[1]) / 1024, 1)
            if "Elapsed (wall clock)" in line:
                row["time_v_elapsed"] = line.split(": ", 1)[1].strip()
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", choices=[*CASES, "all"], default="all")
    p.add_argument("--duration", type=float, default=None, help="override the simulated duration (s)")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        print(json.dumps(run_case(args.child, args.duration)))
        return 0
    cases = list(CASES) if args.case == "all" else [args.case]
    rows = []
    for case in cases:
        duration = args.duration if args.duration is not None else CASES[case]["duration"]
        row = child(case, duration)
        rows.append(row)
        print(json.dumps(row), flush=True)
    print()
    print(f"{'case':12s} {'ticks':>8s} {'sim s':>8s} {'x real':>7s} {'metrics s':>9s} {'write s':>8s} "
          f"{'arrays MB':>9s} {'tm peak MB':>10s} {'peak RSS MB':>11s}")
    for r in rows:
        print(f"{r['case']:12s} {r['ticks']:8d} {r['wall_sim_s']:8.1f} {r['realtime_factor']:7.1f} "
              f"{r['wall_metrics_s']:9.1f} {r['wall_write_s']:8.1f} {r['arrays_expected_MB']:9.1f} "
              f"{max(r['tracemalloc_peak_sim_MB'], r['tracemalloc_peak_metrics_MB'], r['tracemalloc_peak_write_MB']):10.1f} "
              f"{r.get('time_v_max_rss_MB', r['peak_rss_MB']):11.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
