"""Robotarium scripts behave as on rps 2.1: its constants and axle, real-time pacing, its module's
names, set_velocities' shapes, pyplot's figure, one Robotarium per run, the script's own errors,
signals, exits and forks, and the messages of bad input.

rps 2.1 itself cannot be installed by the test extra (the package index has only the PyPI-era
wheel): the tests run scripts that need only numpy (and what the extra installs) with the class
held to rps 2.1's API (`release="2.1"`, `--set release=2.1`), and compare with rps 2.1's published
figures and formulas (its constants, its Euler step and encoder model written out below).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from mjformation import results
from mjformation.cli import main
from mjformation.robot import PRESETS
from mjformation.robotarium import Robotarium, RobotariumError
from mjformation.robotarium import constants as C
from mjformation.robotarium.runner import run_script
from mjformation.robotarium.session import Settings

from _gate import PATIENCE, wait_until

BACKENDS = ["kinematic", "physics"]
ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "robotarium"


def make(n=1, backend="kinematic", **kw):
    kw.setdefault("initial_conditions", np.array([[0.0] * n, [0.3 * i for i in range(n)], [0.0] * n]))
    return Robotarium(number_of_robots=n, backend=backend, release="2.1", **kw)


def drive(r, v, w, steps):
    """Hold (v, w) for every robot over `steps` iterations; the poses (steps + 1, 3, N) read."""
    n = r.number_of_robots
    poses = []
    for _ in range(steps):
        poses.append(r.get_poses())
        r.set_velocities(np.arange(n), np.tile(np.array([[v], [w]]), (1, n)))
        r.step()
    poses.append(r.get_poses())
    return np.array(poses)


def script(tmp_path: Path, body: str, name: str = "script.py") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(body), encoding="utf-8")
    return path


def cli(capsys, path, *options, args=()):
    code = main(["robotarium", str(path), "--set", "release=2.1", *options, "--", *args])
    out = capsys.readouterr()
    return code, out.out, out.err


# --- 1, 2: one set of GRITSbot constants, rps 2.1's -------------------------------------------------
def test_the_class_has_rps21s_constants():
    expected = {
        "TIME_STEP": 0.033, "MAX_LINEAR_VELOCITY": 0.2, "ROBOT_DIAMETER": 0.11, "WHEEL_RADIUS": 0.016,
        "BASE_LENGTH": 0.11, "COLLISION_DIAMETER": 0.135, "COLLISION_OFFSET": 0.025, "CENTER_OFFSET": 0.01,
        "ENCODER_COUNTS_PER_REVOLUTION": 28, "MOTOR_GEAR_RATIO": 100.37, "ENCODER_NOISE_STD": 0.25,
        "MAGNETOMETER_Z_AVG": -39.8594, "MAGNETOMETER_XY_AVG": 6.0712, "ORIENTATION_NOISE_STD": 0.310830,
        "MAX_WHEEL_VELOCITY": 12.5, "MAX_ANGULAR_VELOCITY": 2.0 * (0.016 / 0.11) * 12.5,
    }
    for name, value in expected.items():
        assert getattr(Robotarium, name) == pytest.approx(value), name
    assert Robotarium.IMU_ORIENTATION == pytest.approx([0.0594 - 0.00319, 0.0344628 - 0.0475, 0.0])
    assert Robotarium.GYRO_NOISE_STDS == pytest.approx([0.001663, 0.001216, 0.002372])
    assert Robotarium.ACCELEROMETER_NOISE_STDS == pytest.approx([0.012929, 0.012127, 0.052979])
    assert Robotarium.MAGNETOMETER_NOISE_STDS == pytest.approx([3.275843, 2.365798, 5.232685])
    assert Robotarium.BOUNDARIES.tolist() == [-1.6, 1.6, -1.0, 1.0]
    # the simulated robot is the one the constants describe
    p = PRESETS["gritsbot"]
    assert (p.track, p.wheel_radius, p.length, p.width, p.max_speed) == (
        Robotarium.BASE_LENGTH, Robotarium.WHEEL_RADIUS, Robotarium.ROBOT_DIAMETER, Robotarium.ROBOT_DIAMETER,
        Robotarium.MAX_LINEAR_VELOCITY)
    assert p.omega_max == Robotarium.MAX_WHEEL_VELOCITY


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_spin_beyond_the_wheels_turns_at_max_angular_velocity(backend):
    r = make(backend=backend)
    poses = drive(r, 0.0, 8.0, 60)
    theta = np.unwrap(poses[:, 2, 0])
    rate = (theta[-1] - theta[30]) / (30 * C.TIME_STEP)  # after the 0.1 s ramp of the wheels
    assert rate == pytest.approx(Robotarium.MAX_ANGULAR_VELOCITY, rel=0.02)  # rps 2.1: 3.64 rad/s


@pytest.mark.parametrize("backend", BACKENDS)
def test_encoders_count_what_the_constants_predict(backend):
    r = make(backend=backend, seed=3)
    drive(r, 0.0, 1.0, 91)  # 3 s at 1 rad/s
    counts = r.get_encoders()[:, 0]
    per_rad = Robotarium.ENCODER_COUNTS_PER_REVOLUTION * Robotarium.MOTOR_GEAR_RATIO / (2 * math.pi)
    predicted = 1.0 * Robotarium.BASE_LENGTH / 2 / Robotarium.WHEEL_RADIUS * 91 * Robotarium.TIME_STEP * per_rad
    assert predicted == pytest.approx(4613, rel=2e-3)  # ±4613 counts for 3 s
    assert counts[0] == pytest.approx(-predicted, rel=0.015) and counts[1] == pytest.approx(predicted, rel=0.015)


def _dead_reckon(counts: np.ndarray, start: np.ndarray) -> np.ndarray:
    """rps's dead-reckoning example's integration: encoder increments → wheel angles → (v, w),
    Euler with the class's constants. counts (K + 1, 2) [left, right]."""
    R = Robotarium
    per_rad = R.ENCODER_COUNTS_PER_REVOLUTION * R.MOTOR_GEAR_RATIO / (2 * math.pi)
    x = start.astype(float).copy()
    for dl, dr in np.diff(counts, axis=0) / per_rad / R.TIME_STEP:
        v, w = R.WHEEL_RADIUS * (dr + dl) / 2, R.WHEEL_RADIUS * (dr - dl) / R.BASE_LENGTH
        x += R.TIME_STEP * np.array([v * math.cos(x[2]), v * math.sin(x[2]), w])
    return x


