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

Divergence (`Diverged`): non-finite qpos/qvel, a MuJoCo warning (bad qacc, qpos, qvel, ctrl;
contact or constraint buffer full), a chassis tilted more than TIP_ANGLE, or an axle midpoint more
than max(0.5 r, 2 cm) off its rest height (a robot leaving the floor or sinking through it).

Cost per tick: a fixed number of calls, independent of N — one mj_step, and one compiled kernel
each (mjformation._kernels) to write the motors, to read and check the chassis state and to
record the wheels, with the index arrays of `mjformation.world.WorldIndex` into preallocated
buffers. The returned FleetState holds the backend's own buffers: valid until the next
reset/advance (the run loop copies it into the result arrays).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjformation import arrays, obstacles
from mjformation.world import WorldIndex, build_world, robot_physics_of

from .. import _kernels
from .base import Backend, Diverged, FleetState
from .kinematic import arc_step
from ..ticks import steps_per_tick

TIP_ANGLE = math.radians(60.0)  # chassis tilt that counts as tipped over
HEIGHT_TOL = 0.5  # × r: allowed change of the axle height
HEIGHT_TOL_MIN = 0.02  # m
WINDUP = 2.0  # anti-windup bound e_max = WINDUP · τ_max / kp on |θ* − q|
_BAD_WARNINGS = {
    int(mujoco.mjtWarning.mjWARN_BADQACC): "bad acceleration (NaN/inf/huge qacc)",
    int(mujoco.mjtWarning.mjWARN_BADQPOS): "bad position (NaN/inf/huge qpos)",
    int(mujoco.mjtWarning.mjWARN_BADQVEL): "bad velocity (NaN/inf/huge qvel)",
    int(mujoco.mjtWarning.mjWARN_BADCTRL): "bad control (NaN/inf/huge ctrl)",
    int(mujoco.mjtWarning.mjWARN_CONTACTFULL): "contact buffer full",
    int(mujoco.mjtWarning.mjWARN_CNSTRFULL): "constraint buffer full",
}


