"""Obstacles: geometry against closed forms, scenario validation, the physics world and metrics."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from helpers import one_error_line, run_cli, small_consensus, write_yaml
from mjformation import api
from mjformation.schema import ScenarioError
from mjformation.geoms import robot_obstacle_contacts
from mjformation.obstacles import (Obstacle, ObstacleSet, clearance_series, footprint_clearance,
                                   signed_distance)

BOX = Obstacle(shape="box", center=(2.0, 1.0), size=(1.0, 0.5))
TILTED = Obstacle(shape="box", center=(2.0, 0.0), size=(1.0, 1.0), yaw=math.pi / 4)
POST = Obstacle(shape="cylinder", center=(-1.0, 0.0), radius=0.3)


def test_signed_distance_closed_forms():
    obs = ObstacleSet.of([BOX, BOX, BOX, POST, TILTED])
    pts = np.array([[3.0, 1.0],     # 0.5 right of the box's right side
                    [3.5, 2.25],    # off its top-right corner by (1, 1)
                    [2.1, 1.05],    # inside: 0.2 below its top side
                    [-1.0, 1.0],    # 1 above the post's centre
                    [2.0 - math.sqrt(0.5) - 0.1, 0.0]])  # 0.1 left of the tilted box's corner
    sd, n = signed_distance(pts, obs)
    np.testing.assert_allclose(sd, [0.5, math.sqrt(2.0), -0.2, 0.7, 0.1], atol=1e-12)
    np.testing.assert_allclose(n, [[1, 0], [math.sqrt(0.5)] * 2, [0, 1], [0, 1], [-1, 0]], atol=1e-12)


def test_footprint_clearance_closed_forms():
    """A 0.4 × 0.2 footprint at the origin against cylinders and boxes with known gaps."""
    obs = ObstacleSet.of([
        Obstacle(shape="cylinder", center=(1.0, 0.0), radius=0.1),
        Obstacle(shape="cylinder", center=(1.0, 1.0), radius=0.1),
        Obstacle(shape="box", center=(2.0, 0.0), size=(1.0, 1.0)),
        TILTED,
        Obstacle(shape="box", center=(1.0, 1.0), size=(0.4, 0.4)),
        Obstacle(shape="box", center=(0.3, 0.0), size=(0.4, 0.4), yaw=0.3),  # overlapping
        Obstacle(shape="cylinder", center=(0.1, 0.05), radius=0.01),  # inside the footprint
    ])
    k = len(obs)
    pose = np.zeros((k, 3))
    size = np.tile([0.4, 0.2], (k, 1))
    gap = footprint_clearance(pose, size, obs, np.arange(k))
    expect = [1.0 - 0.2 - 0.1, math.hypot(0.8, 0.9) - 0.1, 2.0 - 0.5 - 0.2, 2.0 - math.sqrt(0.5) - 0.2,
              math.hypot(0.6, 0.7), 0.0, 0.0]
    np.testing.assert_allclose(gap, expect, atol=1e-12)
    # turned by 90°: the footprint's long side now runs along y
    pose[:, 2] = math.pi / 2
    assert footprint_clearance(pose[:1], size[:1], obs, [0])[0] == pytest.approx(1.0 - 0.1 - 0.1)


def test_footprint_clearance_against_sampled_boundaries():
    """Random rectangles and boxes: the gap equals the smallest distance between densely sampled
    boundary points (to the sampling's resolution), and 0 exactly when they intersect."""
    rng = np.random.default_rng(5)

    def boundary(cx, cy, th, L, W, m=200):
        s = np.linspace(0, 1, m, endpoint=False)
        edges = [np.column_stack([L * (s - 0.5), np.full(m, W / 2)]), np.column_stack([L * (s - 0.5), np.full(m, -W / 2)]),
                 np.column_stack([np.full(m, L / 2), W * (s - 0.5)]), np.column_stack([np.full(m, -L / 2), W * (s - 0.5)])]
        p = np.concatenate(edges)
        c, sn = math.cos(th), math.sin(th)
        return np.column_stack([cx + c * p[:, 0] - sn * p[:, 1], cy + sn * p[:, 0] + c * p[:, 1]])

    for _ in range(30):
        L, W = rng.uniform(0.2, 0.6, 2)
        ob = Obstacle(shape="box", center=tuple(rng.uniform(-1, 1, 2)), size=tuple(rng.uniform(0.1, 0.8, 2)),
                      yaw=float(rng.uniform(-3, 3)))
        pose = np.array([[*rng.uniform(-1, 1, 2), rng.uniform(-3, 3)]])
        gap = footprint_clearance(pose, [[L, W]], ObstacleSet.of([ob]), [0])[0]
        a = boundary(*pose[0], L, W)
        b = boundary(*ob.center, ob.yaw, *ob.size)
        sampled = np.min(np.hypot(*(a[:, None] - b[None]).transpose(2, 0, 1)))
        if gap > 0:
            assert gap == pytest.approx(sampled, abs=4e-3)
        else:
            inside = _inside(a, [*ob.center, ob.yaw], ob.size) or _inside(b, pose[0], (L, W))
            assert sampled < 4e-3 or inside


def _inside(points, pose, size) -> bool:
    """All points inside the rectangle (centre and heading `pose`, `size` length × width)."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = points[:, 0] - pose[0], points[:, 1] - pose[1]
    return bool(((np.abs(c * dx + s * dy) <= size[0] / 2) & (np.abs(-s * dx + c * dy) <= size[1] / 2)).all())


def test_clearance_series_and_contact_record():
    obs = ObstacleSet.of([POST, BOX])
    pose = np.zeros((3, 2, 3))
    pose[:, 1, 0] = 5.0
    pose[1, 0, 0] = -0.6  # robot 0 onto the post (footprint 0.4 long)
    gap, robot, obstacle, touching, pairs = clearance_series(pose, np.tile([0.4, 0.2], (2, 1)), obs)
    assert gap[1] == 0.0 and robot[1] == 0 and obstacle[1] == 0
    assert gap[0] == pytest.approx(1.0 - 0.3 - 0.2)
    assert touching.tolist() == [[-1, -1], [0, -1], [-1, -1]]
    assert pairs.tolist() == [[1, 0, 0]]
    # MuJoCo's contact pairs (geom ids): robot geoms 0–1, obstacle geoms 2–3
    geom_robot, geom_obstacle = np.array([0, 1, -1, -1]), np.array([-1, -1, 0, 1])
    row = np.full(2, -1)
    assert robot_obstacle_contacts(np.array([[3, 1], [0, 1], [1, 2]]), geom_robot, geom_obstacle, row) == 2
    assert row.tolist() == [-1, 0]


BAD = [  # (obstacles, safety, what the one error line says)
    ([{"shape": "cylinder", "center": [3, 3], "radius": -0.2}], None, "obstacles.0.radius: must be in [0.0005, 5000] m"),
    ([{"shape": "box", "center": [3, 3], "size": [0, 1]}], None, "obstacles.0.size.0: must be in [0.001, 10000] m"),
    ([{"shape": "box", "center": [3, 3], "size": [1e-16, 1]}], None, "obstacles.0.size.0: must be in [0.001, 10000] m"),
    ([{"shape": "box", "center": [1.4e154, 3], "size": [1, 1]}], None, "obstacles.0.center.0: must be in [-1e+06, 1e+06] m"),
    ([{"shape": "box", "center": [3, 3], "size": [1, 1], "yaw": 1e300}], None, "obstacles.0.yaw: must be in [-1000, 1000]"),
    (None, {"robots": ["F1", "F9"]}, "safety.robots.1: unknown robot 'F9'"),
    ([{"shape": "box", "center": [3, 3], "radius": 1}], None, "obstacles.0.size: is required for a box"),
    ([{"shape": "cylinder", "center": [3, 3], "radius": 1, "yaw": 1}], None, "obstacles.0.yaw: is for boxes"),
    ([{"shape": "cone", "center": [3, 3]}], None, "obstacles.0.shape: must be one of box, cylinder"),
    ([{"shape": "cylinder", "center": [3, 3], "radius": 1, "name": "a"},
      {"shape": "cylinder", "center": [6, 3], "radius": 1, "name": "a"}], None, "duplicate obstacle name 'a'"),
    (None, {"gain": 0}, "safety.gain: must be in (1e-06, 1e+06]"),
    (None, {"gain": 1e-261, "class_k": "cubic"}, "safety.gain: must be in (1e-06, 1e+06]"),
    (None, {"safety_radius": -1}, "safety.safety_radius: must be in (0, 100] m"),
    (None, {"safety_radius": 9e307}, "safety.safety_radius: must be in (0, 100] m"),
    (None, {"projection_distance": 0}, "safety.projection_distance: must be in (0, 10] m"),
    (None, {"projection_distance": 1.4e154}, "safety.projection_distance: must be in (0, 10] m"),
    (None, {"range": 2e4}, "safety.range: must be in (0, 10000] m"),
    (None, {"class_k": "quadratic"}, "safety.class_k: must be one of linear, cubic"),
]


def _with(obstacles, safety):
    data = small_consensus()
    if obstacles is not None:
        data["obstacles"] = obstacles
    if safety is not None:
        data["safety"] = safety
    return data


@pytest.mark.parametrize("obstacles, safety, message", BAD)
def test_bad_input_names_key_and_problem(obstacles, safety, message):
    with pytest.raises(ScenarioError, match=re.escape(message)):
        api.load(_with(obstacles, safety))


@pytest.mark.parametrize("obstacles, safety, message", BAD[:3])  # the three: negative radius,
def test_bad_input_is_one_line_exit_2(tmp_path, obstacles, safety, message):  # zero size, unknown robot
    path = write_yaml(tmp_path / "bad.yaml", _with(obstacles, safety))
    rc, out, err = run_cli(["run", str(path), "--out", str(tmp_path / "out")], tmp_path)
    one_error_line(rc, err, message)
    assert not (tmp_path / "out").exists()


def test_obstacle_on_a_start_pose_is_refused_on_physics_only(tmp_path):
    data = small_consensus()
    data["obstacles"] = [{"shape": "box", "center": [0.3, 1.0], "size": [0.3, 0.3], "name": "crate"}]
    path = write_yaml(tmp_path / "s.yaml", data)
    rc, out, err = run_cli(["validate", str(path), "--backend", "physics"], tmp_path)
    one_error_line(rc, err, "obstacles.0: crate", "start footprint of F1")
    rc, out, err = run_cli(["validate", str(path)], tmp_path)
    assert rc == 0 and "note:" in err
    api.run(api.load(path), "kinematic", out=tmp_path / "kin")  # the kinematic backend takes it


def test_physics_world_has_the_obstacles_and_records_their_contacts(tmp_path):
    """A robot driven into a post: the world holds the static geom, the chassis touches it (robot–
    obstacle contacts recorded, no robot–robot ones), and the kinematic run reports the overlap."""
    import mujoco

    from mjformation.world import build_world

    data = small_consensus()
    data.update(duration=2.0, control_dt=0.01)
    data["robots"][0]["pose"] = [0, 0, 0]
    data["leader"] = {"robot": "L0", "inputs": [[0, 0.8, 0.0]]}
    data["obstacles"] = [{"shape": "cylinder", "center": [1.2, 0.0], "radius": 0.2, "name": "post"},
                         {"shape": "box", "center": [0, -3], "size": [1, 1], "yaw": 0.4, "name": "crate"}]
    sc = api.load(data)
    model = build_world(sc).compile()
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "obstacle_post")
    assert gid >= 0 and model.geom_bodyid[gid] == 0 and model.geom_size[gid, 0] == pytest.approx(0.2)
    phys = api.run(sc, "physics", out=tmp_path / "phys")
    a, m = phys.result.arrays, phys.metrics
    assert a["obstacle_contacts"].max() == 1 and not a["contacts"].any()
    hit = np.flatnonzero(a["obstacle_contacts"])
    assert (a["obstacle_contact_with"][hit, 0] == 0).all() and (a["obstacle_contact_with"][:, 1:] == -1).all()
    assert m["obstacle_contacts"]["pairs"] == [["L0", "post"]] and m["obstacle_contacts"]["ticks"] == len(hit)
    assert m["min_clearance"]["distance"] == 0.0 and m["min_clearance"]["obstacle"] == "post"
    kin = api.run(sc, "kinematic", out=tmp_path / "kin")
    first = kin.metrics["obstacle_contacts"]["first_t"]
    # the kinematic robot overlaps from the tick its front (0.2275 m ahead) reaches the post, x = 0.7725 m:
    # at 1 m/s² up to 0.8 m/s (0.32 m in 0.8 s), then 0.8 m/s
    assert first == pytest.approx(0.8 + (0.7725 - 0.32) / 0.8, abs=0.011)
    assert m["obstacle_contacts"]["first_t"] == pytest.approx(first, abs=0.05)


def test_trajectory_plot_draws_obstacles(tmp_path):
    from matplotlib.patches import Circle, Rectangle

    from mjformation.plots import plot_trajectories

    data = small_consensus()
    data["obstacles"] = [{"shape": "cylinder", "center": [3, 3], "radius": 0.3},
                         {"shape": "box", "center": [4, 0], "size": [1, 0.5], "yaw": 0.3}]
    run = api.run(api.load(data), "kinematic", out=tmp_path / "run")
    fig = plot_trajectories([api.load_run(run.path)])
    patches = fig.axes[0].patches
    assert [type(p) for p in patches] == [Circle, Rectangle]
    assert patches[0].get_radius() == pytest.approx(0.3) and patches[1].get_width() == pytest.approx(1.0)
