"""Open-loop driving of the physics backend next to the exact unicycle (calibration, tests).

`drive(scenario, command)` feeds commands `command(k, state) -> raw (N, 2)` through the same wheel
limits the run loop uses, to the physics backend and to the exact arc integration of SPEC §3 at
once, so any difference between the two is physics.
"""

from __future__ import annotations

import numpy as np

from .backends.kinematic import arc_step
from .backends.physics import PhysicsBackend
from .robot import Limiter, wheel_speeds


def drive(scenario, command, ticks: int | None = None):
    """Returns (physics poses (T+1, N, 3), kinematic poses (T+1, N, 3), recorded series, backend)."""
    ticks = scenario.ticks if ticks is None else ticks
    backend = PhysicsBackend(scenario)
    limits, n = scenario.fleet_limits, len(scenario.robots)
    limiter = Limiter(limits, scenario.control_dt)
    speed0 = np.array([r.speed for r in scenario.robots], dtype=float)
    omega_prev = wheel_speeds(speed0, np.zeros(n), limits.r, limits.b)
    series = {k: np.zeros((ticks + 1, *shape), dtype) for k, (shape, dtype) in backend.series().items()}
    phys, kin = np.zeros((ticks + 1, n, 3)), np.zeros((ticks + 1, n, 3))
    state = backend.reset()
    phys[0], kin[0] = state.pose, backend.pose0
    for k in range(ticks):
        raw = np.asarray(command(k, state), dtype=float).reshape(n, 2)
        applied, omega, _ = limiter(raw, omega_prev)
        backend.record(k, series)
        state = backend.advance(applied, omega)
        omega_prev = omega.copy()
        phys[k + 1] = state.pose
        kin[k + 1] = kin[k]
        arc_step(kin[k + 1], applied[:, 0], applied[:, 1], scenario.control_dt)
    backend.record(ticks, series)
    return phys, kin, series, backend
