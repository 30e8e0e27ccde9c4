"""What users feed the package: scenario files and `--set` overrides at their edges (duplicate
edges, YAML merge keys, devices and FIFOs, long names), and videos on a pip-only machine (the
README's notebook lines with no system ffmpeg)."""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

from mjformation import cli, media
from mjformation import scenario as scenario_mod
from mjformation.channel import Channel, CommunicationSpec
from mjformation.schema import ScenarioError

from helpers import ROOT, one_error_line, run_cli, small_consensus, write_yaml


def _validate(capsys, path, *sets) -> tuple[int, str]:
    """`mjformation validate PATH --set ...` in this process: (exit code, stderr)."""
    args = ["validate", str(path), "--quiet"]
    for item in sets:
        args += ["--set", item]
    rc = cli.main(args)
    return rc, capsys.readouterr().err


# --- duplicate edges --------------------------------------------------------------------------------


@pytest.mark.parametrize("edges", [
    [["L0", "F1"], ["F1", "F2"], ["L0", "F1"]],
    [["L0", "F1", 1.0], ["F1", "F2"], ["L0", "F1", 2.5]],  # the same link with another weight
])
@pytest.mark.parametrize("with_channel", [False, True])
def test_a_duplicate_edge_is_refused_naming_it(tmp_path, capsys, edges, with_channel):
    data = small_consensus()
    data["graph"]["edges"] = edges
    if with_channel:
        data["communication"] = {"loss": 0.2}
    rc, err = _validate(capsys, write_yaml(tmp_path / "dup.yaml", data))
    one_error_line(rc, err, "graph.edges: edge L0 -> F1 is given twice (edges 0 and 2)")


def test_run_of_a_duplicate_edge_writes_nothing(tmp_path, capsys):
    data = small_consensus()
    data["graph"]["edges"].append(["F1", "F2"])
    path = write_yaml(tmp_path / "dup.yaml", data)
    rc = cli.main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    one_error_line(rc, capsys.readouterr().err, "edge F1 -> F2 is given twice")
    assert not (tmp_path / "out").exists()


def test_the_channel_refuses_a_link_listed_twice():
    with pytest.raises(ValueError, match="listed twice"):
        Channel(np.array([0, 0]), np.array([1, 1]), CommunicationSpec(loss=0.5), dt=0.01, ticks=10, seed=0, names=["L0", "F1"])
    Channel(np.array([0, 1]), np.array([1, 0]), CommunicationSpec(loss=0.5), dt=0.01, ticks=10, seed=0, names=["L0", "F1"])


# --- YAML merge keys ---------------------------------------------------------------------------------

MERGED = """\
schema: 1
name: merged
duration: 0.5
control_dt: 0.05
robots:
  - &robot {name: L0, pose: [0, 0, 0], robot: burger}
  - {<<: *robot, name: F1, pose: [0, 1, 0.5]}
  - <<: *robot
    name: F2
    pose: [0, 2, -0.5]
leader: {robot: L0, reference: {speed: 0.2, heading: pi/4}}
graph: {edges: [[L0, F1], [F1, F2]]}
controller: {type: consensus, k_heading: 1.0, k_speed: 1.0}
"""


def test_merge_keys_give_the_same_scenario_as_written_out(tmp_path):
    merged = scenario_mod.load(_write(tmp_path / "merged.yaml", MERGED))
    plain = small_consensus()
    plain.update(name="merged")
    plain["leader"]["reference"]["speed"] = 0.2
    for r in plain["robots"]:
        r["robot"] = "burger"
    assert merged == scenario_mod.from_dict(plain)


def test_merge_precedence_own_keys_then_earlier_sources():
    text = "a: &a {x: 1, y: 1}\nb: &b {y: 2, z: 2}\nc: {<<: [*a, *b], z: 3}\n"
    assert yaml.load(text, Loader=scenario_mod.Loader)["c"] == {"x": 1, "y": 1, "z": 3}


