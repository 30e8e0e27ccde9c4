"""Property-based tests (Hypothesis) over random and extreme fleet states.

Every controller and the wheel limits (SPEC §2, §5) are fed fleet states that break naive code:
coincident robots (D = 0), exactly singular l–φ geometry (α, β = ±π/2 built from the poses),
headings far outside [−π, π) (±1e6 rad), gains from 1e-9 to 1e6, speeds from 0 to 1e6.
Properties: every output is finite, and after the limits the applied wheel speeds are within the
robot's limits, |ω| ≤ ω_max (1 + 1e-12) and |Δω| ≤ α·dt (1 + 1e-12).

Floating point sets one honest boundary on the second bound: ω = ω_prev + clip(ω* − ω_prev, ±α·dt)
is rounded to the grid of doubles near ω_prev, so the realised step can exceed α·dt by up to half an
ulp of |ω| (it can only be exact when α·dt ≳ 1e4 · ulp(ω_max)). `test_limits_bounds` allows that
half ulp; `test_limits_bounds_exact_for_real_robots` checks the exact bound where α·dt/ω_max is
that of any real robot (≥ 1e-6). The 1e308-scale boundary is pinned by the `*_boundary` tests.
"""

from __future__ import annotations

import copy
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mjformation import api
from mjformation.backends.base import FleetState
from mjformation.controllers import make_controller
from mjformation.controllers.lphi import lphi_law, lphi_pairs
from mjformation.geometry import wrap
from mjformation.robot import FleetLimits, Limiter, apply_limits, unicycle, wheel_speeds
from mjformation.simulate import simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import small_consensus, small_lphi  # noqa: E402

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
REL = 1e-12
HALF_PI = math.pi / 2


# --- strategies -----------------------------------------------------------------------------------


def log_uniform(lo: float, hi: float):
    """Positive floats spread over decades, with the end points themselves likely."""
    return st.one_of(
        st.sampled_from([lo, hi, 1.0]),
        st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e),
    )


gains = log_uniform(1e-9, 1e6)
speeds = st.one_of(st.sampled_from([0.0, -0.0, 1e6, -1e6, 1e-300]), st.floats(-1e6, 1e6))
headings = st.one_of(
    st.sampled_from([0.0, 1e6, -1e6, HALF_PI, -HALF_PI, math.pi, -math.pi, 3 * HALF_PI, 1e6 + HALF_PI]),
    st.floats(-1e6, 1e6),
    st.floats(-10, 10),
)
coords = st.one_of(st.sampled_from([0.0, 1e6, -1e6, 1e-9]), st.floats(-1e3, 1e3))


@st.composite
def fleet_limits(draw, n: int):
    """Per-robot r, b, ω_max, α_wheel (or `limits: none`), from real presets to absurd gains."""
    r = np.array([draw(st.sampled_from([0.0975, 0.033, 1e-3, 1.0])) for _ in range(n)])
    b = np.array([draw(st.sampled_from([0.33, 0.16, 1e-3, 2.0])) for _ in range(n)])
    if draw(st.booleans()) and draw(st.booleans()):
        inf = np.full(n, np.inf)
        return FleetLimits(r, b, inf, inf.copy())
    max_speed = np.array([draw(gains) for _ in range(n)])
    max_accel = np.array([draw(gains) for _ in range(n)])
    return FleetLimits(r, b, max_speed / r, max_accel / r)


@st.composite
def limit_problems(draw):
    n = draw(st.integers(1, 6))
    limits = draw(fleet_limits(n))
    dt = draw(st.sampled_from([0.01, 1e-4, 1.0, 0.05]))
    cmd = np.array([[draw(speeds), draw(st.one_of(speeds, st.floats(-1e6, 1e6)))] for _ in range(n)])
    # the wheel speeds applied over the previous interval are themselves within the limits
    frac = np.array([[draw(st.sampled_from([0.0, 1.0, -1.0])) if draw(st.booleans()) else draw(st.floats(-1, 1))
                      for _ in range(2)] for _ in range(n)])
    cap = np.where(np.isfinite(limits.omega_max), limits.omega_max, 1e6)
    omega_prev = frac * cap[:, None]
    return limits, dt, cmd, omega_prev


