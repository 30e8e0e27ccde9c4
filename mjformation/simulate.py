"""The run loop: scenario → backend + controller, tick by tick → a Result (SPEC §3).

Per tick t_k: read the fleet state, compute the raw command, apply the limits, log, and let the
backend integrate [t_k, t_{k+1}). At t_T the command is computed and logged and the run ends.
Result arrays are preallocated for T+1 ticks; a run that stops early (divergence, interrupt)
returns the ticks it completed.

Decimated recording (`record_dt` = R · control_dt, R > 1): every tick is still simulated,
controlled and measured. Where every metric of the run can be accumulated tick by tick (the
metrics every run has, and the controller type's where they are `metrics.SeriesMetrics`), the loop
writes its ticks into a block of a few MB reused from block to block; each full block is added to
the run's `metrics.TickMetrics` and its ticks 0, R, 2R, … are copied into the Result, which holds
those and the last tick (`arrays.recorded_ticks`). Otherwise (a safety filter, obstacles, the
physics backend's records, a controller type's own metrics) every tick is
written into files of a temporary directory mapped into memory (`_Scratch`, under TMPDIR), the
metrics are computed from them at the end by the same functions as for any run, and the files are
removed. Either way the metrics are exactly those of the run recorded at every tick.
"""

from __future__ import annotations

import os
import shutil
import signal
import tempfile
import time
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .backends import Backend, Diverged, make_backend
from .channel import make_channel
from .controllers import make_controller
from .controllers.user import ControllerError
from .robot import Limiter, wheel_speeds
from . import arrays as declared_arrays
from .runview import RunArrays
from .metrics import TickMetrics, compute
from .safety import make_safety
from ._kernels import all_finite, log_tick
from .schema import ScenarioError
from .signals import Interrupted
from . import signals

_F8 = np.dtype(np.float64)
_BLOCK_BYTES = 16 * 2**20  # the ticks a streamed run keeps at once: a block of about this size


@dataclass
class Result(RunArrays):
    """The outcome of one run, in memory: per-tick arrays (SPEC §8.3) and how it ended, with the
    Scenario that ran (plugins imported: it can run again). Its metrics are computed once, when it
    is written (`provenance.metrics_of`). A run directory read back is a `runs.Run` instead: that
    one holds what the files say (metrics as written, the scenario read back without importing
    plugins, and its text) and can exist where no Result could be rebuilt (a user controller's
    plugin missing); both answer `names`, `t` and `scenario` alike.
    """

    scenario: object
    backend: str
    arrays: dict[str, np.ndarray]
    status: str = "complete"  # complete | diverged | interrupted
    ticks_completed: int = 0
    wall_time: float = 0.0
    error: str | None = None
    signum: int | None = None
    metrics: dict | None = None  # with record_dt: metrics.compute over every tick, which the thinned `arrays` do not hold


def simulate(scenario, backend: str = "kinematic", progress: bool = False) -> Result:
    """Run `scenario` on `backend` and return its Result. Divergence and a stop signal during the
    tick loop end the run early, with the ticks completed (status `diverged` / `interrupted`); a
    signal before the first tick is complete (while the world is built, say) raises Interrupted:
    there is nothing to keep."""
    with signals.protected():  # cleaning up and returning the partial run are never interrupted
        try:
            with signals.interruptible(), np.errstate(all="ignore"):  # the initial measurement may
                loop = Loop(scenario, backend)                         # overflow too (pose_noise=1e308)
            result = _run_loop(loop, scenario, backend, progress)
        except Interrupted as exc:
            raise Interrupted(exc.signum, f"before the {backend} simulation started") from None
        return result


def _run_loop(loop: "Loop", scenario, backend: str, progress: bool) -> Result:
    """Drive `loop` to its end, a divergence or a stop signal; returns its (partial) Result, or
    raises Interrupted if the signal came before the first tick was complete."""
    bar = None
    start = time.perf_counter()
    # overflow to inf/NaN is detected and reported as divergence; numpy's own warnings would only
    # add noise to the one `error:` line
    try:
        with signals.interruptible(), np.errstate(all="ignore"), _quiet_mujoco_warnings():
            # the bar is drawn only once signals are handled: a signal from the moment it shows keeps
            # the ticks computed (tests wait for it before they signal)
            bar = _progress(scenario.ticks, scenario.name, backend) if progress else None
            while loop.run(100):
                signals.check()  # a signal that a controller's `except BaseException` swallowed
                if bar is not None:
                    bar.update(100)
    except (Diverged, ControllerError) as exc:
        loop.result.status, loop.result.error = "diverged", str(exc)
    except (Interrupted, KeyboardInterrupt) as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        if loop.k == 0:
            raise Interrupted(signum) from None
        if loop.k <= scenario.ticks:  # else every tick was done: the signal is the caller's to act on
            loop.result.status, loop.result.signum = "interrupted", signum
    finally:
        loop.close()
        if bar is not None:
            bar.close()
    return loop.finish(time.perf_counter() - start)


