"""Running a sweep's tasks: a local spawn process pool or Dask, and stopping either on SIGINT /
SIGTERM (no new run starts, running ones end as `interrupted`, finished rows are kept).

The sweep runs inside a `signals.protected()` block: a signal is only recorded there (nothing is
raised inside the executors' internals, which could leave their locks taken), and the executors
poll it with `signals.check()` between waits; `signals.Interrupted` then stops the pool."""

from __future__ import annotations

import contextlib
import os
import signal
from pathlib import Path

from .. import signals
from .grid import SweepError
from .task import error_row, worker_init, run_point


class SweepInterrupted(signals.Interrupted):
    """The sweep was stopped by SIGINT/SIGTERM; finished rows are kept. `signum` says which; `done`
    is the number of distinct points whose runs have finished (complete or diverged) of `total`,
    None when the signal came before the sweep directory was looked at. The command line prints
    `message` and exits 128 + signum, as for any `signals.Interrupted`."""

    def __init__(self, signum: int, out_dir: Path, done: int | None, total: int):
        name = signal.Signals(signum).name
        if done is None:
            text = f"sweep interrupted by {name} before its runs started; run the same command again to start it"
        else:
            text = (f"sweep interrupted by {name}: {done}/{total} runs finished in {out_dir}; "
                    f"run the same command again to resume")
        BaseException.__init__(self, text)
        self.signum, self.stage = int(signum), None
        self.out_dir, self.done, self.total = out_dir, done, total

    def __reduce__(self):
        return type(self), (self.signum, self.out_dir, self.done, self.total)

    @property
    def message(self) -> str:
        return str(self)


def _local_pool(workers: int):
    """A spawn process pool and its stop event."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("spawn")
    stopping = ctx.Event()
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=worker_init, initargs=(stopping,))
    return pool, stopping


def execute_local(tasks, workers, record, bar):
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
            signals.check()
            finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            for fut in finished:
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    suspects.append(futures[fut])
                    continue
                record(row)
                bar.update(1)
    except signals.Interrupted:
        _stop_pool(pool, stopping, pending, record)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    for task in suspects:
        signals.check()
        single, stopping = _local_pool(1)
        fut = single.submit(run_point, task)
        try:
            while not fut.done():
                signals.check()
                wait([fut], timeout=0.2)
            try:
                row = fut.result()
            except BrokenProcessPool as exc:
                row = error_row(task, f"worker process died ({exc})")
        except signals.Interrupted:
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


def connect_dask(address: str):
    """A client of an existing Dask scheduler, or SweepError (one line) if it cannot be reached;
    the wait is Dask's `distributed.comm.timeouts.connect` (30 s unless configured)."""
    from distributed import Client

    try:
        return Client(address)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(f"--dask {address}: cannot reach the scheduler ({exc})".replace("\n", " ")) from None


def execute_dask(tasks, workers, client, record, bar):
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
                signals.check()
                with contextlib.suppress(Exception):  # distributed's TimeoutError: poll again
                    wait(list(pending), timeout=0.2, return_when="FIRST_COMPLETED")
                for fut in [f for f in pending if f.done()]:
                    pending.discard(fut)
                    try:
                        row = fut.result()
                    except Exception as exc:  # noqa: BLE001 - a lost worker: the point is a failed row
                        row = error_row(futs[fut], f"dask task failed ({type(exc).__name__}: {exc})")
                    record(row)
                    bar.update(1)
        except signals.Interrupted:
            client.cancel(list(pending))
            raise
    finally:
        if cluster is not None:
            client.close()
            cluster.close()
