"""Where MuJoCo's thread pool spends a step: bare mj_step with no pool and with pools of 1, 2, … workers.

    .venv/bin/python bench/bench_threads.py [--robots 1000] [--timestep 0.005] [--steps 200]
                                            [--workers 0 1 2] [--repeat 2]

The world is `bench_scale`'s fleet (N p3dx on a 1.5 m grid, every robot its own island), compiled
once; each measurement steps a fresh MjData with fixed wheel targets, after 20 untimed steps. For
each pool size it prints the wall and CPU time of the steps, the CPU time of every thread of the
process (the caller and the pool's workers, read from /proc), and MuJoCo's own stage timers
(`MjData.timer`: position, collision, constraint, …), so that a pool that does not pay shows where
the time went: a stage that got slower with the pool although it runs on the caller alone points
at the machine (cores that share their execution resources), a constraint stage that got slower
with one worker (no parallelism, only hand-offs) at the cost of the pool's per-task hand-off.

`--workers 0` is no pool (what `physics.threads: 1` runs); `mju_threadpool(d, n)` starts n workers
besides the calling thread. The pool sizes are interleaved `--repeat` times, so a change in the
machine's load hits them alike. Linux only (per-thread CPU times from /proc/self/task).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import mujoco

sys.path.insert(0, str(Path(__file__).resolve().parent))

STAGES = ("POSITION", "POS_KINEMATICS", "POS_COLLISION", "POS_MAKE", "VELOCITY", "CONSTRAINT", "ADVANCE")


def thread_cpu() -> dict[str, float]:
    """CPU seconds (user + system) of every thread of this process, by thread id."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            fields = Path(f"/proc/self/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended meanwhile
            continue
        out[tid] = (int(fields[11]) + int(fields[12])) / tick
    return out


def measure(model: mujoco.MjModel, workers: int, steps: int) -> dict:
    """One measurement: `steps` steps of a fresh MjData with a pool of `workers` (0: none)."""
    data = mujoco.MjData(model)
    data.ctrl[:] = 5.0
    if workers:
        mujoco.mju_threadpool(data, workers)
    mujoco.mj_step(model, data, 20)
    for timer in data.timer:
        timer.duration, timer.number = 0.0, 0
    before, c0, t0 = thread_cpu(), time.process_time(), time.perf_counter()
    mujoco.mj_step(model, data, steps)
    wall, cpu, after = time.perf_counter() - t0, time.process_time() - c0, thread_cpu()
    busy = sorted((after[t] - before.get(t, 0.0) for t in after), reverse=True)
    stages = {s: data.timer[int(getattr(mujoco.mjtTimer, f"mjTIMER_{s}"))].duration for s in STAGES}
    return {"wall": wall, "cpu": cpu, "threads": [b for b in busy if b > 0], "stages": stages}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=1000)
    ap.add_argument("--timestep", type=float, default=0.005)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--workers", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    from bench_physics import fleet
    from mjformation.worldcache import compiled_world

    model, _ = compiled_world(fleet(args.robots, args.timestep, 1.0))
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} cores, load average {load}; "
          f"{args.robots} p3dx, {args.steps} steps of {args.timestep * 1e3:g} ms; times in ms")
    print(f"{'workers':>7} {'wall':>7} {'cpu':>7} {'µs/robot-step':>13}  {'thread CPU':<22}"
          + "".join(f"{s.lower():>15}" for s in STAGES))
    for _ in range(args.repeat):
        for workers in args.workers:
            r = measure(model, workers, args.steps)
            threads = "+".join(f"{1e3 * b:.0f}" for b in r["threads"])
            print(f"{workers:>7} {1e3 * r['wall']:>7.0f} {1e3 * r['cpu']:>7.0f} "
                  f"{1e6 * r['wall'] / args.steps / args.robots:>13.2f}  {threads:<22}"
                  + "".join(f"{1e3 * r['stages'][s]:>15.0f}" for s in STAGES), flush=True)


if __name__ == "__main__":
    main()
