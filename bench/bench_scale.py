"""How mjformation scales with the fleet: composition, stepping, threads, memory, per-tick parts.

    .venv/bin/python bench/bench_scale.py [--sizes 100 1000 10000] [--seconds 1] [--threads 1 2]
                                          [--timesteps 0.002 0.005] [--record-dt S] [--parts-only]

Fleet: N p3dx on a square grid 1.5 m apart, consensus over a star graph of the leader R0
(`bench_physics.fleet`). Every measurement runs in a fresh subprocess of this script, so peak
memory (`ru_maxrss`) is that measurement's alone and no cache or warm-up leaks between them.

  compose / compile   `world.build_world` (the MJCF text of the fleet, parsed once) and
                      `spec.compile()` with an empty cache: what a first run pays
  cached load         `worldcache.compiled_world` on a filled cache (load the .mjb, write the
                      parameters): what every later run, sweep point or trial of that world pays
  sweep               a sweep over start poses (--sweep-points worlds, every robot moved and
                      turned at each point) through `worldcache.compiled_world` on an empty cache:
                      compiles (cache entries made) and CPU seconds, first point and later ones
  run 1 tick          `python -m mjformation run SCENARIO --backend physics` of one tick, end to
                      end (interpreter start, imports, scenario, cached world, writing the run)
  µs / robot-step     the full run loop (`simulate.Loop`: controller, limits, logging, backend),
                      wall time per robot per control tick, after one untimed tick; for physics
                      also per MuJoCo step (control_dt / timestep steps a tick)
  rtf                 real-time factor = simulated / wall time (≥ 1: at least real time)
  peak MB             peak resident memory of the measuring process
  *_cpu, rtf_cpu      the same in CPU time of the process (all its threads): on a shared machine
                      wall times grow with the others' load, CPU times much less; rtf_cpu is the
                      real-time factor the work would reach on cores of its own (for 1 thread;
                      for 2, CPU time counts both threads, so rtf_cpu shows the pool's overhead)

Then, with --parts (default on), the per-tick parts that must stay linear, timed at each N:
the consensus and l–φ controller steps, the ideal and a lossy delayed channel, and the world
index (`WorldIndex` build, `robot_contacts`). Each line prints the CPU time per call (the best
of five batches) and its ratio to the previous size (linear: ≈ the ratio of the sizes).

The numbers depend on the machine and on what else runs on it: report them with the machine's
load (printed first). `--record-dt S` passes `--set record_dt=S` to the runs, for a build of
mjformation whose scenarios have that key (decimated recording); it is refused otherwise.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))


def _scenario(n: int, timestep: float, seconds: float, threads, record_dt=None):
    from bench_physics import fleet

    sc = fleet(n, timestep, seconds)
    data = sc.to_dict()
    data["physics"]["threads"] = threads
    if record_dt is not None:
        data["record_dt"] = record_dt
    from mjformation import scenario as scenario_mod

    return scenario_mod.from_dict(data)


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# --- one measurement, in its own process -----------------------------------------------------

def one_compose(n: int) -> dict:
    from mjformation import world, worldcache

    sc = _scenario(n, 0.005, 0.01, 1)
    c0, t0 = time.process_time(), time.perf_counter()
    spec = world.build_world(sc)
    c1, t1 = time.process_time(), time.perf_counter()
    spec.compile()
    c2, t2 = time.process_time(), time.perf_counter()
    worldcache.compiled_world(sc)  # fills the cache (compiles once more)
    c3, t3 = time.process_time(), time.perf_counter()
    _, hit = worldcache.compiled_world(sc)
    c4, t4 = time.process_time(), time.perf_counter()
    assert hit
    return {"compose_s": t1 - t0, "compile_s": t2 - t1, "cached_load_s": t4 - t3,
            "compose_cpu": c1 - c0, "compile_cpu": c2 - c1, "cached_load_cpu": c4 - c3, "peak_mb": _peak_mb()}


def one_step(n: int, backend: str, timestep: float, threads: int, seconds: float, record_dt) -> dict:
    from mjformation.simulate import Loop

    sc = _scenario(n, timestep, seconds, threads, record_dt)
    loop = Loop(sc, backend)
    loop.run(1)  # untimed: loads the compiled kernels, first contacts
    ticks = sc.ticks - 1
    c0, t0 = time.process_time(), time.perf_counter()
    loop.run(ticks)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sim = ticks * float(sc.control_dt)
    out = {"us_robot_tick": wall / ticks / n * 1e6, "rtf": sim / wall, "cpu_per_wall": cpu / wall,
           "rtf_cpu": sim / cpu, "peak_mb": _peak_mb()}
    if backend == "physics":
        out["us_robot_step"] = out["us_robot_tick"] / round(float(sc.control_dt) / timestep)
    return out


def _timed(fn, repeat: int, batches: int = 5) -> float:
    """CPU seconds per call of `fn`, the best of `batches` batches of `repeat` calls (robust to
    other processes taking the core)."""
    fn()
    best = math.inf
    for _ in range(batches):
        t0 = time.process_time()
        for _ in range(repeat):
            fn()
        best = min(best, (time.process_time() - t0) / repeat)
    return best


def one_parts(n: int, with_index: bool) -> dict:
    import mujoco

    from mjformation import scenario as scenario_mod
    from mjformation.backends.base import FleetState
    from mjformation.channel import Channel, CommunicationSpec
    from mjformation.controllers.consensus import Consensus
    from mjformation.controllers.lphi import Lphi
    from mjformation.world import WorldIndex
    from mjformation.worldcache import compiled_world

    out = {}
    sc = _scenario(n, 0.005, 0.1, 1)
    rng = np.random.default_rng(0)
    state = FleetState(rng.uniform(-50, 50, (n, 3)), rng.uniform(0, 1, (n, 2)))
    src, dst = sc.links.src, sc.links.dst
    ctl = Consensus(sc, Channel(src, dst, None, dt=0.01, ticks=sc.ticks, seed=0, names=sc.names))
    out["consensus_ms"] = _timed(lambda: ctl(state, 1), 50) * 1e3
    data = sc.to_dict()  # l–φ chain: robot i follows robot i−1
    data["controller"] = {"type": "lphi", "pairs": [
        {"leader": f"R{i - 1}", "follower": f"R{i}", "distance": 1.5, "angle": 3.14159} for i in range(1, n)]}
    data.pop("graph")
    lsc = scenario_mod.from_dict(data)
    lctl = Lphi(lsc, Channel(lsc.links.src, lsc.links.dst, None, dt=0.01, ticks=lsc.ticks, seed=0, names=lsc.names))
    out["lphi_ms"] = _timed(lambda: lctl(state, 1), 50) * 1e3
    payload = rng.normal(size=(n, 2))
    ideal = Channel(src, dst, None, dt=0.01, ticks=10**6, seed=0, names=sc.names)
    out["channel_ideal_ms"] = _timed(lambda: ideal.exchange(1, payload), 200) * 1e3
    lossy_spec = scenario_mod.from_dict({**sc.to_dict(), "communication": {"delay": 0.02, "jitter": 0.01, "loss": 0.1}}
                                        ).communication
    lossy = Channel(src, dst, lossy_spec, dt=0.01, ticks=10**6, seed=0, names=sc.names)
    k = iter(range(10**6))
    out["channel_lossy_ms"] = _timed(lambda: lossy.exchange(next(k), payload), 200) * 1e3
    if not with_index:
        return out
    model, _ = compiled_world(sc)
    out["world_index_build_ms"] = _timed(lambda: WorldIndex(model, sc.names), 1, 3) * 1e3
    ix = WorldIndex(model, sc.names)
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    out["robot_contacts_ms"] = _timed(lambda: ix.robot_contacts(d), 50) * 1e3
    out["ncon"] = int(d.ncon)
    return out


def one_sweep(n: int, points: int) -> dict:
    """A sweep over start poses: `points` worlds of the same fleet, each robot moved and turned a
    little more at each point, through `worldcache.compiled_world` on an empty cache. Compiles =
    entries the sweep left in the cache (one per compile, whatever the build of mjformation)."""
    from mjformation import scenario as scenario_mod, worldcache

    with tempfile.TemporaryDirectory() as cache:
        os.environ[worldcache.ENV] = cache
        data = _scenario(n, 0.005, 0.01, 1).to_dict()
        worlds = []
        for k in range(points):
            for i, rb in enumerate(data["robots"]):
                x, y, theta = rb["pose"]
                rb["pose"] = [x + 0.01 * math.cos(i + k), y + 0.01 * math.sin(i + k), theta + 0.05]
            worlds.append(scenario_mod.from_dict(data))
        c0, t0 = time.process_time(), time.perf_counter()
        per_point = []
        for sc in worlds:
            c = time.process_time()
            worldcache.compiled_world(sc)
            per_point.append(time.process_time() - c)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        compiles = len(list(Path(cache).glob("*.mjb")))
    return {"points": points, "compiles": compiles, "sweep_cpu": cpu, "sweep_s": wall,
            "first_point_cpu": per_point[0], "later_point_cpu": sum(per_point[1:]) / max(1, points - 1),
            "peak_mb": _peak_mb()}


def one_run_tick(n: int, cache: str) -> dict:
    """`mjformation run` of one tick, twice: the first fills the cache, the second is timed."""
    from mjformation import scenario as scenario_mod

    sc = _scenario(n, 0.005, 0.01, 1)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.yaml"
        path.write_text(sc.to_yaml())
        env = dict(os.environ, MJFORMATION_CACHE=cache, PYTHONPATH=str(ROOT))
        times = []
        for _ in range(2):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "mjformation", "run", str(path), "--backend", "physics",
                            "--out", str(Path(tmp) / "run"), "--overwrite"], env=env, check=True,
                           capture_output=True)
            times.append(time.perf_counter() - t0)
    return {"first_run_s": times[0], "cached_run_s": times[1]}


# --- the driver ------------------------------------------------------------------------------

def measure(kind: str, *args) -> dict:
    cmd = [sys.executable, __file__, "--one", json.dumps([kind, *args])]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    if proc.returncode != 0:
        return {"error": (proc.stderr.strip().splitlines() or ["failed"])[-1]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _fmt(d: dict) -> str:
    return "  ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in d.items())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 1000, 10000])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per stepping measurement")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--timesteps", type=float, nargs="+", default=[0.002, 0.005])
    ap.add_argument("--record-dt", type=float, default=None)
    ap.add_argument("--skip", nargs="*", default=[], choices=["compose", "sweep", "run", "step", "parts"])
    ap.add_argument("--sweep-points", type=int, default=10, help="worlds in the sweep over start poses")
    ap.add_argument("--physics-max", type=int, default=10**9,
                    help="measure the physics backend (and the world index) only up to this N: the first "
                         "compile of a world is quadratic in MuJoCo (minutes of CPU at 10,000 robots)")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        kind, *rest = json.loads(args.one)
        print(json.dumps({"compose": one_compose, "step": one_step, "parts": one_parts, "run": one_run_tick,
                          "sweep": one_sweep}[kind](*rest)))
        return 0
    if args.record_dt is not None:
        from mjformation.scenario import Scenario
        import dataclasses

        if "record_dt" not in {f.name for f in dataclasses.fields(Scenario)}:
            print("error: --record-dt: this build of mjformation has no record_dt key", file=sys.stderr)
            return 2
    print(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} cores, "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    cache = tempfile.mkdtemp(prefix="bench-scale-cache-")
    prev: dict = {}
    for n in args.sizes:
        physics = n <= args.physics_max
        if "compose" not in args.skip and physics:
            print(f"N={n:>6} physics  compose {_fmt(measure('compose', n))}", flush=True)
        if "sweep" not in args.skip and physics:
            print(f"N={n:>6} physics  sweep {_fmt(measure('sweep', n, args.sweep_points))}", flush=True)
        if "run" not in args.skip and physics:
            print(f"N={n:>6} physics  run 1 tick {_fmt(measure('run', n, cache))}", flush=True)
        if "step" not in args.skip:
            print(f"N={n:>6} kinematic step {_fmt(measure('step', n, 'kinematic', 0.002, 1, args.seconds, args.record_dt))}",
                  flush=True)
            for ts in args.timesteps if physics else ():
                for th in args.threads:
                    r = measure("step", n, "physics", ts, th, args.seconds, args.record_dt)
                    print(f"N={n:>6} physics  step dt={ts * 1e3:g} ms threads={th} {_fmt(r)}", flush=True)
        if "parts" not in args.skip:
            r = measure("parts", n, physics)
            ratio = {k: v / prev[k] for k, v in r.items() if k in prev and k.endswith("_ms") and prev[k] > 0}
            print(f"N={n:>6} parts    {_fmt(r)}" + (f"\n{'':8} ratio to previous N: {_fmt(ratio)}" if ratio else ""),
                  flush=True)
            prev = r
    return 0


if __name__ == "__main__":
    sys.exit(main())
