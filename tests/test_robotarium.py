"""The Robotarium front end: the gritsbot preset, the Robotarium API of both rps
releases, `mjformation robotarium SCRIPT.py`, sensors and the report."""

from __future__ import annotations

import numpy as np
import pytest

from mjformation import api
from mjformation.robot import PRESETS

GRITSBOT_SCENARIO = {
    "name": "gritsbot-consensus", "duration": 4.95, "control_dt": 0.033, "robot": "gritsbot",
    "robots": [{"name": "L0", "pose": [0, 0.3, 0.5]}, {"name": "F1", "pose": [0.3, 0.3, 0]},
               {"name": "F2", "pose": [0, 0, 3.0]}],
    "leader": {"robot": "L0", "reference": {"speed": 0.15, "heading": 0.7}},
    "graph": {"edges": [["L0", "F1"], ["L0", "F2"]]},
    "controller": {"type": "consensus"}, "physics": {"timestep": 0.00165},
}


def test_gritsbot_preset_has_the_published_figures():
    p = PRESETS["gritsbot"]
    assert (p.wheel_radius, p.track, p.length, p.width, p.max_speed) == (0.016, 0.11, 0.11, 0.11, 0.2)
    assert p.omega_max == pytest.approx(12.5)  # rps's MAX_WHEEL_VELOCITY = 0.2 / 0.016


def test_gritsbot_world_has_its_dimensions():
    from mjformation.world import WorldIndex, build_world

    sc = api.load(GRITSBOT_SCENARIO)
    model = build_world(sc).compile()
    ix = WorldIndex(model, sc.names)
    assert model.geom_size[ix.chassis_geom[0], :2] == pytest.approx([0.055, 0.055])  # 0.11 m square
    assert ix.wheel_radius[0] == pytest.approx([0.016, 0.016])
    assert ix.wheel_y[0] == pytest.approx([-0.055, 0.055])
    assert model.body_subtreemass[ix.chassis[0]] == pytest.approx(0.25)
    assert model.actuator_ctrlrange[ix.actuator[0, 0], 1] == pytest.approx(12.5)


def test_gritsbot_runs_an_ordinary_scenario_on_both_backends():
    sc = api.load(GRITSBOT_SCENARIO)
    kin = api.run(sc, backend="kinematic", write=False)
    phys = api.run(sc, backend="physics", write=False)
    assert kin.result.status == phys.result.status == "complete"
    pk, pp = kin.result.arrays["pose"], phys.result.arrays["pose"]
    assert pk.shape == pp.shape == (151, 3, 3)
    # the consensus brought the headings together on both backends ...
    assert kin.metrics["heading_disagreement"] < 0.05 and phys.metrics["heading_disagreement"] < 0.05
    # ... and a 0.25 kg GRITSbot at 0.15 m/s, μ = 1, tracks the ideal unicycle to a millimetre
    assert np.hypot(*(pp[..., :2] - pk[..., :2]).transpose(2, 0, 1)).max() < 1e-3
    assert np.abs(phys.result.arrays["wheel_speed"]).max() <= 12.5 + 1e-6


# --- scripts ------------------------------------------------------------------------------------

import json  # noqa: E402
import os  # noqa: E402
import random  # noqa: E402
import runpy  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

from mjformation import MjformationNote, results  # noqa: E402
from mjformation.cli import main  # noqa: E402
from mjformation.robotarium import Robotarium, RobotariumError  # noqa: E402
from mjformation.robotarium import constants as C  # noqa: E402
from mjformation.robotarium.errors import Tally, count  # noqa: E402

from helpers import cli_env  # noqa: E402

rps_robotarium = pytest.importorskip("rps.robotarium", reason="the test extra robotarium-python-simulator")

SCRIPTS = Path(__file__).resolve().parents[1] / "examples" / "robotarium"
ROOT = Path(__file__).resolve().parents[1]
DT = C.TIME_STEP
# iterations per script (arguments after --): short runs, still long enough to converge or collide
SCRIPT_ARGS = {"consensus": ["200"], "leader_follower": ["300"], "go_to_pose": []}


