"""Figures of large fleets stay readable: the X–Y plot of more robots than LARGE_FLEET draws thin
grey paths and speed-coloured end arrows (no line or legend entry per robot); the sweep's figures
draw each group's points and line in one colour and label the axes with units."""

from __future__ import annotations

import numpy as np
import pytest

from mjformation import api, plots
from mjformation.render.overlays import LARGE_FLEET
from mjformation.results import load
from mjformation.sweep.plots import metric_unit, param_unit, sweep_figure


@pytest.fixture(scope="module")
def swarm(tmp_path_factory):
    n = LARGE_FLEET + 30
    rng = np.random.default_rng(3)
    robots = [{"name": f"r{i}", "pose": [1.2 * (i % 9), 1.2 * (i // 9), float(rng.uniform(-np.pi, np.pi))]}
              for i in range(n)]
    sc = api.load({"schema": 1, "name": "swarm", "duration": 2.0, "control_dt": 0.05, "robots": robots,
                   "leader": {"robot": "r0", "inputs": [[0, 0.4, 0.0]]},
                   "graph": {"edges": [[f"r{(i - 1) // 2}", f"r{i}"] for i in range(1, n)]},
                   "controller": {"type": "consensus"}})
    return load(api.run(sc, out=tmp_path_factory.mktemp("swarm") / "run").path)


def test_large_fleet_trajectories_are_paths_and_speed_coloured_arrows(swarm):
    fig = plots.plot_trajectories(swarm)
    ax = fig.axes[0]
    assert ax.get_lines() == []  # no line (and no legend entry) per robot
    (paths,) = [c for c in ax.collections if type(c).__name__ == "LineCollection"]
    pose = swarm.arrays["pose"]
    assert len(paths.get_segments()) == len(swarm.names)
    np.testing.assert_allclose(paths.get_segments()[5], pose[:, 5, :2])
    (q,) = [c for c in ax.collections if type(c).__name__ == "Quiver"]
    np.testing.assert_allclose(np.arctan2(q.V, q.U), np.arctan2(np.sin(pose[-1, :, 2]), np.cos(pose[-1, :, 2])),
                               atol=1e-9)
    np.testing.assert_allclose(q.get_array(), np.abs(swarm.arrays["vel"][-1, :, 0]))
    assert any(a.get_ylabel() == "speed at the end (m/s)" for a in fig.axes)  # the colour bar
    legend = ax.get_legend()
    assert legend is not None and len(legend.get_texts()) == 1


def test_sweep_points_share_their_lines_colour_and_axes_carry_units():
    rows = [{"status": "complete", "params": {"physics.friction": mu, "controller.k_heading": k},
             "metrics": {"wheel_energy": mu * k + s}}
            for mu in (0.1, 0.5, 1.0) for k in (1.0, 2.0) for s in (0.0, 0.1)]
    fig = sweep_figure(rows, "wheel_energy", ["physics.friction", "controller.k_heading"])
    ax = fig.axes[0]
    lines = ax.get_lines()
    means = [ln for ln in lines if ln.get_linestyle() == "-"]
    points = [ln for ln in lines if ln.get_marker() == "o"]
    assert len(means) == len(points) == 2
    for m, p in zip(means, points):
        assert m.get_color() == p.get_color()
    assert len({m.get_color() for m in means}) == 2
    assert ax.get_ylabel() == "wheel_energy (J)"
    assert ax.get_xlabel() == "physics.friction"  # a friction coefficient has no unit
    assert param_unit("robots.2.speed") == "m/s" and param_unit("controller.pairs.0.distance") == "m"
    assert metric_unit("followers.F1.angle_error") == "rad" and metric_unit("robot_contacts.ticks") == "ticks"
    assert metric_unit("min_separation.t") == "s" and metric_unit("convergence_time_speed") == "s"