@pytest.mark.parametrize("text, problem", [
    ("a: &a {x: 1}\nb: {<<: *a, x: 2, x: 3}\n", "duplicate key 'x'"),  # own keys: still a duplicate
    ("b: {<<: {x: 1, x: 2}}\n", "duplicate key 'x'"),  # inside an inline merge source
    ("b: {<<: [1, 2]}\n", "a merge key (<<) takes a mapping or a list of mappings"),
    ("b: &b {c: 1, <<: *b}\n", "a mapping merges itself"),
])
def test_bad_merges_are_one_line_errors(tmp_path, capsys, text, problem):
    rc, err = _validate(capsys, _write(tmp_path / "bad.yaml", text))
    one_error_line(rc, err, problem)


def test_chained_merges_keep_each_key_once(tmp_path):
    """Each level merges the one below twice: without de-duplication the last mapping would hold
    2^40 pairs (a merge bomb); with it, each holds its distinct keys."""
    lines = ["a0: &a0 {k: 0}"] + [f"a{i}: &a{i} {{<<: [*a{i - 1}, *a{i - 1}], j{i}: {i}}}" for i in range(1, 41)]
    data = yaml.load("\n".join(lines), Loader=scenario_mod.Loader)
    assert len(data["a40"]) == 41 and data["a40"]["j1"] == 1