def robotarium_cli(capsys, script, *options, args=()):
    """`mjformation robotarium SCRIPT options -- args` in this process: (exit code, stdout, stderr)."""
    code = main(["robotarium", str(script), *options, "--", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


class _RpsCurrentOnPypi(rps_robotarium.Robotarium):
    """The PyPI rps (its own Euler step and checks) accepting a current-release script: the newer
    keywords are dropped, `debug()` is `call_at_scripts_end()`, and no figure (the PyPI figure code
    does not run on this matplotlib)."""

    MAX_LINEAR_VELOCITY = C.MAX_LINEAR_VELOCITY

    def __init__(self, number_of_robots=-1, show_figure=True, sim_in_real_time=True,
                 initial_conditions=np.array([]), **current_release_keywords):
        super().__init__(number_of_robots, False, sim_in_real_time, initial_conditions)

    def debug(self):
        self.call_at_scripts_end()


def rps_reference(script: Path, args=()):
    """Run `script` on rps itself (the PyPI wheel, seed 0): the poses (K, 3, N) and commands
    (K, 2, N) it checked at each of its K steps."""
    poses, cmds = [], []

    class Recording(_RpsCurrentOnPypi):
        def step(self):
            poses.append(np.array(self.poses, dtype=float))
            cmds.append(np.array(self.velocities, dtype=float))
            return super().step()

    saved, saved_argv = rps_robotarium.Robotarium, sys.argv
    rps_robotarium.Robotarium = Recording
    try:
        random.seed(0)
        np.random.seed(0)
        sys.argv = [str(script), *args]
        runpy.run_path(str(script), run_name="__main__")
    finally:
        rps_robotarium.Robotarium, sys.argv = saved, saved_argv
    return np.array(poses), np.array(cmds)


@pytest.fixture(scope="module")
def script_runs(tmp_path_factory):
    """Every script on both backends (defaults: gritsbot limits, μ = 1), via the command line."""
    out = tmp_path_factory.mktemp("scripts")
    runs = {}
    for name, args in SCRIPT_ARGS.items():
        for backend in ("kinematic", "physics"):
            d = out / f"{name}-{backend}"
            code = main(["robotarium", str(SCRIPTS / f"{name}.py"), "--backend", backend, "--out", str(d), "--", *args])
            assert code == 0, (name, backend)
            runs[name, backend] = results.load(d)
    return runs


@pytest.mark.parametrize("name", sorted(SCRIPT_ARGS))
@pytest.mark.parametrize("backend", ["kinematic", "physics"])
def test_scripts_run_unmodified_on_both_backends(script_runs, name, backend):
    run = script_runs[name, backend]
    m = run.metrics
    assert m["status"] == "complete" and run.backend == backend
    block = m["robotarium"]
    iterations = block["iterations"]
    assert iterations > 0 and m["ticks_completed"] == iterations + 1  # the state after the last step too
    assert block["testbed_time_s"] == pytest.approx(iterations * DT)
    assert block["report"] == "debug"  # the examples print rps 2.1's report
    a = run.arrays
    for key in ("t", "names", "pose", "cmd", "applied", "vel", "saturated"):
        assert key in a
    assert ("qpos" in a) == ("wheel_torque" in a) == (backend == "physics")
    assert np.allclose(np.diff(a["t"]), DT)
    assert run.scenario.robot == "gritsbot" and run.scenario.control_dt == DT


def test_consensus_gathers_the_robots(script_runs):
    for backend in ("kinematic", "physics"):
        p = script_runs["consensus", backend].arrays["pose"]
        spread = lambda k: np.ptp(p[k, :, :2], axis=0).max()  # noqa: E731
        assert spread(-1) < 0.5 * spread(0)


def test_go_to_pose_reaches_its_goals(script_runs):
    goals = np.array([[0.8, -0.8, 0.0], [0.5, 0.0, -0.6]])
    for backend in ("kinematic", "physics"):
        p = script_runs["go_to_pose", backend].arrays["pose"][-1]
        assert np.hypot(*(p[:, :2].T - goals)).max() < 0.06


def test_physics_at_friction_one_stays_within_5_mm_of_kinematic_until_robots_touch(script_runs):
    """The same script, closed loop, on a 0.25 kg GRITSbot at μ = 1 and on the ideal unicycle (both
    with the gritsbot limits): until two chassis touch, the robots are at most 5 mm apart at any
    tick (measured: 0.7–0.85 mm). The consensus gathers all robots at one point, where the physical
    robots meet and push each other (the kinematic ones overlap, which rps counts as collisions)."""
    for name in SCRIPT_ARGS:
        pk = script_runs[name, "kinematic"].arrays["pose"]
        phys = script_runs[name, "physics"]
        pp = phys.arrays["pose"]
        n = min(len(pk), len(pp))
        touching = np.flatnonzero(phys.arrays["contacts"][:n] > 0)
        until = touching[0] if len(touching) else n
        dev = np.hypot(*(pp[:until, :, :2] - pk[:until, :, :2]).transpose(2, 0, 1))
        assert dev.max() < 5e-3, name
        assert (len(touching) > 0) == (name == "consensus"), name
    kin = script_runs["consensus", "kinematic"].metrics
    assert kin["min_separation"]["distance"] < C.ROBOT_DIAMETER and kin["robotarium"]["errors"]["collision"] > 0


def test_scenario_yaml_replays_the_run_exactly(script_runs, tmp_path):
    """`mjformation run RUN/scenario.yaml` sends the recorded raw commands through the same limits."""
    for backend in ("kinematic", "physics"):
        run = script_runs["leader_follower", backend]
        again = api.run(api.load(Path(run.path) / "scenario.yaml"), backend=backend, out=tmp_path / backend)
        for key in ("pose", "cmd", "applied"):
            assert np.array_equal(again.result.arrays[key], run.arrays[key]), (backend, key)


# --- against rps's own Euler simulation -----------------------------------------------------------


def euler_bound(applied: np.ndarray) -> np.ndarray:
    """B_k (K+1, N): the accumulated difference between rps's Euler step and the exact arc.

    For a held (v, w) over dt from heading θ, the exact displacement is v dt sinc(φ) e^{i(θ+φ)},
    φ = w dt/2 (SPEC §3), Euler's v dt e^{iθ}; their difference has length
    v dt |sinc(φ) e^{iφ} − 1| ≤ |v| |w| dt²/2 (|sinc φ e^{iφ} − 1|² = 1 − 2 sin φ cos φ/φ + sin²φ/φ²
    ≤ φ²), and the heading θ + w dt is the same. With the same commands, errors add up:
    |p_k − p̂_k| ≤ B_k = Σ_{j<k} |v_j w_j| dt²/2."""
    local = np.abs(applied[:, :, 0] * applied[:, :, 1]) * DT * DT / 2.0
    return np.concatenate([np.zeros((1, local.shape[1])), np.cumsum(local[:-1], axis=0)])


def test_sinc_bound_of_one_euler_step():
    phi = np.linspace(-0.5, 0.5, 2001)  # |w| dt / 2 ≤ 0.06 at the Robotarium's limits
    gap = np.abs(np.sinc(phi / np.pi) * np.exp(1j * phi) - 1.0)
    assert (gap <= np.abs(phi) + 1e-15).all()


@pytest.fixture(scope="module")
def unlimited_runs(tmp_path_factory):
    """Every script on rps itself and on the kinematic backend with `limits=none` (the ideal
    unicycle without wheel limits, as rps's) — the scripts keep |v| ≤ 0.2 m/s and |w| ≤ π rad/s, so
    rps's own clipping never acts."""
    out = tmp_path_factory.mktemp("unlimited")
    runs = {}
    for name, args in SCRIPT_ARGS.items():
        d = out / name
        assert main(["robotarium", str(SCRIPTS / f"{name}.py"), "--backend", "kinematic", "--out", str(d),
                     "--set", "limits=none", "--", *args]) == 0
        runs[name] = (results.load(d), *rps_reference(SCRIPTS / f"{name}.py", args))
    return runs


@pytest.mark.parametrize("name", sorted(SCRIPT_ARGS))
def test_rps_commands_on_the_kinematic_backend_stay_within_the_euler_bound(unlimited_runs, name):
    """rps's own commands of its own run, replayed on mjformation's Robotarium (kinematic, no
    limits): every position is within B_k of rps's Euler pose, every heading equal."""
    _, P, U = unlimited_runs[name]
    r = Robotarium(number_of_robots=P.shape[2], show_figure=False, initial_conditions=P[0].copy(),
                   backend="kinematic", overrides=["limits=none"])
    poses = [r.get_poses()]
    for u in U[:-1]:
        r.set_velocities(np.arange(P.shape[2]), u)
        r.step()
        poses.append(r.get_poses())
    mine = np.array(poses)
    B = euler_bound(U.transpose(0, 2, 1))
    d = np.hypot(*(mine[:, :2] - P[:, :2]).transpose(1, 0, 2))
    assert (d <= B + 1e-12).all()
    assert d.max() > 0 or B.max() == 0  # the two integrations do differ
    assert np.abs(np.angle(np.exp(1j * (mine[:, 2] - P[:, 2])))).max() < 1e-9


@pytest.mark.parametrize("name", sorted(SCRIPT_ARGS))
def test_script_on_kinematic_matches_rps_within_the_accumulated_euler_bound(unlimited_runs, name):
    """The script itself, closed loop, on both. Each step injects at most |v w| dt²/2 of
    Euler-vs-arc difference per robot; the controllers pass it on between robots (a follower reacts
    to its leader's error), so the bound is the fleet's: no robot is ever farther from its rps pose
    than Σ_i B_K,i, the whole run's injected discrepancy (measured: 0.16–0.49 of it). Headings are
    not bounded: go_to_pose's hybrid law may switch modes a tick apart on the two."""
    run, P, U = unlimited_runs[name]
    mine = run.arrays["pose"].transpose(0, 2, 1)
    K = min(len(mine), len(P))  # go_to_pose's loop test reads rps's live poses: it may stop a step earlier
    d = np.hypot(*(mine[:K, :2] - P[:K, :2]).transpose(1, 0, 2))
    B = euler_bound(run.arrays["applied"])[:K]
    assert d.max() <= B[-1].sum()
    assert abs(len(mine) - 1 - len(P)) <= 2


# --- the Robotarium's error counts ----------------------------------------------------------------


def test_report_counts_the_errors_rps_counts_on_the_same_trajectory(capsys, tmp_path):
    """errors.py leaves the arena, over-commands the wheels and drives one robot into another. Its
    kinematic trajectory, checked by rps's own validation (the PyPI wheel's _validate on the same
    poses and commands), gives the counts of mjformation's report."""
    code, out, _ = robotarium_cli(capsys, SCRIPTS / "errors.py", "--backend", "kinematic", "--out", str(tmp_path / "e"))
    assert code == 0
    run = results.load(tmp_path / "e")
    pose, cmd = run.arrays["pose"], run.arrays["cmd"]
    K = run.metrics["robotarium"]["iterations"]
    ref = rps_robotarium.Robotarium(number_of_robots=3, show_figure=False, initial_conditions=np.zeros((3, 3)))
    errors: dict = {}
    for k in range(K):
        p = pose[k].T.copy()
        p[2] = np.arctan2(np.sin(p[2]), np.cos(p[2]))
        ref.poses = p
        ref.set_velocities(np.arange(3), cmd[k].T.copy())
        errors = ref._validate(errors)
    expected = {"boundary": errors.get("boundary", 0), "collision": errors.get("collision", 0),
                "actuator": errors.get("actuator", 0)}
    got = run.metrics["robotarium"]["errors_by_release"]["pypi"]
    assert got == expected
    assert got["boundary"] > 0 and got["collision"] > 0 and got["actuator"] == K  # r0 always over-commands
    assert run.metrics["robotarium"]["errors"] == run.metrics["robotarium"]["errors_by_release"]["2.x"]  # debug()
    assert "iterations with robots outside the arena boundaries" in out


def test_current_release_rules():
    """The current release: collision centres 0.025 m ahead, within 0.135 m; one boundary error per
    iteration; the wheel check with the 0.11 m axle, on the commands as set."""
    facing = np.array([[0.0, 0.12], [0.0, 0.0], [0.0, np.pi]])  # centres 0.07 m apart
    away = np.array([[0.0, 0.12], [0.0, 0.0], [np.pi, 0.0]])  # centres 0.17 m apart
    still = np.zeros((2, 2))
    assert count(C.CURRENT, facing, still)[1] == 1 and count(C.CURRENT, away, still)[1] == 0
    assert count(C.PYPI, facing, still)[1] == 0  # PyPI: axle midpoints 0.12 m > 0.11 m
    out = np.array([[2.0, -2.0], [0.0, 0.0], [0.0, 0.0]])
    assert count(C.CURRENT, out, still)[0] == 1 and count(C.PYPI, out, still)[0] == 2
    w = 2 * (C.MAX_WHEEL_VELOCITY * C.WHEEL_RADIUS) / 0.1075  # a turn between the two axles' limits
    spin = np.array([[0.0, 0.0], [w, 0.0]])
    assert count(C.CURRENT, away, spin)[2] == 1 and count(C.PYPI, away, spin)[2] == 0


def test_current_release_holds_the_thresholded_command():
    """rps 2.x thresholds the wheels in step() and keeps that command: a command set once counts
    one actuator error; PyPI keeps its (clipped) command and counts every iteration."""
    tally = Tally(1)
    tally.set([0], np.array([[0.2], [1.0]]))  # (0.2 ± 0.055)/0.016 = 15.9 rad/s
    pose = np.zeros((3, 1))
    for _ in range(5):
        tally.step(pose)
    assert tally.errors("2.x")["actuator"] == 1 and tally.errors("pypi")["actuator"] == 5


# --- the API --------------------------------------------------------------------------------------


def _still(r, n):
    x = r.get_poses()
    r.set_velocities(np.arange(n), np.zeros((2, n)))
    r.step()
    return x


def test_get_poses_and_step_must_alternate_with_a_clear_error():
    r = Robotarium(number_of_robots=2, show_figure=False, backend="kinematic")
    with pytest.raises(RobotariumError, match="get_poses"):
        r.step()
    r.get_poses()
    with pytest.raises(RobotariumError, match="once per step"):
        r.get_poses()
    r.step()
    r.get_poses()  # allowed again after step()


@pytest.mark.parametrize("kwargs, match", [
    ({"number_of_robots": 0}, "between 1 and 50"),
    ({"number_of_robots": 2.0}, "must be an int"),
    ({"number_of_robots": 2, "show_figure": 1}, "True or False"),
    ({"number_of_robots": 2, "initial_conditions": np.zeros((2, 2))}, "3 × 2"),
    ({"number_of_robots": 2, "use_distance_sensor": True}, "did you mean 'use_distance_sensors'"),
    ({"number_of_robots": 2, "obstacles": np.zeros((2, 2))}, "M × 2 × 2"),
])
def test_constructor_refuses_what_rps_refuses(kwargs, match):
    with pytest.raises(RobotariumError, match=match):
        Robotarium(backend="kinematic", **kwargs)


def test_set_velocities_checks_shape_ids_and_finiteness():
    r = Robotarium(number_of_robots=2, show_figure=False, backend="kinematic")
    with pytest.raises(RobotariumError, match="do not fit"):
        r.set_velocities(np.arange(2), np.zeros((3, 2)))
    with pytest.raises(RobotariumError, match="ids"):
        r.set_velocities([5], np.zeros((2, 1)))
    with pytest.raises(RobotariumError, match="non-finite"):
        r.set_velocities(np.arange(2), np.array([[0.1, np.nan], [0.0, 0.0]]))
    r.set_velocities([1], np.array([[0.1], [0.2]]))  # a subset of the robots: the others keep theirs
    assert r.velocities.tolist() == [[0.0, 0.1], [0.0, 0.2]]


def test_attributes_of_both_releases():
    r = Robotarium(number_of_robots=3, show_figure=False, backend="kinematic")
    assert r.time_step == r.TIME_STEP == 0.033
    assert r.boundaries == [-1.6, -1.0, 3.2, 2.0] and r.BOUNDARIES.tolist() == [-1.6, 1.6, -1.0, 1.0]
    assert r.robot_diameter == 0.11 and r.max_linear_velocity == r.MAX_LINEAR_VELOCITY == 0.2
    assert r.number_of_robots == 3 and r.max_wheel_velocity == pytest.approx(12.5)
    assert r.figure == [] and r.axes == []  # no figure asked for: PyPI's empty lists
    x = r.get_poses()
    assert x.shape == (3, 3) and (np.abs(x[2]) <= np.pi).all()


def test_show_figure_draws_with_agg_and_follows_the_robots():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    r = Robotarium(number_of_robots=1, show_figure=True, backend="kinematic", initial_conditions=np.zeros((3, 1)))
    assert isinstance(r.figure.canvas, FigureCanvasAgg) and r.axes in r.figure.axes
    r.axes.scatter([0.5], [0.5])  # scripts draw their own markers on it
    for _ in range(10):
        x = r.get_poses()
        r.set_velocities([0], np.array([[0.2], [0.0]]))
        r.step()
    square = r._arena_figure.robots[0]
    assert square.xy[0] == pytest.approx(r.get_poses()[0, 0])
    import io

    r.figure.savefig(io.BytesIO(), format="png")


def test_python_api_save_writes_a_run_directory(tmp_path):
    r = Robotarium(number_of_robots=2, show_figure=False, backend="physics",
                   initial_conditions=np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 0.0]]))
    for _ in range(15):
        x = r.get_poses()
        r.set_velocities(np.arange(2), np.array([[0.1, 0.1], [0.0, 0.5]]))
        r.step()
    path = r.save(tmp_path / "api")
    run = results.load(path)
    assert run.backend == "physics" and run.metrics["robotarium"]["iterations"] == 15
    assert run.arrays["pose"].shape == (16, 2, 3)
    with pytest.raises(RobotariumError, match="finished"):
        r.get_poses()


