"""A signal at any moment of a command's life (SPEC §8.2): start-up, world composition, the tick
loop, metrics, writing the run directory, after it is in place, exit.

The outcome is exit 0 (the command had finished) or 128 + signum with exactly one line on stderr,
never a traceback and never death by the signal; a run directory under its final name is always
complete, with status `complete` or `interrupted`, and nothing transient is left beside it.

No test depends on how fast the machine is: each moment is one the test controls. A wrapper
script (WRAPPER) stops the real command at a chosen point — an import during start-up, a patched
phase function, an exit handler — by creating `reached-<pid>` and waiting for `release`; the tick
loop stops in the gate controller of tests/_gate.py. The test waits for `reached-*`, sends the
signal, releases, and looks at what the process did. Each phase is also hit by a second signal
while the process exits (Ctrl-C pressed twice): the first decides the outcome.

Then: the same for `compare` and `render --ghosts auto` (a signal recorded while a run is written,
or in a ghost run, stops what would come after it), a plugin whose import exits, and the
mechanism of mjformation/signals.py itself, in process.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mjformation import results

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _gate import gate_scenario, release, wait_reached  # noqa: E402
from helpers import ROOT, run_cli, small_consensus, write_yaml  # noqa: E402

WRAPPER = r'''
"""The console script (`from mjformation.cli import main; sys.exit(main())`), stopped at moments.