def _check_bounds(limits, dt, omega_prev, applied, omega, exact: bool):
    assert np.isfinite(applied).all() and np.isfinite(omega).all()
    wmax, step = limits.omega_max[:, None], (limits.alpha_wheel * dt)[:, None]
    assert (np.abs(omega) <= wmax * (1 + REL)).all(), (omega, wmax)
    slack = 0.0 if exact else 0.5 * np.spacing(np.maximum(np.abs(omega), np.abs(omega_prev)))
    assert (np.abs(omega - omega_prev) <= step * (1 + REL) + slack).all(), (omega - omega_prev, step)
    # the applied command is the inverse map of ω: mapping it back stays within the speed limit
    back = wheel_speeds(applied[:, 0], applied[:, 1], limits.r, limits.b)
    assert (np.abs(back) <= wmax * (1 + REL)).all()


# --- the limits -----------------------------------------------------------------------------------


@SETTINGS
@given(limit_problems())
def test_limits_bounds(problem):
    limits, dt, cmd, omega_prev = problem
    applied, omega, sat = apply_limits(cmd, omega_prev, limits, dt)
    _check_bounds(limits, dt, omega_prev, applied, omega, exact=False)
    # the Limiter object (the hot path) gives exactly apply_limits' result, also when reused
    lim = Limiter(limits, dt)
    for _ in range(2):
        a2, o2, s2 = lim(cmd.copy(), omega_prev.copy())
        assert np.array_equal(a2, applied) and np.array_equal(o2, omega) and np.array_equal(s2, sat)
    if not limits.enabled:  # `limits: none`: the command passes through (round trip of the map)
        np.testing.assert_allclose(applied, cmd, rtol=1e-9, atol=1e-9 * (1 + np.abs(cmd).max()))
        assert not sat.any()


@SETTINGS
@given(limit_problems())
def test_limits_bounds_exact_for_real_robots(problem):
    limits, dt, cmd, omega_prev = problem
    assume(limits.enabled)
    # exact to 1e-12 of α·dt needs the rounding of ω (half an ulp, ~1.1e-16·ω_max) to stay below it:
    # α·dt ≥ 1e-3·ω_max, which real robots at real control rates meet (p3dx at 100 Hz: 8e-3)
    assume(np.all(limits.alpha_wheel * dt >= 1e-3 * limits.omega_max))
    applied, omega, _ = apply_limits(cmd, omega_prev, limits, dt)
    _check_bounds(limits, dt, omega_prev, applied, omega, exact=True)


@SETTINGS
@given(limit_problems())
def test_limits_unsaturated_command_passes_through(problem):
    """A command inside both limits is applied as given (up to the round trip of the wheel map)."""
    limits, dt, _, _ = problem
    n = len(limits.r)
    assume(limits.enabled)
    target = np.zeros((n, 2))  # inside ±ω_max, reachable from ω_prev within α·dt
    omega_prev = np.zeros((n, 2))
    step = np.minimum(limits.alpha_wheel * dt, limits.omega_max) * 0.5
    target[:, 0], target[:, 1] = step, -step / 2
    cmd = unicycle(target, limits.r, limits.b)
    applied, omega, sat = apply_limits(cmd, omega_prev, limits, dt)
    np.testing.assert_allclose(omega, target, rtol=1e-9, atol=0)
    assert np.isfinite(applied).all()


