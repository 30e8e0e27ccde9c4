"""Shared fixtures and helpers for the core test suite.

- `scenario_dict(name)`: a shipped scenario file (scenarios/<name>.yaml) as plain, fresh YAML data.
- `run_cli(args, cwd)`: `python -m mjformation ARGS` in a real subprocess → (rc, stdout, stderr).
- `write_yaml(path, data)`: dump plain data as a scenario file.
- `small_consensus()` / `small_lphi()`: tiny valid scenarios (short duration) to mutate.
"""

from __future__ import annotations

import atexit
import copy
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]

# compiled worlds go to a cache of this test session, never to the user's (inherited by subprocesses)
_CACHE = tempfile.mkdtemp(prefix="mjformation-test-cache-")
os.environ["MJFORMATION_CACHE"] = _CACHE
atexit.register(shutil.rmtree, _CACHE, True)
SCENARIOS = ROOT / "scenarios"


def load_scenario_dict(name: str) -> dict:
    """scenarios/<name>.yaml (name with or without .yaml) as plain data."""
    path = SCENARIOS / (name if name.endswith(".yaml") else f"{name}.yaml")
    with open(path, encoding="utf-8") as fh:
        return yaml.safe_load(fh)


@pytest.fixture
def scenario_dict():
    """`scenario_dict("paper_example1_consensus")` -> a fresh plain dict of that shipped file."""
    return lambda name: copy.deepcopy(load_scenario_dict(name))


def write_yaml(path: Path, data) -> Path:
    path = Path(path)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def run_cli(args, cwd, timeout: float = 600):
    """`python -m mjformation *args` in a subprocess with working directory `cwd`.

    Returns (returncode, stdout, stderr). The package is found through PYTHONPATH, so `cwd` can be
    any temporary directory (its `runs/` is then the default output root).
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("PYTHONWARNINGS", None)
    proc = subprocess.run(
        [sys.executable, "-m", "mjformation", *map(str, args)],
        cwd=str(cwd), env=env, capture_output=True, text=True, timeout=timeout,
    )
    return proc.returncode, proc.stdout, proc.stderr


@pytest.fixture(name="run_cli")
def run_cli_fixture():
    return run_cli


def small_consensus() -> dict:
    """Three robots, chain L0 -> F1 -> F2, 0.5 s at 0.05 s: valid and fast."""
    return {
        "schema": 1,
        "name": "small-consensus",
        "duration": 0.5,
        "control_dt": 0.05,
        "robots": [
            {"name": "L0", "pose": [0, 0, 0]},
            {"name": "F1", "pose": [0, 1, 0.5]},
            {"name": "F2", "pose": [0, 2, -0.5]},
        ],
        "leader": {"robot": "L0", "reference": {"speed": 1.0, "heading": "pi/4"}},
        "graph": {"edges": [["L0", "F1"], ["F1", "F2"]]},
        "controller": {"type": "consensus", "k_heading": 1.0, "k_speed": 1.0},
    }


def small_lphi() -> dict:
    """Three robots, F1 follows L0, F2 follows F1 (a chain), 0.5 s at 0.05 s."""
    return {
        "schema": 1,
        "name": "small-lphi",
        "duration": 0.5,
        "control_dt": 0.05,
        "robots": [
            {"name": "L0", "pose": [0, 0, 0]},
            {"name": "F1", "pose": [-1, 0.3, 0.1]},
            {"name": "F2", "pose": [-2, 0.6, 0.2]},
        ],
        "leader": {"robot": "L0", "inputs": [[0, 0.5, 0.0], [0.25, 0.5, 0.1]]},
        "controller": {
            "type": "lphi",
            "pairs": [
                {"follower": "F1", "leader": "L0", "distance": 1.0, "angle": 0.1},
                {"follower": "F2", "leader": "F1", "distance": 1.0, "angle": -0.1},
            ],
        },
    }


@pytest.fixture
def consensus_data():
    return small_consensus()


@pytest.fixture
def lphi_data():
    return small_lphi()


@pytest.fixture(scope="module")
def small_runs(tmp_path_factory):
    """Run directories of a kinematic consensus run, a physics one and a kinematic l–φ run (0.5 s
    each), by the keys "kin", "phys" and "lphi"."""
    from mjformation import api

    base = tmp_path_factory.mktemp("runs")
    out = {}
    for name, data, backend in (("kin", small_consensus(), "kinematic"), ("phys", small_consensus(), "physics"),
                                ("lphi", small_lphi(), "kinematic")):
        sc = api.load(write_yaml(base / f"{name}.yaml", data))
        out[name] = api.run(sc, backend=backend, out=base / name).path
    return out
