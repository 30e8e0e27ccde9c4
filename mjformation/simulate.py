"""The run loop: scenario → backend + controller, tick by tick → a Result (SPEC §3).

Per tick t_k: read the fleet state, compute the raw command, apply the limits, log, and let the
backend integrate [t_k, t_{k+1}). At t_T the command is computed and logged and the run ends.
Result arrays are preallocated for T+1 ticks; a run that stops early (divergence, interrupt)
returns the ticks it completed.
"""

from __future__ import annotations

import signal
import time
from dataclasses import dataclass, field

import numpy as np

from .backends import Diverged, make_backend
from .channel import make_channel
from .controllers import make_controller
from .robot import Limiter, wheel_speeds
from .schema import ScenarioError


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived during a run; `signum` says which."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@dataclass
class Result:
    """The outcome of one run: per-tick arrays (SPEC §8.3) and how it ended."""

    scenario: object
    backend: str
    arrays: dict[str, np.ndarray]
    status: str = "complete"  # complete | diverged | interrupted
    ticks_completed: int = 0
    wall_time: float = 0.0
    error: str | None = None
    signum: int | None = None
    extra: dict = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.arrays["t"]


class ControllerError(ValueError):
    """A controller returned something the loop cannot use (wrong shape, NaN)."""


def simulate(scenario, backend: str = "kinematic", progress: bool = False) -> Result:
    """Run `scenario` on `backend` and return its Result (never raises for divergence or signals)."""
    sim = make_backend(backend, scenario)
    channel = make_channel(scenario)
    controller = make_controller(scenario, channel)
    T, n, dt = scenario.ticks, len(scenario.robots), scenario.control_dt
    limits = scenario.fleet_limits
    limiter = Limiter(limits, dt)
    arrays = {
        "t": scenario.times.copy(),
        "names": np.array(scenario.names),
        "pose": np.zeros((T + 1, n, 3)),
        "cmd": np.zeros((T + 1, n, 2)),
        "applied": np.zeros((T + 1, n, 2)),
        "vel": np.zeros((T + 1, n, 2)),
        "saturated": np.zeros((T + 1, n), dtype=bool),
    }
    for name, (shape, dtype) in {**sim.series(), **channel.series()}.items():
        arrays[name] = np.zeros((T + 1, *shape), dtype=dtype)
    pose, cmd_log, applied_log, vel_log, sat_log = (arrays[k] for k in ("pose", "cmd", "applied", "vel", "saturated"))
    speed0 = np.array([r.speed for r in scenario.robots], dtype=float)
    omega_prev = wheel_speeds(speed0, np.zeros(n), limits.r, limits.b)

    result = Result(scenario, backend, arrays)
    bar = _progress(T, scenario.name, backend) if progress else None
    start = time.perf_counter()
    k = 0
    with _signals_as_exceptions():
        try:
            state = sim.reset()
            for k in range(T + 1):
                raw = controller(state, k)
                _check_command(raw, n, k, scenario)
                applied, omega, sat = limiter(raw, omega_prev)
                pose[k] = state.pose
                vel_log[k] = state.vel
                cmd_log[k] = raw
                applied_log[k] = applied
                sat_log[k] = sat
                sim.record(k, arrays)
                channel.record(k, arrays)
                if k == T:
                    k = T + 1
                    break
                state = sim.advance(applied, omega)
                omega_prev = omega  # the limiter's own buffer: it reads it before overwriting
                if bar is not None and k % 100 == 0:
                    bar.update(100)
        except Diverged as exc:
            result.status, result.error = "diverged", str(exc)
        except ControllerError as exc:
            result.status, result.error = "diverged", str(exc)
        except (Interrupted, KeyboardInterrupt) as exc:
            result.status = "interrupted"
            result.signum = getattr(exc, "signum", signal.SIGINT)
        finally:
            sim.close()
            if bar is not None:
                bar.close()
    result.wall_time = time.perf_counter() - start
    result.ticks_completed = k
    if k < T + 1:
        result.arrays = {key: (a if key == "names" else a[:k]) for key, a in arrays.items()}
    return result


def _check_command(raw, n: int, k: int, scenario) -> None:
    """A wrong shape at the first tick is invalid input (nothing is written, exit 2); a wrong shape
    later, or a non-finite command, stops the run as diverged with its partial results."""
    if type(raw) is np.ndarray and raw.shape == (n, 2) and np.isfinite(raw).all():
        return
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


class _signals_as_exceptions:
    """Within the block, SIGTERM raises Interrupted (SIGINT already raises KeyboardInterrupt)."""

    def __enter__(self):
        self._old = None
        try:
            self._old = signal.signal(signal.SIGTERM, self._raise)
        except ValueError:  # not in the main thread: leave signals alone
            pass
        return self

    @staticmethod
    def _raise(signum, frame):
        raise Interrupted(signum)

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
        return False


def _progress(total: int, name: str, backend: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=f"{name} [{backend}]", unit="tick", leave=False, mininterval=0.5)
