"""MuJoCo physics backend (SPEC §6): N differential-drive robots on a floor with friction.

Every control tick the applied unicycle command has been mapped to wheel speed targets
ω* = (ω_R, ω_L) (SPEC §2, nominal r and b); the backend gives them to the wheel motors, a PI on
wheel speed that MuJoCo runs inside mj_step (models/robot.xml):

    act_dot = ω*,   τ = clip(kp (act − q) + kv (ω* − q̇), ±τ_max)      (act = θ*, the target angle)

and steps MuJoCo control_dt / timestep times with one `mj_step(m, d, nstep)` call. The term kv ω*
is written into `actuator_biasprm[:, 0]` with ctrl (MuJoCo's affine bias has no ctrl term when an
actuator has an activation). Anti-windup: each tick the target angle is kept within ±e_max of the
wheel angle, e_max = 2 τ_max / kp, so a blocked wheel does not wind up.

Measured state (`FleetState`, what the controller sees) at t_k:
  - sensing "truth": pose (x, y, θ) of the chassis frame (the axle midpoint) from the freejoint,
    θ = atan2(2(q_w q_z + q_x q_y), 1 − 2(q_y² + q_z²)) unwrapped against the previous tick;
    v = ẋ cos θ + ẏ sin θ, w = ẑ_world · ω (the world yaw rate);
  - sensing "odometry": dead reckoning from the wheel angle increments Δq over each tick
    (encoders), with the nominal r and b: Δs = r (Δq_R + Δq_L)/2, Δθ = r (Δq_R − Δq_L)/b,
    integrated along the arc (SPEC §3 formula); v, w = Δs/dt, Δθ/dt. Encoder noise (std σ_e rad/s)
    adds σ_e·dt·N(0, 1) to each Δq. Slip shows as drift;
  - pose noise (std σ_p, m and rad) is added to the measured pose; all noise from `scenario.seed`.
Actuation latency L ticks: the motors get the wheel targets issued L ticks earlier (the initial
wheel speeds before that).

Recorded per tick k (series / record; SPEC §6, §8.3). Tick k is the state at t_k, after the
interval [t_{k−1}, t_k):
  wheel_target (N, 2)  targets the motors tracked over that interval (initial wheel speeds at k=0;
                       delayed by the latency; within the motors' ctrlrange ±ω_max)
  wheel_speed (N, 2)   wheel joint speeds q̇ (rad/s) at t_k
  wheel_torque (N, 2)  motor torques (N·m, after the force limit) of the interval's last physics step
  wheel_energy (N, 2)  energy each motor delivered over the interval, Σ |τ q̇| h over its physics
                       steps (J; from MuJoCo's sensor history of wheel torque and speed, so the
                       torque transient at the start of every tick is counted; 0 at k=0)
  slip_lat (N,)        lateral slip velocity v_lat = −ẋ sin θ + ẏ cos θ at the axle midpoint
  slip_long (N, 2)     longitudinal slip r_real ω − v_contact per wheel, v_contact = v ± w b/2 the
                       forward velocity of the wheel centre (right wheel at −b/2: v + w b/2)
  contacts ()          number of distinct robot–robot pairs in contact (chassis boxes touching)
  obstacle_contacts (), obstacle_contact_with (N,)  with obstacles: robot–obstacle pairs in contact,
                       and each robot's lowest-index touching obstacle (−1 if none)
  contact_with (N,)    for each robot the lowest index of another robot it touches, −1 if none.
                       Exact for the set of robots in contact and for every pair whenever no robot
                       touches more than one other; in a pile-up a pair (i, j) is only listed when
                       j is i's lowest-index contact or i is j's (`contacts` stays exact). Compact:
                       (T+1, N) ints instead of (T+1, N, N) bools.
  qpos (nq,)           the full MuJoCo state
  true_pose (N, 3), true_vel (N, 2)  only when the measured state is not the truth (odometry or
                       pose noise): then `pose`/`vel` in the results are what the controller saw.

Divergence (`Diverged`): what `backends.fleet.Fleet` judges unhealthy — non-finite qpos/qvel, a
MuJoCo warning (bad qacc, qpos, qvel, ctrl; contact or constraint buffer full), a chassis tilted
more than TIP_ANGLE, or an axle midpoint more than max(0.5 r, 2 cm) off its rest height (a robot
leaving the floor or sinking through it).

The MuJoCo-facing half (reset, motor targets, state read, health) is `backends.fleet.Fleet`,
which the dm_control environment (`mjformation.env`) uses too; this backend adds sensing, latency
and recording. The world is compiled once and kept on disk (`mjformation.worldcache`); with
`physics.threads` > 1 MuJoCo steps it on its thread pool (`use_threads`).

Cost per tick: a fixed number of calls, independent of N — one mj_step, and one compiled kernel
each (mjformation._kernels) to write the motors, to read and check the chassis state and to
record the wheels, with the index arrays of `mjformation.world.WorldIndex` into preallocated
buffers. The returned FleetState holds the backend's own buffers: valid until the next
reset/advance (the run loop copies it into the result arrays).
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from mjformation import arrays, geoms
from mjformation.worldcache import compiled_world, compose

from .. import _kernels
from .base import Backend, Diverged, FleetState
from .fleet import HEALTHY, WARNED, Fleet
from .kinematic import arc_step
from ..ticks import steps_per_tick

def thread_count(value: int | str) -> int:
    """The number of threads `physics.threads` asks for: an integer, or `auto` = the cores this
    process may run on (its CPU affinity, which a container or `taskset` may narrow)."""
    if value != "auto":
        return int(value)
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # no affinity API (macOS)
        return os.cpu_count() or 1


def use_threads(data: mujoco.MjData, value: int | str) -> int:
    """Give `data` a MuJoCo thread pool of `physics.threads` workers (none for 1); returns the count.

    MuJoCo runs parts of mj_step (collision detection, the per-island constraint solve) as tasks
    on the pool, and the results are the same for any number of threads. Each step hands work to
    the workers and waits for all of them several times; for a fleet of separate robots (one
    island of a few constraint rows each) that costs about what it saves: on a 2-core machine,
    idle, a 1,000-robot world stepped no faster on 2 threads than on 1, and with another busy
    process on the second core it was slower (bench/bench_threads.py shows it stage by stage).
    Hence the default of 1 thread; `auto` or a number is for a machine where the pool pays."""
    n = thread_count(value)
    if n > 1:
        mujoco.mju_threadpool(data, n)
    return n


class PhysicsBackend(Backend):
    """The fleet in MuJoCo: compose the world once, then one mj_step(m, d, nstep) call per tick."""

    name = "physics"

    def __init__(self, scenario, arena=None):
        """`arena`: what a Robotarium run adds to the scenario's world (`robotarium.arena.Arena`:
        walls, sensors; it changes no robot), or None."""
        phys = scenario.physics
        self.dt = float(scenario.control_dt)
        self.nstep = steps_per_tick(self.dt, float(phys.timestep))
        self.names = [r.name for r in scenario.robots]
        self.n = n = len(self.names)
        self._scenario, self._arena = scenario, arena
        self._spec = None
        # compiled once, then loaded from the cache with the scenario's parameters written in
        self.model, self.from_cache = compiled_world(scenario, arena)
        m = self.model
        self.data = d = mujoco.MjData(m)
        self.threads = use_threads(d, phys.threads)
        self.fleet = fl = Fleet(m, d, scenario)
        self.index = ix = fl.index
        self.params = fl.params
        self.r, self.b, self.r_real, self.pose0 = fl.r, fl.b, fl.r_real, fl.pose0
        self.true_pose, self.true_vel = fl.true_pose, fl.true_vel
        self.sensing = phys.sensing  # the scenario's validated settings, read as they are
        self.pose_noise = float(phys.pose_noise)
        self.encoder_noise = float(phys.encoder_noise)
        self.latency = int(phys.latency_ticks)
        self.measured = self.sensing != "truth" or self.pose_noise > 0
        self.seed = int(scenario.seed)
        self._rng = np.random.default_rng(self.seed)
        self._chassis_geom = np.zeros(m.ngeom, dtype=bool)
        self._chassis_geom[ix.chassis_geom] = True
        # obstacles: geom → obstacle index (None without obstacles: nothing more is recorded)
        self._geom_obstacle = geoms.geom_obstacle_index(m, scenario.obstacles) if scenario.obstacles else None

        z = np.zeros
        self._pending = z((max(self.latency, 1), n, 2))  # latency ring: the last L issued targets
        self._ticks = 0
        self.state = FleetState(z((n, 3)), z((n, 2))) if self.measured else FleetState(self.true_pose, self.true_vel)
        self._odom, self._q_wheel_prev = z((n, 3)), z((n, 2))
        self._noise2, self._noise3 = z((n, 2)), z((n, 3))
        # live views into MjData (persistent buffers), cached to save attribute lookups per tick
        self._qpos, self._force, self._history = d.qpos, d.actuator_force, d.history
        self._h = float(m.opt.timestep)
        if ix.history_samples != self.nstep:
            raise ValueError(f"the world keeps {ix.history_samples} samples of wheel power, not one tick's {self.nstep}")
        self._out = None  # the result arrays record() writes into, and their rows of this backend

    # --- Backend interface ----------------------------------------------------------------
    def reset(self) -> FleetState:
        mujoco.mj_resetData(self.model, self.data)
        self._rng = np.random.default_rng(self.seed)
        fl = self.fleet
        verdict = fl.reset()
        self._pending[:] = fl.target
        self._ticks = 0
        self._judge(verdict, 0.0)
        self._odom[:] = self.true_pose
        self._q_wheel_prev[:] = fl.wheel_q
        return self._measure()

    def advance(self, applied: np.ndarray, omega: np.ndarray) -> FleetState:
        fl = self.fleet
        if self.latency:
            slot = self._ticks % self.latency
            fl.target[:] = self._pending[slot]  # issued L ticks ago (or the initial speeds)
            self._pending[slot] = omega
            omega = fl.target
        fl.write_targets(omega)
        mujoco.mj_step(self.model, self.data, self.nstep)
        self._ticks += 1
        self._judge(fl.read_truth(), self._ticks * self.dt)
        return self._measure()

    def series(self) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
        sizes = {"N": self.n, "Q": self.model.nq}  # the arrays as declared in mjformation.arrays
        out = arrays.series("physics", sizes)
        if self.measured:  # recorded as `true_pose` during the run; results.npz: `pose`, and `measured_pose`
            sensing = arrays.series("sensing", sizes)
            out["true_pose"] = sensing.pop("measured_pose")
            out.update(sensing)
        if self._geom_obstacle is not None:  # robot–obstacle contacts, recorded like robot–robot ones
            out.update(arrays.series("obstacles", sizes))
        return out

    def record(self, k: int, out: dict[str, np.ndarray]) -> None:
        if self._out is not out:  # the first tick of a run: look the arrays up once
            self._out = out
            self._rows = tuple(out[key] for key in (
                "wheel_target", "wheel_speed", "wheel_torque", "wheel_energy", "slip_lat", "slip_long", "qpos"))
            self._contacts, self._contact_with = out["contacts"], out["contact_with"]
            self._contact_with.fill(-1)  # no partner, until _robot_contacts writes one
            self._true_rows = (out["true_pose"], out["true_vel"]) if self.measured else None
        ix, fl = self.index, self.fleet  # wheels, slips, energy and qpos in one pass (_kernels.record_wheels)
        _kernels.record_wheels(k, fl.target, fl.V, fl.C, fl.S, fl.r_real, fl.true_vel, fl.half_b,
                               self._force, ix.actuator, self._qpos, self._history, ix.torque_history,
                               ix.speed_history, self.nstep, self._h, *self._rows)
        self._contacts[k] = self._robot_contacts(k)
        if self._geom_obstacle is not None:
            row = out["obstacle_contact_with"][k]
            row.fill(-1)
            out["obstacle_contacts"][k] = geoms.robot_obstacle_contacts(
                self.data.contact.geom, self.index.geom_robot, self._geom_obstacle, row)
        if self._true_rows is not None:
            self._true_rows[0][k] = self.true_pose
            self._true_rows[1][k] = self.true_vel

    # --- internals --------------------------------------------------------------------------
    def _judge(self, verdict: int, t: float) -> None:
        """Raise Diverged at time t unless the fleet's state read healthy."""
        if verdict == WARNED:
            raise Diverged(t, self.fleet.warning_reason())
        if verdict != HEALTHY:
            raise Diverged(t, self.fleet.health_reason())

    def _measure(self) -> FleetState:
        """The state the controller sees: truth, or odometry; plus pose noise."""
        if not self.measured:
            return self.state
        s = self.state
        if self.sensing == "odometry":
            if self._ticks > 0:
                dq = self.fleet.wheel_q - self._q_wheel_prev
                if self.encoder_noise > 0:
                    self._rng.standard_normal(out=self._noise2)
                    dq += self._noise2 * (self.encoder_noise * self.dt)
                ds = self.r * (dq[:, 0] + dq[:, 1]) / 2.0
                dth = self.r * (dq[:, 0] - dq[:, 1]) / self.b
                arc_step(self._odom, ds, dth, 1.0)  # SPEC §3's arc with Δs = v dt, Δθ = w dt
                s.vel[:, 0] = ds / self.dt
                s.vel[:, 1] = dth / self.dt
            else:
                s.vel[:] = self.true_vel
            self._q_wheel_prev[:] = self.fleet.wheel_q
            s.pose[:] = self._odom
        else:
            s.pose[:] = self.true_pose
            s.vel[:] = self.true_vel
        if self.pose_noise > 0:
            self._rng.standard_normal(out=self._noise3)
            s.pose += self._noise3 * self.pose_noise
        return s

    def _robot_contacts(self, k: int) -> int:
        """Count distinct robot–robot contact pairs; write each robot's lowest-index partner into
        row k of contact_with (filled with −1 beforehand: −1 means none).

        Fast path: a robot–robot contact involves a chassis box (the only geoms robots touch each
        other with), so a tick without chassis contacts costs three calls.
        """
        d = self.data
        if d.ncon == 0:
            return 0
        geoms = d.contact.geom
        if not _kernels.any_marked(self._chassis_geom, geoms):
            return 0
        pairs = self.index.robot_contacts(d)
        if not len(pairs):
            return 0
        both = np.concatenate([pairs, pairs[:, ::-1]])  # (i, j) and (j, i)
        both = both[np.lexsort((both[:, 1], both[:, 0]))]  # by robot, then partner
        first = np.unique(both[:, 0], return_index=True)[1]  # each robot's lowest-index partner
        self._contact_with[k, both[first, 0]] = both[first, 1]
        return len(pairs)

    # --- accessors ---------------------------------------------------------------------------
    def wheel_speed(self) -> np.ndarray:
        """Wheel joint speeds (ω_R, ω_L) per robot at the current tick (N, 2), a copy."""
        return self.fleet.wheel_v.copy()

    @property
    def spec(self) -> mujoco.MjSpec:
        """The world as an MjSpec (composed on first use: the model may come from the cache)."""
        if self._spec is None:
            self._spec = compose(self._scenario, self._arena)
        return self._spec

    def export_mjcf(self, path) -> None:
        """Write this backend's world as one MJCF file."""
        from mjformation.world import export_mjcf

        export_mjcf(self.spec, path)
