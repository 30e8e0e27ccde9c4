"""Nothing lost (issue 6, part 3): run directories, signals, unwritable outputs (SPEC §8.2, §8.3).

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
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mjformation import results
from mjformation.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from conftest import ROOT, run_cli, small_consensus, write_yaml  # noqa: E402

EXAMPLE1 = ROOT / "scenarios" / "paper_example1_consensus.yaml"
FILES = set(results.RESULT_FILES)


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _popen(args, cwd, **kw):
    return subprocess.Popen([sys.executable, *args], cwd=str(cwd), env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _popen_until_ticking(args, cwd, timeout: float = 60):
    """Start a run with its stderr on a pseudo-terminal, so that it shows its progress bar, and
    return once the bar counts some ticks done: the tick loop is running. (A fixed sleep raced both ways:
    imports can outlast it on a loaded machine, and a short run can finish within it.)
    Returns the process and a function that reads the rest of its stderr after it ends."""
    import pty
    import termios

    master, slave = pty.openpty()
    termios.tcsetwinsize(slave, (24, 100))  # a new pty is 0 columns wide, and tqdm draws nothing there
    proc = subprocess.Popen([sys.executable, *args], cwd=str(cwd), env=_env(), stdout=subprocess.PIPE,
                            stderr=slave, text=True)
    os.close(slave)
    ticking = re.compile(rb"\| *[1-9]\d*/\d+ ")  # "| 1200/200000 ": some ticks done
    seen, deadline = b"", time.time() + timeout
    while not ticking.search(seen) and proc.poll() is None and time.time() < deadline:
        readable, _, _ = select.select([master], [], [], 0.1)
        if readable:
            seen += os.read(master, 4096)
    assert ticking.search(seen) and proc.poll() is None, seen.decode(errors="replace")

    def rest_of_stderr() -> str:
        chunks = [seen]
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: the child has closed the terminal
                break
            if not chunk:
                break
            chunks.append(chunk)
        os.close(master)
        return b"".join(chunks).decode(errors="replace")

    return proc, rest_of_stderr


def _main(argv, capsys):
    rc = main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _one_error_line(err: str) -> None:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err


# --- existing results -----------------------------------------------------------------------------


def test_existing_results_need_overwrite(tmp_path, capsys):
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    out = tmp_path / "run"
    assert _main(["run", scen, "--out", out, "--quiet"], capsys)[0] == 0
    before = {f: (out / f).read_bytes() for f in FILES}
    mtimes = {f: (out / f).stat().st_mtime_ns for f in FILES}
    rc, _, err = _main(["run", scen, "--out", out, "--quiet", "--set", "seed=5"], capsys)
    assert rc == 2
    _one_error_line(err)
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
    assert rc == 2
    _one_error_line(err)
    assert (out / "thesis.tex").read_text() == "precious" and len(list(out.iterdir())) == 1


def test_default_directories_never_collide(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    paths = []
    for _ in range(3):  # within one second: the stamp is the same, the -n suffix differs
        rc, out, _ = _main(["run", scen, "--quiet"], capsys)
        assert rc == 0
        paths.append(Path(out.strip()))
    assert len(set(paths)) == 3 and all(FILES <= {f.name for f in p.iterdir()} for p in paths)
    latest = paths[0].parent / "latest"
    assert latest.is_symlink() and latest.resolve() == paths[-1].resolve()


# --- atomic directories ---------------------------------------------------------------------------


def test_run_is_written_under_a_dot_name_then_renamed(tmp_path, capsys, monkeypatch):
    """Deterministic: while the files are being written the final name does not exist and the
    directory being written is a dot-prefixed sibling."""
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    out = tmp_path / "parent" / "run"
    seen = []
    real = results.save_npz

    def spy(path, arrays):
        seen.append((Path(path).parent.name, out.exists(), sorted(p.name for p in out.parent.iterdir())))
        real(path, arrays)

    monkeypatch.setattr(results, "save_npz", spy)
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


def test_reader_never_sees_a_half_written_run(tmp_path):
    """A real run in a subprocess; the parent of --out is watched: the final directory, from the
    moment its name appears, holds all three files."""
    out = tmp_path / "watch" / "run"
    out.parent.mkdir()
    proc = _popen(["-m", "mjformation", "run", EXAMPLE1, "--out", out, "--quiet", "--set", "duration=400"], tmp_path)
    names_seen, incomplete = set(), []
    while proc.poll() is None:
        for entry in os.listdir(out.parent):
            names_seen.add(entry)
            if not entry.startswith("."):
                present = set(os.listdir(out.parent / entry)) if (out.parent / entry).is_dir() else set()
                if not FILES <= present:
                    incomplete.append((entry, present))
        time.sleep(0.0005)
    _, err = proc.communicate()
    assert proc.returncode == 0, err
    assert not incomplete, incomplete
    assert names_seen <= {"run"} | {n for n in names_seen if n.startswith(".")}
    assert sorted(os.listdir(out.parent)) == ["run"]
    # Usually caught: the temporary sibling, and on a slow machine the writability probe. Every
    # transient a run makes beside itself is dot-prefixed and named after it (CI once saw the probe
    # under its old name `.mjformation-probe-<pid>`).
    transient = re.compile(r"\.run\.(partial|probe)-\d+")
    assert all(transient.fullmatch(n) for n in names_seen - {"run"}), names_seen


# --- signals --------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend,signum,code", [
    ("kinematic", signal.SIGINT, 130),
    ("kinematic", signal.SIGTERM, 143),
    ("physics", signal.SIGTERM, 143),
    ("physics", signal.SIGINT, 130),
])
def test_signal_during_run_writes_partial_results(tmp_path, backend, signum, code):
    duration = 2000 if backend == "kinematic" else 400  # long: the signal ends it, whatever the machine
    out = tmp_path / "run"
    proc, rest_of_stderr = _popen_until_ticking(["-m", "mjformation", "run", EXAMPLE1, "--backend", backend,
                                                 "--out", out, "--set", f"duration={duration}"], tmp_path)
    proc.send_signal(signum)
    stdout, _ = proc.communicate(timeout=60)
    stderr = rest_of_stderr()
    assert proc.returncode == code, (proc.returncode, stderr)
    assert "Traceback" not in stderr
    assert "interrupted at t=" in stderr
    assert stdout.strip() == str(out)
    assert {p.name for p in out.iterdir()} >= FILES
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "interrupted"
    k = m["ticks_completed"]
    assert 0 < k < duration * 100 + 1 == m["ticks_total"]
    with np.load(out / "results.npz", allow_pickle=False) as z:
        arrays = {name: z[name] for name in z.files}
    assert len(arrays["names"]) == 5
    for name, a in arrays.items():
        if name != "names":
            assert len(a) == k, (name, a.shape)
    np.testing.assert_array_equal(arrays["t"], np.arange(k) * 0.01)
    assert arrays["pose"].shape == (k, 5, 3) and np.isfinite(arrays["pose"]).all()
    assert np.isfinite(arrays["applied"]).all()
    run = results.load(out)  # and it reads back as a run directory
    assert run.metrics["status"] == "interrupted"


_SIGNAL_WHILE_WRITING = r"""
import os, signal, sys
from mjformation import results
from mjformation.cli import main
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
                           "--quiet"], cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=60)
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
    """exit 2, one line, fast: a 2000 s run would take ~20 s if it started first."""
    for target in _unwritable_targets(tmp_path):
        start = time.perf_counter()
        rc, _, err = run_cli(["run", EXAMPLE1, "--out", target, "--quiet", "--set", "duration=2000"], cwd=tmp_path)
        elapsed = time.perf_counter() - start
        assert rc == 2, (target, rc, err)
        _one_error_line(err)
        assert elapsed < 8, (target, elapsed)
        assert not target.exists()


