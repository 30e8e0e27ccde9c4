"""Compiled per-tick kernels: the wheel limits (SPEC §2), the exact arc step (SPEC §3), the
consensus law (SPEC §5.1), the physics backend's reads, writes and records of MuJoCo state, and
the agreement errors of every tick (SPEC §7).

NumPy costs 1–2 µs a call on these machines (and twice that right after an mj_step has flushed the
caches), so at small N a tick is bounded by the number of array calls, not by arithmetic. These
kernels do each mechanism in one call, robot by robot, in SPEC's order of operations written out
as scalar code (so the order is explicit, not hidden in broadcasting). Numba's own cost is about
0.4 µs a call plus 0.1 µs per array argument. Compiled once per machine (numba's cache).
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def limit(cmd, omega_prev, r, b, omega_max, step, enabled, target, omega, applied, saturated):
    """SPEC §2 steps 1–4 for every robot; writes target, omega, applied (N, 2) and saturated (N,)."""
    for i in range(cmd.shape[0]):
        v, w = cmd[i, 0], cmd[i, 1]
        half_b = b[i] / 2.0
        # 1. wheel targets ω* = ((v + w·b/2)/r, (v − w·b/2)/r)
        tr = (v + w * half_b) / r[i]
        tl = (v - w * half_b) / r[i]
        target[i, 0], target[i, 1] = tr, tl
        if not enabled:  # `limits: none`: steps 2 and 3 skipped
            omega[i, 0], omega[i, 1] = tr, tl
            saturated[i] = False
        else:
            # 2. speed limit: one factor for both wheels keeps w/v
            m = max(abs(tr), abs(tl))
            over = m > omega_max[i]
            if over:
                if math.isinf(m):  # a finite command whose targets overflowed: same direction
                    c = max(abs(v), abs(w))
                    tr = (v / c + (w / c) * half_b) / r[i]
                    tl = (v / c - (w / c) * half_b) / r[i]
                    m = max(abs(tr), abs(tl))
                scale = omega_max[i] / m
                tr *= scale
                tl *= scale
            # 3. acceleration limit per wheel against the previous interval's speeds
            dr = tr - omega_prev[i, 0]
            dl = tl - omega_prev[i, 1]
            cr = min(max(dr, -step[i]), step[i])
            cl = min(max(dl, -step[i]), step[i])
            omega[i, 0] = omega_prev[i, 0] + cr
            omega[i, 1] = omega_prev[i, 1] + cl
            saturated[i] = over or cr != dr or cl != dl
        # 4. the applied command is the inverse map of the applied wheel speeds
        applied[i, 0] = r[i] * (omega[i, 0] + omega[i, 1]) / 2.0
        applied[i, 1] = r[i] * (omega[i, 0] - omega[i, 1]) / b[i]


@numba.njit(cache=True, nogil=True)
def arc(pose, v, w, dt):
    """Advance pose (N, 3) in place by holding (v, w) for dt: SPEC §3's exact arc.

    sinc is even, so sinc(u) = sin(a)/a with a = max(|u|, 1e-300): exactly sin(u)/u in double
    precision for u ≠ 0, and 1 at u = 0 — no threshold on w.
    """
    for i in range(pose.shape[0]):
        u = w[i] * dt / 2.0
        a = max(abs(u), 1e-300)
        chord = v[i] * dt * (math.sin(a) / a)
        mid = pose[i, 2] + u
        pose[i, 0] += chord * math.cos(mid)
        pose[i, 1] += chord * math.sin(mid)
        pose[i, 2] += w[i] * dt


@numba.njit(cache=True, nogil=True)
def consensus_sums(received, x, dst, weight, w, u):
    """Edge sums of first-order consensus (SPEC §5.1), in edge-list order (bincount's order):

        w_i = Σ_{j→i} A_ij wrap(θ_j − θ_i),   u_i = Σ_{j→i} A_ij (s_j − s_i)

    received (E, 2): (θ_j, s_j) as each edge's receiver has them; x (N, 2): own (θ_i, s_i);
    wrap(a) = (a + π) mod 2π − π (Python's float modulo, as np.mod). Writes w, u (N,).
    """
    w[:] = 0.0
    u[:] = 0.0
    two_pi = 2.0 * math.pi
    for e in range(dst.shape[0]):
        i = dst[e]
        dtheta = ((received[e, 0] - x[i, 0]) + math.pi) % two_pi - math.pi
        w[i] += weight[e] * dtheta
        u[i] += weight[e] * (received[e, 1] - x[i, 1])


@numba.njit(cache=True, nogil=True)
def consensus_step(received, x, dst, weight, k_heading, k_speed, dt, leader, w, u, cmd):
    """One tick of first-order consensus for the followers (SPEC §5.1 steps 2–4), x = (θ_i, s_i):

        w_i = k_heading Σ_j A_ij wrap(θ_j − θ_i),  u_i = k_speed Σ_j A_ij (s_j − s_i)
        cmd_i = (s_i, w_i),  then  s_i ← s_i + dt · u_i          (every i ≠ leader; u_leader = 0)

    The leader's row of cmd is left for its own law; its s is not touched.
    """
    consensus_sums(received, x, dst, weight, w, u)
    for i in range(x.shape[0]):
        w[i] *= k_heading
        cmd[i, 0] = x[i, 1]
        cmd[i, 1] = w[i]
        if i == leader:
            u[i] = 0.0
        else:
            u[i] *= k_speed
            x[i, 1] += u[i] * dt


HEALTHY, WARNED, UNHEALTHY = 0, 1, 2  # chassis_truth's verdicts


@numba.njit(cache=True, nogil=True)
def chassis_planar(qw, qx, qy, qz, vx, vy, wx, wy, wz):
    """Yaw, its cosine and sine, and the unicycle velocity (v, w) of one chassis, from its
    freejoint quaternion, world linear velocity (ẋ, ẏ) and body-frame angular velocity ω:
      yaw = atan2(q_w q_z + q_x q_y, 1/2 − q_y² − q_z²)   (heading of the chassis x axis, wrapped)
      v   = ẋ cos(yaw) + ẏ sin(yaw)
      w   = ẑ_world · ω = ω_z + 2[(q_x q_z − q_w q_y) ω_x + (q_y q_z + q_w q_x) ω_y − (q_x² + q_y²) ω_z]
    """
    yaw = math.atan2(qw * qz + qx * qy, 0.5 - (qy * qy + qz * qz))
    c, sn = math.cos(yaw), math.sin(yaw)
    a = (qx * qz - qw * qy) * wx + (qy * qz + qw * qx) * wy
    w = (a - (qx * qx + qy * qy) * wz) * 2.0 + wz
    return yaw, c, sn, vx * c + vy * sn, w


@numba.njit(cache=True, nogil=True)
def chassis_truth(warnings, qpos, qvel, q_idx, v_idx, z0, tip_inv, ztol_inv, Q, V, H, tilt, C, S, pose, vel):
    """The true planar state of every chassis from MuJoCo's qpos/qvel, and its health.

    First the warning counters: any nonzero → WARNED, nothing read. Then per robot, Q (9, N) gets
    x y z q_w q_x q_y q_z q_R q_L and V (8, N) ẋ ẏ ż ω_x ω_y ω_z (body) q̇_R q̇_L. With the products
    P_ij = q_i q_j of the chassis quaternion:
      tilt s = q_x² + q_y²    (up_z = 1 − 2s);  H = (s / s_max, |z − z0| / z_tol): healthy while ≤ 1
      yaw, v, w as `chassis_planar` gives them,  θ ← θ + wrap(yaw − θ)   (θ stays unwrapped)
    pose (N, 3) gets (x, y, θ), vel (N, 2) gets (v, w), C and S cos and sin of the yaw.
    Returns HEALTHY, or UNHEALTHY when a robot is tipped, off the floor or NaN.
    """
    for x in warnings:
        if x != 0:
            return WARNED
    verdict = HEALTHY
    two_pi = 2.0 * math.pi
    for i in range(Q.shape[1]):
        for j in range(9):
            Q[j, i] = qpos[q_idx[j, i]]
        for j in range(8):
            V[j, i] = qvel[v_idx[j, i]]
        qw, qx, qy, qz = Q[3, i], Q[4, i], Q[5, i], Q[6, i]
        s = qx * qx + qy * qy
        tilt[i] = s
        H[0, i] = s * tip_inv
        H[1, i] = abs(Q[2, i] - z0[i]) * ztol_inv[i]
        if not (H[0, i] <= 1.0 and H[1, i] <= 1.0):
            verdict = UNHEALTHY
        yaw, c, sn, v, w = chassis_planar(qw, qx, qy, qz, V[0, i], V[1, i], V[3, i], V[4, i], V[5, i])
        pose[i, 2] += ((yaw - pose[i, 2]) + math.pi) % two_pi - math.pi
        pose[i, 0], pose[i, 1] = Q[0, i], Q[1, i]
        C[i], S[i] = c, sn
        vel[i, 0], vel[i, 1] = v, w
    return verdict


@numba.njit(cache=True, nogil=True)
def motor_targets(omega, target, omega_max, kv, ctrl, ctrl_idx, biasprm, actuator, act, act_idx, wheel_q, e_max):
    """Write the wheel motors' inputs for the next interval (physics backend), for every wheel:

      ω* = clip(ω, −ω_max, ω_max)              (the motor's own speed limit, ctrlrange) → target
      ctrl = ω*,  biasprm[·, 0] = kv ω*          (the PI's velocity reference: τ = kp(θ* − q) + kv(ω* − q̇))
      θ* ← q + clip(θ* − q, −e_max, e_max)       (anti-windup of the integrated target angle)

    `omega` and `target` may be the same array.
    """
    for i in range(target.shape[0]):
        for j in range(2):
            t = min(max(omega[i, j], -omega_max[i, j]), omega_max[i, j])
            target[i, j] = t
            ctrl[ctrl_idx[i, j]] = t
            biasprm[actuator[i, j], 0] = t * kv[i, j]
            q = wheel_q[i, j]
            e = act[act_idx[i, j]] - q
            act[act_idx[i, j]] = q + max(min(e, e_max[i, j]), -e_max[i, j])


@numba.njit(cache=True, nogil=True)
def record_wheels(k, target, V, C, S, r_real, vel, half_b, force, actuator, qpos, history, torque_hist, speed_hist,
                  n, h, wheel_target, wheel_speed, wheel_torque, wheel_energy, slip_lat, slip_long, qpos_log):
    """Row k of the physics backend's per-tick records, for every robot i and wheel j:

      wheel_target = the motor targets, wheel_speed = q̇ (V rows 6, 7), wheel_torque = actuator force
      wheel_energy = Σ_s |τ_s q̇_{s+1}| h over the tick's physics steps s (0 at k = 0)
      slip_lat  = −ẋ sin θ + ẏ cos θ                 (lateral slip velocity at the axle midpoint)
      slip_long = r ω − v_contact, v_contact = v + w·(+b/2, −b/2)   (right wheel at −b/2)
      qpos_log  = the full MuJoCo qpos

    The energy reads MuJoCo's sensor history (mjData.history) of the wheel torque and speed
    sensors, which sample at the start of every physics step and keep the last n = nstep samples;
    each buffer at address a is [·, cursor, times (n), values (n)], the newest sample at `cursor`,
    logical sample s (0 = oldest) at (cursor + 1 + s) mod n (tests/test_physics.py checks this
    reading against a step-by-step integration). Step s moves the wheel by h q̇_{s+1}
    (semi-implicit Euler), so its work is τ_s q̇_{s+1} h, with q̇_n the speed now.
    """
    for i in range(C.shape[0]):
        slip_lat[k, i] = V[1, i] * C[i] - V[0, i] * S[i]
        for j in range(2):
            q_dot = V[6 + j, i]
            wheel_target[k, i, j] = target[i, j]
            wheel_speed[k, i, j] = q_dot
            wheel_torque[k, i, j] = force[actuator[i, j]]
            slip_long[k, i, j] = q_dot * r_real[i] - (vel[i, 1] * half_b[i, j] + vel[i, 0])
            energy = 0.0
            if k > 0:
                at, av = torque_hist[i, j], speed_hist[i, j]
                ct, cv = int(history[at + 1]), int(history[av + 1])
                for s in range(n):
                    tau = history[at + 2 + n + (ct + 1 + s) % n]
                    q_next = history[av + 2 + n + (cv + 2 + s) % n] if s + 1 < n else q_dot
                    energy += abs(tau * q_next)
                energy *= h
            wheel_energy[k, i, j] = energy
    for j in range(qpos.shape[0]):
        qpos_log[k, j] = qpos[j]


@numba.njit(cache=True, nogil=True)
def log_tick(k, pose, vel, cmd, applied, saturated, pose_log, vel_log, cmd_log, applied_log, saturated_log):
    """Row k of the run loop's SPEC §8.3 arrays: copies of this tick's pose, vel, cmd, applied, saturated."""
    for i in range(pose.shape[0]):
        for j in range(3):
            pose_log[k, i, j] = pose[i, j]
        for j in range(2):
            vel_log[k, i, j] = vel[i, j]
            cmd_log[k, i, j] = cmd[i, j]
            applied_log[k, i, j] = applied[i, j]
        saturated_log[k, i] = saturated[i]


@numba.njit(cache=True, nogil=True)
def all_finite(a):
    """True when every entry of the 2-D float array `a` is finite: np.isfinite(a).all() in one call."""
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return False
    return True


@numba.njit(cache=True, nogil=True)
def any_marked(mask, idx):
    """True if any entry of the int array `idx` (any shape) indexes a True of `mask`."""
    for k in idx.ravel():
        if mask[k]:
            return True
    return False


@numba.njit(cache=True, nogil=True)
def wrap_value(a):
    """geometry.wrap of one float, to the bit: NumPy's remainder (a + π) mod 2π (fmod, plus 2π where
    the signs differ, +0 for a zero remainder), then − π; fmod only where |a + π| ≥ 2π."""
    x, b = a + math.pi, 2.0 * math.pi
    if -b < x < b:
        mod = x if x > 0.0 else (x + b if x < 0.0 else 0.0)
    else:
        mod = np.fmod(x, b)  # NaN for ±inf or NaN, as NumPy's
        if mod < 0.0:
            mod += b
        elif mod == 0.0:
            mod = 0.0
    return mod - math.pi


@numba.njit(cache=True, nogil=True)
def agreement_errors(pose, vel, lead, e_heading, e_speed):
    """Per tick k: e_heading[k] = max over i ≠ lead of |wrap(θ_i − θ_lead)|, e_speed[k] = max of
    |v_i − v_lead| (NumPy's max: NaN if any term is NaN). pose (T, N, 3), vel (T, N, 2), N ≥ 2."""
    for k in range(pose.shape[0]):
        th, v = pose[k, lead, 2], vel[k, lead, 0]
        mh, mv = -1.0, -1.0
        for i in range(pose.shape[1]):
            if i == lead:
                continue
            h = abs(wrap_value(pose[k, i, 2] - th))
            s = abs(vel[k, i, 0] - v)
            if not h <= mh:  # larger, or NaN (which then stays)
                if mh == mh:
                    mh = h
            if not s <= mv:
                if mv == mv:
                    mv = s
        e_heading[k], e_speed[k] = mh, mv
