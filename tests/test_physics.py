"""The MuJoCo physics backend against the exact unicycle, friction, export, and failure modes.

Every test drives the backend through `robot.apply_limits` exactly as the run loop does and
compares with the exact arc integration (SPEC §3) of the same applied commands.
"""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from mjformation import scenario as scenario_mod
from mjformation import world
from mjformation.backends.base import Diverged
from mjformation.backends.fleet import HEALTHY
from mjformation.backends.physics import PhysicsBackend, steps_per_tick
from mjformation.calibration import drive
from mjformation.robot import PRESETS, Limiter

from helpers import SCENARIOS, run_cli

G = 9.81


def make_scenario(robots=None, duration=10.0, control_dt=0.01, preset="p3dx", **physics):
    """The one place tests build scenarios: `robots` is a list of (name, pose[, preset[, speed]])."""
    robots = robots or [("R0", (0.0, 0.0, 0.0))]
    entries = []
    for r in robots:
        e = dict(name=r[0], pose=list(r[1]))
        if len(r) > 2 and r[2]:
            e["robot"] = r[2]
        if len(r) > 3:
            e["speed"] = r[3]
        entries.append(e)
    data = dict(
        name="physics-test", duration=duration, control_dt=control_dt, robot=preset, robots=entries,
        leader=dict(robot=entries[0]["name"], inputs=[[0, 0.0, 0.0]]),
        graph=dict(edges=[[entries[0]["name"], e["name"]] for e in entries[1:]]),
        controller=dict(type="consensus"), physics=physics,
    )
    return scenario_mod.from_dict(data)


def circle_error(phys, kin):
    return float(np.hypot(*(phys[-1, 0, :2] - kin[-1, 0, :2])))


@pytest.fixture(scope="module")
def circles():
    """The (1, 0.5) circle for 10 s at μ = 1 and μ = 0.05 (shared by several tests)."""
    out = {}
    for mu in (1.0, 0.05):
        out[mu] = drive(make_scenario(friction=mu), lambda k, s: [[1.0, 0.5]])
    return out


# --- against the exact unicycle -----------------------------------------------------------------


def test_straight_line_5m():
    stop = 500  # 5 s at 1 m/s (ramped by the 1 m/s² limit), then stop
    phys, kin, _, _ = drive(make_scenario(duration=7.0), lambda k, s: [[1.0 if k < stop else 0.0, 0.0]])
    assert kin[-1, 0, 0] == pytest.approx(5.0, abs=1e-9)
    assert np.abs(phys[:, 0, 1]).max() < 0.01  # lateral deviation
    assert abs(phys[-1, 0, 0] - kin[-1, 0, 0]) / kin[-1, 0, 0] < 0.01  # length


def test_turn_in_place():
    stop = int(round(2 * math.pi / 0.01))
    phys, kin, _, _ = drive(make_scenario(duration=8.5), lambda k, s: [[0.0, 1.0 if k < stop else 0.0]])
    assert kin[-1, 0, 2] > 6.2  # a full turn
    assert abs(phys[-1, 0, 2] - kin[-1, 0, 2]) < math.radians(1.0)
    assert np.hypot(*phys[-1, 0, :2]) < 0.01  # stays on the spot


def test_circle_tracks_unicycle(circles):
    phys, kin, series, _ = circles[1.0]
    assert circle_error(phys, kin) < 0.02
    assert abs(phys[-1, 0, 2] - kin[-1, 0, 2]) < math.radians(1.0)
    # the motors track their targets: zero steady-state wheel speed error (PI), torque within limits
    err = series["wheel_speed"][-200:] - series["wheel_target"][-200:]
    assert np.abs(err).max() < 0.02
    assert np.abs(series["wheel_torque"]).max() <= 4.0 + 1e-9


# --- friction --------------------------------------------------------------------------------------


