"""The safety filter in runs: the barrier holds, the order of operations, the records and metrics,
and the paper's Example 2 layout on physics with and without it."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import load_scenario_dict, small_consensus
from mjformation import api
from mjformation.robot import apply_limits
from mjformation.safety import barrier_of, projected_points
from mjformation.simulate import simulate

SAFETY_KEYS = {"safe_cmd", "safety_active", "safety_correction", "safety_infeasible", "safety_failed"}
BARRIER_TOL = 1e-3  # m: the certificate is continuous-time; a held command (10 ms) may overshoot by O(dt²)


def _crossing(seed: int, safety=None, limits="none"):
    """Five robots on a circle of radius 2 m, driving at 1 m/s towards its centre; consensus turns
    them slowly (k_heading 0.3), so without a filter they meet in the middle."""
    rng = np.random.default_rng(seed)
    n = 5
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(-0.2, 0.2, n)
    robots = [{"name": f"R{i}", "pose": [float(2 * np.cos(a)), float(2 * np.sin(a)), float(a + np.pi + rng.uniform(-0.15, 0.15))],
               "speed": 1.0} for i, a in enumerate(ang)]
    data = {"schema": 1, "name": "crossing", "duration": 4.0, "control_dt": 0.01, "robots": robots,
            "leader": {"robot": "R0", "reference": {"speed": 1.0, "heading": float(ang[0] + np.pi)}},
            "graph": {"edges": [["R0", f"R{i}"] for i in range(1, n)]},
            "controller": {"type": "consensus", "k_heading": 0.3, "k_speed": 1.0}}
    if limits is not None:
        data["limits"] = limits
    if safety is not None:
        data["safety"] = safety
    return api.load(data)


def _margin(pose: np.ndarray, barrier) -> float:
    """Smallest |p̃_i − p̃_j| − (ρ_i + ρ_j) over the run and every pair."""
    q = np.stack([projected_points(p, barrier.projection) for p in pose])
    d = np.hypot(*(q[:, :, None] - q[:, None]).transpose(3, 0, 1, 2)) - (barrier.radius[:, None] + barrier.radius[None])
    d[:, np.arange(len(barrier.radius)), np.arange(len(barrier.radius))] = np.inf
    return float(d.min())


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("limits, gain", [("none", 2.0), (None, 1.0)])
def test_barrier_holds_where_the_unfiltered_fleet_collides(seed, limits, gain):
    """Random crossings on the kinematic backend: without the filter some pair of projected points
    comes within the safety distance (their discs, and footprints, overlap); with it, none does
    (to BARRIER_TOL). On the ideal unicycle at the default-like gain 2 /s; with the p3dx's wheel
    limits at the default gain 1 /s (at 2 /s the acceleration limit cannot brake as fast as the
    certificate asks: see the README)."""
    safe = _crossing(seed, {"gain": gain}, limits)
    barrier = barrier_of(safe)
    without = simulate(_crossing(seed, None, limits), "kinematic")
    with_ = simulate(safe, "kinematic")
    assert with_.status == "complete"
    assert _margin(without.arrays["pose"], barrier) < -0.3
    assert _margin(with_.arrays["pose"], barrier) >= -BARRIER_TOL
    assert with_.arrays["safety_active"].any() and not with_.arrays["safety_infeasible"].any()


def test_records_order_of_operations_and_metrics():
    """cmd is the controller's raw command, safe_cmd the filter's, applied = limits(safe_cmd);
    active and correction agree with them; metrics.safety summarises the arrays."""
    sc = _crossing(0, {}, None)
    run = simulate(sc, "kinematic")
    a = run.arrays
    assert SAFETY_KEYS <= set(a)
    l = barrier_of(sc).projection
    delta = a["safe_cmd"] - a["cmd"]
    corr = np.sqrt(delta[..., 0] ** 2 + l * l * delta[..., 1] ** 2)
    np.testing.assert_allclose(a["safety_correction"], corr, atol=1e-12)
    assert np.array_equal(a["safety_active"], corr > 0)
    assert np.array_equal(a["safe_cmd"][~a["safety_active"]], a["cmd"][~a["safety_active"]])
    limits, omega = sc.fleet_limits, np.zeros((len(sc.robots), 2))
    omega[:] = 1.0 / limits.r[:, None]  # initial speed 1 m/s
    for k in range(len(a["t"])):
        applied, omega, _ = apply_limits(a["safe_cmd"][k], omega, limits, sc.control_dt)
        assert np.array_equal(applied, a["applied"][k])
    from mjformation.metrics import compute

    m = compute(run)["safety"]
    assert m["active_fraction"]["per_robot"]["R1"] == pytest.approx(a["safety_active"][:, 1].mean())
    assert m["largest_correction"]["value"] == pytest.approx(a["safety_correction"].max())
    assert m["infeasible_ticks"] == 0 and m["first_infeasible_t"] is None


def test_an_idle_filter_changes_nothing(tmp_path):
    """Robots far apart: the filter never acts, and every array equals the run without `safety:`
    (np.array_equal); obstacles far away change no array either."""
    data = small_consensus()
    plain = api.run(api.load(data), "kinematic", write=False).result.arrays
    data["safety"] = {}
    data["obstacles"] = [{"shape": "cylinder", "center": [40, 40], "radius": 1}]
    guarded = api.run(api.load(data), "kinematic", write=False).result.arrays
    assert set(guarded) - set(plain) == SAFETY_KEYS
    assert not guarded["safety_active"].any()
    for key, value in plain.items():
        assert np.array_equal(value, guarded[key]), key


def test_resolved_scenario_round_trips(tmp_path):
    data = small_consensus()
    data["safety"] = {"robots": ["F1"], "gain": 0.5}
    data["obstacles"] = [{"shape": "box", "center": [5, 0], "size": [1, 2], "yaw": 0.2, "name": "wall"}]
    sc = api.load(data)
    again = api.load(sc.to_dict())
    assert again == sc and again.to_dict()["safety"]["robots"] == ["F1"]
    assert "safety" not in api.load(small_consensus()).to_dict()
    assert "obstacles" not in api.load(small_consensus()).to_dict()


@pytest.mark.slow
def test_paper_example2_layout_on_physics_touches_without_safety_and_not_with_it():
    """The paper's l–φ layout to t = 16.5 s (F1 and F2 touch from 15.28 s on physics): contacts
    without the filter, none with `scenarios/paper_example2_lphi_safe.yaml`'s."""
    plain = load_scenario_dict("paper_example2_lphi")
    safe = load_scenario_dict("paper_example2_lphi_safe")
    assert {k: v for k, v in safe.items() if k not in ("name", "notes", "safety")} == \
        {k: v for k, v in plain.items() if k not in ("name", "notes")}
    for data in (plain, safe):
        data["duration"] = 16.5
    bare = simulate(api.load(plain), "physics")
    guarded = simulate(api.load(safe), "physics")
    assert bare.arrays["contacts"].any()
    assert guarded.status == "complete" and not guarded.arrays["contacts"].any()
    assert not guarded.arrays["safety_infeasible"].any()