def _rps21_simulation(commands: np.ndarray, start: np.ndarray, seed: int):
    """rps 2.1's own step for one robot (Robotarium.step: wheel clipping, Euler, encoder model),
    written out from its published formulas: final pose and encoder counts per step."""
    R = Robotarium
    rng = np.random.RandomState(seed)
    pose, enc, counts = start.astype(float).copy(), np.zeros(2), [np.zeros(2)]
    per_rad = R.ENCODER_COUNTS_PER_REVOLUTION * R.MOTOR_GEAR_RATIO / (2 * math.pi)
    for v, w in commands:
        wheels = np.clip(np.array([2 * v - R.BASE_LENGTH * w, 2 * v + R.BASE_LENGTH * w]) / (2 * R.WHEEL_RADIUS),
                         -R.MAX_WHEEL_VELOCITY, R.MAX_WHEEL_VELOCITY)
        v, w = R.WHEEL_RADIUS * wheels.sum() / 2, R.WHEEL_RADIUS * (wheels[1] - wheels[0]) / R.BASE_LENGTH
        pose += R.TIME_STEP * np.array([v * math.cos(pose[2]), v * math.sin(pose[2]), w])
        delta = wheels * R.TIME_STEP * per_rad
        enc += np.round(delta + R.ENCODER_NOISE_STD * np.sqrt(np.maximum(np.abs(delta), 1)) * rng.randn(2))
        counts.append(enc.copy())
    return pose, np.array(counts)