def test_low_friction_error_is_lateral_slip(circles):
    e1 = circle_error(*circles[1.0][:2])
    e05 = circle_error(*circles[0.05][:2])
    assert e05 > 100 * e1
    lat1, lat05 = circles[1.0][2]["slip_lat"], circles[0.05][2]["slip_lat"]
    # the demanded lateral acceleration v·w = 0.5 m/s² exceeds 0.8 μ g = 0.39 m/s²: the robot skids
    assert np.abs(lat05).max() > 50 * np.abs(lat1).max()
    assert np.abs(lat05).sum() * 0.01 > 0.2 * e05  # ∫|v_lat| dt is a large part of the error


def test_ice_patch_drifts_twin_beside_does_not():
    mu_patch = 0.05
    v, w = 1.0, 1.0  # lateral v·w and forward 1 m/s² both exceed 0.8 μ_patch g = 0.39 m/s²
    assert v * w > 0.8 * mu_patch * G
    scn = make_scenario(
        [("ice", (0.0, 0.0, 0.0)), ("dry", (0.0, 6.0, 0.0))], duration=3.0,
        patches=[dict(center=[0.0, 0.5], size=[4.0, 4.0], friction=mu_patch)],
    )
    phys, kin, series, _ = drive(scn, lambda k, s: [[v, w], [v, w]])
    dev = np.hypot(*(phys[-1, :, :2] - kin[-1, :, :2]).T)
    assert dev[0] > 0.2  # on the patch: drifts
    assert dev[1] < 0.02  # its twin beside the patch follows the unicycle
    assert np.abs(series["slip_lat"][:, 0]).max() > 10 * np.abs(series["slip_lat"][:, 1]).max()


def test_odometry_drift_grows_on_low_friction():
    drift = {}
    for mu in (1.0, 0.1):
        scn = make_scenario(duration=6.0, friction=mu, sensing="odometry")
        phys, kin, series, _ = drive(scn, lambda k, s: [[1.0, 0.5]])
        drift[mu] = float(np.hypot(*(phys[-1, 0, :2] - series["true_pose"][-1, 0, :2])))
    assert drift[1.0] < 0.02
    assert drift[0.1] > 10 * drift[1.0]


# --- the model files ------------------------------------------------------------------------------


def test_model_files_load_on_their_own_as_the_viewer_would():
    """`python -m mujoco.viewer --mjcf=models/robot.xml` (and arena.xml) compile the file as is."""
    models = SCENARIOS.parent / "models"
    robot = mujoco.MjModel.from_xml_path(str(models / "robot.xml"))
    assert robot.nu == 2 and robot.actuator("wheel_right").id >= 0 and robot.actuator("wheel_left").id >= 0
    kinds = sorted(mujoco.mjtJoint(t).name for t in robot.jnt_type)
    assert kinds == ["mjJNT_FREE", "mjJNT_HINGE", "mjJNT_HINGE"]
    for name in ("chassis", "caster", "heading", "standalone_floor"):
        assert robot.geom(name).id >= 0
    pre = PRESETS["p3dx"]
    assert robot.body_subtreemass[robot.body("chassis").id] == pytest.approx(pre.mass)
    assert robot.geom("wheel_right").size[0] == pytest.approx(pre.wheel_radius)
    # standing on its own floor with the motors holding, it stays upright and in place
    d = mujoco.MjData(robot)
    mujoco.mj_step(robot, d, 500)
    assert np.isfinite(d.qpos).all() and abs(d.qpos[2] - pre.wheel_radius) < 0.01
    assert np.hypot(*d.qpos[:2]) < 0.01

    arena = mujoco.MjModel.from_xml_path(str(models / "arena.xml"))
    assert arena.vis.global_.offwidth >= 1280 and arena.vis.global_.offheight >= 720
    assert arena.ncam == 2 and arena.nlight >= 1 and arena.geom("floor").id >= 0


# --- world composition and export --------------------------------------------------------------------


