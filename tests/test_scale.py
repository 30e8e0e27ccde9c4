"""Large worlds: composition without attach, the compiled-world cache, MuJoCo threads, no robot cap."""

from __future__ import annotations

import copy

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
    return scenario_mod.from_dict(_mixed_data(friction, kv_timestep, patch_mu, n))


def _mixed_data(friction=0.7, kv_timestep=0.005, patch_mu=0.1, n=9) -> dict:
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
    return data


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(worldcache.ENV, str(tmp_path / "cache"))
    return tmp_path / "cache"


def _arrays(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every array of an MjModel, and its statistics, by name."""
    out = {name: getattr(model, name) for name in dir(model)
           if not name.startswith("_") and isinstance(getattr(model, name, None), np.ndarray)}
    out.update({f"stat.{k}": np.asarray(getattr(model.stat, k))
                for k in ("center", "extent", "meaninertia", "meanmass", "meansize")})
    return out


def _assert_same_model(model: mujoco.MjModel, fresh: mujoco.MjModel) -> None:
    mine, theirs = _arrays(model), _arrays(fresh)
    differ = [k for k in theirs if not (mine[k].shape == theirs[k].shape and np.array_equal(mine[k], theirs[k]))]
    assert not differ, f"arrays that differ from a fresh compile: {differ}"
    assert _bytes(model) == _bytes(fresh)  # and everything else (options, sizes, names)


def _moved(data: dict, seed: int) -> dict:
    """The scenario data with every start pose moved and turned, and a payload on the first robot."""
    rng = np.random.default_rng(seed)
    poses = [rb.pose for rb in scenario_mod.from_dict(data).robots]  # numbers, where the file writes pi/3
    data = copy.deepcopy(data)
    for rb, pose in zip(data["robots"], poses):
        x, y, theta = (float(c) for c in pose)
        rb["pose"] = [x + rng.normal(0.0, 2.0), y + rng.normal(0.0, 2.0), theta + rng.uniform(-3.0, 3.0)]
    overrides = data.setdefault("physics", {}).setdefault("overrides", {})
    overrides.setdefault(data["robots"][0]["name"], {})["payload"] = float(rng.uniform(0.1, 2.0))
    return data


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


PAPER = ["paper_example1_consensus", "paper_example2_consensus", "paper_example2_lphi", "paper_example2_lphi_apart",
         "paper_example2_lphi_safe"]


@pytest.mark.parametrize("name", PAPER + ["studies/heavy_payload", "studies/wheel_radius_error",
                                          "studies/obstacle_field_consensus"])
def test_new_poses_and_payloads_written_into_a_cached_world_equal_a_fresh_compile(cache, scenario_dict, name):
    """Start poses and payloads are written into the loaded model and MuJoCo's derived constants
    computed again (mj_setConst, the statistics): every array equals the compiler's."""
    data = scenario_dict(name)
    _assert_same_model(worldcache.compiled_world(scenario_mod.from_dict(data))[0],
                       world.build_world(scenario_mod.from_dict(data)).compile())
    for seed in (1, 2):
        sc = scenario_mod.from_dict(_moved(data, seed))
        model, hit = worldcache.compiled_world(sc)
        assert hit
        _assert_same_model(model, world.build_world(sc).compile())
    assert len(list(cache.glob("*.mjb"))) == 1


def test_a_sweep_over_start_poses_and_payloads_compiles_once(cache):
    data = _mixed_data()
    before = worldcache.compiles
    hits = [worldcache.compiled_world(scenario_mod.from_dict(_moved(data, seed)))[1] for seed in range(4)]
    assert hits == [False, True, True, True] and worldcache.compiles - before == 1
    assert len(list(cache.glob("*.mjb"))) == 1


def test_a_rerun_of_the_cached_poses_derives_no_constants_again(cache, monkeypatch):
    """The same world again: no pose or mass differs from the stored one, so nothing is derived."""
    sc = _mixed()
    worldcache.compiled_world(sc)
    monkeypatch.setattr(world, "_derive_constants", lambda *a: pytest.fail("derived an unchanged world again"))
    assert worldcache.compiled_world(sc)[1]


def test_only_the_moved_robots_are_derived_again(cache, monkeypatch):
    data = _mixed_data()
    worldcache.compiled_world(scenario_mod.from_dict(data))
    data["robots"][3]["pose"] = [7.0, -2.0, 1.0]
    seen = []
    real = world._derive_constants
    monkeypatch.setattr(world, "_derive_constants", lambda m, sc, ix, params, moved: (seen.append(list(moved)),
                                                                                      real(m, sc, ix, params, moved)))
    sc = scenario_mod.from_dict(data)
    model, hit = worldcache.compiled_world(sc)
    assert hit and seen == [[3]]
    _assert_same_model(model, world.build_world(sc).compile())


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


def test_a_series_of_trials_in_one_robotarium_arena_compiles_it_once(cache):
    """Walls, obstacle segments and sensors are part of the cached world; start poses are written in."""
    from mjformation.robotarium.arena import Arena

    arena = Arena.of(True, [[[0.0, 0.0], [0.5, 0.2]]], True)
    data = _mixed_data(n=5)
    before = worldcache.compiles
    for seed in range(3):
        sc = scenario_mod.from_dict(_moved(data, seed))
        model, hit = worldcache.compiled_world(sc, arena)
        assert hit == (seed > 0)
        _assert_same_model(model, worldcache.compose(sc, arena).compile())
    assert worldcache.compiles - before == 1
    worldcache.compiled_world(scenario_mod.from_dict(data), Arena.of(False, None, True))  # another arena
    worldcache.compiled_world(scenario_mod.from_dict(data))  # no arena
    assert worldcache.compiles - before == 3 and len(list(cache.glob("*.mjb"))) == 3


def _robotarium_trial(ic):
    from mjformation.robotarium import Robotarium

    r = Robotarium(number_of_robots=2, show_figure=False, backend="physics", arena="walls", initial_conditions=ic)
    poses = []
    for _ in range(10):
        poses.append(r.get_poses().copy())
        r.set_velocities(np.arange(2), np.array([[0.2, 0.1], [0.0, 0.5]]))
        r.step()
    return np.array(poses), r.session.loop.sim.from_cache


def test_robotarium_trials_load_the_arena_and_run_as_from_a_fresh_compile(cache, monkeypatch):
    first, hit = _robotarium_trial(np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 0.0]]))
    moved = np.array([[-0.3, 0.6], [0.2, -0.1], [1.0, -2.0]])
    second, hit2 = _robotarium_trial(moved)
    assert (hit, hit2) == (False, True)
    monkeypatch.setenv(worldcache.ENV, "off")
    fresh, _ = _robotarium_trial(moved)
    assert np.array_equal(second, fresh) and not np.array_equal(first, second)


