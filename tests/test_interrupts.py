"""Nothing lost: run directories, signals, unwritable outputs (SPEC §8.2, §8.3).

- an existing results directory is never overwritten silently (`--overwrite` needed);
- a reader never sees a half-written run directory: the final name appears only complete, the
  temporary one is dot-prefixed;
- SIGINT (exit 130) and SIGTERM (exit 143) during `run` write what was computed, `status: interrupted`;
- an output directory that cannot be written is reported before the simulation starts. We run as
  root in CI, where permission bits (chmod 0o555) do not stop writes; what does fail for root is a
  path under a regular file (ENOTDIR) and a pseudo file system such as /proc (no new files), so
  those are the cases tested; chmod 0o555 is tested for what it does for the current user.
- `render` and `sweep` interrupts, through their modules (the `render` / `sweep` verbs of the
  command line did not exist when these tests were written).
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjformation import results, rundir
from mjformation.cli import main
from mjformation.sweep import read_csv

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _gate import gate_scenario, held_render_script, release, wait_reached, wait_until  # noqa: E402
from helpers import HANG, ROOT, cli_env, one_error_line, run_cli, small_consensus, write_yaml  # noqa: E402

EXAMPLE1 = ROOT / "scenarios" / "paper_example1_consensus.yaml"
FILES = set(results.RESULT_FILES)


def _popen(args, cwd, **kw):
    return subprocess.Popen([sys.executable, *args], cwd=str(cwd), env=cli_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _main(argv, capsys):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


# --- existing results -----------------------------------------------------------------------------


def test_existing_results_need_overwrite(tmp_path, capsys):
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    out = tmp_path / "run"
    assert _main(["run", scen, "--out", out, "--quiet"], capsys)[0] == 0
    before = {f: (out / f).read_bytes() for f in FILES}
    mtimes = {f: (out / f).stat().st_mtime_ns for f in FILES}
    rc, _, err = _main(["run", scen, "--out", out, "--quiet", "--set", "seed=5"], capsys)
    one_error_line(rc, err)
    assert "--overwrite" in err
    assert {f: (out / f).read_bytes() for f in FILES} == before
    assert {f: (out / f).stat().st_mtime_ns for f in FILES} == mtimes
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "s.yaml"]  # no temporary left behind
    rc, _, _ = _main(["run", scen, "--out", out, "--quiet", "--overwrite", "--set", "seed=5"], capsys)
    assert rc == 0
    assert json.loads((out / "metrics.json").read_text())["provenance"]["seed"] == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "s.yaml"]  # the old copy is gone too


def test_non_empty_directory_without_results_is_refused(tmp_path, capsys):
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    rc, _, err = _main(["run", scen, "--out", out, "--quiet"], capsys)
    one_error_line(rc, err)
    assert (out / "thesis.tex").read_text() == "precious" and len(list(out.iterdir())) == 1


def test_default_directories_never_collide(tmp_path, capsys, monkeypatch):
    """Three runs in the same second (the clock is frozen: however fast the machine) get the same
    stamp and distinct -n suffixes."""
    import datetime as dt

    class Frozen(dt.datetime):
        @classmethod
        def now(cls, tz=None):
            return dt.datetime(2026, 12, 13, 18, 0, 0)

    monkeypatch.setattr(rundir._dt, "datetime", Frozen)
    monkeypatch.chdir(tmp_path)
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    paths = []
    for _ in range(3):
        rc, out, _ = _main(["run", scen, "--quiet"], capsys)
        assert rc == 0
        paths.append(Path(out.strip()))
    assert [p.name for p in paths] == ["20261213-180000", "20261213-180000-1", "20261213-180000-2"]
    assert all(FILES <= {f.name for f in p.iterdir()} for p in paths)
    latest = paths[0].parent / "latest"
    assert latest.is_symlink() and latest.resolve() == paths[-1].resolve()


# --- atomic directories ---------------------------------------------------------------------------


def test_run_is_written_under_a_dot_name_then_renamed(tmp_path, capsys, monkeypatch):
    """Deterministic: while the files are being written the final name does not exist and the
    directory being written is a dot-prefixed sibling."""
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    out = tmp_path / "parent" / "run"
    seen = []
    real = rundir.save_npz

    def spy(path, arrays):
        seen.append((Path(path).parent.name, out.exists(), sorted(p.name for p in out.parent.iterdir())))
        real(path, arrays)

    monkeypatch.setattr(rundir, "save_npz", spy)
    assert _main(["run", scen, "--out", out, "--quiet"], capsys)[0] == 0
    (tmp_name, final_existed, listing), = seen
    assert tmp_name.startswith(".") and not final_existed and listing == [tmp_name]
    assert sorted(p.name for p in out.parent.iterdir()) == ["run"]


def test_the_writability_probe_is_named_after_the_run(tmp_path, capsys, monkeypatch):
    """Deterministic: the probe file that checks the parent is writable is a transient of this
    run (`.run.probe-<pid>`), created and removed before the run starts."""
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    out = tmp_path / "parent" / "run"
    out.parent.mkdir()
    probes = []
    real = Path.write_bytes

    def spy(self, data):
        if self.parent == out.parent:
            probes.append(self.name)
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", spy)
    assert _main(["run", scen, "--out", out, "--quiet"], capsys)[0] == 0
    assert probes == [f".run.probe-{os.getpid()}"]
    assert sorted(p.name for p in out.parent.iterdir()) == ["run"]


_HOLD_WHILE_WRITING = r"""
import sys
from pathlib import Path
sys.path.insert(0, %r)
from _gate import hold
from mjformation import rundir as results
from mjformation.cli import main
from mjformation.sweep import read_csv
gate = Path(sys.argv[1])
real = results.save_npz
def save_npz(path, arrays):  # the run is being written: hold it there until the test has looked
    real(path, arrays)
    hold(gate)