@pytest.mark.parametrize("backend", BACKENDS)
def test_dead_reckoning_with_the_class_constants_is_as_accurate_as_on_rps(backend):
    K = 120
    commands = np.array([[0.12, 0.9 * math.sin(0.05 * k)] for k in range(K)])
    start = np.array([0.0, 0.0, 0.3])
    r = make(backend=backend, seed=1, initial_conditions=start.reshape(3, 1))
    counts = [r.get_encoders()[:, 0]]
    for v, w in commands:
        r.get_poses()
        r.set_velocities(np.arange(1), np.array([[v], [w]]))
        r.step()
        counts.append(r.get_encoders()[:, 0])
    truth = r.get_poses()[:, 0]
    ours = np.hypot(*(_dead_reckon(np.array(counts), start) - truth)[:2])
    rps_truth, rps_counts = _rps21_simulation(commands, start, seed=1)
    on_rps = np.hypot(*(_dead_reckon(rps_counts, start) - rps_truth)[:2])
    # on rps the error is encoder noise and rounding only: a few millimetres over 4 s; here the
    # wheels ramp at 2 m/s² and (physics) roll with slip, still within 1 cm of what rps gets
    assert on_rps < 0.01
    assert ours <= on_rps + 0.01, (ours, on_rps)


# --- 3: sim_in_real_time=True paces steps to wall-clock time ------------------------------------------
class FakeClock:
    """time.time and time.sleep for a test: every time.time() call costs `work` seconds (the script's
    own computing), sleep advances the clock by what it was asked."""

    def __init__(self, work=0.002):
        self.now, self.work = 1000.0, work

    def time(self):
        self.now += self.work
        return self.now

    def sleep(self, seconds):
        self.now += max(0.0, seconds)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_wall_clock_bounded_loop_runs_as_many_iterations_as_on_rps(tmp_path, monkeypatch, backend):
    path = script(tmp_path, """
        import time
        import numpy as np
        from rps.robotarium import Robotarium
        r = Robotarium(number_of_robots=1, sim_in_real_time=True, initial_conditions=np.zeros((3, 1)))
        start = time.time()
        while time.time() - start < 4.0:
            x = r.get_poses()
            r.step()
    """)
    clock = FakeClock()
    monkeypatch.setattr(time, "time", clock.time)
    monkeypatch.setattr(time, "sleep", clock.sleep)
    run = run_script(path, backend=backend, settings=Settings(release="2.1", max_time=30))
    assert run.outcome == "finished", run.error
    rps_count = 4.0 / C.TIME_STEP  # rps 2.1 busy-waits each step to TIME_STEP: 121 iterations
    assert abs(run.robotarium.iterations - rps_count) <= 0.25 * rps_count


def test_without_sim_in_real_time_nothing_waits(monkeypatch):
    slept = []
    monkeypatch.setattr(time, "sleep", slept.append)
    r = make()
    drive(r, 0.1, 0.0, 5)
    assert slept == []
    r = make(sim_in_real_time=False)
    drive(r, 0.1, 0.0, 5)
    assert slept == []


# --- 4: the names `from rps.robotarium import *` gives ------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_the_star_import_gives_rps21s_module_names(tmp_path, backend):
    out = tmp_path / "names.json"
    path = script(tmp_path, f"""
        from rps.robotarium import *
        import json
        r = Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)))
        t0 = time.time()
        x: NDArray = r.get_poses()
        r.step()
        json.dump({{"abc": isinstance(r, ARobotarium), "time": callable(time.time),
                   "names": sorted(k for k in dir() if not k.startswith("_"))}}, open({str(out)!r}, "w"))
    """)
    run = run_script(path, backend=backend, settings=Settings(release="2.1"))
    assert run.outcome == "finished", run.error
    seen = json.loads(out.read_text())
    assert seen["abc"] and seen["time"]
    assert {"Robotarium", "ARobotarium", "np", "time", "NDArray"} <= set(seen["names"])


# --- 5: set_velocities takes the shapes rps 2.1 takes, by NumPy's rules -------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_set_velocities_broadcasts_as_rps21(backend):
    r = make(3, backend=backend)
    r.get_poses()
    r.set_velocities(np.arange(3), np.array([[0.1], [0.2]]))  # one column for every id
    assert np.array_equal(r._velocities, [[0.1] * 3, [0.2] * 3])
    r.set_velocities(np.array([1]), np.array([[0.05], [-0.3]]))
    assert r._velocities[:, 1].tolist() == [0.05, -0.3]
    with pytest.raises(RobotariumError, match="2-D"):
        r.set_velocities(1, np.array([0.05, -0.3]))  # rps 2.1 reads velocities.shape[1]: a pair fails there too
    r.set_velocities([0, 2], np.array([[0.0, 0.01], [0.0, 0.02]]))
    assert r._velocities[:, 2].tolist() == [0.01, 0.02]
    with pytest.raises(RobotariumError, match="do not fit"):
        r.set_velocities(1, np.array([[0.1], [0.2]]))  # rps 2.1: NumPy refuses (2, 1) into (2,)
    with pytest.raises(RobotariumError, match="more than the 3 robots"):
        r.set_velocities(np.arange(3), np.zeros((2, 4)))
    with pytest.raises(RobotariumError, match="2-D"):
        r.set_velocities(np.arange(3), np.zeros(3))
    r.step()
    assert r.iterations == 1