# --- sensors --------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["kinematic", "physics"])
def test_distance_sensors_read_a_wall_and_a_robot_at_known_distances(backend):
    """r0 faces the east wall, r1 and r2 face each other; the front sensor sits 0.05 m ahead of the robot
    centre, which is 0.01 m ahead of the axle. Readings: the truth within rps's noise model."""
    ic = np.array([[1.0, -1.0, -0.4], [0.5, -0.5, -0.5], [0.0, 0.0, np.pi]])
    with warnings.catch_warnings():  # on kinematic the walls are sensed only, which a note says
        warnings.filterwarnings("ignore", "arena=walls", MjformationNote)
        r = Robotarium(number_of_robots=3, show_figure=False, initial_conditions=ic, backend=backend,
                       use_distance_sensors=True, arena="walls", seed=3)
    reads = np.array([(_still(r, 3), r.get_distances())[1] for _ in range(100)])  # (100, 7, N)
    wall = 1.6 - (1.0 + 0.06)  # 0.54 m
    robot = (-0.4 - 0.055) - (-1.0 + 0.06)  # r2 faces r1: its chassis front, 0.485 m
    truth = r.session.true_distances
    assert truth[3, 0] == pytest.approx(wall, abs=1e-3) and truth[3, 1] == pytest.approx(robot, abs=1e-3)
    front = reads[:, 3, :2]
    valid = front >= 0
    assert np.isnan(reads).sum() == 0 and (reads <= C.DISTANCE_RANGE).all()
    assert 0.0 < (~valid).mean() < 0.12  # rps's 3.5 % dropout
    for i, d in enumerate((wall, robot)):
        ok = front[valid[:, i], i]
        assert abs(np.median(ok) - d) < 0.01  # σ = 3 % of d ≈ 1.5 cm per reading
        assert np.mean(np.abs(ok - d) < 4 * C.DISTANCE_ERROR * d) > 0.95
    assert (reads[:, 0, 0] == -1).all()  # r0's rear sensor: nothing within 1.2 m


