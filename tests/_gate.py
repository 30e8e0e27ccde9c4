"""A controller plugin that lets a test decide when a run is "mid-way" (no durations involved).

At tick `at` (a key under `controller:`) the controller creates `<dir>/reached-<pid>` and then
waits until `<dir>/release` exists. A test starts a run with `gate_scenario(...)`, waits for the
`reached-*` file with `wait_reached(...)`, does what it wants to the process (send a signal,
look at its files), and releases it with `release(...)` if the run should go on. Every robot but
the leader drives straight at 0.2 m/s, so runs are cheap and deterministic.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from mjformation import register_controller

HERE = Path(__file__).resolve()
PATIENCE = 600.0  # s a gated run waits for its release before it gives up (a stuck test, not a timing)


def hold(gate_dir, patience: float = PATIENCE) -> None:
    """The held side of a gate: create `gate_dir/reached-<pid>`, then wait until `gate_dir/release`
    exists (or `patience` seconds have passed: a stuck test gives up)."""
    where = Path(gate_dir)
    (where / f"reached-{os.getpid()}").touch()
    give_up = time.monotonic() + patience
    while not (where / "release").exists() and time.monotonic() < give_up:
        time.sleep(0.01)


@register_controller("gate")
def gate(state, k, ctx):
    cfg = ctx.config
    if k == int(cfg.at):
        hold(cfg.dir)
    cmd = np.zeros((len(state.pose), 2))
    cmd[:, 0] = 0.2
    return cmd


def gate_scenario(path: Path, gate_dir: Path, at: int, duration: float = 1.0, control_dt: float = 0.05,
                  name: str = "gated") -> Path:
    """Write a 3-robot scenario whose controller stops at tick `at` until `gate_dir/release` exists."""
    import yaml

    gate_dir.mkdir(parents=True, exist_ok=True)
    data = {
        "schema": 1,
        "name": name,
        "duration": duration,
        "control_dt": control_dt,
        "plugins": [str(HERE)],
        "robots": [
            {"name": "L0", "pose": [0, 0, 0]},
            {"name": "F1", "pose": [0, 1, 0]},
            {"name": "F2", "pose": [0, 2, 0]},
        ],
        "leader": {"robot": "L0", "inputs": [[0, 0.2, 0.0]]},
        "graph": {"edges": [["L0", "F1"], ["F1", "F2"]]},
        "controller": {"type": "gate", "at": at, "dir": str(gate_dir)},
    }
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def wait_until(condition, proc=None, what: str = "the condition", patience: float = PATIENCE) -> None:
    """The waiting side: block until `condition()` holds. It must come true while `proc` (if given)
    is still running, held at a gate: a process that ends first fails the test with its output."""
    give_up = time.monotonic() + patience
    while not condition():
        if proc is not None and proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"the process ended (rc {proc.returncode}) before {what}:\n{out}\n{err}")
        if time.monotonic() > give_up:
            raise AssertionError(f"{what} never came true")
        time.sleep(0.01)


def wait_reached(gate_dir: Path, proc=None, count: int = 1, patience: float = PATIENCE) -> list[Path]:
    """Block until `count` runs have reached their gate (or `proc` has ended: then fail loudly)."""
    wait_until(lambda: len(list(gate_dir.glob("reached-*"))) >= count, proc, f"a run reached the gate in {gate_dir}",
               patience)
    return sorted(gate_dir.glob("reached-*"))


def release(gate_dir: Path) -> None:
    (gate_dir / "release").touch()


def held_render_script(call: str) -> str:
    """A script that renders with frame `argv[2]` held until `argv[1]/release` exists (it touches
    `argv[1]/reached-<pid>` there: the video is being encoded), then runs `call` (Python code)."""
    return r"""
import sys
from pathlib import Path
sys.path.insert(0, %r)
from _gate import hold
from mjformation import render
gate, at = Path(sys.argv[1]), int(sys.argv[2])
real = render.FrameRenderer.render
def held(self, i, out=None):  # frame `at` waits for the test: the video is being encoded
    if i == at:
        hold(gate)
    return real(self, i, out)
render.FrameRenderer.render = held
""" % str(HERE.parent) + call + "\n"
