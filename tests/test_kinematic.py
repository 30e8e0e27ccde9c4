"""The exact kinematic backend (SPEC §3): arc integration of a held command, and the run loop's time
and state conventions on it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mjformation import api
from mjformation.backends.kinematic import arc_step
from mjformation.simulate import simulate

from helpers import small_consensus


def step(pose, v, w, dt):
    """One arc step on copies (arc_step may work in place or not: use its return value)."""
    pose = np.array(pose, dtype=float, ndmin=2).copy()
    out = arc_step(pose, np.atleast_1d(np.asarray(v, dtype=float)).copy(),
                   np.atleast_1d(np.asarray(w, dtype=float)).copy(), float(dt))
    return np.array(out, dtype=float)


def steps(pose, v, w, dt, n):
    p = np.array(pose, dtype=float, ndmin=2).copy()
    v = np.atleast_1d(np.asarray(v, dtype=float))
    w = np.atleast_1d(np.asarray(w, dtype=float))
    for _ in range(n):
        p = step(p, v, w, dt)
    return p


def circle(x0, y0, th0, v, w, t):
    """Closed-form unicycle motion under constant (v, w != 0)."""
    return (
        x0 + (v / w) * (math.sin(th0 + w * t) - math.sin(th0)),
        y0 - (v / w) * (math.cos(th0 + w * t) - math.cos(th0)),
        th0 + w * t,
    )


# --- one full turn ---------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 7, 1000])
@pytest.mark.parametrize("v, w", [(1.3, 0.7), (-0.4, -2.5), (0.9, 12.0)])
def test_full_turn_returns_to_start(v, w, n):
    start = [0.3, -1.2, 0.4]
    dt = 2 * math.pi / abs(w) / n
    end = steps(start, v, w, dt, n)[0]
    assert abs(end[0] - start[0]) < 1e-9 and abs(end[1] - start[1]) < 1e-9
    assert end[2] == pytest.approx(start[2] + math.copysign(2 * math.pi, w), abs=1e-9)  # unwrapped


def test_full_turn_in_a_simulated_run():
    """w = π/2 rad/s for 4 s = 400 ticks of 0.01 s: the robot is back where it started (1e-9)."""
    data = {
        "name": "turn", "duration": 8, "control_dt": 0.01, "limits": "none",
        "robots": [{"name": "L", "pose": [1.0, 2.0, "pi/6"], "speed": 0.8}, {"name": "F", "pose": [0, 0, 0]}],
        "leader": {"robot": "L", "inputs": [[0, 0.8, "pi/2"]]},
        "graph": {"edges": [["L", "F"]]},
        "controller": {"type": "consensus"},
    }
    res = simulate(api.load(data), "kinematic")
    pose = res.arrays["pose"][:, 0]
    for k, turns in ((400, 1), (800, 2)):
        assert abs(pose[k, 0] - 1.0) < 1e-9 and abs(pose[k, 1] - 2.0) < 1e-9
        assert pose[k, 2] == pytest.approx(math.pi / 6 + turns * 2 * math.pi, abs=1e-9)
    # half a turn: diametrically opposite, 2·v/w away
    assert math.hypot(pose[200, 0] - 1.0, pose[200, 1] - 2.0) == pytest.approx(2 * 0.8 / (math.pi / 2), abs=1e-9)


# --- closed form ------------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    x0=st.floats(-5, 5), y0=st.floats(-5, 5), th0=st.floats(-10, 10),
    v=st.floats(-2, 2), w=st.one_of(st.floats(0.05, 3), st.floats(-3, -0.05)),
    dt=st.sampled_from([0.001, 0.01, 0.05, 0.3]), n=st.integers(1, 300),
)
def test_arc_step_matches_closed_form_circle(x0, y0, th0, v, w, dt, n):
    got = steps([x0, y0, th0], v, w, dt, n)[0]
    want = circle(x0, y0, th0, v, w, n * dt)
    scale = 1 + abs(v / w)
    assert got[0] == pytest.approx(want[0], abs=1e-9 * scale)
    assert got[1] == pytest.approx(want[1], abs=1e-9 * scale)
    assert got[2] == pytest.approx(want[2], abs=1e-9)


def test_arc_step_is_per_robot_and_does_not_mix_rows():
    rng = np.random.default_rng(3)
    pose = rng.uniform(-3, 3, (6, 3))
    v, w = rng.uniform(-1, 1, 6), np.array([0.0, 1e-12, -0.3, 2.0, -5.0, 0.7])
    batch = step(pose, v, w, 0.05)
    for i in range(6):
        np.testing.assert_array_equal(batch[i], step(pose[i], v[i], w[i], 0.05)[0])
    assert np.array_equal(batch[:, 2], pose[:, 2] + w * 0.05)  # θ1 = θ + w·dt, never wrapped


# --- through w = 0 ----------------------------------------------------------------------------------


def test_sinc_form_is_continuous_through_zero_and_exact_at_zero():
    x0, y0, th0, v, dt = 0.7, -0.2, 0.3, 1.1, 0.1
    ws = np.concatenate([np.linspace(-1e-8, 1e-8, 401), [0.0, -0.0, 5e-324, -5e-324, 1e-300, 1e-6, -1e-6, 1e-4]])
    ws = np.sort(ws)
    out = step(np.tile([x0, y0, th0], (len(ws), 1)), np.full(len(ws), v), ws, dt)
    assert np.isfinite(out).all()
    # at w = 0 exactly: the straight line, bit for bit
    zero = step([x0, y0, th0], v, 0.0, dt)[0]
    assert zero[0] == x0 + v * dt * math.cos(th0)
    assert zero[1] == y0 + v * dt * math.sin(th0)
    assert zero[2] == th0
    # Lipschitz in w with the analytic constant |∂x1/∂w| ≤ v·dt²: no jump anywhere near 0
    d_out = np.abs(np.diff(out[:, :2], axis=0))
    d_w = np.diff(ws)
    assert np.all(d_out <= abs(v) * dt * dt * d_w[:, None] + 4e-16)
    # and against the series sinc(u) = 1 − u²/6 + u⁴/120 (exact to rounding for |u| ≤ 1e-4/2·dt)
    u = ws * dt / 2
    chord = v * dt * (1 - u**2 / 6 + u**4 / 120)
    np.testing.assert_allclose(out[:, 0], x0 + chord * np.cos(th0 + u), rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[:, 1], y0 + chord * np.sin(th0 + u), rtol=0, atol=1e-15)


@settings(max_examples=50, deadline=None)
@given(w=st.floats(-1e-3, 1e-3), v=st.floats(-2, 2), th0=st.floats(-4, 4), dt=st.sampled_from([0.01, 0.1, 1.0]))
def test_small_w_matches_series(w, v, th0, dt):
    got = step([0.0, 0.0, th0], v, w, dt)[0]
    u = w * dt / 2
    chord = v * dt * (1 - u * u / 6 + u**4 / 120)
    assert got[0] == pytest.approx(chord * math.cos(th0 + u), abs=1e-14)
    assert got[1] == pytest.approx(chord * math.sin(th0 + u), abs=1e-14)


# --- the run loop on the kinematic backend --------------------------------------------------------


def test_run_loop_time_state_and_hold_conventions():
    data = small_consensus()
    data.update(duration=3.0, control_dt=0.1)
    data["robots"][1]["speed"] = 0.4
    res = simulate(api.load(data), "kinematic")
    a = res.arrays
    T = 30
    assert res.status == "complete" and res.ticks_completed == T + 1
    # t_k = k·dt by multiplication, never accumulated
    assert np.array_equal(a["t"], np.arange(T + 1) * 0.1)
    assert a["pose"].shape == (T + 1, 3, 3) and a["vel"].shape == (T + 1, 3, 2)
    # measured velocity at t_0: initial speeds, zero yaw rate; after: the command applied before
    np.testing.assert_array_equal(a["vel"][0], [[0.0, 0.0], [0.4, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(a["vel"][1:], a["applied"][:-1])
    # the state at t_{k+1} is the exact arc of the command applied at t_k
    for k in range(T):
        np.testing.assert_allclose(
            a["pose"][k + 1], step(a["pose"][k], a["applied"][k, :, 0], a["applied"][k, :, 1], 0.1), rtol=0, atol=1e-13
        )


def test_headings_are_kept_unwrapped():
    data = {
        "name": "spin", "duration": 10, "control_dt": 0.01, "limits": "none",
        "robots": [{"name": "L", "pose": [0, 0, 3.0]}, {"name": "F", "pose": [0, 1, 3.0]}],
        "leader": {"robot": "L", "inputs": [[0, 0.2, 2.0]]},
        "graph": {"edges": [["L", "F"]]},
        "controller": {"type": "consensus"},
    }
    th = simulate(api.load(data), "kinematic").arrays["pose"][:, 0, 2]
    assert th[-1] == pytest.approx(3.0 + 2.0 * 10, abs=1e-9)  # 23 rad, far outside [−π, π)
    assert np.all(np.abs(np.diff(th) - 0.02) < 1e-12)  # no 2π jumps


def test_single_robot_consensus_run():
    """A fleet of one: the leader alone, `graph: {edges: []}` (a valid, trivial spanning tree)."""
    data = {
        "name": "alone", "duration": 1, "control_dt": 0.1, "limits": "none",
        "robots": [{"name": "L", "pose": [0, 0, 0]}],
        "leader": {"robot": "L", "reference": {"speed": 1.0, "heading": 0.5}},
        "graph": {"edges": []},
        "controller": {"type": "consensus"},
    }
    res = simulate(api.load(data), "kinematic")
    assert res.status == "complete"
    assert res.arrays["cmd"][0, 0, 1] == pytest.approx(0.5)  # w_0 = k_heading · wrap(θ_ref − θ_0)