def test_distances_are_nan_without_distance_sensors_as_rps():
    r = Robotarium(number_of_robots=1, show_figure=False, backend="kinematic")
    assert np.isnan(r.get_distances()).all() and r.get_distances().shape == (7, 1)


@pytest.mark.parametrize("backend", ["kinematic", "physics"])
def test_encoders_count_the_wheel_revolutions_of_a_straight_run(backend):
    r = Robotarium(number_of_robots=1, show_figure=False, initial_conditions=np.array([[-0.5], [0.0], [0.0]]),
                   backend=backend)
    for _ in range(100):
        x = r.get_poses()
        r.set_velocities([0], np.array([[0.15], [0.0]]))
        r.step()
    travelled = r.get_poses()[0, 0] - (-0.5)
    counts = r.get_encoders()
    expected = travelled / C.WHEEL_RADIUS * C.COUNTS_PER_RADIAN  # wheel revolutions × 2810.4 counts
    assert counts.dtype == np.int32 and counts.shape == (2, 1)
    # noise: 0.25 √n counts per step (n ≈ 138), ± 0.5 rounding: σ ≈ 30 counts over 100 steps
    assert np.abs(counts[:, 0] - expected).max() < 150 and expected > 10_000
    gyro = r.get_gyros()
    assert abs(gyro[2, 0]) < 0.02


