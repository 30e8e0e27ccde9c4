"""The grid of a sweep: `--param` values, the points (parameter values × seeds) and their stable
run ids, and the cap of MAX_RUNS runs checked from the counts before the grid is built."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass

import yaml

MAX_RUNS = 10_000  # runs in one sweep: every point is validated first and sweep.csv is rewritten after each run


class SweepError(ValueError):
    """Invalid sweep input (bad --param, a grid point that does not validate, a foreign OUT)."""



def split_values(text: str) -> list[str]:
    """Split at commas outside brackets/braces/quotes: "1,[0,1,0],{a: 1}" → ["1", "[0,1,0]", "{a: 1}"]."""
    parts, depth, cur, quote = [], 0, [], None
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
            if depth < 0:
                raise SweepError(f"unbalanced bracket in {text!r}")
        elif ch == "," and depth == 0:
            parts.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    if depth != 0 or quote:
        raise SweepError(f"unbalanced bracket or quote in {text!r}")
    parts.append("".join(cur))
    return [p.strip() for p in parts]


def parse_param(spec: str) -> tuple[str, list]:
    """'path=v1,v2,...' → (path, [values]); each value read as YAML."""
    path, sep, raw = spec.partition("=")
    path = path.strip()
    if not sep or not path or not raw.strip():
        raise SweepError(f"--param {spec!r}: expected path=v1,v2,...")
    texts = split_values(raw)
    if len(texts) > MAX_RUNS:
        raise SweepError(f"--param {path}: {len(texts):,} values: a sweep takes at most {MAX_RUNS:,} runs; split it")
    values = []
    for text in texts:
        if not text:
            raise SweepError(f"--param {path}: empty value in {raw!r}")
        try:
            values.append(yaml.safe_load(text))
        except yaml.YAMLError:
            raise SweepError(f"--param {path}: cannot read value {text!r} as YAML") from None
    if len({canon(v) for v in values}) != len(values):
        raise SweepError(f"--param {path}: repeated value in {raw!r}")
    return path, values


@dataclass(frozen=True)
class Point:
    index: int
    id: str
    values: dict  # parameter path -> value (plain YAML data)
    seed: int

    @property
    def overrides(self) -> list[str]:
        return [f"{k}={json.dumps(v)}" for k, v in self.values.items()] + [f"seed={self.seed}"]


def canon(v) -> str:
    return json.dumps(v, sort_keys=True, separators=(",", ":"))


def _slug(v) -> str:
    s = v if isinstance(v, str) else canon(v)
    s = re.sub(r"[^A-Za-z0-9.+-]+", "_", s).strip("_")
    return s or "_"


def run_id(values: dict, seed: int) -> str:
    """Readable and stable: leaf key and value of each parameter, the seed, and a short hash of the
    full (path, value) set so that ids never collide."""
    slug = "_".join(f"{k.split('.')[-1]}-{_slug(v)}" for k, v in values.items())
    slug = (slug[:80] + "_" if slug else "") + f"s{seed}"
    digest = hashlib.sha1(canon([sorted(values.items()), seed]).encode()).hexdigest()[:8]
    return f"{slug}_{digest}"


def grid(params: list[tuple[str, list]], seeds: int = 1, base_seed: int = 0) -> list[Point]:
    """Every point of the product of the parameter values × seeds, in a fixed order."""
    paths = [p for p, _ in params]
    if len(set(paths)) != len(paths):
        raise SweepError("the same parameter is swept twice")
    if "seed" in paths:
        raise SweepError("sweep seeds with --seeds, not --param seed=...")
    if seeds < 1:
        raise SweepError(f"seeds must be at least 1, got {seeds}")
    points = []
    for combo in itertools.product(*[vals for _, vals in params]):
        values = dict(zip(paths, combo))
        for i in range(seeds):
            seed = base_seed + i
            points.append(Point(len(points), run_id(values, seed), values, seed))
    return points


def check_grid_size(params: list[tuple[str, list]], seeds: int) -> int:
    """The number of runs of the grid, from the counts alone (before the grid is built); SweepError
    if it is not between 1 and MAX_RUNS."""
    if seeds < 1:
        raise SweepError(f"seeds must be at least 1, got {seeds}")
    count = seeds * math.prod(len(values) for _, values in params)
    if count > MAX_RUNS:
        sizes = " × ".join([*(f"{len(v):,} value{'s' * (len(v) != 1)} of {p}" for p, v in params),
                            f"{seeds:,} seed{'s' * (seeds != 1)}"])
        raise SweepError(f"the grid has {count:,} runs ({sizes}): a sweep takes at most {MAX_RUNS:,}; split it")
    return count