def test_set_velocities_refuses_what_numpy_would_silently_change():
    r = make(2)
    r.get_poses()
    with pytest.raises(RobotariumError, match="real numbers"):
        r.set_velocities(np.arange(2), np.array([[0.1 + 1j, 0.1], [0.0, 0.0]]))
    with pytest.raises(RobotariumError, match="integers"):
        r.set_velocities(np.array([0.0, 1.7]), np.zeros((2, 2)))
    with pytest.raises(RobotariumError, match="True/False"):
        r.set_velocities(np.array([True, False]), np.zeros((2, 2)))
    with pytest.raises(RobotariumError, match="numeric"):
        r.set_velocities(np.arange(2), np.array([["a", "b"], ["c", "d"]]))
    with pytest.raises(RobotariumError, match="0..1"):
        r.set_velocities(np.array([0, 5]), np.zeros((2, 2)))


# --- 6: the arena figure is pyplot's current figure ---------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_the_arena_figure_is_pyplots_current_figure(tmp_path, backend):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = make(backend=backend, show_figure=True)
    assert plt.gcf() is r._fig and plt.gca() is r._axes_handle
    plt.text(0, 0, "goal")
    drive(r, 0.1, 0.0, 2)
    plt.savefig(tmp_path / "arena.png")
    assert (tmp_path / "arena.png").stat().st_size > 1000
    assert any(t.get_text() == "goal" for t in r._axes_handle.texts)
    plt.close(r._fig)


# --- 7, fault 9: one Robotarium per run, the first one's results kept ---------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_second_robotarium_is_refused_at_its_constructor_and_the_first_run_kept(tmp_path, capsys, backend):
    path = script(tmp_path, """
        import numpy as np
        import rps.robotarium as robotarium
        for trial in range(3):
            r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)))
            for k in range(4):
                r.get_poses()
                r.set_velocities(np.arange(1), np.array([[0.1], [0.0]]))
                r.step()
    """)
    code, out, err = cli(capsys, path, "--backend", backend, "--out", str(tmp_path / "run"))
    assert code == 3
    assert "script.py:5:" in err and "second Robotarium()" in err and "Traceback" not in err
    run = results.load(tmp_path / "run")
    assert run.metrics["status"] == "failed" and run.metrics["ticks_completed"] == 5


# --- 8: PyPI-era names under rps 2.1, with the 2.1 spelling -------------------------------------------
def test_pypi_names_fail_under_rps21_with_a_hint():
    r = make()
    for name, hint in (("time_step", "TIME_STEP"), ("axes", "_axes_handle"), ("call_at_scripts_end", "debug()"),
                       ("base_length", "BASE_LENGTH"), ("poses", "get_poses()")):
        with pytest.raises(AttributeError, match=hint.replace("(", r"\(").replace(")", r"\)")):
            getattr(r, name)
    with pytest.raises(RobotariumError, match="keyword arguments only"):
        Robotarium(2, backend="kinematic", release="2.1")


def test_pypi_names_work_under_the_pypi_release():
    r = Robotarium(1, False, False, np.zeros((3, 1)), backend="kinematic", release="pypi")
    assert r.time_step == r.TIME_STEP and r.axes == [] and r.base_length == C.PYPI_BASE_LENGTH
    assert r.poses.shape == (3, 1)
    r.get_poses()
    r.step()
    r.call_at_scripts_end()


# --- 9: the bundled examples run with rps 2.1's API ---------------------------------------------------
@pytest.mark.parametrize("name,args", [("consensus", ["30"]), ("leader_follower", ["30"]), ("errors", []),
                                       ("go_to_pose", [])])