@pytest.mark.parametrize("backend", ["kinematic", "physics"])
def test_gyro_accelerometer_and_orientation_of_a_turn_in_place(backend):
    r = Robotarium(number_of_robots=1, show_figure=False, initial_conditions=np.zeros((3, 1)), backend=backend)
    for _ in range(40):
        x = r.get_poses()
        r.set_velocities([0], np.array([[0.0], [1.0]]))
        r.step()
    assert r.get_gyros()[2, 0] == pytest.approx(1.0, abs=0.02)
    acc = r.get_accelerations()[:, 0]
    assert acc[2] == pytest.approx(-9.81, abs=0.3)  # rps's sign
    # centripetal at the IMU, 0.058 m from the axle: w² |p| ≈ 0.058 m/s²
    assert np.hypot(acc[0], acc[1]) == pytest.approx(np.hypot(*C.IMU_POSITION), abs=0.15)
    heading = np.degrees(r.get_poses()[2, 0]) % 360
    assert abs((r.get_orientations()[0] - heading + 180) % 360 - 180) < 2.0


def test_walls_stop_a_robot_on_physics_only(capsys):
    """arena=walls: on physics the wall stops the chassis at the boundary; the kinematic robot
    drives through, and both count rps's boundary errors."""
    ends = {}
    for backend in ("kinematic", "physics"):
        with warnings.catch_warnings(record=True) as said:
            warnings.simplefilter("always", MjformationNote)
            r = Robotarium(number_of_robots=1, show_figure=False, initial_conditions=np.array([[1.3], [0.0], [0.0]]),
                           backend=backend, arena="walls")
        walls_notes = [w for w in said if issubclass(w.category, MjformationNote) and "arena=walls" in str(w.message)]
        assert len(walls_notes) == (backend == "kinematic"), [str(w.message) for w in said]
        for _ in range(90):  # 3 s at 0.2 m/s: 0.6 m, past the wall at 1.6 m
            x = r.get_poses()
            r.set_velocities([0], np.array([[0.2], [0.0]]))
            r.step()
        ends[backend] = (r.get_poses()[0, 0], r.errors("pypi")["boundary"])
    assert ends["kinematic"][0] > 1.8 and ends["kinematic"][1] > 0
    assert 1.6 - 0.056 - 0.005 < ends["physics"][0] < 1.6 - 0.055 + 0.002
    assert ends["physics"][1] == 0


