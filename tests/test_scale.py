"""Large worlds: composition without attach, the compiled-world cache, MuJoCo threads, no robot cap."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from helpers import one_error_line, run_cli, small_consensus, write_yaml
from mjformation import api, scenario as scenario_mod, world, worldcache
from mjformation.backends.physics import PhysicsBackend, thread_count
from mjformation.schema import ScenarioError


def _bytes(model: mujoco.MjModel) -> bytes:
    buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return buf.tobytes()


def _mixed(friction=0.7, kv_timestep=0.005, patch_mu=0.1, n=9):
    """Three presets, an override of every kind, a patch and an obstacle: every part of the world."""
    robots = [{"name": f"R{i}", "pose": [1.5 * (i % 3), 1.5 * (i // 3), 0.4 * i], "robot": ["p3dx", "burger", "gritsbot"][i % 3]}
              for i in range(n)]
    data = small_consensus()
    data.update(robots=robots, leader={"robot": "R0", "reference": {"speed": 0.2, "heading": 0.0}},
                graph={"edges": [["R0", f"R{i}"] for i in range(1, n)]})
    data["physics"] = {"timestep": kv_timestep, "friction": friction,
                       "overrides": {"R4": {"payload": 0.3, "wheel_radius_error": 0.03, "motor_torque": 0.05}},
                       "patches": [{"center": [1, 1], "size": [2, 1], "friction": patch_mu}]}
    data["obstacles"] = [{"name": "pillar", "shape": "cylinder", "center": [8.0, 8.0], "radius": 0.3}]
    return scenario_mod.from_dict(data)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(worldcache.ENV, str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_cached_and_fresh_models_are_byte_identical(cache):
    sc = _mixed()
    fresh = _bytes(world.build_world(sc).compile())
    first, hit1 = worldcache.compiled_world(sc)
    second, hit2 = worldcache.compiled_world(sc)
    assert (hit1, hit2) == (False, True)
    assert len(list(cache.glob("*.mjb"))) == 1 and not list(cache.glob("*.tmp"))
    assert _bytes(first) == fresh and _bytes(second) == fresh


def test_parameters_that_change_no_structure_share_one_compiled_world(cache):
    """Friction, patch μ and motor gains are written into the cached model, exactly as compiled."""
    worldcache.compiled_world(_mixed())
    other = _mixed(friction=0.35, patch_mu=0.6)
    model, hit = worldcache.compiled_world(other)
    assert hit and len(list(cache.glob("*.mjb"))) == 1
    assert _bytes(model) == _bytes(world.build_world(other).compile())
    moved = _mixed(n=10)  # another structure: its own entry
    assert not worldcache.compiled_world(moved)[1] and len(list(cache.glob("*.mjb"))) == 2


def test_a_corrupt_or_foreign_entry_is_compiled_again(cache):
    sc = _mixed()
    worldcache.compiled_world(sc)
    (entry,) = cache.glob("*.mjb")
    entry.write_bytes(entry.read_bytes()[:1000])  # truncated
    model, hit = worldcache.compiled_world(sc)
    assert not hit and _bytes(model) == _bytes(world.build_world(sc).compile())
    assert worldcache.compiled_world(sc)[1]  # rewritten whole
    mujoco.mj_saveModel(world.build_world(_mixed(n=6)).compile(), str(entry), None)  # another world's model
    assert not worldcache.compiled_world(sc)[1]


def test_the_cache_can_be_switched_off(tmp_path, monkeypatch):
    monkeypatch.setenv(worldcache.ENV, "off")
    assert worldcache.cache_dir() is None
    assert worldcache.compiled_world(_mixed())[1] is False
    monkeypatch.delenv(worldcache.ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert worldcache.cache_dir() == tmp_path / "mjformation"


def _colliding(threads):
    """Six robots driving into each other: contacts between robots, so islands merge and split."""
    data = small_consensus()
    data["duration"] = 1.0
    data["robots"] = [{"name": f"R{i}", "pose": [0.5 * i, 0.0, 0.0 if i % 2 == 0 else 3.14159], "speed": 0.6}
                      for i in range(6)]
    data.update(leader={"robot": "R0", "reference": {"speed": 0.6, "heading": 0.0}},
                graph={"edges": [["R0", f"R{i}"] for i in range(1, 6)]})
    data["physics"] = {"threads": threads}
    return scenario_mod.from_dict(data)


def test_results_do_not_depend_on_the_number_of_threads():
    one = api.run(_colliding(1), backend="physics", write=False).result.arrays
    two = api.run(_colliding(2), backend="physics", write=False).result.arrays
    assert one["contacts"].max() > 0  # the robots did touch
    assert set(one) == set(two)
    assert all(np.array_equal(one[k], two[k]) for k in one if k != "names")


def test_threads_auto_is_the_cores_this_process_may_use():
    import os

    assert thread_count("auto") == len(os.sched_getaffinity(0))
    assert thread_count(3) == 3
    assert PhysicsBackend(_colliding("auto")).threads == len(os.sched_getaffinity(0))


@pytest.mark.parametrize("bad", [0, -1, 1.5, "many", True])
def test_bad_thread_counts_are_refused(bad):
    data = small_consensus()
    data["physics"] = {"threads": bad}
    with pytest.raises(ScenarioError, match=r"^physics\.threads: must be a positive whole number or auto"):
        scenario_mod.from_dict(data)


def test_bad_thread_count_on_the_command_line_is_one_line_exit_2(tmp_path):
    data = small_consensus()
    data["physics"] = {"threads": "many"}
    rc, out, err = run_cli(["run", write_yaml(tmp_path / "s.yaml", data), "--backend", "physics"], tmp_path)
    one_error_line(rc, err, "physics.threads")


def test_the_environment_takes_the_threads_key():
    from mjformation.env import make_env

    data = small_consensus()
    data["physics"] = {"threads": 2}
    env = make_env(data, randomize=False)
    env.reset()
    assert env.task.fleet(env.physics).data is env.physics.data.ptr


def test_more_than_a_thousand_robots_pass_the_physics_checks():
    n = 1001
    data = small_consensus()
    data["robots"] = [{"name": f"R{i}", "pose": [2.0 * (i % 40), 2.0 * (i // 40), 0]} for i in range(n)]
    data["leader"]["robot"] = "R0"
    data["graph"] = {"edges": [["R0", f"R{i}"] for i in range(1, n)]}
    sc = scenario_mod.from_dict(data)
    sc.check_for_physics()
    # MuJoCo's default arena for this many degrees of freedom is gigabytes (and fails to allocate
    # at 10,000 robots): large fleets get an explicit one, smaller ones keep MuJoCo's default
    nbody = 1 + 3 * n
    assert world.build_world(sc).memory == world.ARENA_PER_BODY_PAIR * nbody**2 + world.ARENA_PER_ROBOT * n
    assert world.build_world(_mixed()).memory == mujoco.MjSpec().memory


def test_world_index_maps_every_body_to_its_robot():
    sc = _mixed()
    model = world.build_world(sc).compile()
    ix = world.WorldIndex(model, sc.names)
    for i, name in enumerate(sc.names):
        for part in ("chassis", "wheel_left", "wheel_right"):
            assert ix.body_robot[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{name}/{part}")] == i
    assert ix.body_robot[0] == -1 and (ix.body_robot >= 0).sum() == 3 * len(sc.names)


def test_a_run_is_the_same_from_a_fresh_compile_and_from_the_cache(cache, monkeypatch, scenario_dict):
    data = scenario_dict("studies/ice_patch_turn")  # patches, friction, overrides: parameters written after loading
    data["duration"] = 0.5
    sc = scenario_mod.from_dict(data)
    monkeypatch.setenv(worldcache.ENV, "off")
    fresh = api.run(sc, backend="physics", write=False).result.arrays
    monkeypatch.setenv(worldcache.ENV, str(cache))
    api.run(sc, backend="physics", write=False)  # fills the cache
    backend = PhysicsBackend(sc)
    assert backend.from_cache
    cached = api.run(sc, backend="physics", write=False).result.arrays
    assert all(np.array_equal(fresh[k], cached[k]) for k in fresh if k != "names")
