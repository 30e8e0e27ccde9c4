"""One grid point's run, the task function of both executors: its row (status, error, flattened
metrics, timing), the rows of points that did not run, and a row recovered from a run directory."""

from __future__ import annotations

import json
import os
import signal
import socket
import time
from pathlib import Path
from typing import Any

from ..metrics import flatten_metrics
from .grid import Point

FINISHED = ("complete", "diverged")


def _metric_columns(m: dict) -> dict:
    return {k: v for k, v in flatten_metrics(m).items() if k not in ("status", "error")}


_stopping = None  # in a local pool worker: the pool's stop event, set by the sweep when it stops


def _interrupted_row(task: dict, why: str) -> dict:
    """The row of a point whose run did not finish (not recorded: the point is redone on resume)."""
    return {"id": task["id"], "params": task["values"], "seed": task["seed"], "status": "interrupted",
            "error": why, "metrics": {}, "_timing": {}}


def run_point(task: dict) -> dict:
    """Run one grid point (the task function of both executors). Never raises: an exception is a
    row with status `error`, a signal a row with status `interrupted` (not recorded). Returns the
    row: id, param values, seed, status, error, metrics, and `_timing` (kept out of sweep.csv)."""
    from ..simulate import Interrupted

    start = time.time()
    row: dict[str, Any] = {"id": task["id"], "params": task["values"], "seed": task["seed"]}
    try:
        from .. import api

        sc = api.load(task["base"], task["overrides"])
        if _stopping is not None and _stopping.is_set():
            return _interrupted_row(task, "not started: the sweep is stopping")
        out = Path(task["out"])
        outcome = api.run(sc, backend=task["backend"], out=out, overwrite=True, progress=False)
        m = outcome.metrics
        row["status"] = m["status"]
        row["error"] = m.get("error") or ""
        row["metrics"] = _metric_columns(m)
        if task.get("deviation") and m["status"] != "interrupted" and task["backend"] != "kinematic":
            from ..report.deviation import deviation_summary

            kin = api.run(sc, backend="kinematic", write=False)
            if kin.result.status == "interrupted":  # a deviation from part of the comparison run would be wrong
                return _interrupted_row(task, "interrupted in the kinematic comparison run")
            row["metrics"].update(flatten_metrics({"deviation": deviation_summary(kin.result.arrays, outcome.result.arrays)}))
    except (Interrupted, KeyboardInterrupt):
        return _interrupted_row(task, "interrupted")
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, never a lost sweep
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        row["metrics"] = {}
    end = time.time()
    row["_timing"] = {"pid": os.getpid(), "host": socket.gethostname(), "start": start, "end": end,
                      "wall_s": end - start}
    return row


def row_from_dir(point: Point, run_dir: Path) -> dict | None:
    """A finished run directory whose row was lost (killed between rename and the row append)."""
    try:
        m = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    if m.get("status") not in FINISHED:
        return None
    return {"id": point.id, "params": point.values, "seed": point.seed, "status": m["status"],
            "error": m.get("error") or "", "metrics": _metric_columns(m), "_timing": {}, "_recovered": True}



def worker_init(stopping):
    """A pool worker outside a run ignores SIGINT and SIGTERM (the run loop installs its own
    handlers, so a signal during a run ends it as `interrupted`). Ctrl-C reaches the whole process
    group, and a worker that died of a signal while idle would break the pool and lose the rows of
    the others; the sweep sets `stopping` before it signals its workers, so none starts a new run."""
    global _stopping
    _stopping = stopping
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)



def error_row(task, message):
    """The row of a point whose task failed outside `run_point` (a worker died, a Dask task was lost)."""
    return {"id": task["id"], "params": task["values"], "seed": task["seed"], "status": "error",
            "error": message, "metrics": {}, "_timing": {}}