# --- the command line -----------------------------------------------------------------------------

STILL = """
import numpy as np
import rps.robotarium as robotarium
r = robotarium.Robotarium(number_of_robots=2, show_figure=False,
                          initial_conditions=np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 0.0]]))
"""


def _script(tmp_path, body: str, name: str = "s.py") -> Path:
    path = tmp_path / name
    path.write_text(STILL + body)
    return path


def test_failure_before_the_first_step_is_exit_2_naming_the_line(capsys, tmp_path):
    script = _script(tmp_path, "x = r.get_poses()\nr.set_velocities(np.arange(2), np.zeros((3, 2)))\n")
    code, out, err = robotarium_cli(capsys, script, "--backend", "kinematic", "--out", str(tmp_path / "o"))
    assert code == 2 and not (tmp_path / "o").exists()
    assert err.count("\n") == 1 and err.startswith("error: s.py:7: RobotariumError: set_velocities")


def test_failure_after_steps_is_exit_3_with_partial_results(capsys, tmp_path):
    body = ("for k in range(30):\n    x = r.get_poses()\n    r.set_velocities(np.arange(2), np.full((2, 2), 0.1))\n"
            "    r.step()\n    if k == 9:\n        raise ValueError('bad idea')\n")
    code, out, err = robotarium_cli(capsys, _script(tmp_path, body), "--backend", "kinematic", "--out", str(tmp_path / "o"))
    assert code == 3 and "s.py:11: ValueError: bad idea; partial results in" in err
    run = results.load(tmp_path / "o")
    assert run.metrics["status"] == "failed" and run.metrics["ticks_completed"] == 11  # and the state after
    assert run.metrics["robotarium"]["iterations"] == 10 and "s.py:11" in run.metrics["error"]


