"""Robot model (SPEC §2): presets, wheel mapping, and the speed/acceleration limits, checked on
random commands and over whole simulated runs."""

from __future__ import annotations


import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra import numpy as hnp

from mjformation import api
from mjformation.robot import PRESETS, FleetLimits, apply_limits, unicycle, wheel_speeds
from mjformation.simulate import simulate

from helpers import SCENARIOS

EX1 = SCENARIOS / "paper_example1_consensus.yaml"
REL = 1e-12


def test_presets_match_the_spec_table():
    table = {
        "p3dx": (0.0975, 0.33, 9.0, 0.455, 0.381, 1.2, 1.0),
        "burger": (0.033, 0.16, 1.0, 0.138, 0.178, 0.22, 0.5),
    }
    assert set(PRESETS) >= set(table)
    for name, (r, b, mass, length, width, vmax, amax) in table.items():
        p = PRESETS[name]
        assert (p.wheel_radius, p.track, p.mass, p.length, p.width, p.max_speed, p.max_accel) == (
            r, b, mass, length, width, vmax, amax)
        assert p.omega_max == pytest.approx(vmax / r, rel=1e-15)
        assert p.alpha_wheel == pytest.approx(amax / r, rel=1e-15)


def test_wheel_mapping_values():
    om = wheel_speeds(np.array([1.0]), np.array([0.5]), 0.0975, 0.33)
    assert om.shape == (1, 2)
    assert om[0, 0] == pytest.approx((1 + 0.5 * 0.165) / 0.0975, rel=1e-15)  # ω_R
    assert om[0, 1] == pytest.approx((1 - 0.5 * 0.165) / 0.0975, rel=1e-15)  # ω_L
    vw = unicycle(np.array([[10.0, 6.0]]), 0.0975, 0.33)
    assert vw[0, 0] == pytest.approx(0.0975 * 16 / 2, rel=1e-15)
    assert vw[0, 1] == pytest.approx(0.0975 * 4 / 0.33, rel=1e-15)