results.save_npz = save_npz
sys.exit(main(sys.argv[2:]))
""" % str(Path(__file__).resolve().parent)


def test_reader_never_sees_a_half_written_run(tmp_path):
    """A real run in a subprocess, held while its directory is being written: the final name does
    not exist yet, only the dot-prefixed temporary named after the run; once released, the final
    directory holds all three files and nothing else is left beside it."""
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    out, gate = tmp_path / "watch" / "run", tmp_path / "gate"
    out.parent.mkdir()
    gate.mkdir()
    proc = _popen(["-c", _HOLD_WHILE_WRITING, gate, "run", scen, "--out", out, "--quiet"], tmp_path)
    wait_reached(gate, proc)
    listing = os.listdir(out.parent)
    release(gate)
    _, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 0, err
    assert len(listing) == 1 and re.fullmatch(r"\.run\.partial-\d+", listing[0]), listing
    assert sorted(os.listdir(out.parent)) == ["run"]
    assert FILES <= set(os.listdir(out))


# --- signals --------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend,signum,code", [
    ("kinematic", signal.SIGINT, 130),
    ("kinematic", signal.SIGTERM, 143),
    ("physics", signal.SIGTERM, 143),
    ("physics", signal.SIGINT, 130),
])
def test_signal_during_run_writes_partial_results(tmp_path, backend, signum, code):
    """The run is held at tick AT by the gate controller when the signal is sent: it stops there,
    whatever the speed of the machine, and what it computed is written as an interrupted run."""
    at, dt = 10, 0.05
    gate = tmp_path / "gate"
    scen = gate_scenario(tmp_path / "s.yaml", gate, at=at, duration=1.0, control_dt=dt)
    out = tmp_path / "run"
    proc = _popen(["-m", "mjformation", "run", scen, "--backend", backend, "--out", out], tmp_path)
    wait_reached(gate, proc)
    proc.send_signal(signum)
    stdout, stderr = proc.communicate(timeout=HANG)
    assert proc.returncode == code, (proc.returncode, stderr)
    assert "Traceback" not in stderr
    assert "interrupted at t=" in stderr
    assert stdout.strip() == str(out)
    assert {p.name for p in out.iterdir()} >= FILES
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gate", "run", "s.yaml"]
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted"
    assert m["ticks_completed"] == at and m["ticks_total"] == 21
    with np.load(out / "results.npz", allow_pickle=False) as z:
        arrays = {name: z[name] for name in z.files}
    assert len(arrays["names"]) == 3
    for name, a in arrays.items():
        if name != "names":
            assert len(a) == at, (name, a.shape)
    np.testing.assert_allclose(arrays["t"], np.arange(at) * dt, rtol=0, atol=1e-12)
    assert arrays["pose"].shape == (at, 3, 3) and np.isfinite(arrays["pose"]).all()
    assert np.isfinite(arrays["applied"]).all()
    run = results.load(out)  # and it reads back as a run directory
    assert run.metrics["status"] == "interrupted"


_SIGNAL_WHILE_WRITING = r"""
import os, signal, sys
from mjformation import rundir as results
from mjformation.cli import main
from mjformation.sweep import read_csv
real = results.save_npz
def save_npz(path, arrays):
    os.kill(os.getpid(), getattr(signal, sys.argv[1]))  # the user presses Ctrl-C again / is killed now
    real(path, arrays)
results.save_npz = save_npz
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_signal_while_writing_loses_nothing(tmp_path, sig):
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-c", _SIGNAL_WHILE_WRITING, sig, "run", str(scen), "--out", str(out),
                           "--quiet"], cwd=tmp_path, env=cli_env(), capture_output=True, text=True, timeout=60)
    assert proc.returncode in (0, 128 + getattr(signal, sig)), proc.stderr
    assert "Traceback" not in proc.stderr
    assert out.is_dir() and FILES <= {p.name for p in out.iterdir()}, sorted(p.name for p in tmp_path.iterdir())
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


