"""Run directories of Robotarium runs: `results.write`'s directory plus the `robotarium` block.

The directory is the ordinary one (results.npz, metrics.json, scenario.yaml, SPEC §8.3), written
by mjformation.results, its metrics.json with a `robotarium` block (iterations, testbed time,
the error counts of the release whose report the script printed, and of both releases), written
once with the rest of the directory.
"""

from __future__ import annotations

from pathlib import Path

from .. import results
from ..metrics import json_safe

BLOCK = "robotarium"


def plan(name: str, backend: str, out=None, overwrite: bool = False) -> results.Target:
    """Choose and check the run directory before the script runs (refusals are input errors)."""
    return results.plan(name, backend, out, overwrite)


def write(result, target: results.Target, block: dict) -> Path:
    """Write `result` to `target`, its metrics.json with `block` added; returns the directory."""
    metrics = results.metrics_of(result)
    metrics[BLOCK] = json_safe(block)
    return Path(results.write(result, target, metrics))
