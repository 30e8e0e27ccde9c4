"""Controllers (SPEC §5): consensus and l–φ against an independent scalar implementation of the SPEC
formulas, the fleet leader, and the l–φ derivation checked numerically on kinematic trajectories."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from mjformation import api
from mjformation.backends.base import FleetState
from mjformation.backends.kinematic import arc_step
from mjformation.controllers import REGISTRY, make_controller
from mjformation.controllers.lphi import lphi_law
from mjformation.simulate import simulate

TWO_PI = 2 * math.pi


def wrap(a: float) -> float:
    return (a + math.pi) % TWO_PI - math.pi


def fleet_state(poses, vels):
    return FleetState(np.array(poses, dtype=float), np.array(vels, dtype=float))


def test_registry_has_the_builtin_laws():
    assert {"consensus", "lphi"} <= set(REGISTRY)
    assert REGISTRY["consensus"].uses_graph and not REGISTRY["lphi"].uses_graph


def test_a_name_is_registered_once_built_in_or_not():
    from mjformation import register_controller
    from mjformation.controllers import ControllerType, consensus, lphi, register

    assert REGISTRY["consensus"] is consensus.CONSENSUS and REGISTRY["lphi"] is lphi.LPHI  # through `register`
    for name in ("consensus", "lphi"):
        with pytest.raises(ValueError, match=f"a controller named '{name}' is already registered \\(built in\\)"):
            register_controller(name)(lambda state, k, ctx: None)
        with pytest.raises(ValueError, match=f"'{name}' is already registered"):
            register(ControllerType(name, object, object, uses_graph=True))
    assert REGISTRY["lphi"] is lphi.LPHI  # nothing replaced

    @register_controller("test_registered_once")
    def once(state, k, ctx):
        return np.zeros((len(state.pose), 2))

    try:
        with pytest.raises(ValueError, match=re.escape(f"'test_registered_once' is already registered (by {once.__module__})")):
            register_controller("test_registered_once")(once)
    finally:
        del REGISTRY["test_registered_once"]


def test_an_unregistered_name_gets_a_stand_in_with_the_generic_hooks():
    from mjformation.controllers import type_of

    kind = type_of("nobody_registered_this")
    assert not kind.registered and kind.name == "nobody_registered_this"
    assert kind.figures == {} and kind.overlay(None) is None and kind.tables(None, {}) == []
    assert kind.sweep_metrics({"heading_disagreement", "x"}) == ["heading_disagreement"]
    assert type_of("lphi") is REGISTRY["lphi"] and type_of("lphi").registered
    assert "nobody_registered_this" not in REGISTRY


def test_each_builtin_type_owns_its_links_and_metrics():
    """Consensus listens on the `graph:` and reports agreement; l–φ on its pairs, per follower."""
    from mjformation.metrics import AGREEMENT_KEYS

    cons, lp = api.load(CONS), api.load(LPHI)
    assert cons.controller_type is REGISTRY["consensus"] and lp.controller_type is REGISTRY["lphi"]
    assert (cons.links.src.tolist(), cons.links.dst.tolist()) == (cons.graph_links.src.tolist(), cons.graph_links.dst.tolist())
    assert len(cons.links.src) == len(CONS["graph"]["edges"])
    assert lp.graph is None and len(lp.graph_links.src) == 0
    pairs = LPHI["controller"]["pairs"]
    assert sorted((lp.names[s], lp.names[d]) for s, d in zip(lp.links.src, lp.links.dst)) == sorted(
        (p["leader"], p["follower"]) for p in pairs)
    assert list(cons.controller_type.metrics(cons, simulate(cons).arrays)) == list(AGREEMENT_KEYS)
    out = lp.controller_type.metrics(lp, simulate(lp).arrays)
    assert list(out) == ["followers"] and list(out["followers"]) == [p["follower"] for p in pairs]


# --- consensus, by hand -----------------------------------------------------------------------------


CONS = {
    "name": "hand", "duration": 1.0, "control_dt": 0.05,
    "robots": [
        {"name": "L0", "pose": [0, 0, 3.0], "speed": 0.3},
        {"name": "F1", "pose": [1, 0, -3.0], "speed": 0.7},
        {"name": "F2", "pose": [2, 0, 0.4], "speed": -0.2},
    ],
    "leader": {"robot": "L0", "reference": {"speed": 1.0, "heading": -2.9}},
    "graph": {"edges": [["L0", "F1", 2.0], ["L0", "F2", 0.5], ["F1", "F2", 1.5]]},
    "controller": {"type": "consensus", "k_heading": 0.7, "k_speed": 1.3},
}


def consensus_by_hand(theta, s, edges, kh, ks, ref, lead=0):
    """SPEC §5.1 steps 2–3 for a reference leader, scalar loops: returns (cmd, u, u_0)."""
    n = len(theta)
    w, u = [0.0] * n, [0.0] * n
    for j, i, a in edges:  # j -> i
        if i == lead:
            continue
        w[i] += kh * a * wrap(theta[j] - theta[i])
        u[i] += ks * a * (s[j] - s[i])
    w[lead] = kh * wrap(ref[1] - theta[lead])  # reference gains default to the consensus gains
    u0 = ks * (ref[0] - s[lead])
    cmd = [(s[i], w[i]) for i in range(n)]
    return cmd, u, u0




@pytest.mark.parametrize("weights", [
    (1.0, 1.0, 1.0),
    pytest.param((2.0, 0.5, 1.5), id="weighted"),
], ids=["unit", "weighted"])
def test_consensus_matches_hand_computation_over_ticks(weights):
    data = dict(CONS)
    data["graph"] = {"edges": [["L0", "F1", weights[0]], ["L0", "F2", weights[1]], ["F1", "F2", weights[2]]]}
    sc = api.load(data)
    ctl = make_controller(sc)
    edges = [(0, 1, weights[0]), (0, 2, weights[1]), (1, 2, weights[2])]
    dt, kh, ks, ref = 0.05, 0.7, 1.3, (1.0, -2.9)
    s = [0.3, 0.7, -0.2]
    rng = np.random.default_rng(7)
    theta = [3.0, -3.0, 0.4]  # θ_L − θ_F1 = 6 rad: wrap matters
    for k in range(4):
        poses = [[float(i), 0.0, theta[i]] for i in range(3)]
        got = np.array(ctl(fleet_state(poses, [[9.0, 9.0]] * 3), k))  # measured vel is not used
        want, u, u0 = consensus_by_hand(theta, s, edges, kh, ks, ref)
        assert got.shape == (3, 2)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        # step 4: s ← s + dt·u after the command (leader: ṡ_0 = k_speed (V_ref − s_0))
        s = [s[0] + dt * u0, s[1] + dt * u[1], s[2] + dt * u[2]]
        theta = [t + rng.uniform(-0.5, 0.5) for t in theta]  # unwrapped headings from anywhere
    assert abs(wrap(3.0 - -3.0) - (6.0 - TWO_PI)) < 1e-15  # the case really wrapped


def test_consensus_schedule_leader_step_one():
    """With a schedule, s_0 ← v_0(t_k) first, and followers read that value at the same tick."""
    data = dict(CONS)
    data["leader"] = {"robot": "L0", "inputs": [[0, 0.5, 0.1], [0.1, 0.9, -0.2]]}
    sc = api.load(data)
    ctl = make_controller(sc)
    dt, ks, kh = 0.05, 1.3, 0.7
    s = [0.3, 0.7, -0.2]
    theta = [0.1, 0.2, 0.3]
    poses = [[0, 0, theta[0]], [1, 0, theta[1]], [2, 0, theta[2]]]
    for k, (v0, w0) in enumerate([(0.5, 0.1), (0.5, 0.1), (0.9, -0.2), (0.9, -0.2)]):
        s[0] = v0
        got = ctl(fleet_state(poses, np.zeros((3, 2))), k)
        assert tuple(got[0]) == (v0, w0)
        u1 = ks * 2.0 * (s[0] - s[1])
        u2 = ks * (0.5 * (s[0] - s[2]) + 1.5 * (s[1] - s[2]))
        assert got[1, 0] == pytest.approx(s[1], abs=1e-12) and got[2, 0] == pytest.approx(s[2], abs=1e-12)
        assert got[2, 1] == pytest.approx(kh * (0.5 * (theta[0] - theta[2]) + 1.5 * (theta[1] - theta[2])), abs=1e-12)
        s[1] += dt * u1
        s[2] += dt * u2


def test_schedule_rows_apply_from_their_tick():
    """A row applies from tick round(t_start/dt): 0.3/0.1 = 2.9999999999999996 → tick 3."""
    data = dict(CONS, duration=0.6, control_dt=0.1)
    data["leader"] = {"robot": "L0", "inputs": [[0, 0.5, 0.0], [0.3, 0.8, 0.2]]}
    cmd = simulate(api.load(data, ["limits=none"]), "kinematic").arrays["cmd"][:, 0]
    np.testing.assert_array_equal(cmd[:3], [[0.5, 0.0]] * 3)
    np.testing.assert_array_equal(cmd[3:], [[0.8, 0.2]] * 4)


# --- l–φ, by hand ----------------------------------------------------------------------------------


def lphi_by_hand(pf, pl, v_l, D_d, a_d, k_v, k_w, eps, d_min):
    """SPEC §5.2 for one pair, in scalar math (an independent implementation)."""
    dx, dy = pl[0] - pf[0], pl[1] - pf[1]
    D = max(math.hypot(dx, dy), d_min)
    phi = math.atan2(dy, dx)
    alpha = wrap(pf[2] - phi)
    beta = wrap(pl[2] - phi)
    e_D = D_d - D
    e_a = wrap(a_d - alpha)
    ca = math.cos(alpha)
    c = math.copysign(max(abs(ca), eps), ca)
    v_f = v_l * math.cos(beta) / c - k_v * e_D * c
    w_f = k_w * e_a + (v_l * math.sin(beta) - v_f * math.sin(alpha)) / D
    return v_f, w_f, e_D, e_a, ca


LPHI = {
    "name": "hand-lphi", "duration": 1.0, "control_dt": 0.05,
    "robots": [{"name": "L0", "pose": [0, 0, 0]}, {"name": "F1", "pose": [-1, 0, 0]}, {"name": "F2", "pose": [-2, 0, 0]}],
    "leader": {"robot": "L0", "reference": {"speed": 0.6, "heading": 1.0}},
    "controller": {
        "type": "lphi", "k_v": 0.8, "k_w": 1.7, "cos_eps": 0.05, "d_min": 0.01,
        "pairs": [
            {"follower": "F1", "leader": "L0", "distance": 1.2, "angle": 0.3},
            {"follower": "F2", "leader": "F1", "distance": 0.9, "angle": -2.8},
        ],
    },
}

# (poses of L0, F1, F2; measured vel) — ordinary, guarded (|cos α| < cos_eps), cos α < 0, D < d_min
LPHI_CASES = {
    "ordinary": ([[0.0, 0.0, 0.2], [-1.0, 0.3, 0.1], [-1.5, 1.4, -0.4]], [[0.5, 0.1], [0.45, -0.2], [0.3, 0.0]]),
    "guard": ([[0.0, 0.0, 0.7], [0.0, -1.0, math.pi - 0.01], [1.0, -1.0, -math.pi / 2 + 0.02]], [[0.6, 0.0], [0.2, 0.0], [0.1, 0.0]]),
    "backwards": ([[0.0, 0.0, -0.3], [-1.0, -0.5, 2.9], [-0.7, 0.6, 4.0]], [[0.4, 0.0], [-0.3, 0.0], [0.2, 0.0]]),
    "coincident": ([[0.0, 0.0, 0.0], [0.001, 0.002, 0.5], [-1.0, 0.0, 7.0]], [[0.5, 0.0], [0.1, 0.0], [0.2, 0.0]]),
}


@pytest.mark.parametrize("case", sorted(LPHI_CASES))
def test_lphi_matches_hand_computation(case):
    poses, vels = LPHI_CASES[case]
    sc = api.load(LPHI)
    ctl = make_controller(sc)
    got = np.array(ctl(fleet_state(poses, vels), 0))
    pairs = [(1, 0, 1.2, 0.3), (2, 1, 0.9, -2.8)]
    cosines = []
    for f, l, D_d, a_d in pairs:
        v_f, w_f, _, _, ca = lphi_by_hand(poses[f], poses[l], vels[l][0], D_d, a_d, 0.8, 1.7, 0.05, 0.01)
        assert got[f, 0] == pytest.approx(v_f, rel=1e-12, abs=1e-12)
        assert got[f, 1] == pytest.approx(w_f, rel=1e-12, abs=1e-12)
        cosines.append(ca)
    # the leader follows its reference: v_0 = s_0 (initial speed 0), w_0 = 1 · wrap(θ_ref − θ_0)
    assert got[0, 0] == 0.0
    assert got[0, 1] == pytest.approx(wrap(1.0 - poses[0][2]), abs=1e-12)
    # the cases exercise what they claim
    if case == "guard":
        assert abs(cosines[0]) < 0.05
    if case == "backwards":
        assert min(cosines) < 0
    if case == "coincident":
        assert math.hypot(poses[1][0], poses[1][1]) < 0.01


def test_lphi_law_direct_is_vectorised_over_pairs():
    rng = np.random.default_rng(11)
    pose = rng.uniform(-2, 2, (6, 3))
    f, l = np.array([1, 2, 3, 4, 5]), np.array([0, 1, 1, 0, 4])
    v_l = rng.uniform(-1, 1, 5)
    D_d, a_d = rng.uniform(0.5, 2, 5), rng.uniform(-3, 3, 5)
    v_f, w_f, e_D, e_a = lphi_law(pose, v_l, f, l, D_d, a_d, 1.3, 0.6, 0.02, 1e-3)
    for p in range(5):
        want = lphi_by_hand(pose[f[p]], pose[l[p]], v_l[p], D_d[p], a_d[p], 1.3, 0.6, 0.02, 1e-3)
        np.testing.assert_allclose([v_f[p], w_f[p], e_D[p], e_a[p]], want[:4], rtol=1e-12, atol=1e-12)


# --- the l–φ derivation, numerically -----------------------------------------------------------------


def lphi_run(dt, duration=8.0):
    """F follows L (constant schedule, so the measured v_l is the true one) from a non-singular
    start, without limits. physics.timestep 0.001 so that control_dt = 0.005 is valid too."""
    data = {
        "name": "derivation", "duration": duration, "control_dt": dt, "limits": "none",
        "physics": {"timestep": 0.001},
        "robots": [{"name": "L", "pose": [0, 0, 0], "speed": 0.5}, {"name": "F", "pose": [-2.0, 0.5, 0.3]}],
        "leader": {"robot": "L", "inputs": [[0, 0.5, 0.1]]},
        "controller": {"type": "lphi", "k_v": 1.0, "k_w": 1.0,
                       "pairs": [{"follower": "F", "leader": "L", "distance": 1.0, "angle": 0.15}]},
    }
    return simulate(api.load(data), "kinematic")


def geometry(pose):
    """D, α, β of the pair (F=1 follows L=0) for pose arrays (..., 2, 3)."""
    dx = pose[..., 0, 0] - pose[..., 1, 0]
    dy = pose[..., 0, 1] - pose[..., 1, 1]
    phi = np.arctan2(dy, dx)
    return np.hypot(dx, dy), np.vectorize(wrap)(pose[..., 1, 2] - phi), np.vectorize(wrap)(pose[..., 0, 2] - phi)


def test_lphi_derivative_formulas_hold_along_a_trajectory():
    """Ḋ = v_l cos β − v_f cos α and α̇ = w_f − (v_l sin β − v_f sin α)/D at every tick (central
    differences along the exact arcs of the held commands), and the law makes them
    ė_D = −k_v cos²α e_D, ė_α = −k_w e_α at t_k."""
    res = lphi_run(0.01)
    a = res.arrays
    pose, applied = a["pose"], a["applied"]
    h = 1e-5
    ks = range(0, len(pose) - 1, 7)
    for k in ks:
        p = pose[k]
        D, al, be = geometry(p)
        ahead = np.array(arc_step(p.copy(), applied[k, :, 0].copy(), applied[k, :, 1].copy(), h))
        back = np.array(arc_step(p.copy(), applied[k, :, 0].copy(), applied[k, :, 1].copy(), -h))
        D1, al1, _ = geometry(ahead)
        D0, al0, _ = geometry(back)
        v_l, v_f, w_f = applied[k, 0, 0], applied[k, 1, 0], applied[k, 1, 1]
        D_dot = v_l * math.cos(be) - v_f * math.cos(al)
        a_dot = w_f - (v_l * math.sin(be) - v_f * math.sin(al)) / D
        assert (D1 - D0) / (2 * h) == pytest.approx(D_dot, abs=1e-7)
        assert (al1 - al0) / (2 * h) == pytest.approx(a_dot, abs=1e-7)
        e_D, e_a = 1.0 - D, wrap(0.15 - al)
        assert -D_dot == pytest.approx(-1.0 * math.cos(al) ** 2 * e_D, abs=1e-9)
        assert -a_dot == pytest.approx(-1.0 * e_a, abs=1e-9)
    # the logged trajectory agrees with the formulas to first order in dt (forward differences)
    D, al, be = geometry(pose)
    v_l, v_f, w_f = applied[:-1, 0, 0], applied[:-1, 1, 0], applied[:-1, 1, 1]
    D_dot = v_l * np.cos(be[:-1]) - v_f * np.cos(al[:-1])
    np.testing.assert_allclose(np.diff(D) / 0.01, D_dot, atol=0.02)
    assert np.min(np.abs(np.cos(al))) > 0.5  # the guard never engaged: the pure law was tested


def exponential_errors(dt):
    res = lphi_run(dt)
    t, pose = res.arrays["t"], res.arrays["pose"]
    D, al, _ = geometry(pose)
    assert np.min(np.abs(np.cos(al))) > 0.5
    e_D, e_a = 1.0 - D, np.vectorize(wrap)(0.15 - al)
    c2 = np.cos(al) ** 2
    integral = np.concatenate([[0.0], np.cumsum((c2[1:] + c2[:-1]) / 2 * dt)])  # trapezoid, O(dt²)
    err_a = np.max(np.abs(e_a - e_a[0] * np.exp(-1.0 * t)))
    err_D = np.max(np.abs(e_D - e_D[0] * np.exp(-1.0 * integral)))
    return err_a, err_D, e_a, e_D


def test_lphi_errors_decay_exponentially_with_first_order_hold_error():
    """e_α = e_α(0)·exp(−k_w t), e_D = e_D(0)·exp(−k_v ∫cos²α dt) up to the zero-order-hold error,
    which halves with control_dt."""
    errs = [exponential_errors(dt) for dt in (0.02, 0.01, 0.005)]
    ea0, eD0 = errs[0][2][0], errs[0][3][0]
    assert abs(ea0) > 0.3 and abs(eD0) > 1.0  # substantial initial errors
    for (a1, d1, *_), (a2, d2, *_) in zip(errs, errs[1:]):
        assert 1.6 <= a1 / a2 <= 2.4
        assert 1.6 <= d1 / d2 <= 2.4
    err_a, err_D = errs[1][:2]
    assert err_a < 0.01 * abs(ea0) and err_D < 0.01 * abs(eD0)  # small in absolute terms at 0.01 s
    # and the errors really went to zero
    assert abs(errs[2][2][-1]) < 1e-3 and abs(errs[2][3][-1]) < 1e-2