argv: MOMENTS_DIR PHASE[,PHASE...] ARGS...: at each phase it creates MOMENTS_DIR/PHASE/reached-PID
and waits for MOMENTS_DIR/PHASE/release (the protocol of tests/_gate.py).
"""
import atexit, importlib.abc, os, sys, time
from pathlib import Path

moments, phases = Path(sys.argv[1]), sys.argv[2].split(",")
sys.argv = ["mjformation", *sys.argv[3:]]


def block(phase):
    """Say that the moment has come, then wait for the test's release. (tests/_gate.py's `hold`,
    written out: importing _gate would import mjformation before the moments this script stops at.)"""
    where = moments / phase
    (where / f"reached-{os.getpid()}").touch()
    give_up = time.monotonic() + 600
    while not (where / "release").exists() and time.monotonic() < give_up:
        time.sleep(0.01)


def stop_in(phase, module, name, after=False):
    """Make `module.name` block at `phase` before (or after) it does its work."""
    real = getattr(module, name)

    def stopped(*args, **kwargs):
        if not after:
            block(phase)
        value = real(*args, **kwargs)
        if after:
            block(phase)
        return value

    setattr(module, name, stopped)


class ImportGate(importlib.abc.MetaPathFinder):
    """Blocks the first import of `mjformation.api`: the command is starting up."""

    def find_spec(self, name, path=None, target=None):
        if name == "mjformation.api":
            sys.meta_path.remove(self)
            block("startup")
        return None


for phase in phases:
    if phase == "startup":
        sys.meta_path.insert(0, ImportGate())
    elif phase == "build":  # the world is composed, the loop has not started
        import mjformation.simulate
        stop_in(phase, mjformation.simulate, "make_backend", after=True)
    elif phase == "metrics":
        import mjformation.metrics
        stop_in(phase, mjformation.metrics, "compute")
    elif phase == "writing":  # every file written, the directory not yet under its final name
        import mjformation.rundir
        stop_in(phase, mjformation.rundir, "_move_into_place")
    elif phase == "written":  # the directory in place under its final name, the command not yet done
        import mjformation.results
        stop_in(phase, mjformation.results, "write", after=True)
    elif phase == "exit":  # main has returned; the interpreter is shutting down
        atexit.register(block, phase)
    elif phase:
        raise SystemExit(f"unknown phase {phase}")

from mjformation.cli import main

sys.exit(main())
'''

LOOP_TICK = 5  # the tick at which the gate controller stops the loop (of 21: 1 s at 0.05 s)
SIGNALS = [signal.SIGINT, signal.SIGTERM]
BACKENDS = ["kinematic", "physics"]


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("PYTHONWARNINGS", None)
    return env


def _signal_at(tmp_path: Path, moments: list[tuple[str, int]], backend: str = "kinematic",
               scenario: Path | None = None, command: list | None = None):
    """Run a command (default `mjformation run SCENARIO --backend B --out RUN --quiet`) through
    WRAPPER; at each (phase, signum) of `moments`, in order, wait for the phase, send the signal
    and release it. "loop" is the gate controller's tick LOOP_TICK (in every run of the command).
    Returns (returncode, stdout, stderr lines, run directory)."""
    gate_dir, moments_dir = tmp_path / "gate", tmp_path / "moments"
    phases = [phase for phase, _ in moments]
    if scenario is None:
        scenario = gate_scenario(tmp_path / "s.yaml", gate_dir, at=LOOP_TICK if "loop" in phases else -1)
    for phase in phases:
        (moments_dir / phase).mkdir(parents=True)
    wrapper = tmp_path / "wrapper.py"
    wrapper.write_text(WRAPPER)
    out = tmp_path / "run"
    if command is None:
        command = ["run", scenario, "--backend", backend, "--out", out, "--quiet"]
    proc = subprocess.Popen(
        [sys.executable, str(wrapper), str(moments_dir), ",".join(p for p in phases if p != "loop"), *map(str, command)],
        cwd=tmp_path, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for phase, signum in moments:
            where = gate_dir if phase == "loop" else moments_dir / phase
            wait_reached(where, proc)
            proc.send_signal(signum)
            release(where)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, stdout, [ln for ln in stderr.splitlines() if ln.strip()], out


def _assert_no_transients(tmp_path: Path, out: Path) -> None:
    """Nothing hidden beside the run directory (a `.run.partial-PID`, a probe), only results in it."""
    left = [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert not left, left
    if out.exists():
        assert {p.name for p in out.iterdir()} == set(results.RESULT_FILES)


def _assert_run(out: Path, status: str, ticks: int) -> None:
    """A complete, readable run directory with this status and number of ticks."""
    run = results.load(out)
    assert run.metrics["status"] == status
    assert run.metrics["ticks_completed"] == ticks == len(run.arrays["t"]) == len(run.arrays["pose"])


def _name(signum) -> str:
    return signal.Signals(signum).name


# Each phase: the signal there, and the same signal again while the process exits (the user presses
# Ctrl-C twice, a supervisor repeats its SIGTERM): the first decides the outcome, the second is lost.


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("signum", SIGNALS, ids=_name)
def test_a_signal_during_start_up_is_one_line_and_128_plus_signum(tmp_path, signum, backend):
    rc, stdout, err, out = _signal_at(tmp_path, [("startup", signum), ("exit", signum)], backend)
    assert (rc, err) == (128 + signum, [f"interrupted by {_name(signum)}"])
    assert stdout == "" and not out.exists()
    _assert_no_transients(tmp_path, out)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("signum", SIGNALS, ids=_name)
def test_a_signal_while_the_world_is_built_stops_before_the_simulation(tmp_path, signum, backend):
    rc, stdout, err, out = _signal_at(tmp_path, [("build", signum), ("exit", signum)], backend)
    assert (rc, err) == (128 + signum, [f"interrupted by {_name(signum)} before the {backend} simulation started"])
    assert stdout == "" and not out.exists()  # nothing simulated, nothing written
    _assert_no_transients(tmp_path, out)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("signum", SIGNALS, ids=_name)
def test_a_signal_in_the_tick_loop_writes_the_ticks_done(tmp_path, signum, backend):
    rc, stdout, err, out = _signal_at(tmp_path, [("loop", signum), ("exit", signum)], backend)
    assert (rc, err) == (128 + signum, [f"interrupted at t={LOOP_TICK * 0.05:.2f} s; partial results in {out}"])
    assert stdout.strip() == str(out)
    _assert_run(out, "interrupted", LOOP_TICK)
    _assert_no_transients(tmp_path, out)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("signum", SIGNALS, ids=_name)
def test_a_signal_before_the_first_tick_is_done_keeps_nothing(tmp_path, signum, backend):
    """Stopped inside the controller at tick 0: no tick is complete, so there is no run to write."""
    scenario = gate_scenario(tmp_path / "s.yaml", tmp_path / "gate", at=0)
    rc, stdout, err, out = _signal_at(tmp_path, [("loop", signum), ("exit", signum)], backend, scenario=scenario)
    assert (rc, err) == (128 + signum, [f"interrupted by {_name(signum)} before the {backend} simulation started"])
    assert stdout == "" and not out.exists()
    _assert_no_transients(tmp_path, out)


@pytest.mark.parametrize("phase", ["metrics", "writing", "written"])
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("signum", SIGNALS, ids=_name)
def test_a_signal_while_the_results_are_written_waits_for_them(tmp_path, signum, backend, phase):
    rc, stdout, err, out = _signal_at(tmp_path, [(phase, signum), ("exit", signum)], backend)
    assert (rc, err) == (128 + signum, [f"interrupted after the run completed; results in {out}"])
    assert stdout.strip() == str(out)
    _assert_run(out, "complete", 21)
    _assert_no_transients(tmp_path, out)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("signum", SIGNALS, ids=_name)
def test_a_signal_after_the_command_finished_leaves_exit_0(tmp_path, signum, backend):
    rc, stdout, err, out = _signal_at(tmp_path, [("exit", signum)], backend)
    assert (rc, err) == (0, [])
    assert stdout.strip() == str(out)
    _assert_run(out, "complete", 21)
    _assert_no_transients(tmp_path, out)


_SWALLOWING = '''
import sys

import numpy as np

sys.path.insert(0, %r)
from _gate import hold
from mjformation import register_controller


@register_controller("swallow")
def swallow(state, k, ctx):
    """At tick `at`: say so, wait for the release, and swallow whatever is raised meanwhile."""
    if k == ctx.config.at:
        try:
            hold(ctx.config.dir)
        except BaseException:
            pass
    cmd = np.zeros((len(state.pose), 2))
    cmd[:, 0] = 0.2
    return cmd
'''


@pytest.mark.parametrize("signum", SIGNALS, ids=_name)
def test_a_controller_that_catches_everything_cannot_swallow_a_stop(tmp_path, signum):
    (tmp_path / "swallow.py").write_text(_SWALLOWING % str(Path(__file__).resolve().parent))
    scenario = gate_scenario(tmp_path / "s.yaml", tmp_path / "gate", at=LOOP_TICK, duration=50.0)  # 1,001 ticks
    text = scenario.read_text().replace(str(ROOT / "tests" / "_gate.py"), "swallow.py").replace("type: gate", "type: swallow")
    scenario.write_text(text)
    rc, stdout, err, out = _signal_at(tmp_path, [("loop", signum)], scenario=scenario)
    assert rc == 128 + signum and len(err) == 1 and err[0].startswith("interrupted at t="), (rc, err)
    run = results.load(out)
    assert run.metrics["status"] == "interrupted"
    assert LOOP_TICK < run.metrics["ticks_completed"] < run.metrics["ticks_total"] == 1001


# --- other verbs: a signal recorded while a run was written stops what comes after it ---------------


@pytest.mark.parametrize("signum", SIGNALS, ids=_name)
def test_compare_stops_after_the_run_being_written_not_after_the_report(tmp_path, signum):
    """`compare` runs both backends, then writes its report: a signal while the kinematic run is
    written keeps that run and starts neither the physics run nor the report."""
    scenario = gate_scenario(tmp_path / "s.yaml", tmp_path / "gate", at=-1)
    report = tmp_path / "report"
    rc, stdout, err, _ = _signal_at(tmp_path, [("writing", signum)], command=[
        "compare", scenario, "--out", report, "--no-video", "--quiet"])
    assert (rc, err) == (128 + signum, [
        f"interrupted by {_name(signum)} after the run completed; results in {report / 'kinematic'}"])
    assert sorted(p.name for p in report.iterdir()) == ["kinematic"]
    _assert_run(report / "kinematic", "complete", 21)


@pytest.mark.parametrize("signum", SIGNALS, ids=_name)
def test_compare_interrupted_in_the_tick_loop_keeps_the_partial_run_and_says_where(tmp_path, signum):
    """A signal in the kinematic run's tick loop: that run is written as interrupted, the physics
    run and the report never start, and the one line is the signal's, as for `run`."""
    report = tmp_path / "report"
    rc, stdout, err, _ = _signal_at(tmp_path, [("loop", signum)], command=[
        "compare", tmp_path / "s.yaml", "--out", report, "--no-video", "--quiet"])
    assert (rc, err) == (128 + signum, [f"interrupted by {_name(signum)} at t={LOOP_TICK * 0.05:.2f} s; "
                                        f"partial results in {report / 'kinematic'}"])
    assert sorted(p.name for p in report.iterdir()) == ["kinematic"]
    _assert_run(report / "kinematic", "interrupted", LOOP_TICK)