def test_the_examples_use_only_rps21_names(tmp_path, capsys, name, args):
    code, out, err = cli(capsys, EXAMPLES / f"{name}.py", "--backend", "kinematic", "--set", "max_time=20",
                         "--out", str(tmp_path / name), args=args)
    assert code == 0, err
    assert results.load(tmp_path / name).metrics["robotarium"]["release"] == "2.1"


def test_the_swap_example_uses_only_rps21_names():
    import ast

    tree = ast.parse((EXAMPLES / "swap.py").read_text())
    attrs = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
    from mjformation.robotarium.release import PYPI_ONLY

    assert not attrs & set(PYPI_ONLY)


# --- 10: a script's own exception: its traceback, partial results, status failed, exit 3 --------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_a_scripts_own_exception_keeps_partial_results(tmp_path, capsys, backend):
    path = script(tmp_path, """
        import numpy as np
        import rps.robotarium as robotarium
        r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)))

        def controller(k):
            if k == 6:
                raise ValueError("the gain went negative")
            return np.array([[0.1], [0.0]])

        for k in range(20):
            r.get_poses()
            r.set_velocities(np.arange(1), controller(k))
            r.step()
    """)
    code, out, err = cli(capsys, path, "--backend", backend, "--out", str(tmp_path / "run"))
    assert code == 3
    assert "Traceback (most recent call last)" in err and 'script.py", line 8, in controller' in err
    assert "runpy" not in err and "mjformation" not in err.split("error:")[0]
    assert "error: script.py:8: ValueError: the gain went negative; partial results in" in err
    run = results.load(tmp_path / "run")
    assert run.metrics["status"] == "failed" and run.metrics["ticks_completed"] == 7  # 6 steps + the state after
    assert run.arrays["pose"][-1, 0, 0] == pytest.approx(6 * 0.1 * C.TIME_STEP, abs=2e-3)


def test_sys_exit_after_six_steps_keeps_every_completed_iteration(tmp_path, capsys):
    path = script(tmp_path, """
        import sys
        import numpy as np
        import rps.robotarium as robotarium
        r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)))
        for k in range(6):
            r.get_poses()
            r.step()
        sys.exit(1)
    """)
    code, out, err = cli(capsys, path, "--backend", "kinematic", "--out", str(tmp_path / "run"))
    assert code == 3
    assert results.load(tmp_path / "run").metrics["ticks_completed"] == 7


def test_result_mid_run_then_step_says_failed(tmp_path, capsys):
    path = script(tmp_path, """
        import numpy as np
        import rps.robotarium as robotarium
        r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)))
        for k in range(3):
            r.get_poses()
            r.step()
        r.result()
        r.get_poses()
    """)
    code, out, err = cli(capsys, path, "--backend", "kinematic", "--out", str(tmp_path / "run"))
    assert code == 3 and "finished" in err
    assert results.load(tmp_path / "run").metrics["status"] == "failed"