def test_export_mjcf_loads(tmp_path):
    n = 3
    scn = make_scenario([(f"R{i}", (i * 1.0, 0.0, 0.2 * i)) for i in range(n)], duration=1.0,
                        patches=[dict(center=[0, 0], size=[1, 1], friction=0.2)])
    spec = world.build_world(scn)
    path = world.export_mjcf(spec, tmp_path / "world.xml")
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.nu == 2 * n
    assert int((m.jnt_type == mujoco.mjtJoint.mjJNT_FREE).sum()) == n
    assert m.body("R2/chassis").id > 0 and m.actuator("R1/wheel_left").id >= 0
    assert m.opt.timestep == pytest.approx(0.002)
    d = mujoco.MjData(m)
    mujoco.mj_step(m, d, 10)
    assert np.isfinite(d.qpos).all()


def test_identical_runs_identical_arrays():
    def run():
        scn = make_scenario([("A", (0, 0, 0)), ("B", (0, 1.5, 0.3))], duration=1.0)
        phys, _, series, _ = drive(scn, lambda k, s: [[0.8, 0.3], [0.5, -0.4]])
        return phys, series

    (p1, s1), (p2, s2) = run(), run()
    assert np.array_equal(p1, p2)
    assert s1.keys() == s2.keys()
    for key in s1:
        assert np.array_equal(s1[key], s2[key]), key


def test_mixed_fleet_dimensions():
    scn = make_scenario([("P", (0, 0, 0), "p3dx"), ("B", (0, 2, 0), "burger")], duration=2.0)
    phys, kin, series, be = drive(scn, lambda k, s: [[0.2, 0.0], [0.2, 0.0]])
    ix = be.index
    for i, name in enumerate(("p3dx", "burger")):
        pre = PRESETS[name]
        assert ix.wheel_radius[i] == pytest.approx([pre.wheel_radius] * 2)
        assert ix.wheel_y[i] == pytest.approx([-pre.track / 2, pre.track / 2])
        box = be.model.geom_size[ix.chassis_geom[i]]
        assert box[:2] == pytest.approx([pre.length / 2, pre.width / 2])
        assert be.model.body_subtreemass[ix.chassis[i]] == pytest.approx(pre.mass)
        assert be.model.actuator_ctrlrange[ix.actuator[i, 0], 1] == pytest.approx(pre.omega_max)
        assert phys[-1, i, 2] == pytest.approx(0.0, abs=1e-3)
    assert np.hypot(*(phys[-1, :, :2] - kin[-1, :, :2]).T).max() < 0.01  # each with its own r, b


def test_overrides_payload_radius_error_torque():
    scn = make_scenario([("A", (0, 0, 0)), ("B", (0, 2, 0))], duration=3.0,
                        overrides={"A": dict(payload=5.0, wheel_radius_error=0.05, motor_torque=2.5)})
    phys, kin, series, be = drive(scn, lambda k, s: [[0.5, 0.0], [0.5, 0.0]])
    ix = be.index
    assert be.model.body_subtreemass[ix.chassis[0]] == pytest.approx(14.0)
    assert ix.wheel_radius[0, 0] == pytest.approx(0.0975 * 1.05)
    assert ix.torque[0] == pytest.approx([2.5, 2.5])
    travelled = phys[-1, :, 0] / kin[-1, :, 0]
    assert travelled[0] == pytest.approx(1.05, abs=0.005)  # real wheels 5 % larger: 5 % farther
    assert travelled[1] == pytest.approx(1.0, abs=0.005)


# --- recording -------------------------------------------------------------------------------------


def test_robot_contacts_recorded():
    scn = make_scenario([("A", (0, 0, 0)), ("B", (1.2, 0, math.pi)), ("C", (0, 5, 0))], duration=2.0)
    phys, kin, series, _ = drive(scn, lambda k, s: [[0.5, 0], [0.5, 0], [0.5, 0]])
    touching = series["contacts"] > 0
    assert touching.any() and not touching[:50].any()
    k = int(np.flatnonzero(touching)[0])
    assert list(series["contact_with"][k]) == [1, 0, -1]
    assert series["contacts"].max() == 1