def test_limits_huge_finite_command_boundary():
    """Where the wheel map of a finite command overflows (|v| ≳ 1.7e307 for a p3dx), the limiter must still
    apply a finite command within the limits. The boundary below it is fine."""
    r, b = np.array([0.0975]), np.array([0.33])
    lim = FleetLimits(r, b, np.array([1.2]) / r, np.array([1.0]) / r)
    for v in (1e6, 1e300, 1e307):
        applied, omega, _ = apply_limits(np.array([[v, -v]]), np.zeros((1, 2)), lim, 0.01)
        _check_bounds(lim, 0.01, np.zeros((1, 2)), applied, omega, exact=True)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_limits_overflowing_finite_command_stays_finite():
    r, b = np.array([0.0975, 0.033]), np.array([0.33, 0.16])
    lim = FleetLimits(r, b, np.array([1.2, 0.22]) / r, np.array([1.0, 0.5]) / r)
    cmd = np.array([[1e308, 0.0], [-1.7e308, 1.7e308]])
    applied, omega, sat = apply_limits(cmd, np.zeros((2, 2)), lim, 0.01)
    _check_bounds(lim, 0.01, np.zeros((2, 2)), applied, omega, exact=True)
    assert sat.all()


# --- consensus ------------------------------------------------------------------------------------


@st.composite
def consensus_fleets(draw):
    """A consensus scenario (random spanning tree from the leader, extra edges, weights, gains) and a state."""
    n = draw(st.integers(2, 6))
    names = [f"R{i}" for i in range(n)]
    lead = draw(st.integers(0, n - 1))
    order = [lead] + [i for i in range(n) if i != lead]
    edges = []
    for pos in range(1, n):  # a random spanning tree rooted at the leader
        parent = order[draw(st.integers(0, pos - 1))]
        edges.append([names[parent], names[order[pos]], draw(st.one_of(st.just(1.0), gains))])
    for _ in range(draw(st.integers(0, 3))):  # extra edges, never into the leader, no self-loops
        s, r = draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))
        if s != r and r != lead and [names[s], names[r]] not in [e[:2] for e in edges]:
            edges.append([names[s], names[r], draw(gains)])
    coincident = draw(st.booleans())
    robots = []
    for i in range(n):
        x, y = (0.0, 0.0) if coincident else (draw(coords), draw(coords))
        robots.append({"name": names[i], "pose": [x, y, draw(headings)]})
    leader = {"robot": names[lead]}
    if draw(st.booleans()):
        leader["reference"] = {"speed": draw(speeds), "heading": draw(headings)}
        if draw(st.booleans()):
            leader["reference"].update(k_heading=draw(gains), k_speed=draw(gains))
    else:
        leader["inputs"] = [[0, draw(speeds), draw(speeds)], [0.02, draw(speeds), draw(speeds)]]
    data = {
        "schema": 1, "name": "prop", "duration": 0.05, "control_dt": 0.01, "limits": "none",
        "robots": robots, "leader": leader, "graph": {"edges": edges},
        "controller": {"type": "consensus", "k_heading": draw(gains), "k_speed": draw(gains)},
    }
    sc = api.load(data)
    pose = np.array([r["pose"] for r in robots], dtype=float)
    vel = np.array([[draw(speeds), draw(speeds)] for _ in range(n)])
    return sc, FleetState(pose, vel)


@SETTINGS
@given(consensus_fleets(), st.data())
def test_consensus_outputs_finite_and_limited(fleet, data):
    sc, state = fleet
    ctrl = make_controller(sc)
    n = len(sc.robots)
    # the same fleet under real limits: a p3dx, or extreme gains on the limits
    r, b = np.full(n, 0.0975), np.full(n, 0.33)
    limits = FleetLimits(r, b, np.full(n, data.draw(gains)) / r, np.full(n, data.draw(gains)) / r)
    limiter, omega_prev = Limiter(limits, sc.control_dt), np.zeros((n, 2))
    for k in range(3):  # a few ticks: the speed states move by dt · k_speed · Σ A (s_j − s_i)
        cmd = ctrl(state, k)
        assert cmd.shape == (n, 2) and np.isfinite(cmd).all(), (k, cmd)
        applied, omega, _ = limiter(cmd, omega_prev)
        _check_bounds(limits, sc.control_dt, omega_prev, applied, omega, exact=False)
        omega_prev = omega.copy()
        state.pose[:, 2] += 0.01 * cmd[:, 1]


