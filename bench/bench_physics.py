"""Physics backend speed: the full run loop against bare mj_step of the same model.

For each fleet size N, one scenario (consensus over a star graph, robots on a 1.5 m grid, the
leader on a slow schedule) is stepped two ways in one process, on the same compiled model:

  bare   mujoco.mj_step(m, d, nstep) with fixed controls, nothing else;
  loop   mjformation.simulate.Loop: the controller, the channel, the wheel limits, logging of every
         result array, the backend's record() and advance() (motor targets, one mj_step call,
         health checks, state read) — exactly what `mjformation run --backend physics` executes.

The two are interleaved in chunks of 50 ticks, so load from other processes hits both alike; the
ratio is bare time / loop time over the whole run (1.0 = the Python side costs nothing). Also
printed: the real-time factor of the loop at timesteps of 2 ms and 5 ms, and the largest N that
runs at least in real time (N · rtf, since the cost per tick grows linearly in N).

    .venv/bin/python bench/bench_physics.py [--sizes 5 50 500] [--seconds 20] [--max-ticks-500 400]
"""

from __future__ import annotations

import argparse
import gc
import time

import mujoco
import numpy as np

from mjformation import scenario as scenario_mod
from mjformation.simulate import Loop


def fleet(n: int, timestep: float, duration: float):
    cols = int(np.ceil(np.sqrt(n)))
    robots = [dict(name=f"R{i}", pose=[1.5 * (i % cols), 1.5 * (i // cols), 0.0]) for i in range(n)]
    data = dict(name="bench", duration=duration, control_dt=0.01, robots=robots,
                leader=dict(robot="R0", inputs=[[0, 0.5, 0.0], [2, 0.5, 0.2]]),
                graph=dict(edges=[["R0", f"R{i}"] for i in range(1, n)]),
                controller=dict(type="consensus"), physics=dict(timestep=timestep))
    return scenario_mod.from_dict(data)


def bench(n: int, timestep: float, seconds: float, chunk: int = 50) -> dict:
    sc = fleet(n, timestep, seconds)
    loop = Loop(sc, "physics")
    m, nstep = loop.sim.model, loop.sim.nstep
    d = mujoco.MjData(m)  # bare stepping: the same model, its own data, fixed wheel targets
    d.ctrl[:] = 5.0
    loop.run(1)  # warm-up, untimed: the first call loads the compiled kernels
    mujoco.mj_step(m, d, nstep)
    t_bare = t_loop = 0.0
    gc.disable()
    try:
        done = 1
        while done < sc.ticks:
            c = min(chunk, sc.ticks - done)
            t0 = time.perf_counter()
            for _ in range(c):
                mujoco.mj_step(m, d, nstep)
            t1 = time.perf_counter()
            loop.run(c)
            t2 = time.perf_counter()
            t_bare += t1 - t0
            t_loop += t2 - t1
            done += c
    finally:
        gc.enable()
    assert loop.result.status == "complete" and np.isfinite(loop.arrays["pose"][:done]).all()
    timed = done - 1
    return {"n": n, "timestep": timestep, "ticks": timed, "bare": t_bare, "loop": t_loop,
            "ratio": t_bare / t_loop, "rtf": timed * sc.control_dt / t_loop,
            "us_per_tick_bare": 1e6 * t_bare / timed, "us_per_tick_loop": 1e6 * t_loop / timed}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 50, 500])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--max-ticks-500", type=int, default=400, help="cap the ticks of N >= 500 (slow to build)")
    ap.add_argument("--timesteps", type=float, nargs="+", default=[0.002, 0.005])
    args = ap.parse_args()
    print(f"{'dt':>6} {'N':>5} {'ticks':>6} {'bare us/tick':>13} {'loop us/tick':>13} {'ratio':>6} {'real-time x':>12} {'N at 1x':>8}")
    for timestep in args.timesteps:
        for n in args.sizes:
            seconds = args.seconds if n < 500 else min(args.seconds, args.max_ticks_500 * 0.01)
            r = bench(n, timestep, seconds)
            print(f"{timestep:>6} {n:>5} {r['ticks']:>6} {r['us_per_tick_bare']:>13.0f} {r['us_per_tick_loop']:>13.0f} "
                  f"{r['ratio']:>6.2f} {r['rtf']:>12.1f} {n * r['rtf']:>8.0f}")


if __name__ == "__main__":
    main()