def test_latency_delays_wheel_targets():
    scn = make_scenario(duration=0.5, latency_ticks=3)
    phys, kin, series, _ = drive(scn, lambda k, s: [[1.0, 0.0]])
    target = series["wheel_target"][:, 0, 0]
    assert np.all(target[:4] == 0.0)
    assert target[4] == pytest.approx(0.01 / 0.0975)  # the first ramp step, issued at t_0, reaches the motors at t_3


def test_wheel_energy_is_the_integral_of_motor_power_at_the_physics_rate():
    """wheel_energy = Σ ∫ |τ q̇| dt over physics steps, not over control ticks: every tick starts
    with a torque transient (the new speed target) that a tick-rate sum of τ·ω misses."""
    scn = make_scenario(duration=3.0)  # from rest to 1 m/s (the 1 m/s² ramp), then cruise
    command = np.array([[1.0, 0.0]])
    _, _, series, be = drive(scn, lambda k, s: command)
    recorded = series["wheel_energy"]
    assert (recorded[0] == 0).all() and (recorded >= 0).all()

    # reference: the same run stepped one physics step at a time, power summed after every step
    ref = PhysicsBackend(scn)
    ref.reset()
    m, d, ix = ref.model, ref.data, ref.index
    limiter = Limiter(scn.fleet_limits, scn.control_dt)
    omega_prev, per_tick = np.zeros((1, 2)), np.zeros((scn.ticks + 1, 2))
    for k in range(1, scn.ticks + 1):
        _, omega, _ = limiter(command, omega_prev)
        omega_prev = omega.copy()
        ref.fleet.write_targets(omega)
        for _ in range(ref.nstep):
            mujoco.mj_step(m, d)  # d.actuator_force: the torque of this step; d.qvel: the speed after it
            per_tick[k] += np.abs(d.actuator_force[ix.actuator[0]] * d.qvel[ix.wheel_v[0]]) * m.opt.timestep
        ref._ticks += 1
        assert ref.fleet.read_truth() == HEALTHY
    np.testing.assert_allclose(recorded[:, 0], per_tick, rtol=1e-9, atol=1e-15)

    # and it pays for what the robot gained: ½ m v² plus the wheels' and motors' rotation
    v = float(np.hypot(*d.qvel[ix.free_v[0, :2]]))
    rotor = m.body_inertia[m.dof_bodyid[ix.wheel_v[0]], 1] + m.dof_armature[ix.wheel_v[0]]  # about the axle
    kinetic = 0.5 * PRESETS["p3dx"].mass * v**2 + float(np.sum(0.5 * rotor * d.qvel[ix.wheel_v[0]] ** 2))
    total = float(recorded.sum())
    assert v == pytest.approx(1.0, abs=1e-3) and kinetic < total < 1.5 * kinetic  # measured 1.22
    tick_rate = float(np.sum(np.abs(series["wheel_torque"][1:] * series["wheel_speed"][1:])) * scn.control_dt)
    assert tick_rate < kinetic  # the tick-rate sum would claim less work than the energy gained


def test_series_shapes():
    scn = make_scenario([("A", (0, 0, 0)), ("B", (0, 2, 0))], duration=0.1)
    be = PhysicsBackend(scn)
    s = be.series()
    assert s["wheel_speed"][0] == (2, 2) and s["slip_lat"][0] == (2,) and s["contacts"][0] == ()
    assert s["qpos"][0] == (be.model.nq,)
    assert "true_pose" not in s
    state = be.reset()
    assert state.pose == pytest.approx(np.array([[0, 0, 0], [0, 2, 0]]), abs=1e-9)


# --- failure modes ---------------------------------------------------------------------------------


def test_timestep_must_divide_control_dt():
    assert steps_per_tick(0.01, 0.002) == 5
    with pytest.raises(ValueError, match="whole number"):
        steps_per_tick(0.01, 0.003)


def test_absurd_timestep_diverges():
    scn = make_scenario(duration=2.0, control_dt=0.1, timestep=0.1)
    with pytest.raises(Diverged):
        drive(scn, lambda k, s: [[1.0, 0.5]])