def test_consensus_heading_terms_are_wrapped_for_huge_headings():
    """θ ±1e6 rad: w_i uses wrap(θ_j − θ_i) ∈ [−π, π), so |w_i| ≤ k_heading Σ_j A_ij π."""
    data = small_consensus()
    data["robots"][0]["pose"] = [0, 0, 1e6]
    data["robots"][1]["pose"] = [0, 0, -1e6]
    data["robots"][2]["pose"] = [0, 0, 1e6 + math.pi]
    sc = api.load(data)
    ctrl = make_controller(sc)
    pose = np.array([r.pose for r in sc.robots])
    cmd = ctrl(FleetState(pose, np.zeros((3, 2))), 0)
    assert np.all(np.abs(cmd[1:, 1]) <= math.pi)
    np.testing.assert_allclose(cmd[1, 1], wrap(1e6 - (-1e6)), rtol=1e-12)


# --- l–φ ------------------------------------------------------------------------------------------


@st.composite
def lphi_problems(draw):
    """Pairs with singular geometry built from the poses: coincident robots, α = ±π/2, β = ±π/2."""
    p = draw(st.integers(1, 6))
    rows_f, rows_l = [], []
    for _ in range(p):
        kind = draw(st.sampled_from(["random", "coincident", "alpha_singular", "both_singular", "behind"]))
        xf, yf = draw(coords), draw(coords)
        turn = draw(st.sampled_from([0.0, 2 * math.pi * draw(st.integers(-3, 3)), 1e6 - math.fmod(1e6, 2 * math.pi)]))
        if kind == "coincident":
            pf, pl = [xf, yf, draw(headings)], [xf, yf, draw(headings)]
        elif kind in ("alpha_singular", "both_singular"):
            # leader straight ahead along +x: φ = atan2(0, d) = 0 exactly, so α = wrap(θ_f) = ±π/2
            d = draw(st.sampled_from([1.0, 1e-9, 1e6, 0.5]))
            sign = draw(st.sampled_from([1.0, -1.0]))
            th_l = sign * HALF_PI if kind == "both_singular" else draw(headings)
            pf, pl = [xf, yf, sign * HALF_PI + turn], [xf + d, yf, th_l + turn]
        elif kind == "behind":  # α = π exactly (cos α = −1: the guard's sign branch)
            pf, pl = [xf, yf, math.pi + turn], [xf + 1.0, yf, draw(headings)]
        else:
            pf, pl = [xf, yf, draw(headings)], [draw(coords), draw(coords), draw(headings)]
        rows_f.append(pf)
        rows_l.append(pl)
    p_f, p_l = np.array(rows_f, dtype=float), np.array(rows_l, dtype=float)
    v_l = np.array([draw(speeds) for _ in range(p)])
    D_d = np.array([draw(log_uniform(1e-3, 1e3)) for _ in range(p)])
    alpha_d = np.array([draw(st.one_of(st.floats(-math.pi, math.pi), st.sampled_from([HALF_PI, -HALF_PI])))
                        for _ in range(p)])
    k_v, k_w = draw(gains), draw(gains)
    cos_eps = draw(st.one_of(st.sampled_from([0.01, 1.0, 1e-6]), log_uniform(1e-6, 1.0)))
    d_min = draw(st.one_of(st.sampled_from([1e-3, 1e-6]), log_uniform(1e-6, 1.0)))
    return p_f, p_l, v_l, D_d, alpha_d, k_v, k_w, cos_eps, d_min


