"""Synthetic run directories (SPEC §8.3) for the plot and export tests.

The arrays come from unicycles integrated in NumPy with the paper's laws (consensus, l–φ), on a
coarse grid so the tests stay fast; "physics" runs are the same motion, perturbed, plus the physics
arrays. They only have to look like real runs: the tests compare figures and exports against them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from mjformation.geometry import pair_geometry, wrap

R_WHEEL, TRACK = 0.0975, 0.33


def _arc(pose, vw, dt):
    x, y, th = pose[:, 0], pose[:, 1], pose[:, 2]
    v, w = vw[:, 0], vw[:, 1]
    s = np.sinc(w * dt / 2 / np.pi)
    mid = th + w * dt / 2
    return np.stack([x + v * dt * s * np.cos(mid), y + v * dt * s * np.sin(mid), th + w * dt], axis=1)


def _write(path: Path, arrays: dict, scenario: dict, backend: str) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    np.savez(path / "results.npz", **arrays)
    metrics = {
        "status": "complete",
        "ticks_completed": int(len(arrays["t"])), "ticks_total": int(len(arrays["t"])),
        "provenance": {"backend": backend, "seed": 0, "mjformation": "0.1.0"},
        "heading_disagreement": 1.5e-3,
        "convergence_time_heading": None,
        "min_separation": {"distance": 0.8, "pair": ["F1", "F2"], "t": 2.5},
        "saturation_fraction": {"total": 0.1, "per_robot": {"L0": 0.0, "F1": 0.25}},
        "flags": [True, False],
    }
    (path / "metrics.json").write_text(json.dumps(metrics, indent=2))
    (path / "scenario.yaml").write_text(yaml.safe_dump(scenario, sort_keys=False))
    return path


def _physics_extras(arrays: dict, rng) -> None:
    """Perturb the motion and add the physics-only arrays (SPEC §6 'recorded per tick')."""
    T1, N, _ = arrays["pose"].shape
    arrays["pose"] = arrays["pose"] + np.cumsum(rng.normal(0, 1e-3, arrays["pose"].shape), axis=0)
    arrays["vel"] = arrays["vel"] + rng.normal(0, 1e-2, arrays["vel"].shape)
    ap = arrays["applied"]
    target = np.stack([(ap[..., 0] + ap[..., 1] * TRACK / 2) / R_WHEEL,
                       (ap[..., 0] - ap[..., 1] * TRACK / 2) / R_WHEEL], axis=-1)
    arrays["wheel_target"] = target
    arrays["wheel_speed"] = target + rng.normal(0, 0.05, target.shape)
    arrays["wheel_torque"] = rng.normal(0, 0.5, target.shape)
    arrays["wheel_energy"] = np.abs(arrays["wheel_torque"] * arrays["wheel_speed"]) * 0.01
    arrays["wheel_energy"][0] = 0.0
    arrays["slip_lat"] = rng.normal(0, 1e-3, (T1, N))
    arrays["slip_long"] = rng.normal(0, 2e-3, (T1, N, 2))
    arrays["contacts"] = (rng.random(T1) < 0.05).astype(np.int32)
    arrays["contact_with"] = np.full((T1, N), -1, dtype=np.int32)
    arrays["qpos"] = rng.normal(0, 1, (T1, 7 * N + 2 * N))


def consensus_run(path: Path, backend: str = "kinematic", duration: float = 10.0, dt: float = 0.05) -> Path:
    """Paper Example 1 (SPEC §9): 5 robots, leader reference V_ref = 1, θ_ref = π/4."""
    names = ["L0", "F1", "F2", "F3", "F4"]
    pose0 = np.array([[0, 2, np.pi / 3], [2, 2, 0], [0, 0, np.pi], [1, 0, np.pi / 2], [0, -1, np.pi / 2]])
    edges = [["L0", "F1", 1.0], ["L0", "F2", 1.0], ["F2", "F3", 1.0], ["F2", "F4", 1.0]]
    idx = {n: i for i, n in enumerate(names)}
    T = int(round(duration / dt))
    N = len(names)
    t = np.arange(T + 1) * dt
    pose = np.zeros((T + 1, N, 3))
    cmd = np.zeros((T + 1, N, 2))
    vel = np.zeros((T + 1, N, 2))
    pose[0] = pose0
    s = np.zeros(N)
    for k in range(T + 1):
        th = pose[k, :, 2]
        w = np.zeros(N)
        u = np.zeros(N)
        for snd, rcv, a in edges:
            j, i = idx[snd], idx[rcv]
            w[i] += a * wrap(th[j] - th[i])
            u[i] += a * (s[j] - s[i])
        w[0] = wrap(np.pi / 4 - th[0])
        u[0] = 1.0 - s[0]
        cmd[k] = np.stack([s, w], axis=1)
        if k < T:
            pose[k + 1] = _arc(pose[k], cmd[k], dt)
            vel[k + 1] = cmd[k]
        s = s + dt * u
    arrays = {"t": t, "names": np.array(names), "pose": pose, "cmd": cmd, "applied": cmd.copy(), "vel": vel,
              "saturated": np.zeros((T + 1, N), dtype=bool)}
    if backend == "physics":
        _physics_extras(arrays, np.random.default_rng(1))
    scenario = {
        "schema": 1, "name": "paper-example-1", "notes": "synthetic", "seed": 0,
        "duration": duration, "control_dt": dt, "robot": "p3dx",
        "robots": [{"name": n, "pose": [float(v) for v in p]} for n, p in zip(names, pose0)],
        "leader": {"robot": "L0", "reference": {"speed": 1.0, "heading": float(np.pi / 4)}},
        "graph": {"edges": edges},
        "controller": {"type": "consensus", "k_heading": 1.0, "k_speed": 1.0},
    }
    return _write(path, arrays, scenario, backend)


def lphi_run(path: Path, backend: str = "kinematic", duration: float = 10.0, dt: float = 0.05) -> Path:
    """Paper Example 2, l–φ (SPEC §9): leader schedule, F1 and F2 follow the leader."""
    names = ["L0", "F1", "F2"]
    pose0 = np.array([[0.0, 0, 0], [0, 2, 0], [0, 4, 0]])
    pairs = [{"follower": "F1", "leader": "L0", "distance": 1.0, "angle": 0.5},
             {"follower": "F2", "leader": "L0", "distance": 1.5, "angle": -0.5}]
    f_idx, l_idx, D_d, a_d = np.array([1, 2]), np.array([0, 0]), np.array([1.0, 1.5]), np.array([0.5, -0.5])
    T = int(round(duration / dt))
    t = np.arange(T + 1) * dt
    pose = np.zeros((T + 1, 3, 3))
    cmd = np.zeros((T + 1, 3, 2))
    vel = np.zeros((T + 1, 3, 2))
    pose[0] = pose0
    for k in range(T + 1):
        v0, w0 = 0.5, (0.2 if t[k] >= 3 else 0.0)
        D, _, al, be = pair_geometry(pose[k], f_idx, l_idx, d_min=1e-3)
        e_D, e_a = D_d - D, wrap(a_d - al)
        c = np.copysign(np.maximum(np.abs(np.cos(al)), 0.01), np.cos(al))
        vl = vel[k, l_idx, 0]
        vf = vl * np.cos(be) / c - e_D * c
        wf = e_a + (vl * np.sin(be) - vf * np.sin(al)) / D
        cmd[k, 0] = [v0, w0]
        cmd[k, 1:, 0] = np.clip(vf, -1.2, 1.2)
        cmd[k, 1:, 1] = np.clip(wf, -3, 3)
        if k < T:
            pose[k + 1] = _arc(pose[k], cmd[k], dt)
            vel[k + 1] = cmd[k]
    applied = cmd.copy()
    applied[:, 1:, 0] = np.clip(cmd[:, 1:, 0], -1.0, 1.0)  # a stand-in for the limits
    arrays = {"t": t, "names": np.array(names), "pose": pose, "cmd": cmd, "applied": applied, "vel": vel,
              "saturated": applied[..., 0] != cmd[..., 0]}
    if backend == "physics":
        _physics_extras(arrays, np.random.default_rng(2))
    scenario = {
        "schema": 1, "name": "paper-example-2-lphi", "notes": "synthetic", "seed": 0,
        "duration": duration, "control_dt": dt, "robot": "p3dx",
        "robots": [{"name": n, "pose": [float(v) for v in p]} for n, p in zip(names, pose0)],
        "leader": {"robot": "L0", "inputs": [[0.0, 0.5, 0.0], [3.0, 0.5, 0.2]]},
        "controller": {"type": "lphi", "pairs": pairs, "k_v": 1.0, "k_w": 1.0, "cos_eps": 0.01, "d_min": 1e-3},
    }
    return _write(path, arrays, scenario, backend)


def load(path):
    """A run directory read back with the project's loader (mjformation.results.load)."""
    from mjformation.results import load as load_run

    return load_run(path)