class PhysicsBackend(Backend):
    """The fleet in MuJoCo: compose the world once, then one mj_step(m, d, nstep) call per tick."""

    name = "physics"

    def __init__(self, scenario, spec: mujoco.MjSpec | None = None):
        """`spec`: the scenario's world as `build_world(scenario)` composed it, with additions that
        change no robot (walls, sensors); default: build_world(scenario)."""
        phys = scenario.physics
        self.dt = float(scenario.control_dt)
        self.nstep = steps_per_tick(self.dt, float(phys.timestep))
        self.names = [r.name for r in scenario.robots]
        self.n = n = len(self.names)
        self.spec = build_world(scenario) if spec is None else spec
        self.model = m = self.spec.compile()
        self.data = d = mujoco.MjData(m)
        self.index = ix = WorldIndex(m, self.names)
        self.params = params = robot_physics_of(scenario)
        self.r = np.array([p.r for p in params])  # nominal radius (controller, odometry)
        self.b = np.array([p.b for p in params])
        self.r_real = ix.wheel_radius[:, 0].copy()  # simulated radius r (1 + ε)
        self.half_b = -ix.wheel_y  # (+b/2, −b/2): v_contact = v + w·half_b
        self.kv = ix.kv.copy()
        self._omega_max = m.actuator_ctrlrange[ix.actuator, 1].copy()  # (N, 2) motor speed limits
        self.e_max = WINDUP * ix.torque / ix.kp
        self.pose0 = np.array([r.pose for r in scenario.robots], dtype=float).reshape(n, 3)
        self.speed0 = np.array([r.speed for r in scenario.robots], dtype=float)
        self.z0 = self.r_real.copy()  # rest height of the axle midpoint
        self.sensing = phys.sensing  # the scenario's validated settings, read as they are
        self.pose_noise = float(phys.pose_noise)
        self.encoder_noise = float(phys.encoder_noise)
        self.latency = int(phys.latency_ticks)
        self.measured = self.sensing != "truth" or self.pose_noise > 0
        self.seed = int(scenario.seed)
        self._rng = np.random.default_rng(self.seed)

        # index arrays, quantity-major: row j of Q is quantity j of every robot (one take each)
        self._q_idx = np.concatenate([ix.free_q, ix.wheel_q], axis=1).T.copy()  # (9, N)
        self._v_idx = np.concatenate([ix.free_v, ix.wheel_v], axis=1).T.copy()  # (8, N)
        self._chassis_geom = np.zeros(m.ngeom, dtype=bool)
        self._chassis_geom[ix.chassis_geom] = True
        # obstacles: geom → obstacle index (None without obstacles: nothing more is recorded)
        self._geom_obstacle = obstacles.geom_obstacle_index(m, scenario.obstacles) if scenario.obstacles else None

        # preallocated buffers and their views (no allocation on the hot path)
        z = np.zeros
        # Q rows: x y z qw qx qy qz q_R q_L;  V rows: ẋ ẏ ż ωx ωy ωz (body frame) q̇_R q̇_L
        self._Q, self._V = Q, V = z((9, n)), z((8, n))
        self._H = z((2, n))  # health: tilt / bound, |Δz| / bound
        self._tilt = z(n)
        self._C, self._S = z(n), z(n)  # cos θ, sin θ
        self.true_pose, self.true_vel = z((n, 3)), z((n, 2))
        self._target = z((n, 2))  # wheel targets of the interval just integrated
        self._pending = z((max(self.latency, 1), n, 2))  # latency ring: the last L issued targets
        self._ticks = 0
        self.state = FleetState(z((n, 3)), z((n, 2))) if self.measured else FleetState(self.true_pose, self.true_vel)
        self._odom, self._q_wheel_prev = z((n, 3)), z((n, 2))
        self._noise2, self._noise3 = z((n, 2)), z((n, 3))
        self._ztol_inv = 1.0 / np.maximum(HEIGHT_TOL * self.r_real, HEIGHT_TOL_MIN)
        self._tip = (1.0 - math.cos(TIP_ANGLE)) / 2.0  # bound on q_x² + q_y² (up_z = 1 − 2(q_x² + q_y²))
        self._wheel_qT = Q[7:9].T  # (N, 2)
        self._wheel_vT = V[6:8].T  # (N, 2)
        # live views into MjData (persistent buffers), cached to save attribute lookups per tick
        self._qpos, self._qvel, self._warnings = d.qpos, d.qvel, d.warning.number
        self._ctrl, self._act, self._force = d.ctrl, d.act, d.actuator_force
        self._biasprm = m.actuator_biasprm
        self._history, self._h = d.history, float(m.opt.timestep)
        if ix.history_samples != self.nstep:
            raise ValueError(f"the world keeps {ix.history_samples} samples of wheel power, not one tick's {self.nstep}")
        self._tip_inv = 1.0 / self._tip
        self._out = None  # the result arrays record() writes into, and their rows of this backend

    # --- Backend interface ----------------------------------------------------------------
    def reset(self) -> FleetState:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self._rng = np.random.default_rng(self.seed)
        theta0 = self.pose0[:, 2]
        omega0 = np.repeat((self.speed0 / self.r)[:, None], 2, axis=1)  # motor targets ω = s/r
        v0 = omega0[:, 0] * self.r_real  # the real wheel rolls r_real per radian
        d.qvel[self._v_idx[0]] = v0 * np.cos(theta0)
        d.qvel[self._v_idx[1]] = v0 * np.sin(theta0)
        d.qvel[self._v_idx[6:8].T] = omega0
        d.act[self.index.act] = d.qpos[self.index.wheel_q]  # θ* = q: no initial torque
        self._target[:] = omega0
        self._write_motors(d.qpos[self.index.wheel_q])  # clips the targets to ±ω_max in place
        self._pending[:] = self._target
        self._ticks = 0
        mujoco.mj_forward(m, d)
        self.true_pose[:, 2] = theta0  # the unwrapping reference: θ continues from the given θ_0
        self._read_truth(0.0)
        self._odom[:] = self.true_pose
        self._q_wheel_prev[:] = self._wheel_qT
        return self._measure()

    def advance(self, applied: np.ndarray, omega: np.ndarray) -> FleetState:
        if self.latency:
            slot = self._ticks % self.latency
            self._target[:] = self._pending[slot]  # issued L ticks ago (or the initial speeds)
            self._pending[slot] = omega
            omega = self._target
        self._write_motors(self._wheel_qT, omega)
        mujoco.mj_step(self.model, self.data, self.nstep)
        self._ticks += 1
        self._read_truth(self._ticks * self.dt)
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
        ix = self.index  # wheels, slips, energy and qpos in one pass (_kernels.record_wheels)
        _kernels.record_wheels(k, self._target, self._V, self._C, self._S, self.r_real, self.true_vel, self.half_b,
                               self._force, ix.actuator, self._qpos, self._history, ix.torque_history,
                               ix.speed_history, self.nstep, self._h, *self._rows)
        self._contacts[k] = self._robot_contacts(k)
        if self._geom_obstacle is not None:
            row = out["obstacle_contact_with"][k]
            row.fill(-1)
            out["obstacle_contacts"][k] = obstacles.robot_obstacle_contacts(
                self.data.contact.geom, self.index.geom_robot, self._geom_obstacle, row)
        if self._true_rows is not None:
            self._true_rows[0][k] = self.true_pose
            self._true_rows[1][k] = self.true_vel

    # --- internals --------------------------------------------------------------------------
    def _write_motors(self, wheel_q: np.ndarray, omega: np.ndarray | None = None) -> None:
        """Clip the targets `omega` (default: self._target) to the motors' own speed limit (ctrlrange
        ±ω_max, which also bounds the velocity reference term) into self._target, write ctrl = ω*
        and kv·ω*, and keep θ* within ±e_max of the wheel angles `wheel_q`: one compiled pass
        (_kernels.motor_targets)."""
        ix = self.index
        _kernels.motor_targets(self._target if omega is None else omega, self._target, self._omega_max,
                               self.kv, self._ctrl, ix.ctrl, self._biasprm, ix.actuator, self._act, ix.act,
                               wheel_q, self.e_max)

    def _read_truth(self, t: float) -> None:
        """Read and check the true state of all robots: pose (θ unwrapped), v and w.

        With the chassis quaternion (q_w, q_x, q_y, q_z), in one compiled pass (_kernels.chassis_truth):
          tilt  s = q_x² + q_y²            (up_z = 1 − 2 s; tipped over when s > (1 − cos 60°)/2)
          yaw   atan2(q_w q_z + q_x q_y, 1/2 − q_y² − q_z²)   (heading of the chassis x axis)
          w     = ẑ_world · ω_body = ω_z + 2[(q_x q_z − q_w q_y) ω_x + (q_y q_z + q_w q_x) ω_y − s ω_z]
          v     = ẋ cos θ + ẏ sin θ
        MuJoCo's warning counters are checked first.
        """
        verdict = _kernels.chassis_truth(self._warnings, self._qpos, self._qvel, self._q_idx, self._v_idx, self.z0,
                                         self._tip_inv, self._ztol_inv, self._Q, self._V, self._H, self._tilt,
                                         self._C, self._S, self.true_pose, self.true_vel)
        if verdict == _kernels.WARNED:
            raise Diverged(t, self._warning_reason())
        if verdict != _kernels.HEALTHY:
            raise Diverged(t, self._health_reason())

    def _warning_reason(self) -> str:
        counts = self.data.warning.number
        names = [w for w in mujoco.mjtWarning.__members__ if w.startswith("mjWARN_")]
        hit = [w for w in names if counts[int(getattr(mujoco.mjtWarning, w))] > 0]
        return "MuJoCo warning: " + ", ".join(_BAD_WARNINGS.get(int(getattr(mujoco.mjtWarning, w)), w) for w in hit)

    def _health_reason(self) -> str:
        H = self._H
        if not np.isfinite(self._Q).all() or not np.isfinite(self._V).all():
            return "non-finite state"
        i = int(np.argmax(H[0]))
        if H[0, i] > 1.0:
            return f"robot {self.names[i]} tipped over (tilt {math.degrees(math.acos(1 - 2 * self._tilt[i])):.0f}°)"
        i = int(np.argmax(H[1]))
        return f"robot {self.names[i]} left the floor (axle height {self._Q[2, i]:.3f} m)"

    def _measure(self) -> FleetState:
        """The state the controller sees: truth, or odometry; plus pose noise."""
        if not self.measured:
            return self.state
        s = self.state
        if self.sensing == "odometry":
            if self._ticks > 0:
                dq = self._wheel_qT - self._q_wheel_prev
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
            self._q_wheel_prev[:] = self._wheel_qT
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
        return self._wheel_vT.copy()

    def export_mjcf(self, path) -> None:
        """Write this backend's world as one MJCF file."""
        from mjformation.world import export_mjcf

        export_mjcf(self.spec, path)
