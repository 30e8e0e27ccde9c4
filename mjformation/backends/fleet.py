"""The MuJoCo-facing half of a fleet: reset it, write its wheel targets, read its state, judge its health.

`Fleet` holds a compiled world's `MjModel`/`MjData` and the scenario's robots, and is everything
that touches MuJoCo for them, for the physics backend (`backends.physics`) and for the dm_control
environment (`mjformation.env`) alike, as dm_control splits Physics from Task: the backend adds
sensing, latency and recording on top, the environment specs, observations and rewards.

  reset(pose)     initial state: every robot at its pose (the compiled qpos0 unless moved) and
                  its scenario `speed` — chassis velocity v0 = ω0 r_real along its heading, wheel
                  speeds ω0 = speed / r (the nominal r, as the controller maps speeds to wheels),
                  target angles θ* = q (no initial torque), wheel targets ω0
  write_targets   the wheel motors' inputs for the next interval, one compiled pass
                  (`_kernels.motor_targets`): ω* = clip(ω, ±ω_max) (the motor's ctrlrange), ctrl = ω*,
                  biasprm[0] = kv ω* (the PI's velocity reference), and θ* kept within ±e_max of
                  the wheel angle, e_max = WINDUP τ_max / kp (anti-windup: a blocked wheel does not
                  wind up)
  read_truth      the true planar state of every chassis and its health, one compiled pass
                  (`_kernels.chassis_truth`): pose (x, y, θ) of the axle midpoint, θ unwrapped
                  against the previous read; v = ẋ cos θ + ẏ sin θ, w = ẑ_world · ω
  health          MuJoCo's warnings (bad qacc, qpos, qvel, ctrl; contact or constraint buffer full),
                  a chassis tilted more than TIP_ANGLE, an axle midpoint more than
                  max(HEIGHT_TOL r, HEIGHT_TOL_MIN) off its rest height r_real (leaving the floor or
                  sinking through it), or a non-finite state
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .. import _kernels
from ..world import WorldIndex, robot_physics_of

TIP_ANGLE = math.radians(60.0)  # chassis tilt that counts as tipped over
HEIGHT_TOL = 0.5  # × r: allowed change of the axle height
HEIGHT_TOL_MIN = 0.02  # m
WINDUP = 2.0  # anti-windup bound e_max = WINDUP · τ_max / kp on |θ* − q|
HEALTHY, WARNED, UNHEALTHY = _kernels.HEALTHY, _kernels.WARNED, _kernels.UNHEALTHY
_BAD_WARNINGS = {
    int(mujoco.mjtWarning.mjWARN_BADQACC): "bad acceleration (NaN/inf/huge qacc)",
    int(mujoco.mjtWarning.mjWARN_BADQPOS): "bad position (NaN/inf/huge qpos)",
    int(mujoco.mjtWarning.mjWARN_BADQVEL): "bad velocity (NaN/inf/huge qvel)",
    int(mujoco.mjtWarning.mjWARN_BADCTRL): "bad control (NaN/inf/huge ctrl)",
    int(mujoco.mjtWarning.mjWARN_CONTACTFULL): "contact buffer full",
    int(mujoco.mjtWarning.mjWARN_CNSTRFULL): "constraint buffer full",
}


class Fleet:
    """The scenario's robots in a compiled world (`model`, `data`): their addresses, motor and health
    constants, and preallocated buffers, so that every per-tick call is one compiled pass.

    Public state, valid until the next call: `true_pose` (N, 3), `true_vel` (N, 2), `target` (N, 2)
    (the wheel targets last written), `wheel_q` / `wheel_v` (N, 2) (views of the wheel angles and
    speeds read by `read_truth`), `C`, `S` (N,) (cos and sin of each yaw).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, scenario):
        self.model, self.data = model, data
        self.names = [r.name for r in scenario.robots]
        self.n = n = len(self.names)
        self.index = ix = WorldIndex(model, self.names)
        self.params = params = robot_physics_of(scenario)
        self.r = np.array([p.r for p in params])  # nominal radius (controller, odometry)
        self.b = np.array([p.b for p in params])
        self.r_real = ix.wheel_radius[:, 0].copy()  # simulated radius r (1 + ε)
        self.half_b = -ix.wheel_y  # (+b/2, −b/2): v_contact = v + w·half_b
        self.kv = ix.kv.copy()
        self.omega_max = model.actuator_ctrlrange[ix.actuator, 1].copy()  # (N, 2) motor speed limits
        self.e_max = WINDUP * ix.torque / ix.kp
        self.pose0 = np.array([r.pose for r in scenario.robots], dtype=float).reshape(n, 3)
        self.speed0 = np.array([r.speed for r in scenario.robots], dtype=float)
        self.omega0 = np.repeat((self.speed0 / self.r)[:, None], 2, axis=1)  # wheel targets ω = s/r
        self.z0 = self.r_real.copy()  # rest height of the axle midpoint

        # index arrays, quantity-major: row j of Q is quantity j of every robot (one take each)
        self._q_idx = np.concatenate([ix.free_q, ix.wheel_q], axis=1).T.copy()  # (9, N)
        self._v_idx = np.concatenate([ix.free_v, ix.wheel_v], axis=1).T.copy()  # (8, N)
        z = np.zeros
        # Q rows: x y z qw qx qy qz q_R q_L;  V rows: ẋ ẏ ż ωx ωy ωz (body frame) q̇_R q̇_L
        self.Q, self.V = Q, V = z((9, n)), z((8, n))
        self._H = z((2, n))  # health: tilt / bound, |Δz| / bound
        self._tilt = z(n)
        self.C, self.S = z(n), z(n)
        self.true_pose, self.true_vel = z((n, 3)), z((n, 2))
        self.target = z((n, 2))
        self.wheel_q = Q[7:9].T  # (N, 2)
        self.wheel_v = V[6:8].T  # (N, 2)
        self._ztol_inv = 1.0 / np.maximum(HEIGHT_TOL * self.r_real, HEIGHT_TOL_MIN)
        self._tip_inv = 1.0 / ((1.0 - math.cos(TIP_ANGLE)) / 2.0)  # 1 / bound on q_x² + q_y² (up_z = 1 − 2 s)
        # live views into MjData and MjModel (persistent buffers), looked up once
        self._qpos, self._qvel, self._warnings = data.qpos, data.qvel, data.warning.number
        self._ctrl, self._act = data.ctrl, data.act
        self._biasprm = model.actuator_biasprm

    def reset(self, pose: np.ndarray | None = None) -> int:
        """Set the initial state (after mj_resetData) and read it; returns `read_truth`'s verdict.

        `pose` (N, 3): start poses; rows that differ from the scenario's are written into qpos (the
        others keep the compiled qpos0, which is the scenario's pose)."""
        m, d, ix = self.model, self.data, self.index
        pose = self.pose0 if pose is None else np.asarray(pose, dtype=float)
        moved = np.flatnonzero((pose != self.pose0).any(axis=1))
        if len(moved):
            q = ix.free_q[moved]
            th, zero = pose[moved, 2], np.zeros(len(moved))
            d.qpos[q] = np.column_stack([pose[moved, 0], pose[moved, 1], m.qpos0[q[:, 2]], np.cos(th / 2.0), zero,
                                         zero, np.sin(th / 2.0)])
        theta0 = pose[:, 2]
        v0 = self.omega0[:, 0] * self.r_real  # the real wheel rolls r_real per radian
        d.qvel[self._v_idx[0]] = v0 * np.cos(theta0)
        d.qvel[self._v_idx[1]] = v0 * np.sin(theta0)
        d.qvel[self._v_idx[6:8].T] = self.omega0
        d.act[ix.act] = d.qpos[ix.wheel_q]  # θ* = q: no initial torque
        self.write_targets(self.omega0, d.qpos[ix.wheel_q])  # clips the targets to ±ω_max
        mujoco.mj_forward(m, d)
        self.true_pose[:, 2] = theta0  # the unwrapping reference: θ continues from the given θ_0
        return self.read_truth()

    def write_targets(self, omega: np.ndarray, wheel_q: np.ndarray | None = None) -> None:
        """Wheel targets `omega` (N, 2) for the next interval, clipped into `self.target` (`omega`
        may be `self.target`); `wheel_q` the wheel angles the anti-windup bound is around (default:
        those of the last `read_truth`)."""
        ix = self.index
        _kernels.motor_targets(omega, self.target, self.omega_max, self.kv, self._ctrl, ix.ctrl, self._biasprm,
                               ix.actuator, self._act, ix.act, self.wheel_q if wheel_q is None else wheel_q,
                               self.e_max)

    def read_truth(self) -> int:
        """Read the true state of all robots into `true_pose` / `true_vel` (θ unwrapped) and judge
        it: HEALTHY, WARNED (a MuJoCo warning; nothing read) or UNHEALTHY (see `health_reason`).

        With the chassis quaternion (q_w, q_x, q_y, q_z):
          tilt  s = q_x² + q_y²            (up_z = 1 − 2 s; tipped over when s > (1 − cos 60°)/2)
          yaw   atan2(q_w q_z + q_x q_y, 1/2 − q_y² − q_z²)   (heading of the chassis x axis)
          w     = ẑ_world · ω_body = ω_z + 2[(q_x q_z − q_w q_y) ω_x + (q_y q_z + q_w q_x) ω_y − s ω_z]
          v     = ẋ cos θ + ẏ sin θ
        """
        return _kernels.chassis_truth(self._warnings, self._qpos, self._qvel, self._q_idx, self._v_idx, self.z0,
                                      self._tip_inv, self._ztol_inv, self.Q, self.V, self._H, self._tilt,
                                      self.C, self.S, self.true_pose, self.true_vel)

    def warning_reason(self) -> str:
        """The MuJoCo warnings raised, in words (after a WARNED verdict)."""
        counts = self.data.warning.number
        names = [w for w in mujoco.mjtWarning.__members__ if w.startswith("mjWARN_")]
        hit = [w for w in names if counts[int(getattr(mujoco.mjtWarning, w))] > 0]
        return "MuJoCo warning: " + ", ".join(_BAD_WARNINGS.get(int(getattr(mujoco.mjtWarning, w)), w) for w in hit)

    def health_reason(self) -> str:
        """Which robot is unhealthy and how (after an UNHEALTHY verdict)."""
        H = self._H
        if not np.isfinite(self.Q).all() or not np.isfinite(self.V).all():
            return "non-finite state"
        i = int(np.argmax(H[0]))
        if H[0, i] > 1.0:
            return f"robot {self.names[i]} tipped over (tilt {math.degrees(math.acos(1 - 2 * self._tilt[i])):.0f}°)"
        i = int(np.argmax(H[1]))
        return f"robot {self.names[i]} left the floor (axle height {self.Q[2, i]:.3f} m)"