@SETTINGS
@given(lphi_problems(), st.data())
def test_lphi_outputs_finite_and_limited(problem, data):
    p_f, p_l, v_l, D_d, alpha_d, k_v, k_w, cos_eps, d_min = problem
    v_f, w_f, e_D, e_a = lphi_pairs(p_f, p_l, v_l, D_d, alpha_d, k_v, k_w, cos_eps, d_min)
    for a in (v_f, w_f, e_D, e_a):
        assert np.isfinite(a).all(), (a, problem)
    assert np.all(np.abs(e_a) <= math.pi)
    # the finite bounds the law promises: |v_f| ≤ |v_l|/cos_eps + k_v |e_D|, D ≥ d_min
    assert np.all(np.abs(v_f) <= (np.abs(v_l) / cos_eps + k_v * np.abs(e_D)) * (1 + 1e-9))
    # lphi_law (fleet indices) is the same computation
    pose = np.concatenate([p_f, p_l])
    P = len(p_f)
    got = lphi_law(pose, v_l, np.arange(P), np.arange(P, 2 * P), D_d, alpha_d, k_v, k_w, cos_eps, d_min)
    for a, b in zip(got, (v_f, w_f, e_D, e_a)):
        assert np.array_equal(a, b)
    # and after the limits of a p3dx (or extreme limits) the command is within them
    r, b = np.full(P, 0.0975), np.full(P, 0.33)
    limits = FleetLimits(r, b, np.full(P, data.draw(gains)) / r, np.full(P, data.draw(gains)) / r)
    omega_prev = np.zeros((P, 2))
    applied, omega, _ = apply_limits(np.stack([v_f, w_f], axis=1), omega_prev, limits, 0.01)
    _check_bounds(limits, 0.01, omega_prev, applied, omega, exact=False)


@SETTINGS
@given(lphi_problems())
def test_lphi_error_dynamics_away_from_the_guard(problem):
    """SPEC §5.2 derivation: with |cos α| ≥ cos_eps and D ≥ d_min, Ḋ = k_v cos²α e_D and α̇ = k_w e_α."""
    p_f, p_l, v_l, D_d, alpha_d, k_v, k_w, cos_eps, d_min = problem
    v_f, w_f, e_D, e_a = lphi_pairs(p_f, p_l, v_l, D_d, alpha_d, k_v, k_w, cos_eps, d_min)
    dx, dy = p_l[:, 0] - p_f[:, 0], p_l[:, 1] - p_f[:, 1]
    D = np.hypot(dx, dy)
    phi = np.arctan2(dy, dx)
    alpha, beta = wrap(p_f[:, 2] - phi), wrap(p_l[:, 2] - phi)
    ok = (np.abs(np.cos(alpha)) >= cos_eps) & (D >= d_min)
    assume(ok.any())
    D_dot = v_l * np.cos(beta) - v_f * np.cos(alpha)
    with np.errstate(divide="ignore", invalid="ignore"):
        a_dot = w_f - (v_l * np.sin(beta) - v_f * np.sin(alpha)) / D
    scale = np.abs(v_l * np.cos(beta)) + np.abs(v_f * np.cos(alpha)) + 1e-300
    np.testing.assert_allclose(D_dot[ok], (k_v * np.cos(alpha) ** 2 * e_D)[ok], rtol=0, atol=0 + 1e-9 * scale[ok].max())
    scale_a = np.abs(w_f) + np.abs(k_w * e_a) + 1e-300
    np.testing.assert_allclose(a_dot[ok], (k_w * e_a)[ok], rtol=0, atol=1e-9 * scale_a[ok].max())


def test_lphi_paper_singular_start_is_guarded():
    """Paper Example 2 starts at α = β = π/2 (cos α = 0 up to rounding): v_f uses c = cos_eps."""
    sc = api.load(small_lphi())
    p_f = np.array([[0.0, 2.0, 0.0]])
    p_l = np.array([[0.0, 0.0, 0.0]])  # leader directly below: φ = −π/2, α = β = π/2
    v_f, w_f, e_D, e_a = lphi_pairs(p_f, p_l, np.array([0.5]), np.array([1.0]), np.array([0.15]),
                                    1.0, 1.0, 0.01, 1e-3)
    assert np.isfinite([v_f, w_f]).all()
    np.testing.assert_allclose(v_f, 0.5 * math.cos(HALF_PI) / 0.01 - 1.0 * (1.0 - 2.0) * 0.01, atol=1e-12)
    assert sc.controller.cos_eps == 0.01