# --- 11: the smaller differences ------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_sensors_before_the_first_step_read_rps21s_initial_values(backend):
    r = make(backend=backend, use_distance_sensors=True)
    assert np.isnan(r.get_distances()).all() and r.get_distances().shape == (7, 1)
    assert not r.get_gyros().any() and not r.get_accelerations().any() and not r.get_orientations().any()
    drive(r, 0.0, 0.0, 1)
    d = r.get_distances()
    assert not np.isnan(d).any() and ((d == -1) | (d >= 0)).all()
    assert r.get_accelerations()[2, 0] == pytest.approx(-9.81, abs=0.3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_accelerometer_reads_forward_acceleration_on_x_as_rps21(backend):
    r = make(backend=backend, seed=2)
    for v in (0.0, 0.2):
        r.get_poses()
        r.set_velocities(np.arange(1), np.array([[v], [0.0]]))
        r.step()
    ax = r.get_accelerations()[0, 0]
    assert ax > 0.2  # speeding up forward (2 m/s² ramp): +x of the body, rps 2.1's translational term


def test_a_script_that_never_steps_reports_no_iteration(tmp_path, capsys):
    path = script(tmp_path, """
        import numpy as np
        import rps.robotarium as robotarium
        r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)))
        r.debug()
    """)
    code, out, err = cli(capsys, path, "--backend", "kinematic", "--out", str(tmp_path / "run"))
    assert code == 2 and "will run on the Robotarium" not in out and "ran no iteration" in out
    assert not (tmp_path / "run").exists()


# --- faults: bad input, one line each ------------------------------------------------------------
@pytest.mark.parametrize("options,message", [
    (["--set", "duration=0.066"], "duration: a Robotarium run lasts as long as the script steps"),
    (["--set", "control_dt=0.01"], "control_dt: a Robotarium run keeps its 0.033 s tick"),
    (["--seed", "4294967296"], "--seed: must be an integer from 0 to 4294967295"),
    (["--set", "release=3"], "release: must be one of 2.1, pypi"),
])
def test_settings_refused_before_the_script_runs(tmp_path, capsys, options, message):
    marker = tmp_path / "ran"
    path = script(tmp_path, f"open({str(marker)!r}, 'w')\n")
    code, out, err = cli(capsys, path, *options)
    assert code == 2 and err.strip().splitlines() == [f"error: {message}" + err.strip().split(message, 1)[1]]
    assert message in err and not marker.exists()


def test_latency_ticks_within_max_time_are_accepted(tmp_path, capsys):
    path = script(tmp_path, """
        import numpy as np
        import rps.robotarium as robotarium
        r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)))
        for k in range(8):
            r.get_poses()
            r.set_velocities(np.arange(1), np.array([[0.1], [0.0]]))
            r.step()
    """)
    code, out, err = cli(capsys, path, "--backend", "physics", "--set", "physics.latency_ticks=5",
                         "--out", str(tmp_path / "run"))
    assert code == 0, err


@pytest.mark.parametrize("body,message", [
    ("r = robotarium.Robotarium(number_of_robots=2, initial_conditions=np.array([[0, 1], [0, np.nan], [0, 0]]))",
     "script.py:3: RobotariumError: initial_conditions: robot(s) [1] have a non-finite value"),
    ("r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.array([['a'], ['b'], ['c']]))",
     "script.py:3: RobotariumError: initial_conditions must be a numeric array"),
    ("r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.array([[0j], [0], [0]]))",
     "script.py:3: RobotariumError: initial_conditions must be real numbers"),
    ("r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.array([[0], [0], [1e308]]))",
     "script.py:3: RobotariumError: initial_conditions: the heading of robot(s) [0] is beyond"),
    ("r = robotarium.Robotarium(number_of_robots=1, obstacles=np.full((1, 2, 2), np.nan))",
     "script.py:3: RobotariumError: obstacles: segment(s) [0] have a non-finite end point"),
    ("r = robotarium.Robotarium(number_of_robots=2, initial_conditions=np.zeros((3, 2)))",
     "script.py:3: Robotarium(): initial_conditions[:, 1]: r1 starts overlapping r0"),
    ("r = robotarium.Robotarium(number_of_robots=1)\nr.errors('foo')",
     "script.py:4: RobotariumError: errors(): release must be one of 'pypi', '2.x', got 'foo'"),
    ("x = (", "script.py:3: SyntaxError:"),
])
def test_a_bad_script_is_one_line_naming_its_line(tmp_path, capsys, body, message):
    path = script(tmp_path, "import numpy as np\nimport rps.robotarium as robotarium\n" + body + "\n")
    code, out, err = cli(capsys, path, "--backend", "physics", "--out", str(tmp_path / "run"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and f"error: {message}" in err, err
    assert not (tmp_path / "run").exists()


def test_a_directory_or_fifo_is_not_a_script(tmp_path, capsys):
    (tmp_path / "d.py").mkdir()
    code, out, err = cli(capsys, tmp_path / "d.py")
    assert code == 2 and "is a directory" in err
    if hasattr(os, "mkfifo"):
        os.mkfifo(tmp_path / "f.py")
        code, out, err = cli(capsys, tmp_path / "f.py")
        assert code == 2 and "not a regular file" in err


def test_an_error_inside_the_first_step_is_shown(tmp_path, capsys, monkeypatch):
    from mjformation.robotarium.session import Session

    def broken(self, cmd):
        raise FloatingPointError("the safety filter's solver failed")

    monkeypatch.setattr(Session, "step", broken)
    path = script(tmp_path, """
        import numpy as np
        import rps.robotarium as robotarium
        r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)))
        r.get_poses()
        r.step()
    """)
    code, out, err = cli(capsys, path, "--backend", "kinematic", "--out", str(tmp_path / "run"))
    assert code == 2 and "the safety filter's solver failed" in err and "never" not in err


def test_both_backends_check_the_physics_refusals_before_either_runs(tmp_path, capsys):
    path = script(tmp_path, """
        import numpy as np
        import rps.robotarium as robotarium
        r = robotarium.Robotarium(number_of_robots=2, initial_conditions=np.array([[0, 0.05], [0, 0], [0, 0]]))
        for k in range(3):
            r.get_poses()
            r.step()
    """)
    for _ in range(2):  # a rerun says the same: nothing was written
        code, out, err = cli(capsys, path, "--backend", "both", "--out", str(tmp_path / "both"))
        assert code == 2 and "starts overlapping" in err and "already holds" not in err
        assert not (tmp_path / "both" / "kinematic").exists()


def test_a_script_that_changes_directory_writes_where_asked(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "elsewhere").mkdir()
    path = script(tmp_path, """
        import os
        import numpy as np
        import rps.robotarium as robotarium
        os.chdir("elsewhere")
        r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)))
        r.get_poses()
        r.step()
    """)
    code, out, err = cli(capsys, path, "--backend", "kinematic", "--out", "o/chd")
    assert code == 0 and out.strip().splitlines()[-1] == os.path.join("o", "chd")
    assert results.load(tmp_path / "o" / "chd").metrics["status"] == "complete"
    assert Path.cwd() == tmp_path and not (tmp_path / "elsewhere" / "o").exists()


def test_the_runner_puts_back_the_process_state(tmp_path):
    path = script(tmp_path, """
        import numpy as np
        import rps.robotarium as robotarium
        r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)))
        np.random.rand(5)
        r.get_poses()
        r.step()
    """)
    saved_env = os.environ.get("MPLBACKEND")
    np.random.seed(123)
    expected = np.random.rand()
    np.random.seed(123)
    run = run_script(path, backend="kinematic", seed=7, settings=Settings(release="2.1"))
    assert run.outcome == "finished"
    assert np.random.rand() == expected and os.environ.get("MPLBACKEND") == saved_env


# --- faults: signals, exits, forks and threads (the command as its own process) -------------------------
LOOP = """
import os, sys
from pathlib import Path
import numpy as np
import rps.robotarium as robotarium
gate = Path(sys.argv[1])
r = robotarium.Robotarium(number_of_robots=1, initial_conditions=np.zeros((3, 1)))
k = 0
"""


def start(tmp_path: Path, body: str, backend: str = "kinematic", extra=()):
    path = tmp_path / "script.py"
    path.write_text(LOOP + textwrap.dedent(body), encoding="utf-8")
    gate = tmp_path / "gate"
    gate.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "mjformation", "robotarium", str(path), "--backend", backend,
                             "--set", "release=2.1", "--set", "max_time=60", "--out", str(tmp_path / "run"),
                             *extra, "--", str(gate)], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    return proc, gate


def wait_for(path: Path, proc):
    wait_until(path.exists, proc, f"{path} appeared")


STEP_FOREVER_IN_BARE_EXCEPT = """
while True:
    try:
        r.get_poses()
        r.step()
        k += 1
        if k == 5:
            (gate / "reached").touch()
    except:  # noqa: E722 - the script swallows everything
        (gate / "caught").touch()
"""


def test_a_bare_except_cannot_keep_a_second_sigint_from_stopping_the_run(tmp_path):
    proc, gate = start(tmp_path, STEP_FOREVER_IN_BARE_EXCEPT)
    wait_for(gate / "reached", proc)
    proc.send_signal(signal.SIGINT)  # swallowed by the script, as under plain Python
    wait_for(gate / "caught", proc)  # (two signals sent at once would arrive as one)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=PATIENCE)
    assert proc.returncode == 130, err
    run = results.load(tmp_path / "run")
    assert run.metrics["status"] == "interrupted" and run.metrics["ticks_completed"] >= 6
    assert "interrupted by SIGINT" in err


def test_sigterm_stops_a_bare_except_script_at_once_with_its_results(tmp_path):
    proc, gate = start(tmp_path, STEP_FOREVER_IN_BARE_EXCEPT, backend="physics")
    wait_for(gate / "reached", proc)
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=PATIENCE)
    assert proc.returncode == 143, err
    assert results.load(tmp_path / "run").metrics["status"] == "interrupted"


def test_a_closed_stdout_cannot_keep_a_bare_except_script_from_stopping(tmp_path):
    """At SIGTERM the results are written and their path printed; with the reader gone (stdout and
    stderr closed) that print raises where the script is, inside its bare `except:`, and the
    process must still end, with its results."""
    proc, gate = start(tmp_path, STEP_FOREVER_IN_BARE_EXCEPT)
    wait_for(gate / "reached", proc)
    proc.stdout.close()
    proc.stderr.close()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=PATIENCE) == 143
    assert results.load(tmp_path / "run").metrics["status"] == "interrupted"