@pytest.mark.parametrize("signum", SIGNALS, ids=_name)
def test_render_stops_when_its_ghost_run_is_interrupted(tmp_path, signum):
    """`render --ghosts auto` simulates the kinematic run first: a signal there ends the command,
    rather than a video drawn with the ghosts of a run cut short."""
    gate_dir = tmp_path / "gate"
    scenario = gate_scenario(tmp_path / "s.yaml", gate_dir, at=LOOP_TICK)
    release(gate_dir)  # the physics run itself passes its gate
    run = tmp_path / "run"
    rc, _, err = run_cli(["run", scenario, "--backend", "physics", "--out", run, "--quiet"], cwd=tmp_path)
    assert rc == 0, err
    (gate_dir / "release").unlink()
    for reached in gate_dir.glob("reached-*"):
        reached.unlink()
    video = tmp_path / "v" / "video.mp4"
    rc, stdout, err, _ = _signal_at(tmp_path, [("loop", signum)], scenario=scenario, command=[
        "render", run, "--ghosts", "auto", "--out", video, "--size", "64x48", "--quiet"])
    assert (rc, err) == (128 + signum, [f"interrupted by {_name(signum)}"])
    assert stdout == "" and not video.exists()
    assert not video.parent.exists() or not list(video.parent.iterdir())


