"""Parameter sweeps: a grid of runs of one scenario, in parallel, resumable (SPEC §8.2, §8.3).

    mjformation sweep scenarios/paper_example2_lphi_apart.yaml \\
        --param physics.friction=1.0,0.3,0.1 --param controller.k_v=0.5,1 --seeds 2 --out sweeps/mu

The grid is the product of the parameter values × seeds (seed i sets `seed` to the scenario's
seed + i). Each point is one run directory `OUT/runs/<id>/` whose id is built from the parameter
values and the seed (stable: the same values give the same id in every sweep). Files in OUT:

  sweep.json    the grid definition (base scenario, parameters, seeds, backend)
  rows.jsonl    the durable log: one JSON line per finished run, appended and fsynced as each
                run finishes (a kill keeps every finished row); never two lines for one id
  sweep.csv     one row per run (id, parameters, seed, status, error, metrics flattened), rewritten
                atomically after every finished run; rows in grid order. No wall-clock columns:
                the local pool and Dask give the same file byte for byte
  timings.csv   id, pid, host, start, end, wall_s of each run (what differs between executions)
  plots/        one PNG per chosen metric against the first swept parameter

Resume: re-running the same command on OUT skips every point whose row says complete or
diverged *and* whose run directory is complete; a complete directory without a row (killed
between the two) gets its row back from its metrics.json. Failed points (status `error`, an
exception) and interrupted ones are run again; their old rows are dropped from rows.jsonl before
they start. A diverged run is a row with status `diverged`; an exception is a row with status
`error` and its message; neither stops the sweep.

A sweep has at most MAX_RUNS (10,000) runs, checked from the counts before the grid is built.

SIGINT / SIGTERM, at any moment: no worker starts another run, running workers are told to stop
(their runs end as `interrupted` and are not counted as finished), each finished run is recorded
once, and `SweepInterrupted` is raised with the number of distinct finished runs (the command line
exits 130 / 143); run the same command again to resume.

Executors: a local `concurrent.futures.ProcessPoolExecutor` (spawn context: MuJoCo and fork do not
mix) or Dask (`dask="local"`: a `distributed.LocalCluster`; `dask="tcp://host:port"`: an existing
scheduler, e.g. one started by dask-jobqueue). The same task function `run_point` runs either way.
"""

from __future__ import annotations

import contextlib
import csv
import difflib
import hashlib
import io
import json
import math
import os
import re
import signal
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from . import results
from .schema import ScenarioError

SWEEP_VERSION = 1
FINISHED = ("complete", "diverged")
MAX_RUNS = 10_000  # runs in one sweep: every point is validated first and sweep.csv is rewritten after each run
TIMING_KEYS = ("pid", "host", "start", "end", "wall_s")


class SweepError(ValueError):
    """Invalid sweep input (bad --param, a grid point that does not validate, a foreign OUT)."""


class SweepInterrupted(Exception):
    """The sweep was stopped by SIGINT/SIGTERM; finished rows are kept. `signum` says which; `done`
    is the number of distinct points whose runs have finished (complete or diverged) of `total`,
    None when the signal came before the sweep directory was looked at."""

    def __init__(self, signum: int, out_dir: Path, done: int | None, total: int):
        name = signal.Signals(signum).name
        if done is None:
            message = f"sweep interrupted by {name} before its runs started; run the same command again to start it"
        else:
            message = (f"sweep interrupted by {name}: {done}/{total} runs finished in {out_dir}; "
                       f"run the same command again to resume")
        super().__init__(message)
        self.signum, self.out_dir, self.done, self.total = signum, out_dir, done, total


# --- the grid -------------------------------------------------------------------------------------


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
    if len({_canon(v) for v in values}) != len(values):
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


def _canon(v) -> str:
    return json.dumps(v, sort_keys=True, separators=(",", ":"))


def _slug(v) -> str:
    s = v if isinstance(v, str) else _canon(v)
    s = re.sub(r"[^A-Za-z0-9.+-]+", "_", s).strip("_")
    return s or "_"