def test_nan_command_diverges():
    scn = make_scenario(duration=1.0)
    with pytest.raises(Diverged, match="MuJoCo warning"):
        drive(scn, lambda k, s: [[np.nan, 0.0]] if k == 10 else [[0.5, 0.0]])


def test_a_diverging_scenario_exits_3_with_one_line_and_readable_partial_results(tmp_path):
    """SPEC §8.2: a 0.1 s physics timestep cannot hold the robots on the floor. The run stops with
    `error: physics diverged at t=… (…)`, exit 3, and the ticks up to the failure written."""
    out = tmp_path / "run"
    rc, _, err = run_cli(["run", SCENARIOS / "paper_example1_consensus.yaml", "--backend", "physics", "--quiet",
                          "--set", "control_dt=0.1", "--set", "physics.timestep=0.1", "--out", out], cwd=tmp_path)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 3 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("error: physics diverged at t=0.100 s (") and "left the floor" in lines[0]
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "diverged" and m["ticks_completed"] == 1  # t_0 was complete when t_1 failed
    with np.load(out / "results.npz", allow_pickle=False) as z:
        assert z["t"].tolist() == [0.0] and z["qpos"].shape[0] == 1
        for key in z.files:
            if z[key].dtype.kind == "f":
                assert np.isfinite(z[key]).all(), key


def test_divergence_mid_run_keeps_every_tick_before_it(monkeypatch):
    """The ticks recorded before the backend failed are in the result, and nothing after them."""
    from mjformation.simulate import simulate

    sc = scenario_mod.from_dict(dict(
        name="mid-run", duration=1.0, control_dt=0.01,
        robots=[dict(name="A", pose=[0, 0, 0]), dict(name="B", pose=[0, 1.5, 0.3])],
        leader=dict(robot="A", inputs=[[0, 0.5, 0.2]]), graph=dict(edges=[["A", "B"]]),
        controller=dict(type="consensus")))
    full = simulate(sc, "physics").arrays
    advance = PhysicsBackend.advance

    def failing(self, applied, omega):
        if self._ticks == 30:
            raise Diverged(0.31, "injected")
        return advance(self, applied, omega)

    monkeypatch.setattr(PhysicsBackend, "advance", failing)
    res = simulate(sc, "physics")
    assert res.status == "diverged" and res.ticks_completed == 31 and "injected" in res.error
    for key, value in res.arrays.items():
        if key != "names":
            assert len(value) == 31, key
            np.testing.assert_array_equal(value, full[key][:31], err_msg=key)


def test_state_read_is_exact_for_a_tilted_chassis():
    """Heading = direction of the chassis x axis on the floor, w = world yaw rate (R ω_body)_z."""
    be = PhysicsBackend(make_scenario(duration=0.1))
    be.reset()
    rng = np.random.default_rng(1)
    q = np.array([math.cos(0.4), 0, 0, math.sin(0.4)]) + 0.02 * rng.normal(size=4)
    q /= np.linalg.norm(q)
    omega = rng.normal(size=3)
    adr = be.index.free_q[0, 3]
    be.data.qpos[adr:adr + 4] = q
    be.data.qvel[be.index.free_v[0, 3]:be.index.free_v[0, 3] + 3] = omega
    assert be.fleet.read_truth() == HEALTHY
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    R = R.reshape(3, 3)
    assert be.true_pose[0, 2] == pytest.approx(math.atan2(R[1, 0], R[0, 0]), abs=1e-12)
    assert be.true_vel[0, 1] == pytest.approx((R @ omega)[2], abs=1e-12)


def test_wheel_speed_is_one_row_per_robot_read_from_the_wheel_joints():
    robots = [(f"R{i}", (0.0, 2.0 * i, 0.0), None, 0.3 + 0.1 * i) for i in range(5)]
    be = PhysicsBackend(make_scenario(robots=robots, duration=0.1))
    be.reset()
    be.advance(np.zeros((5, 2)), np.tile([[4.0, 2.0]], (5, 1)))
    got = be.wheel_speed()
    assert got.shape == (5, 2)
    np.testing.assert_array_equal(got, be.data.qvel[be.index.wheel_v])