@pytest.mark.parametrize("body, message", [
    ("", "never completed a step()"),
    ("x = r.get_poses()\nx = r.get_poses()\n", "s.py:7: RobotariumError: get_poses() can be called only once"),
    ("r.step()\n", "call get_poses() before each step()"),
])
def test_misuse_is_exit_2_and_nothing_written(capsys, tmp_path, body, message):
    code, out, err = robotarium_cli(capsys, _script(tmp_path, body), "--backend", "kinematic", "--out", str(tmp_path / "o"))
    assert code == 2 and message in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("options, message", [
    (["--set", "arena=wall"], "arena: must be one of open, walls"),
    (["--set", "physics.frction=0.5"], "did you mean 'friction'"),
    (["--set", "max_time=0"], "max_time"),
    (["--backend", "kinematic", "--seed", "-1"], "--seed"),
])
def test_bad_options_are_exit_2_before_the_script_runs(capsys, tmp_path, options, message):
    script = _script(tmp_path, "open('ran', 'w').close()\n")
    code, out, err = robotarium_cli(capsys, script, *options, "--out", str(tmp_path / "o"))
    assert code == 2 and message in err and not (tmp_path / "o").exists()
    assert not Path("ran").exists()


def test_a_script_past_max_time_stops_with_exit_3_and_its_iterations(capsys, tmp_path):
    body = "for k in range(30):\n    x = r.get_poses()\n    r.step()\n"
    code, _, err = robotarium_cli(capsys, _script(tmp_path, body), "--backend", "kinematic", "--set", "max_time=0.33",
                                  "--out", str(tmp_path / "o"))
    assert code == 3 and "max_time = 0.33 s" in err
    assert results.load(tmp_path / "o").metrics["robotarium"]["iterations"] == 10


def test_missing_script_is_exit_2(capsys, tmp_path):
    code, _, err = robotarium_cli(capsys, tmp_path / "nope.py")
    assert code == 2 and "no such script" in err


def test_seed_makes_random_initial_conditions_reproducible(capsys, tmp_path):
    script = tmp_path / "rand.py"
    script.write_text("import numpy as np\nfrom rps.robotarium import Robotarium\n"
                      "r = Robotarium(number_of_robots=4, show_figure=False)\n"
                      "for _ in range(3):\n    x = r.get_poses()\n    r.step()\n")
    poses = {}
    for tag, seed in (("a", 0), ("b", 0), ("c", 1)):
        assert robotarium_cli(capsys, script, "--backend", "kinematic", "--seed", str(seed),
                              "--out", str(tmp_path / tag))[0] == 0
        poses[tag] = results.load(tmp_path / tag).arrays["pose"][0]
    assert np.array_equal(poses["a"], poses["b"]) and not np.array_equal(poses["a"], poses["c"])