def run_id(values: dict, seed: int) -> str:
    """Readable and stable: leaf key and value of each parameter, the seed, and a short hash of the
    full (path, value) set so that ids never collide."""
    slug = "_".join(f"{k.split('.')[-1]}-{_slug(v)}" for k, v in values.items())
    slug = (slug[:80] + "_" if slug else "") + f"s{seed}"
    digest = hashlib.sha1(_canon([sorted(values.items()), seed]).encode()).hexdigest()[:8]
    return f"{slug}_{digest}"


def grid(params: list[tuple[str, list]], seeds: int = 1, base_seed: int = 0) -> list[Point]:
    """Every point of the product of the parameter values × seeds, in a fixed order."""
    import itertools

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


# --- rows -----------------------------------------------------------------------------------------


def flatten(metrics: dict, prefix: str = "") -> dict:
    """Nested metrics → {dotted.key: scalar}; provenance dropped; lists of names joined
    ("F1-F2", pairs "F1-F2;F1-L"). None stays None (an empty CSV cell)."""
    out = {}
    for key, value in metrics.items():
        if not prefix and key == "provenance":
            continue
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(flatten(value, name + "."))
        elif isinstance(value, (list, tuple)):
            if all(isinstance(x, (list, tuple)) for x in value):
                out[name] = ";".join("-".join(map(str, x)) for x in value)
            else:
                out[name] = "-".join(map(str, value))
        else:
            out[name] = value
    return out


def _metric_columns(m: dict) -> dict:
    return {k: v for k, v in flatten(m).items() if k not in ("status", "error")}


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    if isinstance(v, (dict, list)):
        return _canon(v)
    return str(v)


_stopping = None  # in a local pool worker: the pool's stop event, set by the sweep when it stops


def _interrupted_row(task: dict, why: str) -> dict:
    """The row of a point whose run did not finish (not recorded: the point is redone on resume)."""
    return {"id": task["id"], "params": task["values"], "seed": task["seed"], "status": "interrupted",
            "error": why, "metrics": {}, "_timing": {}}


def run_point(task: dict) -> dict:
    """Run one grid point (the task function of both executors). Never raises: an exception is a
    row with status `error`, a signal a row with status `interrupted` (not recorded). Returns the
    row: id, param values, seed, status, error, metrics, and `_timing` (kept out of sweep.csv)."""
    from .simulate import Interrupted

    start = time.time()
    row: dict[str, Any] = {"id": task["id"], "params": task["values"], "seed": task["seed"]}
    try:
        from . import api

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
            from .report import deviation_summary

            kin = api.run(sc, backend="kinematic", write=False)
            if kin.result.status == "interrupted":  # a deviation from part of the comparison run would be wrong
                return _interrupted_row(task, "interrupted in the kinematic comparison run")
            row["metrics"].update(flatten({"deviation": deviation_summary(kin.result.arrays, outcome.result.arrays)}))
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


def _row_from_dir(point: Point, run_dir: Path) -> dict | None:
    """A finished run directory whose row was lost (killed between rename and the row append)."""
    try:
        m = json.loads((run_dir / "metrics.json").read_text())
    except (OSError, ValueError):
        return None
    if m.get("status") not in FINISHED:
        return None
    return {"id": point.id, "params": point.values, "seed": point.seed, "status": m["status"],
            "error": m.get("error") or "", "metrics": _metric_columns(m), "_timing": {}, "_recovered": True}


