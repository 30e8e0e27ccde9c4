"""Where the Python time of one physics tick goes, timed in place (between real mj_step calls).

A tick right after mj_step runs with cold caches, where every NumPy or numba call costs about
twice its warm `timeit` figure, so the parts are timed inside a run: the body of
`mjformation.simulate.Loop.run` and `PhysicsBackend.advance`/`record`, written out here with a
clock between the parts (keep it in step with those two). The benchmark scenario of
bench_physics.py; means over the run, in µs per tick.

    .venv/bin/python bench/profile_tick.py [--n 5] [--seconds 20] [--timestep 0.002]
"""

from __future__ import annotations

import argparse
import gc
import time

import mujoco
import numpy as np

from bench_physics import fleet
from mjformation import _kernels
from mjformation.simulate import Loop, _check_command

PARTS = ("controller", "command check", "limits", "logging", "wheel records", "contact query",
         "channel record", "motor writes", "mj_step", "state read")


def profile(n: int, seconds: float, timestep: float) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Mean µs per tick of each part, and the result arrays of ticks 0..T−1 (for checking)."""
    sc = fleet(n, timestep, seconds)
    loop = Loop(sc, "physics")
    loop.run(1)  # binds the record arrays, loads the kernels
    sim, controller, limiter, channel, a = loop.sim, loop.controller, loop.limiter, loop.channel, loop.arrays
    state, omega_prev, T = loop.state, loop.omega_prev, sc.ticks
    clock, total = time.perf_counter, np.zeros(len(PARTS))
    assert sim.latency == 0 and not sim.measured  # the plain path of advance()/_measure()
    gc.disable()
    try:
        fl = sim.fleet
        for k in range(1, T):
            t0 = clock()
            raw = controller(state, k)
            t1 = clock()
            raw = _check_command(raw, n, k, sc)
            t2 = clock()
            applied, omega, sat = limiter(raw, omega_prev)
            t3 = clock()
            _kernels.log_tick(k, state.pose, state.vel, raw, applied, sat,
                              a["pose"], a["vel"], a["cmd"], a["applied"], a["saturated"])
            t4 = clock()
            _kernels.record_wheels(k, fl.target, fl.V, fl.C, fl.S, fl.r_real, fl.true_vel, fl.half_b,
                                   sim._force, sim.index.actuator, sim._qpos, sim._history, sim.index.torque_history,
                                   sim.index.speed_history, sim.nstep, sim._h, *sim._rows)
            t5 = clock()
            sim._contacts[k] = sim._robot_contacts(k)
            t6 = clock()
            channel.record(k, a)
            t7 = clock()
            fl.write_targets(omega)
            t8 = clock()
            mujoco.mj_step(sim.model, sim.data, sim.nstep)
            t9 = clock()
            sim._ticks += 1
            sim._judge(fl.read_truth(), sim._ticks * sim.dt)
            state = sim._measure()
            t10 = clock()
            omega_prev = omega
            total += np.diff([t0, t1, t2, t3, t4, t5, t6, t7, t8, t9, t10])
    finally:
        gc.enable()
    return dict(zip(PARTS, 1e6 * total / (T - 1))), {key: v[:T] for key, v in a.items() if key != "names"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--timestep", type=float, default=0.002)
    args = ap.parse_args()
    parts, _ = profile(args.n, args.seconds, args.timestep)
    for name, us in parts.items():
        print(f"{name:15s} {us:8.1f} µs")
    python = sum(us for name, us in parts.items() if name != "mj_step")
    print(f"{'Python, all':15s} {python:8.1f} µs per tick (N = {args.n}, timestep {args.timestep * 1e3:g} ms)")


if __name__ == "__main__":
    main()
