"""The output verbs through the command line: plot, export, render, view, export-mjcf."""

from __future__ import annotations

import subprocess
import sys

import mujoco
import numpy as np
import pytest
from _gate import held_render_script, wait_reached, wait_until
from helpers import HANG, ROOT, cli_env, one_error_line, run_cli

EX1 = ROOT / "scenarios" / "paper_example1_consensus.yaml"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "r"
    rc, _, err = run_cli(["run", EX1, "--set", "duration=1", "--out", out], out.parent)
    assert rc == 0, err
    return out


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
        rc, _, err = run_cli([*verb], tmp_path)
        one_error_line(rc, err, str(broken))
    assert not (broken / "video.mp4").exists() and not (tmp_path / "p").exists()


def test_plot_and_export_write_their_files(run_dir, tmp_path):
    rc, out, err = run_cli(["plot", run_dir, "--out", tmp_path / "plots", "--format", "svg"], tmp_path)
    assert rc == 0, err
    assert {p.name for p in (tmp_path / "plots").iterdir()} >= {"headings.svg", "speeds.svg", "trajectories.svg"}
    rc, out, err = run_cli(["export", run_dir, "--format", "mat", "--out", tmp_path / "r.mat"], tmp_path)
    assert rc == 0 and (tmp_path / "r.mat").is_file(), err


def test_view_without_a_display_says_so(run_dir, tmp_path):
    rc, _, err = run_cli(["view", run_dir], tmp_path, env=cli_env(DISPLAY=None, WAYLAND_DISPLAY=None))
    one_error_line(rc, err, "no display", "mjformation render")


def test_export_mjcf_writes_a_world_that_mujoco_loads(tmp_path):
    rc, out, err = run_cli(["export-mjcf", EX1, "--out", tmp_path / "world.xml"], tmp_path)
    assert rc == 0, err
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "world.xml"))
    assert model.nu == 10 and int(np.sum(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)) == 5
    for name in ("L0", "F1", "F2", "F3", "F4"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{name}/chassis") >= 0


def test_render_writes_a_video_of_the_run(run_dir, tmp_path):
    rc, out, err = run_cli(["render", run_dir, "--out", tmp_path / "v.mp4", "--size", "96x64", "--fps", "10",
                            "--copy-to-renders"], tmp_path)
    assert rc == 0, err
    assert (tmp_path / "v.mp4").stat().st_size > 0
    assert len(list((tmp_path / "renders").glob("paper-example-1-kinematic-*.mp4"))) == 1


_RENDER_HELD = held_render_script('from mjformation.cli import main\nsys.exit(main(sys.argv[3:]))')


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_during_render_exits_128_plus_signum_and_leaves_no_partial_video(tmp_path, sig):
    """`render` held at frame 20 of 60 (a test-side gate: the frame waits for a file), its
    temporary video being written, when the signal comes."""
    import signal

    run, gate, out = tmp_path / "run", tmp_path / "gate", tmp_path / "v"
    gate.mkdir()
    rc, _, err = run_cli(["run", EX1, "--set", "duration=2", "--out", run], tmp_path)
    assert rc == 0, err
    proc = subprocess.Popen([sys.executable, "-c", _RENDER_HELD, str(gate), "20", "render", str(run),
                             "--out", str(out / "video.mp4"), "--size", "320x240", "--quiet"],
                            cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    wait_reached(gate, proc)
    wait_until(lambda: out.is_dir() and any(out.iterdir()), proc, "ffmpeg's output exists (it has 20 frames)")
    assert [p.name.startswith(".video.partial-") for p in out.iterdir()] == [True]
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 128 + getattr(signal, sig), err
    assert "Traceback" not in err
    assert not out.exists()  # neither a half-encoded video nor its temporary, nor the directory made for them
    assert (run / "results.npz").is_file()  # the run itself is untouched
