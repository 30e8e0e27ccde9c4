"""mjformation.env: the dm_env / dm_control environment over a scenario's MuJoCo world."""

from __future__ import annotations

import math
import sys

import dm_env
import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

import mjformation.api as api
from mjformation.controllers.lphi import lphi_policy
from mjformation.env import FormationTask, expert_policy, make_env
from mjformation.geometry import wrap
from mjformation.simulate import simulate

from helpers import ROOT, cli_env, run_cli

LPHI = ROOT / "scenarios" / "paper_example2_lphi_apart.yaml"
CONSENSUS = ROOT / "scenarios" / "paper_example1_consensus.yaml"
P3DX_V, P3DX_W = 1.2, 2 * 1.2 / 0.33  # max_speed, 2·max_speed/b


def _episode(env, policy):
    """Run one episode; returns (time steps, actions)."""
    steps, actions = [env.reset()], []
    while not steps[-1].last():
        a = policy(steps[-1])
        actions.append(np.array(a, dtype=float))
        steps.append(env.step(a))
    return steps, actions


def _random_policy(env, seed):
    spec, rng = env.action_spec(), np.random.RandomState(seed)
    return lambda ts: rng.uniform(spec.minimum, spec.maximum)


# --- dm_env's own conformance suite -----------------------------------------------------------
class EnvConformanceTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    """dm_env.test_utils.EnvironmentTestMixin, with an action sequence that crosses episode ends."""

    def make_object_under_test(self):
        return make_env(LPHI, seed=3, time_limit=0.2)  # 20 ticks

    def make_action_sequence(self):
        policy = _random_policy(self.environment, 0)
        for _ in range(45):  # > two episodes: LAST -> FIRST is checked
            yield policy(None)


# --- specs and the episode structure ----------------------------------------------------------
def test_specs_and_step_types():
    env = make_env(LPHI, seed=0, time_limit=0.5)
    task = env.task
    assert task.follower_names == ["F1", "F2"]
    spec = env.action_spec()
    assert spec.shape == (2, 2) and spec.dtype == np.float64
    np.testing.assert_allclose(spec.maximum, [[P3DX_V, P3DX_W]] * 2)
    np.testing.assert_allclose(spec.minimum, -spec.maximum)
    obs_spec = env.observation_spec()
    assert list(obs_spec) == ["relative_pose", "formation_error", "velocity", "leader_velocity"]
    assert [s.shape for s in obs_spec.values()] == [(2, 3), (2, 2), (2, 2), (2, 2)]
    assert env.reward_spec().shape == () and env.discount_spec().shape == ()
    assert math.isclose(env.control_timestep(), 0.01)
    assert math.isclose(env.physics.timestep(), 0.002)

    steps, _ = _episode(env, _random_policy(env, 1))
    first, mids, last = steps[0], steps[1:-1], steps[-1]
    assert first.step_type == dm_env.StepType.FIRST and first.reward is None and first.discount is None
    assert all(ts.step_type == dm_env.StepType.MID and ts.discount == 1.0 for ts in mids)
    assert last.step_type == dm_env.StepType.LAST and last.discount == 1.0  # truncation at the time limit
    assert len(steps) - 1 == 50  # exactly T = time_limit / control_dt steps
    assert math.isclose(env.physics.data.time, 0.5)
    for ts in steps:
        for key, s in obs_spec.items():
            s.validate(ts.observation[key])
            assert ts.observation[key].dtype == np.float64
        if not ts.first():
            env.reward_spec().validate(np.float64(ts.reward))
            assert np.isfinite(ts.reward) and ts.reward <= 0.0
    assert env.step(np.zeros((2, 2))).first()  # after LAST, step() starts a new episode


