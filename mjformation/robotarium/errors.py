"""The Robotarium's error counts and its end-of-script report, with each rps release's rules.

rps checks every iteration, in `step()` before the robots move, the poses the script read and the
velocities it set:
  boundary   a robot outside the arena (PYPI: one error per robot outside; CURRENT: one per
             iteration with any robot outside);
  collision  one error per pair of robots whose collision centres are within the collision
             diameter (PYPI: axle midpoints, 0.11 m; CURRENT: 0.025 m ahead, 0.135 m);
  actuator   one error per iteration where some wheel speed (v ∓ w·l/2)/r of the commands
             exceeds 12.5 rad/s (PYPI: l = 0.105 m, the axle it publishes, after its set_velocities clipped |v| ≤ 0.2 m/s
             and |w| ≤ 3.64 rad/s; CURRENT: l = 0.11 m, the commands as set).
`count(release, pose, cmd)` gives one iteration's increments; `Tally` adds them up for both
releases at once, so a script gets the counts of whichever report it prints.
"""

from __future__ import annotations

import math
import numpy as np

from .constants import (ARENA, MAX_ANGULAR_VELOCITY, MAX_LINEAR_VELOCITY, MAX_WHEEL_VELOCITY, RELEASES,
                        TIME_STEP, WHEEL_RADIUS, Release)

KINDS = ("boundary", "collision", "actuator")


def count(release: Release, pose: np.ndarray, cmd: np.ndarray, pairs=None) -> np.ndarray:
    """(boundary, collision, actuator) errors of one iteration under `release`'s rules.

    pose: (3, N) x, y, θ the script read; cmd: (2, N) v, w the release holds (`Tally.held`);
    pairs: np.triu_indices(N, 1), if the caller keeps it.
    """
    x, y, th = pose
    x0, x1, y0, y1 = ARENA
    outside = (x < x0) | (x > x1) | (y < y0) | (y > y1)
    boundary = int(outside.sum()) if release.boundary_per_robot else int(outside.any())
    cx = x + release.collision_offset * np.cos(th)
    cy = y + release.collision_offset * np.sin(th)
    i, j = np.triu_indices(len(x), k=1) if pairs is None else pairs
    collision = int((np.hypot(cx[i] - cx[j], cy[i] - cy[j]) <= release.collision_diameter).sum())
    v, w = cmd
    half = w * release.base_length / 2.0
    wheels = np.abs(np.concatenate([v - half, v + half])) / WHEEL_RADIUS
    actuator = int((wheels > MAX_WHEEL_VELOCITY).any())
    return np.array([boundary, collision, actuator])


def threshold_wheels(cmd: np.ndarray, base_length: float) -> np.ndarray:
    """CURRENT's step(): each wheel speed of (2, N) commands clipped to ±12.5 rad/s on its own."""
    v, w = cmd
    half = w * base_length / 2.0
    left = np.clip((v - half) / WHEEL_RADIUS, -MAX_WHEEL_VELOCITY, MAX_WHEEL_VELOCITY)
    right = np.clip((v + half) / WHEEL_RADIUS, -MAX_WHEEL_VELOCITY, MAX_WHEEL_VELOCITY)
    return np.stack([WHEEL_RADIUS * (left + right) / 2.0, WHEEL_RADIUS * (right - left) / base_length])


class Tally:
    """Error counts of a run so far under the rules of every release, with each release's own
    copy of the velocities it would hold: PYPI keeps them clipped as set_velocities stored them;
    CURRENT checks them as set, then its step() thresholds the wheels, and that thresholded
    command is what it holds (and checks) until the script sets new ones."""

    def __init__(self, n: int):
        self.iterations = 0
        self.counts = {name: np.zeros(3, dtype=np.int64) for name in RELEASES}
        self.held = {name: np.zeros((2, n)) for name in RELEASES}
        self._pairs = np.triu_indices(n, k=1)

    def set(self, ids, velocities: np.ndarray) -> None:
        """The script's set_velocities(ids, velocities), velocities (2, len(ids))."""
        for name, release in RELEASES.items():
            v = velocities
            if release.clips_commands:
                v = np.stack([np.clip(v[0], -MAX_LINEAR_VELOCITY, MAX_LINEAR_VELOCITY),
                              np.clip(v[1], -MAX_ANGULAR_VELOCITY, MAX_ANGULAR_VELOCITY)])
            self.held[name][:, ids] = v

    def step(self, pose: np.ndarray) -> None:
        """Count one iteration: the poses (3, N) the script read, the velocities held now."""
        for name, release in RELEASES.items():
            self.counts[name] += count(release, pose, self.held[name], self._pairs)
            if release.thresholds_wheels:
                self.held[name] = threshold_wheels(self.held[name], release.base_length)
        self.iterations += 1

    def errors(self, release: str) -> dict:
        """{boundary, collision, actuator} under the rules of `release` ("pypi" or "2.x")."""
        return dict(zip(KINDS, (int(c) for c in self.counts[release])))

    def as_metrics(self, report: str | None) -> dict:
        """The `robotarium` block of metrics.json; `report` is the report method the script called."""
        rules = next((r.name for r in RELEASES.values() if r.report == report), "2.x")
        return {
            "iterations": self.iterations,
            "testbed_time_s": round(self.iterations * TIME_STEP, 6),
            "report": report,
            "rules": rules,
            "errors": self.errors(rules),
            "errors_by_release": {name: self.errors(name) for name in RELEASES},
        }


def report_text(tally: Tally, release: str, backend: str) -> str:
    """The end-of-script report of `release`: iterations, testbed time, errors, and the verdict."""
    K = tally.iterations
    e = tally.errors(release)
    lines = [f"##### Robotarium report (mjformation, {backend} backend) #####"]
    if K == 0:
        return "\n".join(lines + ["Your script ran no iteration (it never called step()): there is nothing to "
                                   "run on the Robotarium."])
    if release == "pypi":
        lines.append(f"Your script ran {K} iterations: about {math.ceil(K * TIME_STEP)} s on the Robotarium.")
        found = [(e["boundary"], "robot-iterations outside the arena boundaries"),
                 (e["collision"], "robot pairs too close (collisions), summed over iterations"),
                 (e["actuator"], "iterations whose commands exceed the wheel speed limit")]
        found = [(n, what) for n, what in found if n]
        lines += [f"\t {n} {what}" for n, what in found] or [
            "No errors in your simulation: acceptance of your experiment is likely."]
        return "\n".join(lines)
    lines.append(f"Your script ran {K} iterations: about {K * TIME_STEP:.2f} s on the Robotarium.")
    hard = e["collision"] + e["boundary"]
    if hard == 0 and e["actuator"] == 0:
        lines.append("No errors or warnings: your script will run on the Robotarium.")
    elif hard == 0:
        share = 100.0 * e["actuator"] / max(K, 1)
        lines += ["No hard errors: your script will run on the Robotarium.",
                  f"WARNING: {e['actuator']} of {K} iterations (~{share:.0f}%) commanded wheel speeds above "
                  "the actuator limit; many of them make the testbed differ from this simulation."]
    else:
        lines.append("Errors: your script will NOT run on the Robotarium.")
        if e["collision"]:
            lines.append(f"\t {e['collision']} robot pairs too close (potential collisions), summed over iterations")
        if e["boundary"]:
            lines.append(f"\t {e['boundary']} iterations with robots outside the arena boundaries")
    return "\n".join(lines)
