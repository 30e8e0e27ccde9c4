"""Run directories and the files of the output verbs under hostile conditions (SPEC §8.2, §8.3):
a disk that fills up, names too long for the file system, `--out` a link that leads nowhere, .npz
headers that lie, run directories whose files contradict each other, plugins named by a run,
a `latest` that is not a link. Each gives one `error:` line and exit 2 (or a `note:` and exit 0),
nothing half-written, no transient left, and the refusal before the work where it is knowable then.

A full disk is simulated with RLIMIT_FSIZE in a child process: writing past the limit fails with
EFBIG (Python ignores SIGXFSZ), through the same code paths as ENOSPC, for mjformation and ffmpeg.
"""

from __future__ import annotations

import io
import json
import os
import resource
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from mjformation import api, results, rundir

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import cli_env, main_in_process, one_error_line, run_cli, small_consensus, write_yaml  # noqa: E402

NAME_MAX = 255


_main = main_in_process


def _listing(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _hidden(root: Path) -> list[str]:
    return [str(p) for p in root.rglob(".*")]


def _no_work(monkeypatch):
    """Make every kind of work fail loudly: a refusal must come before any of it."""
    from mjformation import render, world

    def fail(*a, **k):
        pytest.fail("the work started before the refusal")

    monkeypatch.setattr(api, "_simulate", fail)
    monkeypatch.setattr(world, "build_world", fail)
    monkeypatch.setattr(render, "FrameRenderer", fail)


@pytest.fixture(scope="module")
def runs(small_runs):
    return small_runs


# --- a full disk ----------------------------------------------------------------------------------


def _with_file_limit(args, cwd, limit: int):
    """The command line whose files cannot grow past `limit` bytes (RLIMIT_FSIZE: a full disk)."""
    return run_cli(args, cwd, timeout=300, limits={resource.RLIMIT_FSIZE: limit},
                   env=cli_env(MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl")))


def test_a_full_disk_after_the_run_says_so_keeps_the_metrics_and_leaves_nothing(tmp_path, tmp_path_factory):
    """The run completes, results.npz (430 kB) cannot be written: one line saying the run finished
    and nothing was kept on disk, its metrics.json on stdout, and neither the run directory, its
    transient nor the directories made for it (`runs/<name>/<backend>/`) left to fill the disk."""
    data = small_consensus()
    data["duration"] = 100.0
    scen = write_yaml(tmp_path / "s.yaml", data)
    # The same run, short and unlimited, first: numba's compiled kernels are then in its on-disk
    # cache, which the limited run could not write (a fresh checkout has none).
    warm = tmp_path_factory.mktemp("warm")
    rc, _, err = run_cli(["run", scen, "--set", "duration=0.5", "--out", warm / "run", "--quiet"], warm)
    assert rc == 0, err
    for out in (["--out", tmp_path / "deep" / "run"], []):
        rc, stdout, err = _with_file_limit(["run", scen, "--quiet", *out], tmp_path, 64 * 1024)
        one_error_line(rc, err, "the run finished (complete, 2001 of 2001 ticks)", "nothing was left on disk",
                        "metrics.json is on stdout")
        m = json.loads(stdout)
        assert m["status"] == "complete" and m["ticks_completed"] == 2001 and "heading_disagreement" in m
        assert _listing(tmp_path) == ["s.yaml"], _listing(tmp_path)


def test_a_full_disk_keeps_the_result_in_memory_for_the_api(tmp_path, monkeypatch):
    """api.run raises RunWriteError with the Result, which writes once there is room again."""
    sc = api.load(write_yaml(tmp_path / "s.yaml", small_consensus()))
    real = rundir.save_npz

    def disk_full(path, arrays):
        Path(path).write_bytes(b"\0" * 1000)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rundir, "save_npz", disk_full)
    with pytest.raises(results.RunWriteError, match="No space left on device") as exc:
        api.run(sc, out=tmp_path / "run")
    assert _listing(tmp_path) == ["s.yaml"]
    monkeypatch.setattr(rundir, "save_npz", real)
    final = results.write(exc.value.result, results.plan(sc.name, "kinematic", tmp_path / "run"))
    assert results.load(final).metrics["status"] == "complete"


@pytest.mark.parametrize("verb", ["plot", "export-csv", "export-mat", "render"])
def test_a_full_disk_during_an_output_verb_leaves_nothing(runs, tmp_path, verb):
    """One error line, no traceback, and neither the output directory nor a file of it left behind."""
    out = tmp_path / "out" / "deeper"
    argv = {"plot": ["plot", runs["phys"], "--out", out],
            "export-csv": ["export", runs["phys"], "--format", "csv", "--out", out],
            "export-mat": ["export", runs["phys"], "--format", "mat", "--out", out / "r.mat"],
            "render": ["render", runs["phys"], "--size", "320x240", "--quiet", "--out", out / "v.mp4"]}[verb]
    rc, stdout, err = _with_file_limit(argv, tmp_path, 2048)
    one_error_line(rc, err, str(out), "cannot be written", "nothing was written")
    assert stdout == "" and _listing(tmp_path) == [], _listing(tmp_path)


def test_a_failure_mid_way_through_the_plots_writes_none_of_them(runs, tmp_path, monkeypatch):
    from mjformation import plots

    def broken(runs_):
        raise ValueError("this figure cannot be drawn")

    monkeypatch.setitem(plots.GENERIC_PLOTS, "trajectories", broken)  # the 4th of 4
    with pytest.raises(ValueError, match="cannot be drawn"):
        plots.write_plots([runs["kin"]], tmp_path / "p")
    assert _listing(tmp_path) == []


# --- names too long for the file system -----------------------------------------------------------


def test_transient_names_always_fit(tmp_path):
    for name in ("run", "a" * 255, "é" * 127 + ".mp4", "b" * 250 + ".png", "x." + "c" * 253):
        for kind, keep in (("partial", True), ("partial", False), ("probe", False), ("old", False)):
            t = results.transient(tmp_path / name, kind, keep_suffix=keep)
            assert t.parent == tmp_path and t.name.startswith(".") and f".{kind}-{os.getpid()}" in t.name
            assert len(os.fsencode(t.name)) <= NAME_MAX, (name, t.name)
            if keep and name.endswith((".mp4", ".png")):
                assert t.suffix == Path(name).suffix
            t.write_bytes(b"")  # the file system takes it
            t.unlink()
    assert results.transient(tmp_path / "run", "partial").name == f".run.partial-{os.getpid()}"  # the usual form


def test_long_names_that_fit_are_written(runs, tmp_path, capsys):
    """A name of 245-250 bytes fits, though `.<name>.partial-<pid>.<ext>` would not: each verb
    writes it (they failed with ENAMETOOLONG tracebacks, `run` after simulating)."""
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    long = "n" * 245
    cases = [(["run", scen, "--quiet", "--out", tmp_path / ("r" * 250)], tmp_path / ("r" * 250) / "results.npz"),
             (["export", runs["kin"], "--format", "mat", "--out", tmp_path / f"{long}.mat"], tmp_path / f"{long}.mat"),
             (["export-mjcf", scen, "--out", tmp_path / f"{long}.xml"], tmp_path / f"{long}.xml"),
             (["render", runs["kin"], "--size", "64x48", "--quiet", "--out", tmp_path / f"{long}.mp4"],
              tmp_path / f"{long}.mp4")]
    for argv, made in cases:
        rc, out, err = _main(argv, capsys)
        assert rc == 0 and err == "", (argv[0], err)
        assert made.is_file()
    assert _hidden(tmp_path) == []


@pytest.mark.parametrize("verb", ["run", "run-default", "export-mat", "export-csv", "export-mjcf", "render", "plot"])
def test_a_name_too_long_is_refused_before_any_work(runs, tmp_path, capsys, monkeypatch, verb):
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    monkeypatch.chdir(tmp_path)
    long = "z" * 256
    argv = {"run": ["run", scen, "--quiet", "--out", tmp_path / long],
            "run-default": ["run", scen, "--quiet", "--set", f"name={'q' * 256}"],
            "export-mat": ["export", runs["kin"], "--format", "mat", "--out", tmp_path / f"{long}.mat"],
            "export-csv": ["export", runs["kin"], "--format", "csv", "--out", tmp_path / long / "csv"],
            "export-mjcf": ["export-mjcf", scen, "--out", tmp_path / f"{long}.xml"],
            "render": ["render", runs["kin"], "--size", "64x48", "--quiet", "--out", tmp_path / f"{long}.mp4"],
            "plot": ["plot", runs["kin"], "--out", tmp_path / long]}[verb]
    _no_work(monkeypatch)
    rc, out, err = _main(argv, capsys)  # a long scenario name may also be refused as such (mjformation.scenario)
    one_error_line(rc, err, *(["bytes; this file system allows at most 255"] if verb != "run-default" else []))
    assert _listing(tmp_path) == ["s.yaml"]


# --- --out a link that leads nowhere --------------------------------------------------------------


@pytest.mark.parametrize("kind", ["dangling", "loop", "under-a-loop"])
def test_out_a_broken_link_is_refused_before_the_run(runs, tmp_path, capsys, monkeypatch, kind):
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    (tmp_path / "dangling").symlink_to("nowhere")
    (tmp_path / "loop").symlink_to("loop2")
    (tmp_path / "loop2").symlink_to("loop")
    out = {"dangling": tmp_path / "dangling", "loop": tmp_path / "loop", "under-a-loop": tmp_path / "loop" / "run"}[kind]
    monkeypatch.setattr(api, "_simulate", lambda *a, **k: pytest.fail("simulated before the refusal"))
    rc, _, err = _main(["run", scen, "--quiet", "--out", out], capsys)
    one_error_line(rc, err, "dangling: a symbolic link to 'nowhere', which does not exist" if kind == "dangling"
                    else "loop: a loop of symbolic links")
    assert _listing(tmp_path) == ["dangling", "loop", "loop2", "s.yaml"]
    for argv in (["plot", out, "--out", out], ["render", out, "--out", tmp_path / "v.mp4"]):
        one_error_line(*_main(argv, capsys)[::2])  # as a run directory to read
    for argv in (["export-mjcf", scen, "--out", out], ["export", runs["kin"], "--format", "mat", "--out", out],
                 ["plot", runs["kin"], "--out", out]):
        one_error_line(*_main(argv, capsys)[::2], "symbolic link")
    assert _listing(tmp_path) == ["dangling", "loop", "loop2", "s.yaml"]


def test_out_a_link_to_a_directory_writes_there(tmp_path, capsys):
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to("real")
    rc, out, err = _main(["run", scen, "--quiet", "--out", tmp_path / "link"], capsys)
    assert rc == 0 and err == "", err
    assert sorted(p.name for p in (tmp_path / "real").iterdir()) == sorted(results.RESULT_FILES)
    assert (tmp_path / "link").is_symlink() and _hidden(tmp_path) == []
    rc, out, err = _main(["run", scen, "--quiet", "--out", tmp_path / "link", "--overwrite", "--set", "seed=4"], capsys)
    assert rc == 0 and results.load(tmp_path / "link").scenario.seed == 4 and _hidden(tmp_path) == []


# --- `latest` that is not a link ------------------------------------------------------------------


def test_a_latest_that_is_a_directory_is_left_alone_with_a_note(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    scen = write_yaml(tmp_path / "s.yaml", small_consensus())
    latest = tmp_path / "runs" / "small-consensus" / "kinematic" / "latest"
    latest.mkdir(parents=True)
    (latest / "mine.txt").write_text("a user's file\n")
    rc, out, err = _main(["run", scen, "--quiet"], capsys)
    assert rc == 0
    assert err == (f"note: {Path.cwd() / 'runs/small-consensus/kinematic/latest'} is not a link but a directory: "
                   "left as it is, and not pointed at this run\n")  # `run` plans its paths absolute
    assert (Path(out.strip()) / "results.npz").is_file()
    assert sorted(p.name for p in latest.iterdir()) == ["mine.txt"]
    assert _hidden(tmp_path) == []  # no `.latest-<pid>` link left beside it


# --- .npz headers that lie, run directories that contradict themselves -----------------------------


def _npz_with(src: Path, dst: Path, member: str, header: dict, data: bytes) -> Path:
    """A copy of run `src` whose `member` array has the given .npy header and data bytes."""
    shutil.copytree(src, dst)
    with zipfile.ZipFile(src / "results.npz") as zin, zipfile.ZipFile(dst / "results.npz", "w") as zout:
        for info in zin.infolist():
            raw = zin.read(info)
            if info.filename == f"{member}.npy":
                buf = io.BytesIO()
                np.lib.format.write_array_header_1_0(buf, header)
                raw = buf.getvalue() + data
            zout.writestr(info, raw)
    return dst


def test_an_npz_header_declaring_a_huge_shape_is_one_error_line(runs, tmp_path, capsys):
    """Declared 120 TB in 64 bytes: refused from the header, before any array is read (not a
    MemoryError traceback in export, plot, render or --ghosts)."""
    bad = _npz_with(runs["kin"], tmp_path / "bad", "pose",
                    {"descr": "<f8", "fortran_order": False, "shape": (10**12, 5, 3)}, b"\0" * 64)
    says = [f"{bad / 'results.npz'}: pose: its header declares shape (1000000000000, 5, 3)", "but the archive holds 64"]
    for argv in (["export", bad, "--format", "csv", "--out", tmp_path / "csv"],
                 ["export", bad, "--format", "mat", "--out", tmp_path / "r.mat"],
                 ["plot", bad, "--out", tmp_path / "plots"],
                 ["render", bad, "--size", "64x48", "--quiet", "--out", tmp_path / "v.mp4"],
                 ["render", runs["phys"], "--ghosts", bad, "--size", "64x48", "--quiet", "--out", tmp_path / "g.mp4"]):
        one_error_line(*_main(argv, capsys)[::2], *says)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad"]


def _damaged(src: Path, dst: Path, arrays=None, metrics=None, scenario=None) -> Path:
    """A copy of run `src` with its arrays, metrics or scenario passed through the given edits."""
    shutil.copytree(src, dst)
    if arrays is not None:
        with np.load(src / "results.npz") as z:
            a = {k: z[k] for k in z.files}
        arrays(a)
        np.savez(dst / "results.npz", **a)
    if metrics is not None:
        m = json.loads((src / "metrics.json").read_text())
        metrics(m)
        (dst / "metrics.json").write_text(json.dumps(m))
    if scenario is not None:
        sc = yaml.safe_load((src / "scenario.yaml").read_text())
        scenario(sc)
        (dst / "scenario.yaml").write_text(yaml.safe_dump(sc))
    return dst


def _drop_tick(a):
    for k in list(a):
        if k != "names":
            a[k] = a[k][:-1]


DAMAGES = {  # each must be refused by plot, export and render
    "cmd-one-tick-short": ("kin", dict(arrays=lambda a: a.update(cmd=a["cmd"][:-1])),
                           "cmd has shape (10, 3, 2), but the run has 11 ticks, 3 robots"),
    "vel-a-robot-too-many": ("kin", dict(arrays=lambda a: a.update(vel=np.zeros((11, 4, 2)))),
                             "vel has shape (11, 4, 2)"),
    "saturated-wrong-shape": ("kin", dict(arrays=lambda a: a.update(saturated=np.zeros((11, 3, 2), bool))),
                              "saturated has shape (11, 3, 2)"),
    "a-name-changed": ("kin", dict(arrays=lambda a: a.update(names=np.array(["L0", "F1", "X9"]))),
                       "names[2] is 'X9' where scenario.yaml has robot 'F2'"),
    "names-not-text": ("kin", dict(arrays=lambda a: a.update(names=np.array([1, 2, 3]))),
                       "names is of type int64, not text"),
    "t-not-the-ticks": ("kin", dict(arrays=lambda a: a.update(t=a["t"] * 2)),
                        "t[1] is 0.1 but tick 1 of scenario.yaml's control_dt 0.05 s is at 0.05"),
    "other-duration": ("kin", dict(scenario=lambda s: s.update(duration=1.0)),
                       "ticks_total 11, but scenario.yaml's run has 21 ticks"),
    "physics-arrays-on-a-kinematic-run": ("kin", dict(arrays=lambda a: a.update(wheel_speed=np.zeros((11, 3, 2)))),
                                          "holds physics arrays (wheel_speed) but metrics.json says a kinematic run"),
    "physics-run-without-qpos": ("phys", dict(arrays=lambda a: a.pop("qpos")), "missing arrays qpos (of a physics run)"),
    "arrays-a-tick-short": ("kin", dict(arrays=_drop_tick), "t has shape (10,), but the run has 11 ticks"),
    "complete-but-short": ("kin", dict(arrays=_drop_tick, metrics=lambda m: m.update(ticks_completed=10)),
                           "status complete but 10 of 11 ticks completed"),
    "provenance-not-a-mapping": ("kin", dict(metrics=lambda m: m.update(provenance="kinematic")),
                                 "provenance is a str, not a mapping"),
    "backend-unknown": ("kin", dict(metrics=lambda m: m["provenance"].update(backend="gazebo")),
                        "provenance.backend 'gazebo' is neither kinematic nor physics"),
    "status-unknown": ("kin", dict(metrics=lambda m: m.update(status="finished")),
                       "status 'finished' is not one of complete, diverged, interrupted"),
    "scenario-of-other-robots": ("kin", dict(scenario=lambda s: s.update(robots=s["robots"][:2],
                                                                         graph={"edges": [["L0", "F1"]]})),
                                 "names has shape (3,), but the run has 11 ticks, 2 robots"),
    "scenario-invalid": ("kin", dict(scenario=lambda s: s.update(control_dt=-1)), "control_dt"),
    "names-bytes": ("kin", dict(arrays=lambda a: a.update(names=a["names"].astype("S"))),
                    "names is of type |S2, not text"),
    "object-array": ("kin", dict(arrays=lambda a: a.update(extra=np.array([{"a": 1}], dtype=object))),
                     "extra: holds Python objects"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGES))
def test_a_run_directory_that_contradicts_itself_is_refused_by_load(runs, tmp_path, damage):
    which, edits, says = DAMAGES[damage]
    bad = _damaged(runs[which], tmp_path / "bad", **edits)
    with pytest.raises(results.RunDirError) as exc:
        results.load(bad)
    text = str(exc.value)
    assert text.startswith(str(bad / "")) and says in text and "\n" not in text, text


def test_plot_export_render_refuse_a_contradictory_run_before_writing(runs, tmp_path, capsys):
    """plot on a run whose scenario.yaml is another scenario's (an l–φ one of robots L, A, B) wrote
    four figures, then failed."""
    other = yaml.safe_load((runs["lphi"] / "scenario.yaml").read_text().replace("L0", "L").replace("F1", "A")
                           .replace("F2", "B"))
    bad = _damaged(runs["kin"], tmp_path / "bad", scenario=lambda s: (s.clear(), s.update(other)))
    for argv in (["plot", bad, "--out", tmp_path / "plots"],
                 ["export", bad, "--format", "csv", "--out", tmp_path / "csv"],
                 ["render", bad, "--size", "64x48", "--quiet", "--out", tmp_path / "v.mp4"]):
        one_error_line(*_main(argv, capsys)[::2], str(bad / "results.npz"), "names[0] is 'L0' where scenario.yaml has robot 'L'")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad"]


def test_partial_runs_still_load(runs, tmp_path):
    """An interrupted run holds the ticks it completed: consistent, and accepted."""
    part = _damaged(runs["phys"], tmp_path / "part", arrays=lambda a: [a.update({k: v[:4]}) for k, v in list(a.items())
                                                                      if k != "names"],
                    metrics=lambda m: m.update(status="interrupted", ticks_completed=4))
    run = results.load(part)
    assert len(run.arrays["t"]) == 4 and run.arrays["qpos"].shape[0] == 4


# --- plugins are never imported to read a run -----------------------------------------------------

PLUGIN = '''
import numpy as np, pathlib
from mjformation import register_controller
pathlib.Path(__file__).with_name("imported").touch()

@register_controller("spin", uses_graph=False)
def spin(state, k, ctx):
    cmd = np.zeros((len(state.pose), 2))
    cmd[:, 1] = ctx.config.rate
    return cmd
'''


def test_reading_a_run_back_imports_its_recorded_plugin_and_goes_on_without_it_once_moved(tmp_path):
    """render, plot and export import the plugin a run records (its controller's hooks draw the
    run); once the file has moved they still work, with a note, on the generic hooks."""
    plug = tmp_path / "plug"
    plug.mkdir()
    (plug / "spin.py").write_text(PLUGIN)
    data = small_consensus()
    del data["graph"]
    data.update(plugins=["spin.py"], controller={"type": "spin", "rate": 0.5})
    scen = write_yaml(plug / "s.yaml", data)
    rc, _, err = run_cli(["run", scen, "--quiet", "--out", tmp_path / "run"], cwd=tmp_path)
    assert rc == 0, err
    (plug / "imported").unlink()  # the run imported it
    for argv, made in ((["render", tmp_path / "run", "--size", "64x48", "--quiet"], tmp_path / "run" / "video.mp4"),
                       (["plot", tmp_path / "run", "--out", tmp_path / "plots"], tmp_path / "plots" / "headings.png"),
                       (["export", tmp_path / "run", "--format", "csv"], tmp_path / "run" / "export" / "robots.csv")):
        rc, _, err = run_cli(argv, cwd=tmp_path)
        assert rc == 0 and err == "", (argv[0], err)
        assert made.is_file() and (plug / "imported").exists(), argv[0]
        (plug / "imported").unlink()
    (plug / "spin.py").rename(plug / "moved.py")
    rc, _, err = run_cli(["render", tmp_path / "run", "--size", "64x48", "--quiet", "--out", tmp_path / "v.mp4"],
                         cwd=tmp_path)
    assert rc == 0 and (tmp_path / "v.mp4").is_file(), err
    assert err and all(ln.startswith("note: ") for ln in err.splitlines()) and "missing here" in err, err