def test_out_of_bounds_actions_are_clipped_along_the_ray():
    """Outside the box, (v, w) is scaled back onto it keeping w/v; bad shapes and NaN are rejected."""
    big = np.array([[10.0, 5.0], [-3.0, 40.0]])
    m = np.array([[P3DX_V, P3DX_W]] * 2)
    s = np.min(m / np.abs(big), axis=1, initial=1.0)
    results = []
    for action in (big, big * s[:, None]):
        env = make_env(LPHI, seed=0, time_limit=0.3)
        env.reset()
        for _ in range(30):
            env.step(action)
        results.append((env.task.applied.copy(), env.physics.data.qpos.copy()))
        applied = env.task.applied[env.task.followers]
        assert (np.abs(applied) <= m + 1e-12).all()
    np.testing.assert_allclose(results[0][0], results[1][0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(results[0][1], results[1][1], rtol=0, atol=1e-9)
    env.step(big.ravel())  # a flat (2F,) action is accepted
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([[np.nan, 0.0], [0.0, 0.0]]))


def test_time_and_control_dt_overrides():
    env = make_env(LPHI, time_limit=0.4, control_dt=0.02)
    assert math.isclose(env.control_timestep(), 0.02) and env.task.ticks == 20
    steps, _ = _episode(env, lambda ts: np.zeros((2, 2)))
    assert len(steps) - 1 == 20
    with pytest.raises(ValueError):
        make_env(LPHI, control_dt=0.003)  # not a whole number of 0.002 s timesteps
    with pytest.raises(ValueError):
        make_env(LPHI, time_limit=0.105)  # not a whole number of ticks


# --- determinism ------------------------------------------------------------------------------
def _obs_sequence(seed, actions=None, episodes=1, **kw):
    env = make_env(LPHI, seed=seed, time_limit=0.5, **kw)
    rng = np.random.RandomState(42)
    seq = []
    for _ in range(episodes):
        ts = env.reset()
        seq.append(np.concatenate([v.ravel() for v in ts.observation.values()]))
        while not ts.last():
            ts = env.step(rng.uniform(-1.0, 1.0, (2, 2)) * env.action_spec().maximum)
            seq.append(np.concatenate([v.ravel() for v in ts.observation.values()] + [[ts.reward]]))
    return seq, env


def test_deterministic_under_a_seed():
    a, env_a = _obs_sequence(7, episodes=2)
    b, _ = _obs_sequence(7, episodes=2)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    c, _ = _obs_sequence(8)
    assert not np.array_equal(a[0], c[0])  # a different seed: a different start
    first_episode, second_episode = a[0], a[len(a) // 2]
    assert not np.array_equal(first_episode, second_episode)  # the RandomState moves on between episodes
    # perturbation: followers within the noise box around their scenario poses, the leader exact
    env = make_env(LPHI, seed=5)
    for _ in range(5):
        env.reset()
        dev = env.task.initial_pose - env.task.pose0
        assert np.array_equal(dev[env.task.leader_index], np.zeros(3))
        assert (np.abs(dev) <= 0.2 + 1e-12).all() and np.abs(dev).max() > 0
        np.testing.assert_allclose(env.task.fleet_state(env.physics).pose, env.task.initial_pose, atol=1e-6)
    env = make_env(LPHI, seed=5, randomize=False)
    env.reset()
    np.testing.assert_allclose(env.task.fleet_state(env.physics).pose, env.task.pose0, atol=1e-12)


# --- the same physics as the run loop -----------------------------------------------------------
def test_lphi_policy_from_observations_reproduces_the_physics_backend():
    """Unperturbed start + the l–φ law on the observations = `mjformation run --backend physics`."""
    sc = api.load(LPHI, ["duration=3"])
    ref = simulate(sc, "physics")
    assert ref.status == "complete"
    env = make_env(sc, randomize=False)
    steps, _ = _episode(env, lphi_policy(env.task))
    assert len(steps) == sc.ticks + 1
    obs_pose = np.array([ts.observation["relative_pose"] for ts in steps])
    P = ref.arrays["pose"]  # (T+1, N, 3): recompute the observation from the backend's poses
    f, l = env.task.followers, env.task.ref
    dp = P[:, f, :2] - P[:, l, :2]
    th = P[:, l, 2]
    rel = np.stack([np.cos(th) * dp[..., 0] + np.sin(th) * dp[..., 1],
                    -np.sin(th) * dp[..., 0] + np.cos(th) * dp[..., 1], wrap(P[:, f, 2] - th)], axis=-1)
    np.testing.assert_allclose(obs_pose, rel, rtol=0, atol=1e-9)
    vel = np.array([ts.observation["velocity"] for ts in steps])
    np.testing.assert_allclose(vel, ref.arrays["vel"][:, f], rtol=0, atol=1e-9)


def test_consensus_replay_matches_the_physics_backend():
    """A consensus run's raw follower commands replayed open loop: same poses (reference leader)."""
    sc = api.load(CONSENSUS, ["duration=2"])
    ref = simulate(sc, "physics")
    env = make_env(sc, randomize=False)
    task = env.task
    env.reset()
    for k in range(sc.ticks):
        ts = env.step(ref.arrays["cmd"][k, task.followers])
        np.testing.assert_allclose(task.applied, ref.arrays["applied"][k], rtol=0, atol=1e-12)
    assert ts.last()
    pose = task.fleet_state(env.physics).pose
    np.testing.assert_allclose(pose[:, :2], ref.arrays["pose"][-1, :, :2], rtol=0, atol=1e-9)
    np.testing.assert_allclose(wrap(pose[:, 2] - ref.arrays["pose"][-1, :, 2]), 0.0, atol=1e-9)
    # consensus observation: heading and speed disagreement with the fleet leader
    obs, st = ts.observation, task.fleet_state(env.physics)
    L, F = task.leader_index, task.followers
    np.testing.assert_allclose(obs["formation_error"][:, 0], wrap(st.pose[L, 2] - st.pose[F, 2]), atol=1e-12)
    np.testing.assert_allclose(obs["formation_error"][:, 1], st.vel[L, 0] - st.vel[F, 0], atol=1e-12)


# --- observations and reward ------------------------------------------------------------------
def test_observation_and_reward_definitions():
    env = make_env(LPHI, seed=2, time_limit=0.3, effort_weight=0.05, error_weights=(2.0, 0.5))
    task = env.task
    ts = env.reset()
    while not ts.last():
        ts = env.step(_random_policy(env, 0)(ts))
        obs = ts.observation
        dx, dy = obs["relative_pose"][:, 0], obs["relative_pose"][:, 1]
        np.testing.assert_allclose(obs["formation_error"][:, 0], task.tracking.D_d - np.hypot(dx, dy), atol=1e-12)
        e = obs["formation_error"]
        u = task.applied[task.followers]
        expected = -np.mean(2.0 * e[:, 0] ** 2 + 0.5 * e[:, 1] ** 2) - 0.05 * np.mean((u ** 2).sum(axis=1))
        assert math.isclose(ts.reward, expected, rel_tol=1e-12, abs_tol=1e-15)
    np.testing.assert_allclose(obs["leader_velocity"], task.fleet_state(env.physics).vel[task.ref])


def test_tipping_over_ends_the_episode_with_discount_zero():
    env = make_env(LPHI, seed=0)
    env.reset()
    task, d = env.task, env.physics.data.ptr
    assert task.get_termination(env.physics) is None
    q = task.index(env.physics).free_q[1, 3:]
    d.qpos[q] = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]  # F1 rolled 90°
    assert task.get_termination(env.physics) == 0.0


def test_lphi_policy_earns_clearly_more_reward_than_random():
    """10 s episodes on the apart layout. Measured (seeds 0, 1, 2): l–φ mean reward per step
    −0.79, −0.85, −0.85; uniform random actions −9.8, −11.6, −10.9; zero actions −9.2 to −9.6."""
    margin = 5.0
    for seed in (0, 1):
        env = make_env(LPHI, seed=seed, time_limit=10.0)
        lphi = np.mean([ts.reward for ts in _episode(env, expert_policy(env))[0][1:]])
        rand = np.mean([ts.reward for ts in _episode(env, _random_policy(env, seed))[0][1:]])
        assert lphi > rand + margin, (seed, lphi, rand)
        assert lphi > -1.5, (seed, lphi)


def test_formation_task_rejects_a_fleet_without_followers(lphi_data):
    data = dict(lphi_data)
    data["robots"] = data["robots"][:1]
    data["controller"] = {"type": "lphi", "pairs": []}
    sc = api.load(data)
    with pytest.raises(ValueError, match="no follower"):
        FormationTask(sc)


# --- the viewer entry point -------------------------------------------------------------------
def _viewer_without_display(*args):
    return run_cli(args, ROOT, module="mjformation.env", env=cli_env(DISPLAY=None, WAYLAND_DISPLAY=None))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="display detection is X11/Wayland")
def test_viewer_without_display_exits_2():
    rc, _, err = _viewer_without_display(LPHI)
    assert rc == 2, err
    assert "no display" in err
    rc, _, err = _viewer_without_display(ROOT / "scenarios" / "missing.yaml")
    assert rc == 2 and err.startswith("error:")
