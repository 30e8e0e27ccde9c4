"""The paper's experiments as shipped scenarios (SPEC §9), on the kinematic backend."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjformation import api
from mjformation.geometry import wrap
from mjformation.schema import ScenarioError
from mjformation.simulate import simulate

from helpers import SCENARIOS, one_error_line, run_cli, write_yaml

EX1 = SCENARIOS / "paper_example1_consensus.yaml"
EX2C = SCENARIOS / "paper_example2_consensus.yaml"
EX2L = SCENARIOS / "paper_example2_lphi.yaml"
EX2A = SCENARIOS / "paper_example2_lphi_apart.yaml"


def test_example1_layout_is_the_papers():
    sc = api.load(EX1)
    assert sc.names == ["L0", "F1", "F2", "F3", "F4"] and sc.duration == 20.0
    poses = [r.pose for r in sc.robots]
    want = [(0, 2, math.pi / 3), (2, 2, 0), (0, 0, math.pi), (1, 0, math.pi / 2), (0, -1, math.pi / 2)]
    np.testing.assert_allclose(poses, want, rtol=0, atol=1e-15)
    assert sorted(zip(sc.links.src.tolist(), sc.links.dst.tolist())) == [(0, 1), (0, 2), (2, 3), (2, 4)]
    assert sc.leader.reference.speed == 1.0 and sc.leader.reference.heading == pytest.approx(math.pi / 4)


@pytest.mark.parametrize("sets", [["limits=none"], []], ids=["unlimited", "p3dx-limits"])
def test_example1_consensus(sets):
    """Paper Figs. 7–8: at t = 20 s every heading is π/4 and every speed 1 m/s (within 1e-3)."""
    sc = api.load(EX1, sets)
    res = simulate(sc, "kinematic")
    a = res.arrays
    assert res.status == "complete" and a["t"][-1] == pytest.approx(20.0)
    assert np.max(np.abs(wrap(a["pose"][-1, :, 2] - math.pi / 4))) < 1e-3
    assert np.max(np.abs(a["vel"][-1, :, 0] - 1.0)) < 1e-3
    assert np.max(np.abs(a["applied"][-1, :, 0] - 1.0)) < 1e-3
    assert bool(a["saturated"].any()) == (sets == [])  # the limits engaged only where they exist
    # the start was far from consensus (F2 faces π)
    assert np.max(np.abs(wrap(a["pose"][0, :, 2] - math.pi / 4))) > 2.0


def pair_state(pose, f, lead=0):
    dx = pose[:, lead, 0] - pose[:, f, 0]
    dy = pose[:, lead, 1] - pose[:, f, 1]
    return np.hypot(dx, dy), wrap(pose[:, f, 2] - np.arctan2(dy, dx))


@pytest.mark.parametrize("path, sets, alphas", [
    (EX2L, [], (0.15, 0.15)),
    (EX2L, ["limits=none"], (0.15, 0.15)),
    (EX2A, [], (0.5, -0.5)),
], ids=["paper-layout", "paper-layout-unlimited", "apart"])
def test_example2_lphi_from_the_singular_start(path, sets, alphas):
    sc = api.load(path, sets)
    res = simulate(sc, "kinematic")
    a = res.arrays
    assert res.status == "complete" and a["t"][-1] == pytest.approx(30.0)
    for name, arr in a.items():
        if arr.dtype.kind == "f":
            assert np.isfinite(arr).all(), name
    for f, D_d, a_d in ((1, 1.0, alphas[0]), (2, 1.5, alphas[1])):
        D, alpha = pair_state(a["pose"], f)
        assert abs(math.cos(alpha[0])) < 1e-12  # α = π/2 exactly at t_0: singular
        assert abs(D[-1] - D_d) < 1e-3
        assert abs(alpha[-1] - a_d) < 1e-3
        # the guard carried the first command: v_f = v_l cos β / c − k_v e_D c with v_l = 0 (the
        # leader's measured speed at t_0) and c = cos_eps = 0.01
        assert a["cmd"][0, f, 0] == pytest.approx(-(D_d - D[0]) * 0.01, abs=1e-12)


def test_example2_consensus():
    res = simulate(api.load(EX2C), "kinematic")
    a = res.arrays
    th, v = a["pose"][-1, :, 2], a["vel"][-1, :, 0]
    assert a["t"][-1] == pytest.approx(30.0)
    assert np.max(np.abs(wrap(th[1:] - th[0]))) < 0.02
    assert np.max(np.abs(v[1:] - v[0])) < 0.02
    # the stand-in schedule drove the leader (SPEC §9)
    np.testing.assert_array_equal(a["cmd"][[0, 499, 500, 1500, 2500], 0], [[0.5, 0.0], [0.5, 0.0], [0.5, 0.2],
                                                                        [0.5, -0.2], [0.5, 0.0]])


PAPER_MATRIX = [[0, 1, 0], [0, 0, 1], [0, 0, 0]]  # the paper's Example 2 matrix, sender-per-row


def test_example2_paper_matrix_is_refused_and_its_transpose_is_the_chain(scenario_dict):
    data = scenario_dict("paper_example2_consensus")
    data["graph"] = {"adjacency": PAPER_MATRIX}
    with pytest.raises(ScenarioError) as exc:
        api.load(data)
    assert exc.value.path == "graph.adjacency" and "sender-per-row" in exc.value.message
    # the transpose, row = receiver, is exactly the shipped edge list: identical runs
    data["graph"] = {"adjacency": np.array(PAPER_MATRIX).T.tolist()}
    a = simulate(api.load(data), "kinematic").arrays
    b = simulate(api.load(EX2C), "kinematic").arrays
    for key in ("pose", "cmd", "applied", "vel"):
        np.testing.assert_array_equal(a[key], b[key])


def test_example2_paper_matrix_through_the_cli(tmp_path, scenario_dict):
    data = scenario_dict("paper_example2_consensus")
    data["graph"] = {"adjacency": PAPER_MATRIX}
    path = write_yaml(tmp_path / "paper_matrix.yaml", data)
    rc, out, err = run_cli(["run", path, "--out", tmp_path / "out"], cwd=tmp_path)
    one_error_line(rc, err, "paper_matrix.yaml", "graph.adjacency", "sender-per-row")
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()
