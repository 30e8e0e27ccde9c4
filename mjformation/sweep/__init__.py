"""Parameter sweeps: a grid of runs of one scenario, in parallel, resumable (SPEC §8.2, §8.3).

    mjformation sweep scenarios/paper_example2_lphi_apart.yaml \\
        --param physics.friction=1.0,0.3,0.1 --param controller.k_v=0.5,1 --seeds 2 --out sweeps/mu

The package: `grid` (parameters, points, ids, the size cap), `task` (one point's run), `log`
(rows.jsonl and the tables), `execute` (local pool and Dask, stopping), `plots`; this module runs
a sweep directory from start or resume to its plots, and the `sweep` verb's arguments.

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

import json
import sys
from pathlib import Path

from .. import results
from ..schema import ScenarioError
from .execute import SweepInterrupted, _connect_dask, _execute_dask, _execute_local, _Stop, _StopFlag
from .grid import MAX_RUNS, Point, SweepError, check_grid_size, grid, parse_param, run_id, split_values
from .log import TIMING_KEYS, _Log, _write_synced, read_csv
from .plots import default_metrics, plot_sweep
from .task import FINISHED, _row_from_dir, run_point

__all__ = ["FINISHED", "MAX_RUNS", "TIMING_KEYS", "Point", "SweepError", "SweepInterrupted", "add_arguments",
           "check_grid_size", "default_metrics", "grid", "parse_param", "plot_sweep", "read_csv", "run_cli",
           "run_id", "run_point", "split_values", "sweep"]

SWEEP_VERSION = 1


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
    results.check_writable(out.parent if not out.exists() else out, out.name)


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
    from .. import api
    from ..scenario import read_yaml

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
        _write_synced(out / "sweep.json", json.dumps(definition, indent=2, allow_nan=False) + "\n")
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