class _Log:
    """rows.jsonl (append + fsync per row), sweep.csv and timings.csv (atomic rewrite).

    rows.jsonl holds one line per run id: `start(redo)` rewrites it without the rows of the runs
    about to be run again (and without a line cut by a kill) before anything is appended, and each
    run of this invocation is appended once, when it has finished."""

    def __init__(self, out: Path, points: list[Point], params: list[str]):
        self.out, self.params = out, params
        self.order = {p.id: p.index for p in points}
        self.rows: dict[str, dict] = {}
        self._fh = None
        log = out / "rows.jsonl"
        if log.exists():
            for line in log.read_text().splitlines():
                try:
                    row = json.loads(line)
                except ValueError:  # a line cut by a kill: the run is redone
                    continue
                if isinstance(row, dict) and "id" in row:
                    self.rows[row["id"]] = row

    def start(self, redo: set[str]) -> None:
        """Forget the rows of the runs in `redo`, rewrite rows.jsonl as one line per kept row
        (only where that changes it), and open it for appending."""
        for run in redo:
            self.rows.pop(run, None)
        log = self.out / "rows.jsonl"
        text = "".join(json.dumps(r, allow_nan=False) + "\n" for r in self.rows.values())
        if not log.exists() or log.read_text() != text:
            _atomic_write(log, text)
        self._fh = open(log, "a")

    def close(self):
        if self._fh is not None:
            self._fh.close()

    def add(self, row: dict) -> None:
        """Append the row of a run that has finished in this invocation and rewrite the tables."""
        self.rows[row["id"]] = row
        self._fh.write(json.dumps(row, allow_nan=False) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.write_tables()

    def sorted_rows(self) -> list[dict]:
        big = len(self.order)
        return sorted(self.rows.values(), key=lambda r: (self.order.get(r["id"], big), r["id"]))

    def write_tables(self) -> None:
        rows = self.sorted_rows()
        params = list(self.params)
        for r in rows:  # rows kept from an earlier grid may have other parameters
            params += [k for k in r.get("params", {}) if k not in params]
        metric_cols: list[str] = []
        seen = set()
        for r in rows:
            for k in r.get("metrics", {}):
                if k not in seen:
                    seen.add(k)
                    metric_cols.append(k)
        header = ["id", *params, "seed", "status", "error", *metric_cols]
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(header)
        for r in rows:
            p, m = r.get("params", {}), r.get("metrics", {})
            w.writerow([r["id"], *[_cell(p.get(k)) for k in params], r["seed"], r["status"], r.get("error", ""),
                        *[_cell(m.get(k)) for k in metric_cols]])
        _atomic_write(self.out / "sweep.csv", buf.getvalue())
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["id", *TIMING_KEYS])
        for r in rows:
            t = r.get("_timing") or {}
            w.writerow([r["id"], *[_cell(t.get(k)) for k in TIMING_KEYS]])
        _atomic_write(self.out / "timings.csv", buf.getvalue())


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def read_csv(path) -> list[dict]:
    """sweep.csv as a list of dicts (strings; empty cells "")."""
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# --- executors ------------------------------------------------------------------------------------


class _Stop(Exception):
    def __init__(self, signum):
        self.signum = signum


class _StopFlag:
    """SIGTERM and SIGINT set a flag (no exception raised inside executor internals: that could
    leave their locks taken); the sweep checks it at its safe points. Left alone outside the main thread."""

    def __init__(self):
        self.signum = None
        self._old = {}

    def __enter__(self):
        def handler(signum, frame):
            if self.signum is None:
                self.signum = signum

        try:
            for s in (signal.SIGTERM, signal.SIGINT):
                self._old[s] = signal.signal(s, handler)
        except ValueError:
            pass
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False

    def check(self):
        if self.signum is not None:
            raise _Stop(self.signum)


def _worker_init(stopping):
    """A pool worker outside a run ignores SIGINT and SIGTERM (the run loop installs its own
    handlers, so a signal during a run ends it as `interrupted`). Ctrl-C reaches the whole process
    group, and a worker that died of a signal while idle would break the pool and lose the rows of
    the others; the sweep sets `stopping` before it signals its workers, so none starts a new run."""
    global _stopping
    _stopping = stopping
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _local_pool(workers: int):
    """A spawn process pool and its stop event."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    stopping = ctx.Event()
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(stopping,))
    return pool, stopping


def _error_row(task, message):
    return {"id": task["id"], "params": task["values"], "seed": task["seed"], "status": "error",
            "error": message, "metrics": {}, "_timing": {}}


def _execute_local(tasks, workers, record, bar, stop):
    """Run tasks on a spawn process pool; a crashed worker (BrokenProcessPool) gets its points
    retried one at a time in their own process, so a crash is pinned to its point. Each future's
    row is collected once: here while the sweep runs, or by `_stop_pool` if it is stopped first."""
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    if not tasks:
        return
    suspects = []
    pool, stopping = _local_pool(min(workers, len(tasks)))
    futures = {pool.submit(run_point, t): t for t in tasks}
    pending = set(futures)  # not collected yet
    try:
        while pending:
            stop.check()
            finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            for fut in finished:
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    suspects.append(futures[fut])
                    continue
                record(row)
                bar.update(1)
    except _Stop:
        _stop_pool(pool, stopping, pending, record)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    for task in suspects:
        stop.check()
        single, stopping = _local_pool(1)
        fut = single.submit(run_point, task)
        try:
            while not fut.done():
                stop.check()
                wait([fut], timeout=0.2)
            try:
                row = fut.result()
            except BrokenProcessPool as exc:
                row = _error_row(task, f"worker process died ({exc})")
        except _Stop:
            _stop_pool(single, stopping, {fut}, record)
            raise
        finally:
            single.shutdown(wait=True, cancel_futures=True)
        record(row)
        bar.update(1)


def _stop_pool(pool, stopping, pending, record, grace: float = 30.0):
    """Stop a pool whose `pending` futures have not been collected: no worker starts another run,
    what has not started is cancelled, running runs are asked to stop (SIGTERM → interrupted run),
    the row of a run that finished meanwhile is kept, and workers still alive after `grace`
    seconds are killed."""
    from concurrent.futures import wait

    stopping.set()
    for fut in pending:
        fut.cancel()
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            if proc.is_alive():
                os.kill(proc.pid, signal.SIGTERM)
    done, _ = wait([f for f in pending if not f.cancelled()], timeout=grace)
    for fut in done:
        with contextlib.suppress(Exception):
            record(fut.result())
    for proc in procs:  # a worker stuck after the pool broke must not block shutdown
        with contextlib.suppress(OSError, ValueError, AttributeError):
            proc.join(timeout=2.0)
            if proc.is_alive():
                os.kill(proc.pid, signal.SIGKILL)


def _connect_dask(address: str):
    """A client of an existing Dask scheduler, or SweepError (one line) if it cannot be reached;
    the wait is Dask's `distributed.comm.timeouts.connect` (30 s unless configured)."""
    from distributed import Client

    try:
        return Client(address)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(f"--dask {address}: cannot reach the scheduler ({exc})".replace("\n", " ")) from None


def _execute_dask(tasks, workers, client, record, bar, stop):
    """Run tasks on Dask: `client` of an existing scheduler, or None for a new LocalCluster."""
    from distributed import Client, LocalCluster, wait

    if not tasks:
        return
    cluster = None
    if client is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        futs = {client.submit(run_point, t, key=f"mjformation-run-{t['id']}", pure=False): t for t in tasks}
        pending = set(futs)
        try:
            while pending:
                stop.check()
                with contextlib.suppress(Exception):  # distributed's TimeoutError: poll again
                    wait(list(pending), timeout=0.2, return_when="FIRST_COMPLETED")
                for fut in [f for f in pending if f.done()]:
                    pending.discard(fut)
                    try:
                        row = fut.result()
                    except Exception as exc:  # noqa: BLE001 - a lost worker: the point is a failed row
                        row = _error_row(futs[fut], f"dask task failed ({type(exc).__name__}: {exc})")
                    record(row)
                    bar.update(1)
        except _Stop:
            client.cancel(list(pending))
            raise
    finally:
        if cluster is not None:
            client.close()
            cluster.close()


# --- the sweep ------------------------------------------------------------------------------------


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


def _check_out(out: Path, base: dict, backend: str, deviation: bool) -> None:
    """Refuse an OUT that is not a directory, holds another sweep, or holds something else."""
    if out.exists() and not out.is_dir():
        raise SweepError(f"{out}: exists and is not a directory")
    if (out / "sweep.json").exists():
        try:
            old = json.loads((out / "sweep.json").read_text())
        except ValueError:
            old = {}
        if old.get("base") != base or old.get("backend") != backend or old.get("deviation") != deviation:
            raise SweepError(f"{out}: holds a sweep of another base scenario or backend; choose another --out")
    elif out.is_dir() and any(out.iterdir()):
        raise SweepError(f"{out}: is not empty and holds no sweep; choose another --out")
    results._check_writable(out.parent if not out.exists() else out, out.name)


def _todo(points: list[Point], log: "_Log", out: Path, task: dict) -> tuple[list[dict], list[dict]]:
    """The tasks still to run, and the rows recovered from complete run directories whose row was
    lost. A point is done when its row says complete or diverged and its directory is complete."""
    todo, recovered = [], []
    for p in points:
        run_dir = out / "runs" / p.id
        row = log.rows.get(p.id)
        complete = results.holds_results(run_dir) and all((run_dir / f).is_file() for f in results.RESULT_FILES)
        if row is not None and row.get("status") in FINISHED and complete:
            continue
        if row is None and complete:
            row = _row_from_dir(p, run_dir)
            if row is not None:
                recovered.append(row)
                continue
        todo.append({**task, "id": p.id, "values": p.values, "seed": p.seed, "overrides": p.overrides,
                     "out": str(run_dir)})
    return todo, recovered


def sweep(scenario_path, params: list[str], out_dir, seeds: int = 1, backend: str = "physics",
          workers: int = 2, dask: str | None = None, progress: bool = True, overrides=(),
          metrics: list[str] | None = None, deviation: bool | None = None) -> Path:
    """Run the grid of `params` ("path=v1,v2,..." each) × `seeds` of a scenario; return out_dir.

    `overrides` are `--set` items applied to the base scenario first. `metrics` chooses the
    plotted metric columns (default: a set suited to the controller and backend). `deviation`
    (default: on for physics) also runs each point on the kinematic backend in memory and adds
    `deviation.<robot>.position_deviation_{rms,final,max,t_max}`, `.heading_deviation_final` and `deviation.position_deviation_rms_max`.
    Raises SweepError / ScenarioError for invalid input (nothing written: among others a grid of
    more than MAX_RUNS runs, an unreachable Dask scheduler), SweepInterrupted on SIGINT/SIGTERM
    at any moment (finished rows kept)."""
    if backend not in ("kinematic", "physics"):
        raise SweepError(f"unknown backend {backend!r}: choose kinematic or physics")
    if workers < 1:
        raise SweepError(f"workers must be at least 1, got {workers}")
    out = Path(out_dir)
    with _StopFlag() as stop:
        base_seed, base, parsed, points = _validated_grid(scenario_path, params, seeds, overrides, stop, out)
        if deviation is None:
            deviation = backend == "physics"
        definition = {"sweep": SWEEP_VERSION,
                      "scenario": str(scenario_path) if not isinstance(scenario_path, dict) else None,
                      "backend": backend, "params": [{"path": p, "values": v} for p, v in parsed], "seeds": seeds,
                      "base_seed": base_seed, "overrides": list(overrides), "deviation": deviation,
                      "points": [{"id": p.id, "params": p.values, "seed": p.seed} for p in points],
                      "base": base}
        _check_out(out, base, backend, deviation)
        client = _connect_dask(dask) if dask and dask != "local" else None  # before OUT is created

        def execute(todo, record, bar):
            if dask:
                _execute_dask(todo, workers, client, record, bar, stop)
            else:
                _execute_local(todo, workers, record, bar, stop)

        try:
            if stop.signum is not None:
                raise SweepInterrupted(stop.signum, out, None, len(points))
            task = {"base": base, "backend": backend, "deviation": deviation}
            finished = _run_grid(out, points, [p for p, _ in parsed], definition, task, execute, stop, progress,
                                 metrics)
        finally:
            if client is not None:
                client.close()
        if stop.signum is not None:  # every run had ended: the caller was asked to stop anyway
            raise SweepInterrupted(stop.signum, out, finished, len(points))
    return out


def _validated_grid(scenario_path, params, seeds, overrides, stop, out):
    """(base seed, resolved base scenario, parsed params, points) once every point validates;
    SweepError / ScenarioError otherwise, SweepInterrupted if a signal came meanwhile."""
    from . import api
    from .scenario import read_yaml

    if isinstance(scenario_path, dict):
        raw = scenario_path
    else:
        try:
            raw = read_yaml(scenario_path)
        except ScenarioError as exc:
            raise exc.in_file(str(scenario_path)) from None
    try:
        base_sc = api.load(raw, list(overrides))
    except ScenarioError as exc:
        raise (exc.in_file(str(scenario_path)) if not isinstance(scenario_path, dict) else exc) from None
    base = base_sc.to_dict()  # the resolved base scenario: what every point starts from
    parsed = [parse_param(p) for p in params]
    check_grid_size(parsed, seeds)
    points = grid(parsed, seeds, base_sc.seed)
    for p in points:
        if stop.signum is not None:
            raise SweepInterrupted(stop.signum, out, None, len(points))
        try:
            api.load(base, p.overrides)
        except ScenarioError as exc:
            raise SweepError(f"{scenario_path}: grid point {p.id}: {exc}") from None
    return base_sc.seed, base, parsed, points


