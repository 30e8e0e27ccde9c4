"""Running a sweep's tasks: a local spawn process pool or Dask, and stopping either on SIGINT /
SIGTERM (no new run starts, running ones end as `interrupted`, finished rows are kept)."""

from __future__ import annotations

import contextlib
import os
import signal
from pathlib import Path

from .grid import SweepError
from .task import _error_row, _worker_init, run_point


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


def _local_pool(workers: int):
    """A spawn process pool and its stop event."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    stopping = ctx.Event()
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(stopping,))
    return pool, stopping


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