# --- a plugin that exits while it is imported ----------------------------------------------------


@pytest.mark.parametrize("code", ["sys.exit(0)", "sys.exit(7)", "raise SystemExit('bye')", "1 / 0"])
def test_a_plugin_whose_import_exits_or_fails_is_one_error_line_and_exit_2(tmp_path, code):
    plugin = tmp_path / "exiting.py"
    plugin.write_text(f"import sys\n{code}\n")
    data = small_consensus()
    data["plugins"] = ["exiting.py"]
    scen = write_yaml(tmp_path / "s.yaml", data)
    rc, stdout, stderr = run_cli(["run", scen, "--out", tmp_path / "run", "--quiet"], cwd=tmp_path)
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: "), (rc, stderr)
    assert str(plugin) in lines[0] and "exiting.py:2" in lines[0]  # the plugin file, and its line
    assert stdout == "" and sorted(p.name for p in tmp_path.iterdir()) == ["exiting.py", "s.yaml"]


def test_a_plugin_that_exits_is_not_left_half_imported(tmp_path):
    """The scenario is refused again, the same way, when loaded a second time in one process."""
    from mjformation import api
    from mjformation.schema import ScenarioError

    (tmp_path / "exiting.py").write_text("import sys\nsys.exit(0)\n")
    data = small_consensus()
    data["plugins"] = [str(tmp_path / "exiting.py")]
    for _ in range(2):
        with pytest.raises(ScenarioError, match="SystemExit: 0"):
            api.load(data)
    assert not [m for m in sys.modules if m.startswith("mjformation_plugin_exiting_")]


# --- the mechanism itself, in process ---------------------------------------------------------------


def test_a_signal_in_a_protected_block_is_raised_where_it_ends_inside_an_interruptible_one():
    from mjformation import signals

    before = signal.getsignal(signal.SIGTERM)
    with signals.command() as command:
        with pytest.raises(signals.Interrupted) as caught:
            with signals.protected():
                os.kill(os.getpid(), signal.SIGTERM)
                done = True  # the protected block runs to its end
        assert done and caught.value.signum == signal.SIGTERM
        with pytest.raises(signals.Interrupted):  # a command asked to stop starts nothing new
            with signals.interruptible():
                raise AssertionError("not entered")
        command.settle()
    assert signal.getsignal(signal.SIGTERM) is before  # put back for the test process


def test_taking_the_signal_hands_it_on_instead():
    from mjformation import signals

    before = signal.getsignal(signal.SIGINT)
    with signals.command():
        with signals.protected() as block:
            os.kill(os.getpid(), signal.SIGINT)
            assert block.take() == signal.SIGINT
        assert signals.pending() == signal.SIGINT
    assert signals.pending() is None and signal.getsignal(signal.SIGINT) is before


def test_an_ignored_signal_stays_ignored():
    from mjformation import signals

    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with signals.interruptible():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGINT)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old)


def test_interrupted_crosses_process_boundaries():
    import pickle

    from mjformation.signals import Interrupted

    back = pickle.loads(pickle.dumps(Interrupted(signal.SIGTERM, "before the physics simulation started")))
    assert (back.signum, back.message) == (signal.SIGTERM, "interrupted by SIGTERM before the physics simulation started")


def test_the_command_line_module_imports_nothing_heavy_before_main(tmp_path):
    """The console script imports mjformation.cli before main() can install the handlers."""
    heavy = ["numpy", "mujoco", "numba", "matplotlib", "yaml", "argparse", "mjformation.api"]
    code = ("import json, sys; import mjformation; before = set(sys.modules); import mjformation.cli; "
            f"print(json.dumps(sorted(set({heavy!r}) & (set(sys.modules) - before))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(), capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == []
