"""What a run tells its user, and the command line's rough edges: the summary after `run`, notes as
warnings, a closed stdout, verbs and options named in messages, hints for misplaced keys and
tab-indented YAML, a sweep's --out holding another grid, metrics.json without float noise, and the
API module exposing only its API."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import pytest

from mjformation import MjformationNote, cli, notes
from mjformation.runsummary import summary_lines

from helpers import ROOT, run_cli, small_consensus, small_lphi, write_yaml


def _metrics(**extra) -> dict:
    return {"status": "complete", "ticks_completed": 201, "ticks_total": 201,
            "provenance": {"backend": "physics", "wall_time_s": 0.5}, **extra}


def test_the_summary_says_status_ticks_real_time_factor_contacts_saturation_and_files():
    m = _metrics(saturation_fraction={"total": 0.25, "per_robot": {}},
                 robot_contacts={"ticks": 12, "first_t": 3.2, "pairs": [["F1", "F2"]]},
                 obstacle_contacts={"ticks": 0, "first_t": None, "pairs": []})
    lines = summary_lines(m, 0.05, [("F1 error", "0.01 m, 0.02 rad")], ["r/results.npz", "r/video.mp4"])
    assert lines[0] == "complete: 201 of 201 ticks, 10.00 s simulated in 0.50 s wall (20x real time), physics"
    assert lines[1].split() == ["F1", "error", "0.01", "m,", "0.02", "rad"]
    assert "robot contacts" in lines[2] and "12 ticks, first at t=3.20 s (F1-F2)" in lines[2]
    assert "saturation" in lines[3] and "25.0 % of robot-ticks" in lines[3]
    assert not any("obstacle" in line for line in lines)  # none: not said
    assert lines[4:] == ["files:", "  r/results.npz", "  r/video.mp4"]


def test_each_controller_type_summarises_its_own_metrics():
    from mjformation.controllers import REGISTRY

    lphi = REGISTRY["lphi"].summary({"followers": {"F1": {"distance_error": 0.0123, "angle_error": 0.5}}})
    assert lphi == [("F1 error", "0.0123 m, 0.5 rad")]
    consensus = REGISTRY["consensus"].summary({"heading_disagreement": 0.25, "speed_disagreement": 1e-7})
    assert consensus == [("heading disagreement", "0.25 rad"), ("speed disagreement", "1e-07 m/s")]


def test_run_prints_the_summary_and_quiet_only_the_paths(tmp_path, capsys):
    path = write_yaml(tmp_path / "ok.yaml", small_lphi())
    assert cli.main(["run", str(path), "--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("complete: ") and "real time" in out[0] and "F1 error" in out[1]
    assert out[-3:] == [f"  {tmp_path / 'a' / f}" for f in ("results.npz", "metrics.json", "scenario.yaml")]
    assert cli.main(["run", str(path), "--out", str(tmp_path / "b"), "--quiet", "--plots"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == str(tmp_path / "b") and all(line.endswith(".png") for line in out[1:]) and len(out) > 4


def test_the_renders_copy_carries_the_runs_own_stamp():
    assert cli.run_stamp("runs/x/physics/20260102-030405-2", {}) == "20260102-030405"
    assert cli.run_stamp("elsewhere", {"provenance": {"created": "2026-01-02T03:04:05+00:00"}}) == "20260102-030405"


def test_a_library_note_is_a_warning_a_notebook_can_filter(recwarn):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MjformationNote)
        notes.note("hidden")
    assert len(recwarn) == 0
    with pytest.warns(MjformationNote, match="shown"):
        notes.note("shown")


def test_the_command_line_prints_notes_as_note_lines(capsys):
    with notes.printed():
        notes.note("twice")
        notes.note("twice")
    assert capsys.readouterr().err == "note: twice\nnote: twice\n"


@pytest.mark.parametrize("argv, says", [
    (["rn", "x"], "did you mean 'run'?"),
    (["run", "x.yaml", "--frob"], "error: mjformation run: unrecognized arguments: --frob"),
    (["sweep", "x.yaml", "--param", "a=1", "--out", "o", "--frob"], "error: mjformation sweep: unrecognized"),
])
def test_a_misspelled_verb_gets_a_suggestion_and_an_unknown_option_names_its_verb(capsys, argv, says):
    with pytest.raises(SystemExit):
        cli.main(argv)
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1, err


def test_the_synopsis_lists_every_verb_and_option(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = capsys.readouterr().out
    synopsis = text.split("synopsis:", 1)[1]
    for verb in ("run", "validate", "compare", "sweep", "table1", "render", "robotarium", "export"):
        assert f"mjformation {verb}" in synopsis
    for option in ("--camera", "--ghosts", "--antialias", "--no-renders-copy", "--param", "--dask"):
        assert option in synopsis
    assert "`run` defaults to the kinematic backend" in " ".join(text.split())


def test_compare_and_sweep_say_that_names_work(capsys):
    for verb in ("compare", "sweep"):
        with pytest.raises(SystemExit):
            cli.main([verb, "--help"])
        assert "bundled scenario's name" in " ".join(capsys.readouterr().out.split())


def test_a_key_of_another_controller_type_says_whose_it_is(tmp_path, capsys):
    path = write_yaml(tmp_path / "c.yaml", small_consensus())
    assert cli.main(["validate", str(path), "--set", "controller.pairs=[]"]) == 2
    err = capsys.readouterr().err
    assert "controller.pairs: unknown key for controller 'consensus': 'pairs' belongs to controller type 'lphi'" in err


def test_a_tab_indented_file_says_so(tmp_path, capsys):
    path = tmp_path / "tab.yaml"
    path.write_text("schema: 1\nrobots:\n  - name: a\n\t  pose: [0, 0, 0]\n")
    assert cli.main(["validate", str(path)]) == 2
    assert capsys.readouterr().err == (f"error: {path}: line 4: invalid YAML: indented with a tab; YAML indents with "
                                       "spaces only (replace the tab by spaces)\n")


def test_a_kinematic_run_of_overlapping_robots_says_physics_would_refuse_it(tmp_path, capsys):
    data = small_consensus()
    data["robots"][1]["pose"] = [0.1, 0.0, 0.0]
    path = write_yaml(tmp_path / "o.yaml", data)
    assert cli.main(["run", str(path), "--out", str(tmp_path / "r"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("note: the kinematic backend runs it; --backend physics would refuse it") and "overlapping" in err


def test_metrics_json_has_no_float_noise(tmp_path):
    from mjformation.jsontext import rounded

    assert rounded({"a": 15.780000000000001, "b": [1e-17, 3], "c": True, "d": None}) == {
        "a": 15.78, "b": [1e-17, 3], "c": True, "d": None}
    from mjformation import api

    out = api.run(api.load(small_consensus()), out=tmp_path / "r")
    text = (tmp_path / "r" / "metrics.json").read_text()
    assert json.loads(text) == json.loads(json.dumps(out.metrics))  # what the API returns is what is written
    numbers = [v for v in json.loads(text, parse_float=str).values() if isinstance(v, str) and v[:1].isdigit()]
    assert all(len(v.replace(".", "").replace("-", "").split("e")[0].lstrip("0")) <= 12 for v in numbers), numbers


def test_a_sweep_into_an_out_of_another_grid_is_refused(tmp_path):
    from mjformation.sweep import SweepError, sweep

    base = small_consensus()
    base["duration"] = 0.1
    sweep(base, ["controller.k_speed=1,2"], tmp_path / "sw", backend="kinematic", workers=1, progress=False)
    sweep(base, ["controller.k_speed=1,2"], tmp_path / "sw", backend="kinematic", workers=1, progress=False)  # resumes
    with pytest.raises(SweepError, match="holds a sweep of another --param grid"):
        sweep(base, ["controller.k_speed=1,3"], tmp_path / "sw", backend="kinematic", workers=1, progress=False)


def test_the_api_module_exposes_only_its_api():
    import mjformation.api as api

    public = {n for n in vars(api) if not n.startswith("_")}
    assert public == set(api.__all__) and {"Path", "dataclass", "annotations", "signals"}.isdisjoint(dir(api))


@pytest.mark.parametrize("argv", [["run", "{scenario}", "--set", "duration=0.2", "--out", "r"], ["schema"],
                                  ["scenarios"]])
def test_a_closed_stdout_is_no_error(tmp_path, argv):
    """`mjformation ... | true`: the reader is gone before anything is printed; the results are
    written and the exit code is the command's own, with nothing on stderr."""
    scenario = write_yaml(tmp_path / "s.yaml", small_consensus())
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-m", "mjformation", *(a.format(scenario=scenario) for a in argv)]
    reader = subprocess.Popen(["true"], stdin=subprocess.PIPE)
    reader.wait()
    proc = subprocess.run(command, stdout=reader.stdin, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env,
                          timeout=600)
    reader.stdin.close()
    assert (proc.returncode, proc.stderr) == (0, ""), proc.stderr
    if argv[0] == "run":
        assert (tmp_path / "r" / "metrics.json").is_file()


def test_the_environment_viewer_answers_like_the_command_line(tmp_path):
    rc, out, err = run_cli([], tmp_path, module="mjformation.env")
    assert rc == 2 and err.startswith("error: python -m mjformation.env: the following arguments are required")