def _run_grid(out: Path, points: list[Point], params: list[str], definition: dict, task: dict, execute, stop,
              progress: bool, metrics: list[str] | None) -> int:
    """Create or resume the sweep directory, run what is missing with `execute(todo, record, bar)`,
    then write the tables and plots; return the number of distinct points whose runs have finished
    (complete or diverged). Raises SweepInterrupted, with that number, when `stop` reports a signal
    during the runs."""
    (out / "runs").mkdir(parents=True, exist_ok=True)
    lock = _lock(out)
    try:
        _atomic_write(out / "sweep.json", json.dumps(definition, indent=2, allow_nan=False) + "\n")
        _clean_partials(out / "runs")
        log = _Log(out, points, params)
        try:
            todo, recovered = _todo(points, log, out, task)
            log.rows.update((row["id"], row) for row in recovered)
            log.start(redo={t["id"] for t in todo})
            log.write_tables()
            total = len(points)
            finished = total - len(todo)

            def record(row):
                nonlocal finished
                if row.get("status") == "interrupted":
                    return  # not finished: redone on resume
                log.add(row)
                if row.get("status") in FINISHED:
                    finished += 1

            bar = _bar(total, finished, str(out.name), progress)
            try:
                stop.check()
                execute(todo, record, bar)
            except _Stop as exc:
                raise SweepInterrupted(exc.signum, out, finished, total) from None
            finally:
                bar.close()
                log.write_tables()
            plot_sweep(out, log.sorted_rows(), params, metrics, task["base"])
            return finished
        finally:
            log.close()
    finally:
        _unlock(lock)


def _bar(total, initial, name, enabled):
    if not enabled:
        class _Null:
            def update(self, n=1):
                pass

            def close(self):
                pass

        return _Null()
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=f"sweep {name}", unit="run", file=sys.stderr)


def _lock(out: Path):
    import fcntl

    fh = open(out / ".lock", "w")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        raise SweepError(f"{out}: another sweep is running in this directory") from None
    return fh


def _unlock(fh):
    fh.close()


def _clean_partials(runs: Path) -> None:
    import shutil

    for p in runs.glob(".*"):
        if ".partial-" in p.name or ".old-" in p.name:
            shutil.rmtree(p, ignore_errors=True)


# --- plots ----------------------------------------------------------------------------------------


def default_metrics(base: dict, rows: list[dict]) -> list[str]:
    """The metric columns a sweep plots by default: generic ones and those of its controller type."""
    from .controllers import type_of

    cols = set()
    for r in rows:
        cols.update(r.get("metrics", {}))
    want = ["control_effort", "saturation_fraction.total", "min_separation.distance"]
    want += type_of((base.get("controller") or {}).get("type")).sweep_metrics(cols)  # l–φ: the followers' errors
    want += ["wheel_energy", "slip_lateral_rms", "slip_longitudinal_rms", "robot_contacts.ticks",
             "deviation.position_deviation_rms_max"]
    return [c for c in want if c in cols]


def _num(v):
    if isinstance(v, bool) or v is None:
        return None
    if isinstance(v, (int, float)):
        return float(v) if math.isfinite(v) else None
    return None


