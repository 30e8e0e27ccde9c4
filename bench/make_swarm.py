"""Write scenarios/studies/swarm_1000.yaml: 1,000 p3dx converging from random headings.

    .venv/bin/python bench/make_swarm.py [--robots 1000] [--seed 1] [--out scenarios/studies/swarm_1000.yaml]

The scenario format lists a graph's edges explicitly, so this script draws the random parts once,
deterministically from --seed, and writes them out: robots on a square grid 1.5 m apart (the
leader R0 at a corner), headings uniform in [−π, π), standing still; the graph a random recursive
spanning tree rooted at the leader — robot i (i ≥ 1, in order) listens to one robot drawn
uniformly from R0 … R(⌈i/8⌉ − 1), so every robot is reached from the leader along a chain of
about log_8 N links (a chain of first-order lags: the deeper the tree, the slower the agreement). First-order consensus (gains 2) brings every heading to the leader's reference
heading and every speed to its reference speed. Rerunning the script reproduces the file byte for byte.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SPACING = 1.5  # m between grid neighbours: 2.5 footprint diagonals of a p3dx
DURATION = 10.0  # s: the headings agree within a few seconds; kept short for bench/identical.py
BRANCHING = 8  # robot i listens to one of the first ⌈i/8⌉ robots: a tree of depth about log_8 N


def swarm(n: int, seed: int) -> str:
    rng = np.random.default_rng(seed)
    cols = math.ceil(math.sqrt(n))
    headings = rng.uniform(-math.pi, math.pi, n)
    parents = [int(rng.integers(0, max(1, i // BRANCHING))) for i in range(1, n)]
    robots = "\n".join(f"  - {{name: R{i}, pose: [{SPACING * (i % cols):g}, {SPACING * (i // cols):g}, "
                       f"{headings[i]:.6f}]}}" for i in range(n))
    edges = "\n".join(f"    - [R{p}, R{i}]" for i, p in enumerate(parents, start=1))
    return f"""schema: 1
name: swarm-{n}
notes: >-
  {n:,} p3dx robots on a {SPACING:g} m grid, standing still with random headings, reach heading and
  speed consensus with the leader R0 (speed 0.5 m/s, heading pi/4) over a random spanning tree of
  the leader. Written by bench/make_swarm.py --robots {n} --seed {seed}; rerun it to change the fleet.
seed: {seed}
duration: {DURATION:g}
control_dt: 0.01
robot: p3dx
robots:
{robots}
leader:
  robot: R0
  reference: {{speed: 0.5, heading: pi/4}}
graph:
  edges:
{edges}
controller:
  type: consensus
  k_heading: 2.0
  k_speed: 2.0
physics:
  timestep: 0.005
"""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "scenarios" / "studies" / "swarm_1000.yaml")
    args = ap.parse_args(argv)
    args.out.write_text(swarm(args.robots, args.seed), encoding="utf-8")
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