class Loop:
    """One run, tick by tick: the arrays of SPEC §8.3 filled as the backend advances.

    `run(count)` executes up to `count` ticks and says whether any remain; `finish()` returns the
    Result, truncated to the ticks completed. simulate() drives it; benchmarks interleave it with
    bare stepping. Per tick the Python work is a fixed number of array calls, whatever N.
    """

    def __init__(self, scenario, backend: "str | Backend" = "kinematic"):
        """`backend`: a name (`make_backend` builds it) or a Backend already built for `scenario`."""
        self.scenario = scenario
        T, n = scenario.ticks, len(scenario.robots)
        # per-tick arrays (shape of one tick, dtype), as mjformation.arrays declares them: every
        # run's, then the backend's, the channel's and the safety filter's
        series = declared_arrays.series("always", declared_arrays.sizes_of(scenario))
        self.every = scenario.record_every
        rows = len(declared_arrays.recorded_ticks(T + 1, self.every))
        physics = getattr(backend, "name", backend) == "physics"
        # a lower bound, before a physics world takes a minute to build
        _check_memory(scenario, series, rows, _mjdata(scenario) if physics else None)
        self.sim = backend if isinstance(backend, Backend) else make_backend(backend, scenario)
        self.channel = make_channel(scenario)
        self.controller = make_controller(scenario, self.channel)
        self.safety = make_safety(scenario)  # None without `safety:`: then the loop is exactly as without it
        limits = scenario.fleet_limits
        self.limiter = Limiter(limits, scenario.control_dt)
        series.update(self.sim.series())
        series.update(self.channel.series())
        if self.safety is not None:
            series.update(self.safety.series())
        _check_memory(scenario, series, rows, _mjdata(scenario, self.sim.model) if physics else None)
        self._streamed = self.every > 1 and _streams(scenario, series)
        self._scratch = _Scratch(series, T + 1) if self.every > 1 and not self._streamed else None
        # the loop writes tick k into row k − base of `arrays`; a streamed run's arrays are a block
        # of `block` ticks, measured and kept by `_finished` and then reused (base += block)
        self.block, self.base = T + 1, 0
        if self._streamed:
            self.block = max(1, min(T + 1, _BLOCK_BYTES // max(1, declared_arrays.nbytes(series, 1))))
            self.every_tick = TickMetrics(scenario)
            self.kept = {name: np.zeros((rows, *shape), dtype=dtype) for name, (shape, dtype) in series.items()}
        self.arrays = arrays = {"t": scenario.times.copy(), "names": np.array(scenario.names)}
        for name, (shape, dtype) in series.items():
            if self._scratch is None:
                arrays[name] = np.zeros((self.block, *shape), dtype=dtype)
            else:
                arrays[name] = self._scratch.array(name, shape, dtype)
        speed0 = np.array([r.speed for r in scenario.robots], dtype=float)
        self.omega_prev = wheel_speeds(speed0, np.zeros(n), limits.r, limits.b)
        self.result = Result(scenario, self.sim.name, arrays)
        self.k = 0  # the next tick to execute; T + 1 when done
        self.state = self.sim.reset()

    def run(self, count: int) -> bool:
        """Execute up to `count` ticks; True while ticks remain."""
        sc, a, sim, channel, controller, limiter = (
            self.scenario, self.arrays, self.sim, self.channel, self.controller, self.limiter)
        pose, cmd_log, applied_log, vel_log, sat_log = a["pose"], a["cmd"], a["applied"], a["vel"], a["saturated"]
        T, n, state, omega_prev = sc.ticks, len(pose[0]), self.state, self.omega_prev
        safety = self.safety
        k, block = self.k, self.block
        stop = min(k + count, T + 1)
        try:
            while k < stop:
                row = k - self.base
                if row == block:  # a streamed run's block is full: measured, its recorded ticks kept, reused
                    self._finished(block)
                    row = 0
                raw = _check_command(controller(state, k), n, k, sc)
                # SPEC §5.3: controller → safety filter → limits → backend; `cmd` logs the raw command
                applied, omega, sat = limiter(raw if safety is None else safety(k, state, raw), omega_prev)
                log_tick(row, state.pose, state.vel, raw, applied, sat, pose, vel_log, cmd_log, applied_log, sat_log)
                sim.record(row, a)
                channel.record(k, a, row)
                if safety is not None:
                    safety.record(row, a)
                k += 1  # tick k − 1 is complete: kept even if the backend diverges integrating past it
                if k <= T:
                    state = sim.advance(applied, omega)
                    omega_prev = omega  # the limiter's own buffer: it reads it before overwriting
        finally:
            self.k, self.state, self.omega_prev = k, state, omega_prev
        return k <= T

    def _finished(self, rows: int) -> None:
        """The first `rows` ticks of a streamed run's block (ticks base, base + 1, …) are complete:
        add them to the metrics, copy the recorded ones (multiples of `every`) into `kept`, and
        start the next block after them. All or nothing: a stop signal waits for its end."""
        with signals.protected():
            block = {key: v[:rows] for key, v in self.arrays.items() if key not in ("t", "names")}
            self.every_tick.add(block)
            every, base = self.every, self.base
            ks = np.arange(-(-base // every) * every, base + rows, every)
            for key, v in block.items():
                self.kept[key][ks // every] = v[ks - base]
            self.base = base + rows

    def close(self) -> None:
        self.sim.close()

    def finish(self, wall_time: float = 0.0) -> Result:
        result, k = self.result, self.k
        result.wall_time = wall_time
        result.ticks_completed = k
        arrays = dict(self.arrays)
        if self._streamed:
            arrays.update(self._kept_arrays(k))
        if "true_pose" in arrays:  # the controller saw an estimate (odometry, noise): `pose` is the truth,
            # `measured_pose` what it saw; `vel` stays the measured velocity (SPEC §8.3), `true_vel` the truth
            arrays["measured_pose"] = arrays.pop("pose")
            arrays["pose"] = arrays.pop("true_pose")
        if k < self.scenario.ticks + 1:
            arrays = {key: (v if key == "names" else v[:k]) for key, v in arrays.items()}
        result.arrays = arrays
        if self._streamed:
            result.metrics = compute(result, self.every_tick, self.scenario.times[:k])
        elif self._scratch is not None:  # the metrics of every tick, then only the recorded ticks kept
            result.metrics = compute(result)
            rows = declared_arrays.recorded_ticks(k, self.every)
            result.arrays = {key: (v if key == "names" else v[rows]) for key, v in arrays.items()}
            self._scratch.remove()
        return result

    def _kept_arrays(self, done: int) -> dict:
        """A streamed run's recorded rows after `done` ticks: the last block measured, the last tick
        kept, rows as many as `recorded_ticks(done, every)` (the truncation to `done` in `finish`
        leaves them whole), and `t` of those ticks."""
        # the last tick's row in the block; −1 where the run stopped right after a block was
        # finished: its last row, which no completed tick overwrote
        last = done - 1 - self.base
        if done > self.base:
            self._finished(done - self.base)
        rows = declared_arrays.recorded_ticks(done, self.every)
        out = {"t": self.scenario.times[rows]}
        for key, v in self.kept.items():
            if done and (done - 1) % self.every:
                v[len(rows) - 1] = self.arrays[key][last]
            out[key] = v[: len(rows)]
        return out


def _streams(scenario, series: dict) -> bool:
    """Whether a run's metrics can all be accumulated tick by tick (`metrics.TickMetrics`): it
    records only the arrays every run has and a channel's, in a world without obstacles, and its
    controller type's metrics are SeriesMetrics."""
    sizes = declared_arrays.sizes_of(scenario)
    streamed = {**declared_arrays.series("always", sizes), **declared_arrays.series("channel", sizes)}
    return set(series) <= set(streamed) and not scenario.obstacles and TickMetrics.streams(scenario)


class _Scratch:
    """Every tick of a run that records fewer (record_dt): its per-tick arrays in .npy files of a
    temporary directory, mapped into memory, for the metrics. Removed when the run is finished,
    or when the loop is dropped without finishing (an error, a signal before the first tick)."""

    def __init__(self, series: dict, ticks: int):
        self.ticks = ticks
        self.path = Path(tempfile.mkdtemp(prefix="mjformation-ticks-"))
        self._finalizer = weakref.finalize(self, shutil.rmtree, str(self.path), True)
        need, free = declared_arrays.nbytes(series, ticks), shutil.disk_usage(self.path).free
        if need > free:
            self.remove()
            raise ScenarioError(
                "record_dt", f"every tick of the run, kept for its metrics, needs {need / 2**30:.1f} GiB in "
                f"{self.path.parent}, which has {free / 2**30:.1f} GiB free (point TMPDIR at a larger disk)")

    def array(self, name: str, shape: tuple, dtype) -> np.ndarray:
        if 0 in shape:  # nothing to keep (a radio without links): a file cannot map zero bytes
            return np.zeros((self.ticks, *shape), dtype=dtype)
        mapped = np.lib.format.open_memmap(self.path / f"{name}.npy", mode="w+", dtype=dtype, shape=(self.ticks, *shape))
        return mapped.view(np.ndarray)  # a plain array (the compiled kernels' type) on the mapped file

    def remove(self) -> None:
        self._finalizer()


def _mjdata(scenario, model=None) -> tuple[int, int | None]:
    from .world import mjdata_memory

    return mjdata_memory(scenario, model)


def _check_memory(scenario, series: dict, rows: int, mjdata: tuple[int, int | None] | None = None) -> None:
    """Refuse a run whose result arrays (`rows` recorded ticks) and MuJoCo's MjData (`mjdata`:
    bytes touched, address space reserved) cannot fit in memory (invalid input, before allocating)."""
    need = declared_arrays.nbytes(series, rows)
    touched, reserved = mjdata if mjdata is not None else (0, None)
    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return
    what = f"the result arrays of {rows:,} ticks × {len(scenario.robots):,} robots would need {need / 2**30:.1f} GiB"
    if mjdata is not None:
        what += f" and MuJoCo's MjData {touched / 2**30:.1f} GiB"
    if need + touched > 0.8 * have:
        raise ScenarioError("duration", f"{what}, more than 80 % of this machine's {have / 2**30:.1f} GiB")
    if reserved is not None and reserved > have:
        raise ScenarioError("robots", f"MuJoCo's MjData of {len(scenario.robots):,} robots reserves {reserved / 2**30:.1f} GiB "
                            f"at once, more than this machine's {have / 2**30:.1f} GiB")


def _check_command(raw, n: int, k: int, scenario) -> np.ndarray:
    """The controller's command as a float64 (N, 2) array, checked.

    A wrong shape at the first tick is invalid input (nothing is written, exit 2); a wrong shape
    later, or a non-finite command, stops the run as diverged with its partial results.
    """
    if (type(raw) is np.ndarray and raw.dtype is _F8 and raw.shape == (n, 2) and raw.flags.c_contiguous
            and all_finite(raw)):
        return raw  # the per-tick path: cheap tests and one compiled call, no copy
    if not isinstance(raw, np.ndarray) or raw.shape != (n, 2) or raw.dtype.kind not in "fiu":
        shape = getattr(raw, "shape", None)
        got = f"an array of shape {shape} ({raw.dtype})" if shape is not None else type(raw).__name__
        message = f"controller {scenario.controller.type!r} returned {got} at tick {k}, expected a float array of shape ({n}, 2)"
        if k == 0:
            raise ScenarioError("controller.type", message)
        raise ControllerError(message)
    if not np.isfinite(raw).all():
        bad = scenario.names[int(np.flatnonzero(~np.isfinite(raw).all(axis=1))[0])]
        raise ControllerError(
            f"controller {scenario.controller.type!r} returned a non-finite command for {bad} at t={k * scenario.control_dt:.3f} s"
        )
    return np.ascontiguousarray(raw, dtype=_F8)


class _quiet_mujoco_warnings:
    """MuJoCo prints warnings (and appends them to MUJOCO_LOG.TXT in the working directory); the
    physics backend reads the warning counters instead and reports them as divergence."""

    def __enter__(self):
        import mujoco

        self._mujoco = mujoco
        self._old = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(lambda message: None)
        return self

    def __exit__(self, *exc):
        self._mujoco.set_mju_user_warning(self._old)
        return False


def _progress(total: int, name: str, backend: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=f"{name} [{backend}]", unit="tick", leave=False, mininterval=0.5)