def test_only_rps_robotarium_is_replaced(capsys, tmp_path):
    """Inside the script rps.robotarium is mjformation's and rps.utilities the installed rps; after
    the run the interpreter's rps.robotarium is the installed one again."""
    import rps.utilities.graph as graph

    script = tmp_path / "which.py"
    script.write_text(
        "import sys, json\nimport rps.robotarium as robotarium\nfrom rps.robotarium import Robotarium\n"
        "import rps.utilities.graph as graph\n"
        "json.dump({'class': robotarium.Robotarium.__module__, 'same': Robotarium is robotarium.Robotarium,\n"
        "           'graph': graph.__file__, 'argv': sys.argv[1:]}, open('which.json', 'w'))\n"
        "r = Robotarium(number_of_robots=1, show_figure=False)\nx = r.get_poses()\nr.step()\n")
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        code, _, _ = robotarium_cli(capsys, script, "--backend", "kinematic", "--out", "o", args=["--fast", "7"])
    finally:
        os.chdir(cwd)
    seen = json.loads((tmp_path / "which.json").read_text())
    assert code == 0 and seen["class"] == "mjformation.robotarium.robotarium" and seen["same"]
    assert seen["graph"] == graph.__file__ and seen["argv"] == ["--fast", "7"]
    assert sys.modules["rps.robotarium"] is rps_robotarium


def test_backend_both_writes_a_comparison(capsys, tmp_path):
    code, out, _ = robotarium_cli(capsys, SCRIPTS / "consensus.py", "--backend", "both", "--out", str(tmp_path / "cmp"),
                                  args=["60"])
    assert code == 0
    cmp = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert cmp["status"] == {"kinematic": "complete", "physics": "complete"}
    assert cmp["robotarium"]["physics"]["iterations"] == cmp["robotarium"]["kinematic"]["iterations"] == 60
    assert set(cmp["robots"]) == {f"r{i}" for i in range(6)}
    assert cmp["position_deviation_rms_max"] < 5e-3
    assert "What rps would count" in (tmp_path / "cmp" / "report.md").read_text()


GATED = """
import sys
sys.path.insert(0, %r)
from _gate import hold
import numpy as np
import rps.robotarium as robotarium
gate = sys.argv[1]
r = robotarium.Robotarium(number_of_robots=2, show_figure=False,
                          initial_conditions=np.array([[0.0, 0.5], [0.0, 0.0], [0.0, 0.0]]))
for k in range(1000):
    x = r.get_poses()
    r.set_velocities(np.arange(2), np.full((2, 2), 0.1))
    r.step()
    if k == 19:
        hold(gate)
""" % str(Path(__file__).resolve().parent)


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_mid_script_keeps_the_partial_run(tmp_path, sig, code):
    from _gate import wait_reached

    script = tmp_path / "gated.py"
    script.write_text(GATED)
    env = cli_env()
    proc = subprocess.Popen([sys.executable, "-m", "mjformation", "robotarium", str(script), "--backend", "kinematic",
                             "--out", str(tmp_path / "o"), "--", str(tmp_path)], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_reached(tmp_path, proc)  # the script waits at its gate
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == code, err
    run = results.load(tmp_path / "o")
    assert run.metrics["status"] == "interrupted" and run.metrics["ticks_completed"] == 21  # and the state after
    assert run.metrics["robotarium"]["iterations"] == 20 and "partial results" in err


def test_video_draws_the_arena_boundary(script_runs):
    """The arena's four sides are on the floor of every frame (dark pixels where they project)."""
    from mjformation.render import project
    from mjformation.robotarium.video import ArenaRenderer

    run = script_runs["go_to_pose", "physics"]
    with ArenaRenderer(run, width=320, height=240, fps=2, trails=False, labels=False, text=False) as fr:
        frame = fr.render(0)
        cam = fr.camera_path
        mid = np.array([[0.0, 1.0, 0.012], [1.6, 0.0, 0.012], [0.0, -1.0, 0.012], [-1.6, 0.0, 0.012]])
        uv = project(mid, cam.lookat[0], cam.distance[0], cam.azimuth[0], cam.elevation[0],
                     fovy=fr.fovy, width=320, height=240)
    assert np.isfinite(uv).all() and (uv >= 0).all() and (uv[:, 0] < 320).all() and (uv[:, 1] < 240).all()
    for u, v in uv.astype(int):
        patch = frame[max(v - 2, 0):v + 3, max(u - 2, 0):u + 3].mean(axis=2)
        assert patch.min() < 80  # a dark line; the floor is light grey
    assert frame.mean() > 120
