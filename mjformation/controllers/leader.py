"""The fleet leader (SPEC §5.0): it follows a reference or a schedule, never another robot."""

from __future__ import annotations

import numpy as np

from ..geometry import wrap_scalar


class Leader:
    """Command of the fleet leader at each tick, and its speed state s_0.

    Reference: w_0 = k_heading · wrap(θ_ref − θ_0), ṡ_0 = k_speed (V_ref − s_0), v_0 = s_0.
    Schedule: rows [t_start, v, w], piecewise constant from tick round(t_start / control_dt); s_0 = v_0.
    """

    def __init__(self, scenario, default_gains: tuple[float, float] = (1.0, 1.0)):
        spec = scenario.leader
        self.index = scenario.index(spec.robot)
        self.dt = scenario.control_dt
        self.s = float(scenario.robots[self.index].speed)
        self.reference = spec.reference
        if spec.reference is not None:
            ref = spec.reference
            self.k_heading = default_gains[0] if ref.k_heading is None else ref.k_heading
            self.k_speed = default_gains[1] if ref.k_speed is None else ref.k_speed
            self.u = 0.0
        else:
            self.v_sched, self.w_sched = schedule_table(spec.inputs, scenario.control_dt, scenario.ticks)

    def begin(self, k: int) -> None:
        """Step 1 of §5.1: with a schedule, s_0 ← v_0(t_k) before anyone reads it."""
        if self.reference is None:
            self.s = float(self.v_sched[k])

    def command(self, theta0: float, k: int) -> tuple[float, float]:
        """(v_0, w_0) at tick k; computes ṡ_0 for `end`."""
        if self.reference is None:
            return float(self.v_sched[k]), float(self.w_sched[k])
        ref = self.reference
        w0 = self.k_heading * wrap_scalar(ref.heading - float(theta0))
        self.u = self.k_speed * (ref.speed - self.s)
        return self.s, w0

    def end(self) -> None:
        """Step 4 of §5.1: s_0 ← s_0 + control_dt · ṡ_0, after the command was issued."""
        if self.reference is not None:
            self.s = self.s + self.dt * self.u


def schedule_table(rows, dt: float, ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-tick (v, w) of a piecewise-constant schedule, ticks 0..T."""
    v = np.empty(ticks + 1)
    w = np.empty(ticks + 1)
    starts = [min(int(round(row[0] / dt)), ticks + 1) for row in rows] + [ticks + 1]
    for (t0, vi, wi), a, b in zip(rows, starts[:-1], starts[1:]):
        v[a:b] = vi
        w[a:b] = wi
    return v, w