# --- unwritable output ----------------------------------------------------------------------------


def _unwritable_targets(tmp_path) -> list[Path]:
    afile = tmp_path / "a-file"
    afile.write_text("not a directory")
    targets = [afile / "run", afile / "deeper" / "run"]
    if Path("/proc").is_dir():
        targets.append(Path("/proc") / f"mjformation-test-{os.getpid()}")
    return targets


def test_unwritable_out_is_reported_before_the_simulation(tmp_path):
    """exit 2, one line, and the simulation never started: the gate controller, already released,
    would mark its first tick (`reached-<pid>`) had the run begun."""
    gate = tmp_path / "gate"
    scen = gate_scenario(tmp_path / "s.yaml", gate, at=0)
    release(gate)
    for target in _unwritable_targets(tmp_path):
        rc, _, err = run_cli(["run", scen, "--out", target, "--quiet"], cwd=tmp_path)
        one_error_line(rc, err)
        assert not target.exists()
        assert not list(gate.glob("reached-*")), target
    assert run_cli(["run", scen, "--out", tmp_path / "ok", "--quiet"], cwd=tmp_path)[0] == 0
    assert list(gate.glob("reached-*"))  # the marker does show a run that started


def test_out_under_a_file_in_process(tmp_path, capsys):
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    for target in _unwritable_targets(tmp_path):
        rc, _, err = _main(["run", scen, "--out", target, "--quiet"], capsys)
        one_error_line(rc, err)
    rc, _, err = _main(["run", scen, "--out", tmp_path / "a-file", "--quiet"], capsys)  # the file itself
    assert rc == 2 and "not a directory" in err


def test_read_only_directory_for_this_user(tmp_path, capsys):
    """chmod 0o555: refused (exit 2, before the run) for a normal user; root writes through it, so
    there the run succeeds — which is what a root user asked for."""
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        rc, _, err = _main(["run", scen, "--out", ro / "run", "--quiet"], capsys)
        if os.geteuid() == 0:
            assert rc == 0, err
        else:
            one_error_line(rc, err)
            assert not (ro / "run").exists()
    finally:
        ro.chmod(0o755)


# --- render and sweep -----------------------------------------------------------------------------


@pytest.mark.parametrize("to, workers", [("sweep", 1), ("group", 2)])
def test_sweep_interrupt_keeps_finished_rows_and_resumes(tmp_path, workers, to):
    """SIGINT to the sweep (or to its whole process group, as Ctrl-C sends it) while runs are held at
    their gates and the first four rows exist: each finished run is recorded once, the message
    counts the distinct finished runs, and the resume runs only the missing ones. Each target and
    each pool size is taken once (a case costs a whole sweep and its resume: about 50 s of CI)."""
    from test_sweep import BEFORE_GATES, grid_ids, held_sweep, log_lines, resume_and_check

    cmd, out, gate, proc = held_sweep(tmp_path, workers)
    (os.killpg if to == "group" else os.kill)(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == [
        f"sweep interrupted by SIGINT: {BEFORE_GATES}/8 runs finished in {out}; run the same command again to resume"]
    finished = grid_ids(out)[:BEFORE_GATES]
    assert sorted(json.loads(line)["id"] for line in log_lines(out)) == sorted(finished)  # in the order they finished
    assert [r["id"] for r in read_csv(out / "sweep.csv")] == finished
    for d in (p for p in (out / "runs").iterdir() if not p.name.startswith(".")):  # nothing half-written
        assert FILES <= {p.name for p in d.iterdir()}, d
        assert d.name in finished or json.loads((d / "metrics.json").read_text())["status"] == "interrupted"
    resume_and_check(cmd, out, gate, tmp_path)


_RENDER_HELD = held_render_script('from mjformation.api import render_run\nrender_run(sys.argv[3], out=sys.argv[4], width=320, height=240)')


def test_render_interrupt_leaves_no_partial_video(tmp_path):
    """Ctrl-C while `render_run` is held at frame 20 of 60, its temporary video being written."""
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    run_dir, gate = tmp_path / "run", tmp_path / "gate"
    gate.mkdir()
    assert run_cli(["run", scen, "--out", run_dir, "--quiet", "--set", "duration=2"], cwd=tmp_path)[0] == 0
    video = tmp_path / "v" / "video.mp4"
    proc = _popen(["-c", _RENDER_HELD, gate, "20", run_dir, video], tmp_path)
    wait_reached(gate, proc)
    wait_until(lambda: video.parent.is_dir() and os.listdir(video.parent), proc, "ffmpeg's output exists")  # ffmpeg has 20 frames
    assert [p.name.startswith(".video.partial-") for p in video.parent.iterdir()] == [True]
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=HANG)
    assert proc.returncode != 0, err  # stopped, not finished
    assert not video.exists()  # no half-encoded video under the final name
    assert not video.parent.exists()  # and no temporary left, nor the directory made for it