def test_the_memory_check_counts_what_mujocos_mjdata_reserves_and_touches(monkeypatch):
    """Above ARENA_FLEET robots the arena is explicit, so a world MuJoCo could not allocate is
    refused before it is compiled; a compiled world's estimate uses its own arena."""
    from mjformation import simulate as sim

    n = world.ARENA_FLEET + 1
    data = small_consensus()
    data["robots"] = [{"name": f"R{i}", "pose": [2.0 * (i % 40), 2.0 * (i // 40), 0]} for i in range(n)]
    data["leader"]["robot"] = "R0"
    data["graph"] = {"edges": [["R0", f"R{i}"] for i in range(1, n)]}
    big = scenario_mod.from_dict(data)
    touched, reserved = world.mjdata_memory(big)
    nbody = 1 + 3 * n
    buffer = world.DATA_FIXED + world.DATA_PER_ROBOT * n
    assert reserved == buffer + world.ARENA_PER_BODY_PAIR * nbody**2 + world.ARENA_PER_ROBOT * n
    assert touched == buffer + world.ARENA_USE_PER_BODY_PAIR * nbody**2 + world.ARENA_USE_PER_ROBOT * n
    have = reserved - 1  # room for the touched part and the arrays, not for the reservation
    monkeypatch.setattr(sim.os, "sysconf", lambda name: {"SC_PHYS_PAGES": 1, "SC_PAGE_SIZE": have}[name])
    monkeypatch.setattr(sim, "make_backend", lambda *a: pytest.fail("built the world of a refused run"))
    with pytest.raises(ScenarioError, match=r"^robots: MuJoCo's MjData of 1,001 robots reserves 0\.\d GiB at once"):
        sim.Loop(big, "physics")
    small = _mixed()
    model = world.build_world(small).compile()
    touched, reserved = world.mjdata_memory(small, model)
    buffer = world.DATA_FIXED + world.DATA_PER_ROBOT * 9
    assert reserved == buffer + model.narena and touched < reserved
    assert mujoco.MjData(model).nbuffer <= buffer


def test_chassis_frames_and_inertials_are_the_compilers_numbers():
    """The start poses and payloads written into a loaded world are the numbers MuJoCo's compiler
    stores for them (frames composed, quaternions normalized), for turns all round and far off."""
    rng = np.random.default_rng(3)
    data = _mixed_data(n=30)
    for rb in data["robots"]:
        rb["pose"] = [float(rng.uniform(-500, 500)), float(rng.uniform(-500, 500)), float(rng.uniform(-3.2, 3.2))]
    data["robots"][0]["pose"] = [0.0, 0.0, 0.0]
    data["physics"]["overrides"] = {"R2": {"payload": 0.7}, "R4": {"payload": 3.3, "wheel_radius_error": -0.02}}
    sc = scenario_mod.from_dict(data)
    model = world.build_world(sc).compile()
    ix = world.WorldIndex(model, sc.names)
    pos, quat = world.chassis_frames(sc)
    assert np.array_equal(model.body_pos[ix.chassis], pos) and np.array_equal(model.body_quat[ix.chassis], quat)
    assert np.array_equal(model.qpos0[ix.free_q], np.column_stack([pos, quat]))
    for i, p in enumerate(world.robot_physics_of(sc)):
        ipos, mass, inertia = world.chassis_inertial(p)
        assert (list(model.body_ipos[ix.chassis[i]]), model.body_mass[ix.chassis[i]],
                list(model.body_inertia[ix.chassis[i]])) == (ipos, mass, inertia)


@pytest.mark.parametrize("name", ["paper_example2_lphi", "studies/heavy_payload"])
def test_a_run_with_moved_starts_and_payloads_is_the_same_from_the_cache(cache, monkeypatch, scenario_dict, name):
    """The cache holds the world of the file's poses; a run of other poses and payloads loads it,
    writes them in, and every result array equals the run of a fresh compile."""
    data = scenario_dict(name)
    data["duration"] = 0.5
    api.run(scenario_mod.from_dict(data), backend="physics", write=False)  # fills the cache
    moved = _moved(data, 7)
    for rb in moved["robots"]:  # apart enough for the physics checks
        rb["pose"][:2] = [3.0 * float(c) for c in rb["pose"][:2]]
    sc = scenario_mod.from_dict(moved)
    before = worldcache.compiles
    cached = api.run(sc, backend="physics", write=False).result.arrays
    assert worldcache.compiles == before
    monkeypatch.setenv(worldcache.ENV, "off")
    fresh = api.run(sc, backend="physics", write=False).result.arrays
    assert set(fresh) == set(cached)
    assert all(np.array_equal(fresh[k], cached[k]) for k in fresh if k != "names")
