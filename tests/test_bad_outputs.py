"""Where the secondary commands write, and their options: one `error:` line and exit 2, nothing
written (SPEC §8.2): unwritable `--out`s, render options out of range (`--fps 1e6`), an export that fails
half-way (no files left), a `compare` that cannot finish (no half comparison)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from mjformation import results

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import ROOT, main_in_process, one_error_line, small_consensus, write_yaml  # noqa: E402

EX2 = ROOT / "scenarios" / "paper_example2_lphi.yaml"


@pytest.fixture(scope="module")
def runs(small_runs):
    return small_runs


@pytest.fixture
def afile(tmp_path):
    path = tmp_path / "afile"
    path.write_text("in the way\n")
    return path


_main = main_in_process


def _refused(argv, capsys, says: str):
    rc, out, err = _main(argv, capsys)
    one_error_line(rc, err, says)
    assert out == "", out


@pytest.mark.parametrize("verb", ["plot", "export-csv", "export-mat", "render"])
def test_an_output_under_a_file_is_one_error_line(runs, afile, capsys, verb):
    target = {"plot": afile / "sub", "export-csv": afile / "sub", "export-mat": afile / "x.mat",
              "render": afile / "x.mp4"}[verb]
    argv = {"plot": ["plot", runs["kin"], "--out", target],
            "export-csv": ["export", runs["kin"], "--format", "csv", "--out", target],
            "export-mat": ["export", runs["kin"], "--format", "mat", "--out", target],
            "render": ["render", runs["kin"], "--size", "64x48", "--quiet", "--out", target]}[verb]
    _refused(argv, capsys, f"{afile}")
    assert afile.read_text() == "in the way\n"


def test_an_output_that_is_a_file_is_refused(runs, afile, capsys):
    _refused(["plot", runs["kin"], "--out", afile], capsys, f"{afile}: exists and is not a directory")
    _refused(["export", runs["kin"], "--format", "csv", "--out", afile], capsys, f"{afile}: exists and is not a directory")


def test_a_read_only_place_is_refused(runs, capsys):
    """/proc refuses new files whatever the permission bits say (even to root): the probe catches it."""
    _refused(["plot", runs["kin"], "--out", "/proc/mjformation-test"], capsys, "/proc/mjformation-test: cannot be created")
    _refused(["export", runs["kin"], "--format", "mat", "--out", "/proc/x.mat"], capsys, "/proc: cannot write there")
    _refused(["render", runs["kin"], "--size", "64x48", "--quiet", "--out", "/proc/x.mp4"], capsys, "/proc: cannot write there")


def test_an_empty_out_is_refused(runs, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _refused(["plot", runs["kin"], "--out", ""], capsys, "argument --out: an empty path")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("option, says", [
    (["--fps", "inf"], "fps inf must lie in (0, 1000]"),
    (["--fps", "1e6"], "fps 1e+06 must lie in (0, 1000]"),
    (["--crf", "-1"], "crf -1: x264's quality scale runs from 0 (lossless) to 51"),
    (["--crf", "100"], "crf 100: x264's quality scale"),
])
def test_render_options_out_of_range(runs, tmp_path, capsys, option, says):
    out = tmp_path / "v" / "video.mp4"
    _refused(["render", runs["kin"], "--size", "64x48", "--quiet", "--out", out, *option], capsys, says)
    assert not out.parent.exists()  # checked before anything is made


def test_ghosts_must_be_a_kinematic_run(runs, tmp_path, capsys):
    _refused(["render", runs["phys"], "--size", "64x48", "--quiet", "--ghosts", runs["phys"], "--out", tmp_path / "v.mp4"],
             capsys, "a physics run; ghosts are a kinematic run of the same robots")


def test_a_failed_csv_export_writes_nothing(runs, tmp_path, capsys):
    """A run whose scenario.yaml names robots its arrays lack: the pairs table cannot be made, and
    the tables computed before it are not left behind (each file is also written atomically)."""
    broken = tmp_path / "broken"
    broken.mkdir()
    for f in results.RESULT_FILES:
        (broken / f).write_bytes((runs["lphi"] / f).read_bytes())
    sc = yaml.safe_load((broken / "scenario.yaml").read_text())
    sc["controller"]["pairs"][0]["leader"] = "Nobody"
    (broken / "scenario.yaml").write_text(yaml.safe_dump(sc))
    out = tmp_path / "csv"
    _refused(["export", broken, "--format", "csv", "--out", out], capsys, f"{broken / 'scenario.yaml'}: ")
    assert not out.exists() or list(out.iterdir()) == []
    rc, printed, _ = _main(["export", runs["lphi"], "--format", "csv", "--out", out], capsys)
    assert rc == 0 and sorted(p.name for p in out.iterdir()) == sorted(Path(p).name for p in printed.split())


def test_exports_and_plots_leave_no_temporaries(runs, tmp_path, capsys):
    for argv in (["export", runs["phys"], "--format", "csv", "--out", tmp_path / "csv"],
                 ["export", runs["phys"], "--format", "mat", "--out", tmp_path / "mat" / "r.mat"],
                 ["plot", runs["phys"], "--out", tmp_path / "plots"]):
        assert _main(argv, capsys)[0] == 0
    leftovers = [p for p in tmp_path.rglob(".*")]
    assert leftovers == [], leftovers
    from scipy.io import loadmat

    np.testing.assert_array_equal(loadmat(tmp_path / "mat" / "r.mat")["pose"], results.load(runs["phys"]).arrays["pose"])


def test_export_mjcf_applies_the_physics_checks(tmp_path, capsys):
    path = write_yaml(tmp_path / "s.yaml", small_consensus())
    for override, says in (("physics.timestep=0.003", "physics.timestep: control_dt 0.05 s is not a whole number"),
                           ("physics.timestep=1e-9", "more than 100,000 MuJoCo steps per control tick"),
                           ("robots.F1.pose=[0.1,0,0]", "robots.1.pose: F1 starts overlapping L0")):
        _refused(["export-mjcf", path, "--out", tmp_path / "w.xml", "--set", override], capsys, f"{path}: ")
        assert not (tmp_path / "w.xml").exists()


def test_compare_refuses_a_physics_only_problem_before_either_run(tmp_path, capsys):
    out = tmp_path / "cmp"
    _refused(["compare", EX2, "--quiet", "--no-video", "--out", out, "--set", "physics.timestep=0.003",
              "--set", "duration=1"], capsys, f"error: {EX2}: physics.timestep: control_dt 0.01 s is not a whole number")
    assert not out.exists()


def test_sweep_names_a_metric_column_that_does_not_exist(tmp_path, capsys):
    path = write_yaml(tmp_path / "s.yaml", small_consensus())
    rc, out, err = _main(["sweep", path, "--param", "controller.k_heading=1,2", "--out", tmp_path / "sw", "--quiet",
                          "--workers", "1", "--metric", "heading_disagreemnt", "--metric", "speed_disagreement"], capsys)
    assert rc == 0
    assert err == (f"note: --metric 'heading_disagreemnt': no such column in {tmp_path / 'sw' / 'sweep.csv'}, "
                   "not plotted (did you mean 'heading_disagreement'?)\n")
    assert sorted(p.name for p in (tmp_path / "sw" / "plots").iterdir()) == ["speed_disagreement.png"]