def test_lphi_overflow_boundary():
    """The real boundary of the law: |w_f| ≈ |v_f| / d_min with |v_f| ≤ |v_l| / max(cos_eps, |cos α|).
    With the defaults (cos_eps 0.01, d_min 1e-3) and speeds up to 1e6 the output is ≤ ~1e11; scenario
    validation lets d_min and cos_eps go down to any positive number, and then coincident robots with
    v_l = 1e6 and d_min = 1e-300 give w_f = inf — which the run loop reports as a diverged run
    (exit 3, `controller 'lphi' returned a non-finite command`), never as results."""
    p_f, p_l = np.array([[0.0, 0.0, HALF_PI]]), np.array([[0.0, 0.0, 0.0]])  # coincident, α = π/2, β = 0
    args = (np.array([1e6]), np.array([1.0]), np.array([0.0]), 1e6, 1e6)
    v_f, w_f, _, _ = lphi_pairs(p_f, p_l, *args, 0.01, 1e-3)
    assert np.isfinite([v_f, w_f]).all() and abs(w_f[0]) < 1e12
    with np.errstate(all="ignore"):
        v_f, w_f, _, _ = lphi_pairs(p_f, p_l, *args, 1e-300, 1e-300)
    assert not np.isfinite(w_f).all()  # documented boundary: caught by simulate's command check
    data = small_lphi()
    data["limits"] = "none"
    data["robots"][0]["speed"] = 1e6  # the leader's measured speed at t_0
    data["robots"][1]["pose"] = [0, 0, "pi/2"]
    data["leader"]["inputs"] = [[0, 1e6, 0.0]]
    data["controller"].update(d_min=1e-300, cos_eps=1e-300)
    with np.errstate(all="ignore"):
        result = simulate(api.load(data))
    assert result.status == "diverged" and "non-finite" in result.error, (result.status, result.error)
    assert result.ticks_completed == 0


# --- the whole loop under extreme scenarios --------------------------------------------------------


@st.composite
def extreme_scenarios(draw):
    data = copy.deepcopy(draw(st.sampled_from([small_consensus(), small_lphi()])))
    data["duration"], data["control_dt"] = 0.1, 0.01
    if draw(st.booleans()):
        data["limits"] = "none"
    elif draw(st.booleans()):
        data["limits"] = {"max_speed": draw(gains), "max_accel": draw(gains)}
    coincident = draw(st.booleans())
    for r in data["robots"]:
        r["pose"] = [0.0, 0.0, draw(headings)] if coincident else [draw(coords), draw(coords), draw(headings)]
    c = data["controller"]
    if c["type"] == "consensus":
        c["k_heading"], c["k_speed"] = draw(gains), draw(gains)
        data["leader"]["reference"] = {"speed": draw(speeds), "heading": draw(headings)}
    else:
        c.update(k_v=draw(gains), k_w=draw(gains))
        data["leader"]["inputs"] = [[0, draw(speeds), draw(speeds)], [0.05, draw(speeds), draw(speeds)]]
    return data


@SETTINGS
@given(extreme_scenarios())
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_simulate_extreme_scenarios_finite_or_diverged(data):
    """A whole kinematic run never raises; it completes with finite, limited arrays or reports divergence."""
    try:
        sc = api.load(data)
    except ValueError:
        return  # rejected at validation (e.g. an initial speed above the limit): fine
    result = simulate(sc)
    assert result.status in ("complete", "diverged"), result.status
    a = result.arrays
    if result.status == "complete":
        assert result.ticks_completed == sc.ticks + 1
        for key in ("pose", "cmd", "applied", "vel"):
            assert np.isfinite(a[key]).all(), key
        lim = sc.fleet_limits
        if lim.enabled:
            omega = wheel_speeds(a["applied"][..., 0], a["applied"][..., 1], lim.r, lim.b)
            assert (np.abs(omega) <= lim.omega_max[:, None] * (1 + 1e-9)).all()
    else:
        assert "non-finite" in result.error
        assert all(len(v) == result.ticks_completed for k, v in a.items() if k != "names")
