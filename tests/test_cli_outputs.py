"""The output verbs through the command line: plot, export, render, view, export-mjcf."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from _gate import held_render_script

ROOT = Path(__file__).resolve().parents[1]
EX1 = ROOT / "scenarios" / "paper_example1_consensus.yaml"
HANG = 600  # s: a guard against a stuck test, never what decides a healthy one


def cli(*args, cwd, env=None):
    proc = subprocess.run([sys.executable, "-m", "mjformation", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=HANG, env=env)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "r"
    rc, _, err = cli("run", EX1, "--set", "duration=1", "--out", out, cwd=out.parent)
    assert rc == 0, err
    return out


def one_error_line(rc, err, *words):
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.mark.parametrize("damage", ["missing-npz", "corrupt-npz", "corrupt-json", "no-dir"])
def test_render_plot_export_refuse_a_broken_run_directory(run_dir, tmp_path, damage):
    broken = tmp_path / "broken"
    if damage != "no-dir":
        broken.mkdir()
        for f in ("results.npz", "metrics.json", "scenario.yaml"):
            (broken / f).write_bytes((run_dir / f).read_bytes())
        if damage == "missing-npz":
            (broken / "results.npz").unlink()
        elif damage == "corrupt-npz":
            (broken / "results.npz").write_bytes(b"PK\x03\x04 not a zip")
        else:
            (broken / "metrics.json").write_text("{not json")
    for verb in (["render", broken, "--size", "64x48"], ["plot", broken, "--out", tmp_path / "p"],
                 ["export", broken, "--format", "csv", "--out", tmp_path / "e"]):
        rc, _, err = cli(*verb, cwd=tmp_path)
        one_error_line(rc, err, str(broken))
    assert not (broken / "video.mp4").exists() and not (tmp_path / "p").exists()


def test_plot_and_export_write_their_files(run_dir, tmp_path):
    rc, out, err = cli("plot", run_dir, "--out", tmp_path / "plots", "--format", "svg", cwd=tmp_path)
    assert rc == 0, err
    assert {p.name for p in (tmp_path / "plots").iterdir()} >= {"headings.svg", "speeds.svg", "trajectories.svg"}
    rc, out, err = cli("export", run_dir, "--format", "mat", "--out", tmp_path / "r.mat", cwd=tmp_path)
    assert rc == 0 and (tmp_path / "r.mat").is_file(), err


def test_view_without_a_display_says_so(run_dir, tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    rc, _, err = cli("view", run_dir, cwd=tmp_path, env=env)
    one_error_line(rc, err, "no display", "mjformation render")


def test_export_mjcf_writes_a_world_that_mujoco_loads(tmp_path):
    rc, out, err = cli("export-mjcf", EX1, "--out", tmp_path / "world.xml", cwd=tmp_path)
    assert rc == 0, err
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "world.xml"))
    assert model.nu == 10 and int(np.sum(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)) == 5
    for name in ("L0", "F1", "F2", "F3", "F4"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{name}/chassis") >= 0


def test_render_writes_a_video_of_the_run(run_dir, tmp_path):
    rc, out, err = cli("render", run_dir, "--out", tmp_path / "v.mp4", "--size", "96x64", "--fps", "10",
                       "--copy-to-renders", cwd=tmp_path)
    assert rc == 0, err
    assert (tmp_path / "v.mp4").stat().st_size > 0
    assert len(list((tmp_path / "renders").glob("paper-example-1-kinematic-*.mp4"))) == 1


_RENDER_HELD = held_render_script('from mjformation.cli import main\nsys.exit(main(sys.argv[3:]))')


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_during_render_exits_128_plus_signum_and_leaves_no_partial_video(tmp_path, sig):
    """`render` held at frame 20 of 60 (a test-side gate: the frame waits for a file), its
    temporary video being written, when the signal comes."""
    import signal
    import time

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _gate import wait_reached

    run, gate, out = tmp_path / "run", tmp_path / "gate", tmp_path / "v"
    gate.mkdir()
    rc, _, err = cli("run", EX1, "--set", "duration=2", "--out", run, cwd=tmp_path)
    assert rc == 0, err
    proc = subprocess.Popen([sys.executable, "-c", _RENDER_HELD, str(gate), "20", "render", str(run),
                             "--out", str(out / "video.mp4"), "--size", "320x240", "--quiet"],
                            cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    wait_reached(gate, proc)
    give_up = time.monotonic() + HANG
    while not (out.is_dir() and any(out.iterdir())):  # ffmpeg has 20 frames: its output exists
        assert proc.poll() is None and time.monotonic() < give_up
        time.sleep(0.01)
    assert [p.name.startswith(".video.partial-") for p in out.iterdir()] == [True]
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 128 + getattr(signal, sig), err
    assert "Traceback" not in err
    assert not out.exists()  # neither a half-encoded video nor its temporary, nor the directory made for them
    assert (run / "results.npz").is_file()  # the run itself is untouched
