"""What metrics.json holds beside the metrics: how the run ended and where it came from (the
versions, the commit, the host, the wall time)."""

from __future__ import annotations

import datetime as _dt
import platform
import socket
import subprocess
from pathlib import Path

import numpy as np

from . import __version__, metrics
from .controllers.user import plugin_digests
from .jsontext import rounded


def provenance(result) -> dict:
    import mujoco

    return {
        "mjformation": __version__,
        "git_commit": _git_commit(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "backend": result.backend,
        "seed": result.scenario.seed,
        "wall_time_s": round(result.wall_time, 6),
        "host": socket.gethostname(),
        "created": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        **({"plugins": plugin_digests(result.scenario.plugins)} if result.scenario.plugins else {}),
    }


def _git_commit() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def metrics_of(result) -> dict:
    data = {
        "status": result.status,
        "ticks_completed": result.ticks_completed,
        "ticks_total": result.scenario.ticks + 1,
    }
    if result.error:
        data["error"] = result.error
    data.update(metrics.compute(result) if result.metrics is None else result.metrics)  # record_dt: every tick's
    data["provenance"] = provenance(result)
    return rounded(metrics.json_safe(data))