finite = st.floats(-50, 50, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(v=finite, w=finite, preset=st.sampled_from(["p3dx", "burger"]))
def test_wheel_mapping_round_trip(v, w, preset):
    p = PRESETS[preset]
    back = unicycle(wheel_speeds(np.array([v]), np.array([w]), p.wheel_radius, p.track), p.wheel_radius, p.track)[0]
    scale = abs(v) + abs(w) * p.track + 1e-300
    assert abs(back[0] - v) <= 1e-14 * scale
    assert abs(back[1] - w) <= 1e-14 * scale / p.track


def spec_limits(v, w, prev_r, prev_l, r, b, omega_max, alpha, dt):
    """SPEC §2 steps 1–4 for one robot, written out in scalar Python (an independent version)."""
    tr, tl = (v + w * b / 2) / r, (v - w * b / 2) / r
    m = max(abs(tr), abs(tl))
    over = m > omega_max
    if over:
        tr, tl = tr * (omega_max / m), tl * (omega_max / m)
    step = alpha * dt

    def clip(x):
        return min(max(x, -step), step)

    dr, dl = tr - prev_r, tl - prev_l
    cr, cl = clip(dr), clip(dl)
    wr, wl = prev_r + cr, prev_l + cl
    return (r * (wr + wl) / 2, r * (wr - wl) / b), (wr, wl), over or cr != dr or cl != dl


def fleet(presets):
    ps = [PRESETS[p] for p in presets]
    return FleetLimits(
        np.array([p.wheel_radius for p in ps]), np.array([p.track for p in ps]),
        np.array([p.omega_max for p in ps]), np.array([p.alpha_wheel for p in ps]),
    )


commands = st.integers(1, 6).flatmap(
    lambda n: st.tuples(
        hnp.arrays(float, (n, 2), elements=st.floats(-4, 4)),
        hnp.arrays(float, (n, 2), elements=st.floats(-1, 1)),  # ω_prev as a fraction of ω_max
        st.lists(st.sampled_from(["p3dx", "burger"]), min_size=n, max_size=n),
    )
)


@settings(max_examples=150, deadline=None)
@given(c=commands, dt=st.sampled_from([0.005, 0.01, 0.02, 0.1]))
def test_limits_on_random_commands(c, dt):
    cmd, frac, presets = c
    lim = fleet(presets)
    prev = frac * lim.omega_max[:, None]
    applied, omega, sat = apply_limits(cmd.copy(), prev.copy(), lim, dt)
    assert applied.shape == cmd.shape and omega.shape == cmd.shape and sat.shape == (len(cmd),)
    # the applied command is the inverse map of the returned wheel speeds
    np.testing.assert_allclose(applied, unicycle(omega, lim.r, lim.b), rtol=1e-13, atol=1e-15)
    # both bounds hold on the applied command (wheel speeds recomputed from it)
    om = wheel_speeds(applied[:, 0], applied[:, 1], lim.r, lim.b)
    wmax, step = lim.omega_max[:, None], (lim.alpha_wheel * dt)[:, None]
    assert np.all(np.abs(om) <= wmax * (1 + REL))
    assert np.all(np.abs(om - prev) <= step * (1 + REL) + 1e-14 * wmax)
    # the values equal an independent scalar implementation of SPEC §2
    for i in range(len(cmd)):
        (v, w), (wr, wl), s = spec_limits(
            cmd[i, 0], cmd[i, 1], prev[i, 0], prev[i, 1], lim.r[i], lim.b[i], lim.omega_max[i], lim.alpha_wheel[i], dt)
        assert applied[i, 0] == pytest.approx(v, rel=1e-12, abs=1e-14)
        assert applied[i, 1] == pytest.approx(w, rel=1e-12, abs=1e-14)
        assert omega[i, 0] == pytest.approx(wr, rel=1e-12, abs=1e-14)
        assert omega[i, 1] == pytest.approx(wl, rel=1e-12, abs=1e-14)
        assert bool(sat[i]) == s


@settings(max_examples=100, deadline=None)
@given(v=st.floats(-5, 5).filter(lambda x: abs(x) > 1e-3), curv=st.floats(-20, 20),
       preset=st.sampled_from(["p3dx", "burger"]))
def test_speed_limit_keeps_curvature(v, curv, preset):
    """With no acceleration bound in the way, the speed limit scales both wheels: w/v is kept and
    the faster wheel sits exactly at ω_max."""
    p = PRESETS[preset]
    lim = FleetLimits(np.array([p.wheel_radius]), np.array([p.track]), np.array([p.omega_max]), np.array([np.inf]))
    cmd = np.array([[v, curv * v]])
    applied, omega, sat = apply_limits(cmd, np.zeros((1, 2)), lim, 0.01)
    m = max(abs((v + curv * v * p.track / 2) / p.wheel_radius), abs((v - curv * v * p.track / 2) / p.wheel_radius))
    if m > p.omega_max:
        assert sat[0]
        assert np.max(np.abs(omega)) == pytest.approx(p.omega_max, rel=REL)
        assert applied[0, 1] / applied[0, 0] == pytest.approx(curv, rel=1e-12, abs=1e-12)
        assert abs(applied[0, 0]) < abs(v)
    else:
        assert not sat[0]
        np.testing.assert_allclose(applied[0], cmd[0], rtol=1e-13, atol=1e-14)


@settings(max_examples=60, deadline=None)
@given(cmd=hnp.arrays(float, (4, 2), elements=st.floats(-1e3, 1e3)),
       prev=hnp.arrays(float, (4, 2), elements=st.floats(-1e3, 1e3)))
def test_limits_none_pass_commands_through(cmd, prev):
    lim = FleetLimits(np.full(4, 0.0975), np.full(4, 0.33), np.full(4, np.inf), np.full(4, np.inf))
    applied, _, sat = apply_limits(cmd.copy(), prev, lim, 0.01)
    np.testing.assert_allclose(applied, cmd, rtol=1e-12, atol=1e-12)
    assert not sat.any()


# --- over whole runs --------------------------------------------------------------------------------


def check_run_bounds(sc, res):
    a, fl, dt = res.arrays, sc.fleet_limits, sc.control_dt
    om = wheel_speeds(a["applied"][..., 0], a["applied"][..., 1], fl.r, fl.b)  # (T+1, N, 2)
    speed0 = np.array([r.speed for r in sc.robots])
    prev0 = wheel_speeds(speed0, np.zeros(len(speed0)), fl.r, fl.b)
    d = np.diff(np.concatenate([prev0[None], om]), axis=0)
    wmax = fl.omega_max[None, :, None]
    step = (fl.alpha_wheel * dt)[None, :, None]
    assert np.all(np.abs(om) <= wmax * (1 + REL)), np.max(np.abs(om) / wmax)
    assert np.all(np.abs(d) <= step * (1 + REL)), np.max(np.abs(d) / step)
    return om, d, wmax, step


@pytest.mark.parametrize("sets", [
    [],  # p3dx limits; the acceleration bound binds at the start
    ["leader.reference.speed=2.0"],  # above max_speed 1.2: the speed bound binds too
    ["robots.F2.robot=burger", "robots.F4.robot=burger", "duration=10"],  # a mixed fleet
    ["limits={max_speed: 0.6, max_accel: 0.3}", "duration=10"],  # overridden limits
])
def test_bounds_hold_over_a_whole_run(sets):
    sc = api.load(EX1, sets)
    res = simulate(sc, "kinematic")
    om, d, wmax, step = check_run_bounds(sc, res)
    sat = res.arrays["saturated"]
    assert sat.any()  # the limits did something in this run, so the check above has teeth
    assert np.any(np.abs(d) >= step * (1 - 1e-9))  # the acceleration bound is reached
    if sets and "speed=2.0" in sets[0]:
        assert np.any(np.abs(om) >= wmax * (1 - 1e-9))  # the speed bound is reached
    if "limits" in "".join(sets):
        assert sc.fleet_limits.omega_max == pytest.approx(0.6 / 0.0975)
    # the saturated flag marks exactly the robot-ticks where the command changed
    changed = np.any(np.abs(res.arrays["applied"] - res.arrays["cmd"]) > 1e-12, axis=-1)
    assert np.all(sat[changed])


def test_limits_none_over_a_whole_run():
    sc = api.load(EX1, ["limits=none"])
    res = simulate(sc, "kinematic")
    a = res.arrays
    np.testing.assert_allclose(a["applied"], a["cmd"], rtol=1e-12, atol=1e-12)
    assert not a["saturated"].any()
    # it would have been limited: the raw commands break the p3dx acceleration bound at t_0
    om = wheel_speeds(a["cmd"][0, :, 0], a["cmd"][0, :, 1], 0.0975, 0.33)
    assert np.max(np.abs(om)) > PRESETS["p3dx"].alpha_wheel * sc.control_dt


def test_initial_speed_is_the_acceleration_reference():
    """ω_prev at t_0 is the map of the robots' initial speeds (SPEC §2 step 3)."""
    sc = api.load(EX1, ["robots.F1.speed=0.8", "duration=1"])
    res = simulate(sc, "kinematic")
    check_run_bounds(sc, res)
    # F1 starts at 0.8 m/s: its applied speed at t_0 is within α·dt·r of 0.8, not of 0
    assert abs(res.arrays["applied"][0, 1, 0] - 0.8) <= 1.0 * 0.01 + 1e-12


def test_initial_speed_above_max_speed_is_refused_or_bounded():
    from mjformation.schema import ScenarioError

    try:
        sc = api.load(EX1, ["robots.F1.speed=3", "duration=1"])
    except ScenarioError as exc:
        assert "speed" in exc.path
        return
    check_run_bounds(sc, simulate(sc, "kinematic"))