def test_out_under_a_file_in_process(tmp_path, capsys):
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    for target in _unwritable_targets(tmp_path):
        rc, _, err = _main(["run", scen, "--out", target, "--quiet"], capsys)
        assert rc == 2, (target, err)
        _one_error_line(err)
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
            assert rc == 2
            _one_error_line(err)
            assert not (ro / "run").exists()
    finally:
        ro.chmod(0o755)


# --- render and sweep -----------------------------------------------------------------------------


def test_sweep_interrupt_keeps_finished_rows_and_resumes(tmp_path):
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    out = tmp_path / "sw"
    args = ["-m", "mjformation.sweep", scen, "--param", "controller.k_heading=0.5,1,2,4,8,16", "--out", out,
            "--backend", "kinematic", "--workers", "1", "--quiet", "--set", "duration=600"]
    proc = _popen(args, tmp_path)
    rows_path = out / "rows.jsonl"
    deadline = time.time() + 60
    while time.time() < deadline and proc.poll() is None:  # wait for the first finished row
        if rows_path.exists() and rows_path.read_text().strip():
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    rows = [json.loads(ln) for ln in rows_path.read_text().splitlines() if ln.strip()]
    assert 1 <= len(rows) < 6
    for row in rows:  # every finished row has its complete run directory
        run_dir = out / "runs" / row["id"]
        assert FILES <= {p.name for p in run_dir.iterdir()}
    visible = [p for p in (out / "runs").iterdir() if not p.name.startswith(".")]
    for d in visible:  # nothing half-written under a final name
        assert FILES <= {p.name for p in d.iterdir()}, d
    done_before = {r["id"] for r in rows}
    mtimes = {i: (out / "runs" / i / "results.npz").stat().st_mtime_ns for i in done_before}
    rc = subprocess.run([sys.executable, *map(str, args[:-2]), "--set", "duration=600"], cwd=tmp_path, env=_env(),
                        capture_output=True, text=True, timeout=300)
    assert rc.returncode == 0, rc.stderr
    rows = [json.loads(ln) for ln in rows_path.read_text().splitlines() if ln.strip()]
    assert {r["id"] for r in rows if r["status"] == "complete"} >= done_before and len({r["id"] for r in rows}) == 6
    assert {i: (out / "runs" / i / "results.npz").stat().st_mtime_ns for i in done_before} == mtimes  # not redone


_RENDER = r"""
import sys
from mjformation.api import render_run
render_run(sys.argv[1], out=sys.argv[2], width=320, height=240)
"""


@pytest.mark.slow
def test_render_interrupt_leaves_no_partial_video(tmp_path):
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    run_dir = tmp_path / "run"
    assert run_cli(["run", scen, "--out", run_dir, "--quiet", "--set", "duration=600"], cwd=tmp_path)[0] == 0
    video = tmp_path / "v" / "video.mp4"
    proc = _popen(["-c", _RENDER, run_dir, video], tmp_path)
    deadline = time.time() + 60
    while time.time() < deadline and proc.poll() is None:  # until frames are being encoded
        if video.parent.is_dir() and any(p.name.startswith(".") for p in video.parent.iterdir()):
            break
        time.sleep(0.05)
    time.sleep(0.5)
    assert proc.poll() is None, proc.communicate()[1][-300:]  # 18000 frames: far from done
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert not video.exists()  # no half-encoded video under the final name
    assert not video.parent.exists()  # and no temporary left, nor the directory made for it
