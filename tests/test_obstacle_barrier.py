"""The obstacle barrier inside an obstacle, and the obstacle metrics against every pair."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from helpers import small_consensus
from mjformation import api
from mjformation.metrics import obstacle_metrics
from mjformation.obstacles import Obstacle, ObstacleSet, clearance_series, footprint_clearance
from mjformation.safety import obstacle_barrier, safe_command
from test_safety import _p3dx_barrier


def test_obstacle_barrier_increases_with_the_signed_distance_everywhere():
    """h(s) and its slope: increasing on both sides of the surface, continuous there with its slope."""
    rho = 0.35
    s = np.linspace(-5.0, 5.0, 2001)
    h = np.array([obstacle_barrier(x, rho)[0] for x in s])
    slope = np.array([obstacle_barrier(x, rho)[1] for x in s])
    assert (np.diff(h) > 0).all() and (slope >= 2 * rho).all()
    assert obstacle_barrier(-1e-12, rho)[0] == pytest.approx(obstacle_barrier(0.0, rho)[0])
    assert obstacle_barrier(0.0, rho)[1] == pytest.approx(obstacle_barrier(-1e-12, rho)[1])
    assert obstacle_barrier(rho, rho)[0] == pytest.approx(0.0)  # zero where the disc meets its mirror image


def _one_robot(pose, obstacles, seconds=2.0, speed=0.5):
    data = small_consensus()
    data.update(duration=seconds, control_dt=0.01, robots=[{"name": "L0", "pose": list(pose)}],
                leader={"robot": "L0", "inputs": [[0, speed, 0.0]]}, graph={"edges": []})
    data["obstacles"] = obstacles
    data["safety"] = {}
    return api.run(api.load(data), "kinematic", write=False)


def test_partly_embedded_robot_is_pushed_out_not_in():
    """Projected point 0.55 m inside a cylinder of radius 2, commanded outwards at 0.5 m/s: the
    filter never slows it below its command, and it ends outside, not deeper in."""
    post = [{"shape": "cylinder", "center": [0.0, 0.0], "radius": 2.0}]
    run = _one_robot([2.0 - 0.55 - 0.05, 0.0, 0.0], post)
    a = run.result.arrays
    assert (a["safe_cmd"][:, 0, 0] >= 0.5 - 1e-9).all()
    assert a["pose"][-1, 0, 0] > a["pose"][0, 0, 0] + 0.5
    barrier = _p3dx_barrier(1)  # commanded inwards, the filter turns it round
    out = safe_command(np.array([[1.4, 0.0, 0.0]]), np.array([[-0.5, 0.0]]), barrier, ObstacleSet.of(
        [Obstacle(shape="cylinder", center=(0.0, 0.0), radius=2.0)]))
    assert out.cmd[0, 0] > 0 and out.active[0]


def test_robots_inside_a_box_are_driven_out():
    """Three robots well inside a 6 × 6 m box: the filter acts on each, pushing it towards the
    nearest side (their commands along the heading grow), and none is infeasible."""
    box = ObstacleSet.of([Obstacle(shape="box", center=(0.0, 0.0), size=(6.0, 6.0))])
    pose = np.array([[0.5, 0.0, 0.0], [-2.0, 1.0, math.pi], [0.0, -2.2, -math.pi / 2]])
    out = safe_command(pose, np.zeros((3, 2)), _p3dx_barrier(3), box)
    assert out.active.all() and not out.infeasible
    assert (out.cmd[:, 0] > 0).all()


def _brute(pose, size, obs):
    """Every robot × obstacle gap at every tick (T, N, M)."""
    T, n = pose.shape[:2]
    m = len(obs)
    ii, oo = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    d = footprint_clearance(pose[:, ii.ravel()].reshape(-1, 3), np.tile(size[ii.ravel()], (T, 1)), obs,
                            np.tile(oo.ravel(), T))
    return d.reshape(T, n, m)


def test_pruned_clearance_series_equals_every_pair():
    """Random fleets among posts and boxes of every size (one far larger than the rest): the
    smallest gap, its pair and every touching pair equal those of every robot × obstacle pair."""
    rng = np.random.default_rng(5)
    obs = ObstacleSet.of([Obstacle(shape="cylinder", center=tuple(rng.uniform(-10, 10, 2)), radius=float(rng.uniform(0.05, 0.5)))
                          for _ in range(60)]
                         + [Obstacle(shape="box", center=tuple(rng.uniform(-10, 10, 2)), size=tuple(rng.uniform(0.1, 2, 2)),
                                     yaw=float(rng.uniform(-3, 3))) for _ in range(30)]
                         + [Obstacle(shape="box", center=(30.0, 0.0), size=(40.0, 1.0))])
    T, n = 12, 15
    pose = np.concatenate([rng.uniform(-12, 12, (T, n, 2)), rng.uniform(-3, 3, (T, n, 1))], axis=2)
    size = np.tile([0.455, 0.381], (n, 1))
    gap, robot, obstacle, touching, pairs = clearance_series(pose, size, obs)
    d = _brute(pose, size, obs)
    flat = d.reshape(T, -1)
    np.testing.assert_array_equal(gap, flat.min(axis=1))
    np.testing.assert_array_equal(d[np.arange(T), robot, obstacle], gap)
    expect = np.argwhere(d <= 0.0)
    assert len(expect) > 5
    assert sorted(map(tuple, pairs.tolist())) == sorted(map(tuple, expect.tolist()))
    first = np.where((d <= 0).any(axis=2), np.argmax(d <= 0, axis=2), -1)
    np.testing.assert_array_equal(touching, first)


def _result(pose, obstacles, arrays):
    robots = [SimpleNamespace(preset=SimpleNamespace(length=0.455, width=0.381)) for _ in range(pose.shape[1])]
    sc = SimpleNamespace(obstacles=obstacles, robots=robots, names=[f"R{i}" for i in range(pose.shape[1])])
    return SimpleNamespace(scenario=sc, arrays={"t": np.arange(len(pose)) * 0.01, "pose": pose, **arrays})


TWO_BOXES = (Obstacle(shape="box", center=(0.0, 0.0), size=(1.0, 1.0), name="a"),
             Obstacle(shape="box", center=(0.2275 + 0.5, 0.88), size=(1.0, 1.0), name="b"))


def test_contact_pairs_list_every_obstacle_a_robot_touches():
    """A robot pressed against two boxes for 80 ticks lists both, on the kinematic backend (from the
    footprints) and on physics (whose record keeps the lowest-index box and the pair count)."""
    pose = np.zeros((80, 1, 3))
    pose[:, 0] = [0.5 + 0.2275, 0.2, 0.0]  # its rear edge 0 m into box a, its left side 0.01 m into box b
    kinematic = obstacle_metrics(_result(pose, TWO_BOXES, {}))
    assert kinematic["obstacle_contacts"]["pairs"] == [["R0", "a"], ["R0", "b"]]
    physics = obstacle_metrics(_result(pose, TWO_BOXES, {"obstacle_contact_with": np.zeros((80, 1), dtype=np.int32),
                                                         "obstacle_contacts": np.full(80, 2, dtype=np.int32)}))
    assert physics["obstacle_contacts"]["pairs"] == [["R0", "a"], ["R0", "b"]]
    assert physics["obstacle_contacts"]["ticks"] == 80


def test_min_clearance_names_the_nearest_obstacle():
    """The smallest gap and its obstacle, with a far larger obstacle in the set."""
    obs = (Obstacle(shape="cylinder", center=(3.0, 0.0), radius=0.5, name="near"),
           Obstacle(shape="box", center=(0.0, 5000.0), size=(9000.0, 10.0), name="huge"))
    pose = np.zeros((3, 1, 3))
    m = obstacle_metrics(_result(pose, obs, {}))["min_clearance"]
    assert m["obstacle"] == "near" and m["distance"] == pytest.approx(3.0 - 0.5 - 0.2275)


def test_export_mjcf_at_the_ends_of_the_obstacle_ranges_loads_in_mujoco(tmp_path):
    """The smallest and largest box and cylinder the schema accepts make a world MuJoCo loads; one
    below the range is refused with one line, exit 2."""
    import mujoco

    from helpers import run_cli, write_yaml
    from mjformation.obstacles import MAX_SIZE, MIN_SIZE

    data = small_consensus()
    data["obstacles"] = [{"shape": "box", "center": [10, 0], "size": [MIN_SIZE, MIN_SIZE]},
                         {"shape": "cylinder", "center": [-10, 0], "radius": MIN_SIZE / 2},
                         {"shape": "box", "center": [0, 2 * MAX_SIZE], "size": [MAX_SIZE, MAX_SIZE], "yaw": 0.3},
                         {"shape": "cylinder", "center": [0, -2 * MAX_SIZE], "radius": MAX_SIZE / 2}]
    code, _, err = run_cli(["export-mjcf", str(write_yaml(tmp_path / "s.yaml", data)), "--out", str(tmp_path / "w.xml")],
                           tmp_path)
    assert code == 0, err
    assert mujoco.MjModel.from_xml_path(str(tmp_path / "w.xml")).ngeom > 4
    data["obstacles"][0]["size"] = [MIN_SIZE / 2, MIN_SIZE]
    code, _, err = run_cli(["export-mjcf", str(write_yaml(tmp_path / "t.yaml", data)), "--out", str(tmp_path / "v.xml")],
                           tmp_path)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "obstacles.0.size.0" in err
