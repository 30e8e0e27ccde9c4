"""What the tests share, imported as `from helpers import ...` (fixtures live in conftest.py).

- `ROOT`, `SCENARIOS`: the checkout and its shipped scenarios; `load_scenario_dict(name)` reads one.
- `write_yaml(path, data)`: dump plain data as a scenario file.
- `small_consensus()` / `small_lphi()`: tiny valid scenarios (short duration) to mutate.
- `cli_env(**changes)` / `run_cli(args, cwd, ...)`: `python -m mjformation ARGS` in a real subprocess
  that finds this checkout's package → (rc, stdout, stderr); options for the environment, another
  module, the timeout and resource limits.
- `one_error_line(rc, err, *says)`: the refusal every command gives bad input: exit 2, one
  `error:` line on stderr (no traceback) containing each of `says`.
- `consensus_scenario()` / `lphi_scenario()` and `write_run(path, data, backend)`: runs for the
  readers' tests (figures, exports), made by the real simulator and writer, so that they have the
  format a user's runs have.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
HANG = 600  # s: a guard against a stuck subprocess, never what decides a healthy test


def load_scenario_dict(name: str) -> dict:
    """scenarios/<name>.yaml (name with or without .yaml) as plain data."""
    path = SCENARIOS / (name if name.endswith(".yaml") else f"{name}.yaml")
    with open(path, encoding="utf-8") as fh:
        return yaml.safe_load(fh)


def write_yaml(path: Path, data) -> Path:
    path = Path(path)
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def cli_env(**changes: str | None) -> dict:
    """The environment of a test's subprocess: this one's, with the checkout first on PYTHONPATH
    and PYTHONWARNINGS unset; then `changes` (a value of None removes the variable)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("PYTHONWARNINGS", None)
    for name, value in changes.items():
        if value is None:
            env.pop(name, None)
        else:
            env[name] = value
    return env


def run_cli(args, cwd, *, env: dict | None = None, module: str = "mjformation", timeout: float = HANG,
            limits: dict[int, int] | None = None):
    """`python -m MODULE *args` in a subprocess with working directory `cwd` → (rc, stdout, stderr).

    `env` defaults to `cli_env()`; `limits` maps `resource.RLIMIT_*` to the soft and hard limit the
    child runs under (RLIMIT_AS: a reader that never stops fails instead of taking the machine's
    memory; RLIMIT_FSIZE: a full disk). `cwd` can be any temporary directory (its `runs/` is then
    the default output root).
    """
    def apply_limits():
        for which, value in (limits or {}).items():
            resource.setrlimit(which, (value, value))

    proc = subprocess.run(
        [sys.executable, "-m", module, *map(str, args)], cwd=str(cwd), env=cli_env() if env is None else env,
        capture_output=True, text=True, timeout=timeout, preexec_fn=apply_limits if limits else None,
    )
    return proc.returncode, proc.stdout, proc.stderr


def one_error_line(rc, err: str, *says: str) -> str:
    """Assert the refusal of bad input: exit 2 and exactly one `error: ...` line on stderr, no
    traceback, containing each of `says`. Returns the line."""
    assert rc == 2, (rc, err)
    lines = err.splitlines()
    assert len(lines) == 1 and err.endswith("\n") and lines[0].startswith("error: ") and "Traceback" not in err, err
    for s in says:
        assert s in lines[0], (s, lines[0])
    return lines[0]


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


def consensus_scenario(duration: float = 10.0, dt: float = 0.05) -> dict:
    """Paper Example 1 (SPEC §9) on a coarse grid: 5 robots, leader reference V_ref = 1, θ_ref = π/4."""
    data = load_scenario_dict("paper_example1_consensus")
    data.update(duration=duration, control_dt=dt)
    return data


def lphi_scenario(duration: float = 10.0, dt: float = 0.05) -> dict:
    """An l–φ run on a coarse grid: F1 and F2 follow the leader L0, which turns from t = 3 s."""
    return {
        "schema": 1, "name": "paper-example-2-lphi", "notes": "F1 and F2 follow L0", "seed": 0,
        "duration": duration, "control_dt": dt, "robot": "p3dx",
        "robots": [{"name": "L0", "pose": [0.0, 0.0, 0.0]}, {"name": "F1", "pose": [0.0, 2.0, 0.0]},
                   {"name": "F2", "pose": [0.0, 4.0, 0.0]}],
        "leader": {"robot": "L0", "inputs": [[0.0, 0.5, 0.0], [3.0, 0.5, 0.2]]},
        "controller": {"type": "lphi", "k_v": 1.0, "k_w": 1.0, "cos_eps": 0.01, "d_min": 1e-3,
                       "pairs": [{"follower": "F1", "leader": "L0", "distance": 1.0, "angle": 0.5},
                                 {"follower": "F2", "leader": "L0", "distance": 1.5, "angle": -0.5}]},
    }


def write_run(path: Path, data: dict, backend: str = "kinematic"):
    """Run the scenario `data` on `backend` with the real simulator and writer into the run
    directory `path`; returns the run read back with the project's loader (`results.load`)."""
    from mjformation import api, results

    scenario = api.load(write_yaml(Path(path).with_suffix(".yaml"), data))
    return results.load(api.run(scenario, backend=backend, out=path).path)


def main_in_process(argv, capsys):
    """`mjformation ARGV` in this process (`cli.main`) → (rc, stdout, stderr) as captured by pytest's
    `capsys`; an argparse usage error's SystemExit gives its code."""
    from mjformation import cli

    try:
        rc = cli.main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err