def test_wide_merges_stop_at_the_budget(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(scenario_mod.yamlio, "MAX_MERGED", 1_000)
    keys = ", ".join(f"k{i}: {i}" for i in range(100))
    text = f"base: &b {{{keys}}}\nm: [{', '.join(['{<<: *b}'] * 11)}]\n"
    rc, err = _validate(capsys, _write(tmp_path / "bomb.yaml", text))
    one_error_line(rc, err, "merge keys copy more than 1,000 values")


# --- --set paths --------------------------------------------------------------------------------------


def test_set_indexes_lists_with_ascii_digits_only(tmp_path, capsys):
    path = write_yaml(tmp_path / "ok.yaml", small_consensus())
    for digit in ("١", "𝟏", "１"):  # Arabic-Indic, mathematical and fullwidth one
        rc, err = _validate(capsys, path, f"robots.{digit}.pose=[0, 5, 0]")
        one_error_line(rc, err, f"--set robots.{digit}: no list item named {digit!r}")
    sc = scenario_mod.load(path, ["robots.1.pose=[0, 5, 0]"])
    assert sc.robots[1].pose == (0.0, 5.0, 0.0)


@pytest.mark.parametrize("item", [".duration=1", "duration.=1", "robots..pose=1", "leader..robot=F1"])
def test_set_names_an_empty_path_segment(tmp_path, capsys, item):
    rc, err = _validate(capsys, write_yaml(tmp_path / "ok.yaml", small_consensus()), item)
    one_error_line(rc, err, "empty key in the path")


@pytest.mark.parametrize("key, shown", [("", "''"), (" duration", "' duration'"), ("dur\u0430tion", "'dur\\u0430tion'")])
def test_an_unknown_key_the_path_cannot_show_is_quoted(tmp_path, capsys, key, shown):
    data = small_consensus()
    data[key] = 1
    rc, err = _validate(capsys, write_yaml(tmp_path / "key.yaml", data))
    one_error_line(rc, err, f"unknown key {shown}")


# --- what a scenario file can be --------------------------------------------------------------------


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_a_device_is_refused_before_reading(tmp_path):
    # the address space capped (4 GB, as test_fuzz's runs; a run needs under 1 GB): a reader that
    # never stops fails here instead of taking the machine's memory
    rc, _, err = run_cli(["run", "/dev/zero", "--out", tmp_path / "out"], tmp_path, timeout=300,
                         limits={resource.RLIMIT_AS: 4 << 30})
    assert rc == 2 and err == "error: /dev/zero: is not a regular file (a character device)\n"
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "scenario.yaml"
    os.mkfifo(fifo)
    rc, _, err = run_cli(["validate", fifo], tmp_path, timeout=300)  # the timeout only guards a hang
    assert rc == 2 and err == f"error: {fifo}: is not a regular file (a FIFO)\n"


def test_a_directory_is_refused(tmp_path, capsys):
    rc, err = _validate(capsys, tmp_path)
    assert rc == 2 and err == f"error: {tmp_path}: is not a regular file (a directory)\n"


def test_files_above_the_size_cap_are_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(scenario_mod.yamlio, "MAX_FILE_BYTES", 400)
    path = write_yaml(tmp_path / "ok.yaml", small_consensus())
    assert path.stat().st_size < 400 and _validate(capsys, path)[0] == 0
    path.write_text(path.read_text() + "#" * 400 + "\n")
    rc, err = _validate(capsys, path)
    assert rc == 2 and err == f"error: {path}: is larger than 400 bytes: not a scenario file\n"


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs /proc")
def test_a_file_that_reports_size_zero_is_still_read_within_the_cap(monkeypatch):
    """/proc files are regular files of size 0 whose content is generated as they are read: the
    read itself is bounded, not only the size that stat reports."""
    assert os.stat("/proc/self/status").st_size == 0
    monkeypatch.setattr(scenario_mod.yamlio, "MAX_FILE_BYTES", 20)
    with pytest.raises(ScenarioError, match="is larger than 20 bytes"):
        scenario_mod.read_yaml("/proc/self/status")


def test_the_size_cap_is_documented():
    assert f"at most {scenario_mod.MAX_FILE_BYTES:,} bytes" in scenario_mod.format_reference()
    assert scenario_mod.MAX_FILE_BYTES == 10_000_000


@pytest.mark.parametrize("encode", [
    lambda text: b"\xef\xbb\xbf" + text.encode("utf-8"),  # UTF-8 with a byte-order mark
    lambda text: text.encode("utf-16"),  # UTF-16 with its byte-order mark
    lambda text: text.replace("\n", "\r\n").encode("utf-8"),  # Windows line ends
])
def test_byte_order_marks_and_line_ends(tmp_path, encode):
    plain = tmp_path / "plain.yaml"
    write_yaml(plain, small_consensus())
    other = tmp_path / "other.yaml"
    other.write_bytes(encode(plain.read_text()))
    assert scenario_mod.load(other) == scenario_mod.load(plain)


# --- names that become file names ---------------------------------------------------------------------


def test_a_long_name_is_refused_before_the_run(tmp_path):
    path = write_yaml(tmp_path / "ok.yaml", small_consensus())
    rc, _, err = run_cli(["run", path, "--set", "name=" + "n" * 300], tmp_path)
    assert rc == 2
    assert err == f"error: {path}: name: 300 characters: at most {scenario_mod.MAX_NAME_LEN} (it names files and directories)\n"
    assert not (tmp_path / "runs").exists()  # refused at validation: nothing simulated, nothing written


def test_every_path_made_from_the_longest_name_fits(tmp_path, monkeypatch):
    """A name at the cap: the run directory and the renders/ copy (the longest name derived from
    it, with a -n suffix) are created, and each file name is within 255 bytes."""
    from mjformation import api
    from mjformation.render import copy_to_renders_dir

    name = "n" * scenario_mod.MAX_NAME_LEN
    monkeypatch.chdir(tmp_path)
    sc = api.load(small_consensus(), [f"name={name}"])
    out = api.run(sc, backend="kinematic")
    assert out.path.parent.parent.name == name and (out.path / "results.npz").is_file()
    video = tmp_path / "video.mp4"
    video.write_bytes(b"")
    copies = [copy_to_renders_dir(video, name, "kinematic") for _ in range(12)]
    assert copies[-1].name.endswith("-11.mp4")
    longest = max(len(p.name.encode()) for p in [*copies, *tmp_path.rglob("*")])
    assert longest <= 255 - 64  # room to spare for the hidden transients written beside them
    assert f"at most {scenario_mod.MAX_NAME_LEN} characters" in scenario_mod.format_reference()


# --- videos without a system ffmpeg ----------------------------------------------------------------------


def _no_ffmpeg_env(tmp_path) -> dict:
    """The environment of a pip-only machine: PATH holds no ffmpeg (an empty directory)."""
    empty = tmp_path / "empty-path"
    empty.mkdir(exist_ok=True)
    env = dict(os.environ, PATH=str(empty), PYTHONPATH=str(ROOT), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    env.pop("IMAGEIO_FFMPEG_EXE", None)
    return env


def _python(code: str, tmp_path, env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=600)


def _readme_python_api_block() -> str:
    readme = (ROOT / "docs/api.md").read_text(encoding="utf-8")
    section = readme.split("# Python API", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_readme_notebook_lines_run_without_a_system_ffmpeg(tmp_path):
    """The README's Python API block, as written (shorter: duration=1 instead of 10), on a PATH
    with no ffmpeg; then what it promises: show_video makes an H.264 <video>, write_video works,
    and read_video gives the frames back."""
    block = _readme_python_api_block()
    assert "mediapy.show_video(frames" in block and "mjf.read_video(video)" in block
    block = block.replace('"scenarios/', f'"{ROOT}/scenarios/').replace('["duration=10"]', '["duration=1"]')
    checks = textwrap.dedent("""
        import shutil
        assert shutil.which("ffmpeg") is None
        assert frames.dtype == np.uint8 and frames.shape == (6, 120, 160, 3)  # 1 s at 5 fps, both ends
        html = mediapy.show_video(frames, fps=5, return_html=True)
        assert "<video" in html and "data:video/mp4;base64," in html
        mediapy.write_video("again.mp4", frames, fps=5)
        again = mjf.read_video("again.mp4")
        assert again.frames.shape == frames.shape and again.fps == 5
        assert np.abs(again.frames.astype(int) - frames).mean() < 8  # H.264 of the same frames
        assert back.frames.shape == (31, 240, 320, 3) and back.fps == 30  # the render: 1 s at 30 fps
        print("checked")
    """)
    proc = _python("import numpy as np\n" + block + checks, tmp_path, _no_ffmpeg_env(tmp_path))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "<IPython.core.display.HTML object>" in proc.stdout  # show_video outside a notebook
    assert proc.stdout.rstrip().endswith("checked")


@pytest.mark.parametrize("order", ["mediapy first", "mjformation first"])
def test_mediapy_uses_the_package_ffmpeg_once_set_up_at_the_point_of_use(tmp_path, order):
    imports = "import mediapy, mjformation" if order == "mediapy first" else "import mjformation, mediapy"
    code = textwrap.dedent(f"""
        {imports}
        import numpy as np
        from mjformation import media
        assert media.mediapy_module() is mediapy
        frames = np.zeros((3, 16, 16, 3), np.uint8)
        frames[1] = 255
        mediapy.write_video("v.mp4", frames, fps=10)
        back = mjformation.read_video("v.mp4")
        assert back.frames.shape == (3, 16, 16, 3) and back.fps == 10, back.frames.shape
        assert back.frames[1].min() > 200 and back.frames[0].max() < 50
        print(media.ffmpeg_exe())
    """)
    proc = _python(code, tmp_path, _no_ffmpeg_env(tmp_path))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "imageio_ffmpeg" in proc.stdout or os.environ.get("IMAGEIO_FFMPEG_EXE")


def test_importing_the_package_stays_cheap(tmp_path):
    """`import mjformation` neither imports mediapy (matplotlib, IPython) nor NumPy, MuJoCo or
    numba: the command line installs its signal handlers right after it."""
    code = ("import sys, mjformation; heavy = {'mediapy', 'matplotlib', 'IPython', 'numpy', 'mujoco', 'numba', "
            "'imageio_ffmpeg', 'yaml'}; print(sorted(heavy & {m.split('.')[0] for m in sys.modules}))")
    proc = _python(code, tmp_path, _no_ffmpeg_env(tmp_path))
    assert proc.returncode == 0 and proc.stdout.strip() == "[]", proc.stdout + proc.stderr
    from mjformation import register_controller  # still there, imported on first use
    assert callable(register_controller)


def test_read_video_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such video file"):
        media.read_video(tmp_path / "missing.mp4")
    with pytest.raises(ValueError, match="is not a file"):
        media.read_video(tmp_path)
    (tmp_path / "text.mp4").write_text("not a video\n")
    with pytest.raises(ValueError, match="not a video that ffmpeg can read"):
        media.read_video(tmp_path / "text.mp4")


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path