def test_a_scripts_keyboard_interrupt_clean_up_runs(tmp_path):
    proc, gate = start(tmp_path, """
    try:
        while True:
            r.get_poses()
            r.step()
            k += 1
            if k == 5:
                (gate / "reached").touch()
    except KeyboardInterrupt:
        (gate / "cleaned").touch()
        raise
    """)
    wait_for(gate / "reached", proc)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=PATIENCE)
    assert proc.returncode == 130 and (gate / "cleaned").exists(), err
    assert results.load(tmp_path / "run").metrics["status"] == "interrupted"


def test_a_non_daemon_thread_does_not_hold_the_command(tmp_path):
    proc, gate = start(tmp_path, """
    import threading
    threading.Thread(target=threading.Event().wait, name="logger").start()
    for k in range(5):
        r.get_poses()
        r.step()
    """)
    out, err = proc.communicate(timeout=PATIENCE)
    assert proc.returncode == 0 and "left 1 thread(s) running (logger)" in err
    assert results.load(tmp_path / "run").metrics["status"] == "complete"


@pytest.mark.parametrize("status,code,kept", [(0, 0, "complete"), (7, 3, "failed")])
def test_os_exit_mid_run_keeps_the_results(tmp_path, status, code, kept):
    proc, gate = start(tmp_path, f"""
    for k in range(5):
        r.get_poses()
        r.step()
    os._exit({status})
    """)
    out, err = proc.communicate(timeout=PATIENCE)
    assert proc.returncode == code, err
    run = results.load(tmp_path / "run")
    assert run.metrics["status"] == kept and run.metrics["ticks_completed"] == 6