def test_filter_on_no_robot_changes_nothing_but_is_recorded():
    """`safety: {robots: []}`: every robot is only an obstacle to the others, so no command changes."""
    run = simulate(_crossing(1, {"robots": []}), "kinematic")
    a = run.arrays
    assert np.array_equal(a["safe_cmd"], a["cmd"]) and not a["safety_active"].any()
    assert _margin(a["pose"], barrier_of(_crossing(1, {}))) < 0  # they collide as without the filter


def test_a_single_robot_passes_an_obstacle():
    """One robot driving at a post on its line (slightly off-centre): it steers round it."""
    data = small_consensus()
    data.update(duration=8.0, control_dt=0.01, robots=[{"name": "L0", "pose": [0, 0, 0]}],
                leader={"robot": "L0", "inputs": [[0, 0.6, 0.0]]}, graph={"edges": []})
    data["obstacles"] = [{"shape": "cylinder", "center": [2.5, 0.05], "radius": 0.3, "name": "post"}]
    bare = api.run(api.load(data), "kinematic", write=False)
    data["safety"] = {}
    safe = api.run(api.load(data), "kinematic", write=False)
    assert bare.metrics["obstacle_contacts"]["ticks"] > 0
    assert safe.metrics["obstacle_contacts"]["ticks"] == 0 and safe.metrics["min_clearance"]["distance"] > 0.01
    # it got past: its rear (0.2275 m behind the axle) beyond the post's far side at x = 2.8 m
    assert safe.result.arrays["pose"][-1, 0, 0] - 0.2275 > 2.8