def plot_sweep(out: Path, rows: list[dict], params: list[str], metrics: list[str] | None = None,
               base: dict | None = None) -> list[Path]:
    """One PNG per metric against the first swept parameter (a line per combination of the other
    parameters; seeds as points, their mean as the line). Returns the paths."""
    if not params or not rows:
        return []
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    metrics = list(metrics) if metrics else default_metrics(base or {}, rows)
    x_key, others = params[0], params[1:]
    xs_all = [r["params"].get(x_key) for r in rows]
    numeric_x = all(_num(x) is not None for x in xs_all)
    categories = list(dict.fromkeys(_canon(x) for x in xs_all))
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    columns = {k for r in rows for k in r.get("metrics", {})}
    for metric in (m for m in metrics if m not in columns):  # known only once the runs have given their metrics
        like = difflib.get_close_matches(metric, sorted(columns), n=1)
        hint = f" (did you mean {like[0]!r}?)" if like else ""
        print(f"note: --metric {metric!r}: no such column in {out / 'sweep.csv'}, not plotted{hint}", file=sys.stderr)
    paths = []
    for metric in (m for m in metrics if m in columns):
        fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
        groups: dict[str, list] = {}
        for r in rows:
            if r.get("status") not in FINISHED:
                continue
            y = _num(r.get("metrics", {}).get(metric))
            if y is None:
                continue
            label = ", ".join(f"{k.split('.')[-1]}={r['params'].get(k)}" for k in others)
            x = r["params"].get(x_key)
            groups.setdefault(label, []).append((float(x) if numeric_x else categories.index(_canon(x)), y))
        if not groups:
            plt.close(fig)
            continue
        for label, pts in groups.items():
            pts.sort()
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o", alpha=0.4, ms=4)
            xs = sorted(set(p[0] for p in pts))
            means = [sum(p[1] for p in pts if p[0] == x) / sum(1 for p in pts if p[0] == x) for x in xs]
            ax.plot(xs, means, "-", label=label or None)
        if not numeric_x:
            ax.set_xticks(range(len(categories)), categories)
        elif all(_num(x) and _num(x) > 0 for x in xs_all) and max(map(float, xs_all)) / min(map(float, xs_all)) >= 20:
            ax.set_xscale("log")
        ax.set_xlabel(x_key)
        ax.set_ylabel(metric)
        ax.grid(True, alpha=0.3)
        if others:
            ax.legend(fontsize=7)
        ax.set_title(f"{metric} vs {x_key}", fontsize=9)
        path = plots / (re.sub(r"[^A-Za-z0-9_.-]+", "_", metric) + ".png")
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


# --- python -m mjformation.sweep ------------------------------------------------------------------


def add_arguments(sp) -> None:
    """The `sweep` verb's arguments (shared by cli.py and `python -m mjformation.sweep`)."""
    sp.add_argument("scenario", metavar="SCENARIO", help="base scenario YAML file")
    sp.add_argument("--param", dest="params", action="append", required=True, metavar="PATH=V1,V2,...",
                    help="a swept key and its values (split at commas outside brackets; each read as YAML)")
    sp.add_argument("--out", required=True, metavar="DIR", help="sweep directory (re-running resumes it)")
    sp.add_argument("--seeds", type=int, default=1, help=f"seeds per point: seed, seed+1, ... (default 1; at most {MAX_RUNS:,} runs in all)")
    sp.add_argument("--backend", choices=("kinematic", "physics"), default="physics")
    sp.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    sp.add_argument("--dask", metavar="local|tcp://HOST:PORT", default=None,
                    help="run on Dask: a LocalCluster, or an existing scheduler (e.g. dask-jobqueue)")
    sp.add_argument("--metric", dest="metrics", action="append", default=None, metavar="COLUMN",
                    help="metric column to plot against the first parameter (repeatable)")
    sp.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                    help="override a key of the base scenario")
    sp.add_argument("--no-deviation", action="store_true",
                    help="physics: skip the in-memory kinematic run per point (no deviation.* columns)")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")


def run_cli(args) -> int:
    """Dispatch of the `sweep` verb: 0 done (failed points are rows), 2 invalid input, 130/143."""
    try:
        out = sweep(args.scenario, args.params, args.out, seeds=args.seeds, backend=args.backend,
                    workers=args.workers, dask=args.dask, progress=not args.quiet and sys.stderr.isatty(),
                    overrides=args.sets, metrics=args.metrics, deviation=False if args.no_deviation else None)
    except SweepInterrupted as exc:
        print(str(exc), file=sys.stderr)
        return 128 + int(exc.signum)
    print(out / "sweep.csv")
    return 0


def main(argv=None) -> int:
    """`python -m mjformation.sweep` is `mjformation sweep` (same arguments, errors and exit codes)."""
    import sys

    from .cli import main as cli_main

    return cli_main(["sweep", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    raise SystemExit(main())