@pytest.mark.skipif(not hasattr(os, "fork"), reason="os.fork")
def test_a_forked_process_writes_nothing(tmp_path):
    proc, gate = start(tmp_path, """
    for k in range(3):
        r.get_poses()
        r.step()
    child = os.fork()
    for k in range(3):
        r.get_poses()
        r.step()
    if child:
        os.waitpid(child, 0)
    """)
    out, err = proc.communicate(timeout=PATIENCE)
    assert proc.returncode == 0, err
    assert results.load(tmp_path / "run").metrics["ticks_completed"] == 7
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gate", "run", "script.py"]  # no transient left


OBSTACLES = ("obstacles=[{shape: box, center: [0.6, 0.0], size: [0.2, 0.4]}, "
             "{shape: cylinder, center: [0.0, 0.6], radius: 0.1}]")


@pytest.mark.parametrize("backend", BACKENDS)
def test_distance_sensors_see_the_scenarios_obstacles_on_both_backends(backend):
    r = make(backend=backend, use_distance_sensors=True, overrides=(OBSTACLES,))
    drive(r, 0.0, 0.0, 1)
    truth = r.session.true_distances[:, 0]
    assert truth[3] == pytest.approx(0.5 - 0.06, abs=3e-3)  # the front sensor, 0.06 m ahead, to the box
    assert truth[1] == pytest.approx(0.6 - math.sqrt(0.1**2 - 0.01**2) - 0.06, abs=3e-3)  # the left one, the cylinder


def test_the_video_stamp_fits_a_640_pixel_frame():
    from mjformation.render.overlays import Stamp
    from mjformation.robotarium.video import fit_caption

    fits = Stamp(480).chars_fitting(640)
    text = fit_caption(12.34, "leader_follower_with_plotting", "physics", True, fits)
    assert len(text) <= fits and text.startswith("t=12.34 s") and text.endswith("physics +ghosts")
    assert fit_caption(1.0, "swap", "kinematic", False, 200) == "t=1.00 s  swap  kinematic"
