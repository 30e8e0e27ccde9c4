"""The command line (SPEC §8.2): every kind of bad input that SPEC §2–§5 and §8 rule out is refused
with exit status 2, one `error: ` line naming the file and the key, no traceback and nothing written.

The table runs each case in a real subprocess (`python -m mjformation run FILE --out DIR`), in a
fresh working directory, so that "no traceback" and "nothing written" are what a user would see.
"""

from __future__ import annotations

import json

import pytest
import yaml

from mjformation import cli

from helpers import ROOT, one_error_line, run_cli, small_consensus, small_lphi, write_yaml


def _set(path, value):
    def mutate(d):
        node = d
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    return mutate


def _drop(path):
    def mutate(d):
        node = d
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]
    return mutate


def _pairs(*rows):
    return _set(["controller", "pairs"], [
        {"follower": f, "leader": l, "distance": 1.0, "angle": 0.0} for f, l in rows])


C, L = "consensus", "lphi"
# (id, base scenario, mutation of its data | raw file text | None for no file, extra args, words in the error)
CASES = [
    ("leader-both", C, _set(["leader", "inputs"], [[0, 1, 0]]), [], ["leader", "exactly one"]),
    ("leader-neither", C, _drop(["leader", "reference"]), [], ["leader", "exactly one"]),
    ("edge-into-leader", C, _set(["graph", "edges"], [["L0", "F1"], ["F1", "F2"], ["F2", "L0"]]), [],
     ["graph.edges", "into the leader"]),
    ("self-loop", C, _set(["graph", "edges"], [["L0", "F1"], ["F1", "F2"], ["F2", "F2"]]), [],
     ["graph.edges", "self-loop"]),
    ("adjacency-negative", C, _set(["graph"], {"adjacency": [[0, 0, 0], [1, 0, 0], [0, -1, 0]]}), [],
     ["graph.adjacency", "non-negative"]),
    ("adjacency-not-square", C, _set(["graph"], {"adjacency": [[0, 0], [1, 0], [0, 1]]}), [],
     ["graph.adjacency", "3×3"]),
    ("duration-not-ticks", C, _set(["duration"], 0.52), [], ["duration", "whole number of control ticks"]),
    ("follower-two-pairs", L, _pairs(("F1", "L0"), ("F2", "L0"), ("F2", "F1")), [],
     ["controller.pairs.2.follower", "two pairs"]),
    ("pairs-cycle", L, _pairs(("F1", "F2"), ("F2", "F1")), [], ["controller.pairs", "cycle"]),
    ("robot-in-no-pair", L, _pairs(("F1", "L0")), [], ["controller.pairs", "F2", "no pair"]),
    ("unknown-key", C, _set(["durration"], 1.0), [], ["durration", "did you mean 'duration'"]),
    ("string-for-number", C, _set(["control_dt"], "fast"), [], ["control_dt", "number"]),
    ("list-for-mapping", C, _set(["leader"], ["L0"]), [], ["leader", "expected a mapping"]),
    ("yaml-nan", C, _set(["robots", 1, "pose"], [float("nan"), 0, 0]), [], ["robots.1.pose.0", "finite"]),
    ("yaml-inf", C, _set(["controller", "k_heading"], float("inf")), [], ["controller.k_heading", "finite"]),
    ("string-nan", C, _set(["leader", "reference", "speed"], "nan"), [], ["leader.reference.speed", "nan"]),
    ("function-call", C, _set(["robots", 0, "pose"], [0, 0, "__import__('os').system('touch pwned')"]), [],
     ["robots.0.pose.2", "only numbers"]),
    ("duplicate-names", C, _set(["robots", 2, "name"], "F1"), [], ["robots.2.name", "duplicate"]),
    ("unknown-robot-edge", C, _set(["graph", "edges"], [["L0", "F1"], ["F1", "F3"]]), [],
     ["graph.edges.1.1", "unknown robot 'F3'"]),
    ("unknown-robot-pair", L, _pairs(("F1", "L9"), ("F2", "F1")), [],
     ["controller.pairs.0.leader", "unknown robot 'L9'"]),
    ("graph-with-lphi", L, _set(["graph"], {"edges": [["L0", "F1"], ["F1", "F2"]]}), [], ["graph", "not used"]),
    ("schedule-not-at-0", L, _set(["leader", "inputs"], [[0.1, 0.5, 0.0]]), [], ["leader.inputs.0", "t = 0"]),
    ("schedule-not-increasing", L, _set(["leader", "inputs"], [[0, 0.5, 0], [0.3, 0.5, 0.1], [0.2, 0.5, 0]]), [],
     ["leader.inputs.2", "strictly increasing"]),
    ("schedule-off-tick", L, _set(["leader", "inputs"], [[0, 0.5, 0], [0.27, 0.5, 0.1]]), [],
     ["leader.inputs.1", "tick"]),
    ("invalid-yaml", C, "name: x\nrobots: [unclosed\n  - {\n", [], ["invalid YAML", "line"]),
    ("missing-file", C, None, [], ["no such file"]),
    ("set-unknown-item", C, None, ["--set", "robots.F9.pose=[0, 0, 0]"], ["--set robots.F9", "no list item"]),
    ("physics-timestep", C, _set(["physics"], {"timestep": 0.003}), ["--backend", "physics"], ["physics.timestep", "whole number"]),
    ("overlapping-start", C, _set(["robots", 1, "pose"], [0.1, 0.0, 0.0]), ["--backend", "physics"], ["robots.1.pose", "overlapping"]),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_refused_cleanly(case, tmp_path):
    ident, base, mutation, extra, words = case
    path = tmp_path / f"{ident}.yaml"
    if isinstance(mutation, str):
        path.write_text(mutation)
    elif callable(mutation) or ident != "missing-file":
        data = small_consensus() if base == C else small_lphi()
        if callable(mutation):
            mutation(data)
        write_yaml(path, data)
    out_dir = tmp_path / "out"
    rc, out, err = run_cli(["run", path, "--out", out_dir, *extra], cwd=tmp_path)
    one_error_line(rc, err, f"{ident}.yaml", *words)
    assert out == ""
    # nothing written
    assert not out_dir.exists()
    assert not (tmp_path / "runs").exists()
    assert not (tmp_path / "pwned").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ([] if ident == "missing-file" else [path.name])


def test_table_covers_every_case_once():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids))


# --- in-process: exit codes and outputs -------------------------------------------------------------------


def test_validate_prints_the_resolved_scenario(tmp_path, capsys):
    path = write_yaml(tmp_path / "ok.yaml", small_consensus())
    assert cli.main(["validate", str(path)]) == 0
    cap = capsys.readouterr()
    data = yaml.safe_load(cap.out)
    assert data["name"] == "small-consensus" and data["controller"]["type"] == "consensus"
    assert cap.err == ""
    assert cli.main(["validate", str(path), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    assert list(tmp_path.iterdir()) == [path]  # validate writes nothing


@pytest.mark.parametrize("override, problem", [
    ("physics.timestep=0.003", "physics.timestep: control_dt 0.05 s is not a whole number of timesteps 0.003 s"),
    ("robots.F1.pose=[0.1,0,0]", "robots.1.pose: F1 starts overlapping L0 (their footprints intersect)"),
])
def test_validate_applies_the_physics_checks_with_backend_physics(tmp_path, capsys, override, problem):
    """The physics-only checks (README: readings of SPEC) are an error with `--backend physics`, a
    note on stderr without `--backend` (exit 0: the kinematic backend runs it), silent with
    `--backend kinematic`."""
    path = write_yaml(tmp_path / "s.yaml", small_consensus())
    base = ["validate", str(path), "--quiet", "--set", override]
    assert cli.main([*base, "--backend", "physics"]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {path}: {problem}\n"
    assert cli.main(base) == 0
    assert capsys.readouterr().err == f"note: valid for the kinematic backend; --backend physics would refuse it: {path}: {problem}\n"
    assert cli.main([*base, "--backend", "kinematic"]) == 0
    assert capsys.readouterr().err == ""
    assert cli.main(["validate", str(path), "--quiet", "--backend", "physics"]) == 0  # the scenario itself is fine
    assert capsys.readouterr().err == ""


def test_validate_bad_input_in_process(tmp_path, capsys):
    data = small_consensus()
    data["controller"]["k_heding"] = 1.0
    path = write_yaml(tmp_path / "typo.yaml", data)
    assert cli.main(["validate", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"error: {path}: controller.k_heding: unknown key (did you mean 'k_heading'?)")


def test_run_writes_and_prints_the_directory(tmp_path, capsys):
    path = write_yaml(tmp_path / "ok.yaml", small_lphi())
    out_dir = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out_dir), "--quiet"]) == 0
    assert capsys.readouterr().out.strip() == str(out_dir)
    assert sorted(p.name for p in out_dir.iterdir()) >= ["metrics.json", "results.npz", "scenario.yaml"]


@pytest.mark.parametrize("argv, says", [
    (["run"], "mjformation run: the following arguments are required: SCENARIO"),
    (["frobnicate"], "mjformation: argument VERB: invalid choice: 'frobnicate'"),
    ([], "mjformation: the following arguments are required: VERB"),
    (["run", "s.yaml", "--backend", "foo"], "mjformation run: argument --backend: invalid choice: 'foo'"),
    (["run", "s.yaml", "--frobnicate"], "mjformation run: unrecognized arguments: --frobnicate"),
    (["export-mjcf", "s.yaml"], "mjformation export-mjcf: the following arguments are required: --out"),
])
def test_usage_errors_are_one_error_line_and_exit_2(capsys, argv, says):
    """SPEC §8.2: invalid input is one `error:` line, exit 2; argparse's usage text is not printed."""
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    assert one_error_line(exc.value.code, cap.err).startswith(f"error: {says}")
    assert "--help)" in cap.err


def test_a_diverged_run_says_one_line_even_when_its_numbers_overflow(tmp_path):
    """Without limits and with a huge speed gain the command overflows to inf (tick 76): exit 3 with
    the one `error:` line; the metrics of the partial run overflow too, silently, to `null`."""
    out = tmp_path / "dv"
    rc, stdout, err = run_cli(["run", ROOT / "scenarios" / "paper_example1_consensus.yaml", "--out", out, "--quiet",
                               "--set", "limits=none", "--set", "controller.k_speed=1e6"], cwd=tmp_path)
    assert rc == 3
    assert err.count("\n") == 1, err
    assert err.startswith("error: controller 'consensus' returned a non-finite command for F3 at t=0.760 s")
    m = json.loads((out / "metrics.json").read_text(), parse_constant=lambda c: pytest.fail(f"metrics hold {c}"))
    assert m["status"] == "diverged" and m["ticks_completed"] == 76 and m["control_effort"] is None


def test_absurd_pose_noise_overflows_silently_to_one_divergence_line(tmp_path):
    """pose_noise = 1e308 overflows the first measurement, before the tick loop: still exactly one
    line (NumPy's overflow warning came first), exit 3, and a readable partial run."""
    out = tmp_path / "pn"
    rc, _, err = run_cli(["run", ROOT / "scenarios" / "paper_example1_consensus.yaml", "--backend", "physics",
                          "--out", out, "--quiet", "--set", "physics.pose_noise=1e308", "--set", "duration=1"], cwd=tmp_path)
    assert rc == 3 and err.count("\n") == 1 and err.startswith("error: controller 'consensus' returned a non-finite"), err
    assert json.loads((out / "metrics.json").read_text())["status"] == "diverged"


@pytest.mark.parametrize("module,verb,args", [
    ("sweep", "sweep", []),
    ("sweep", "sweep", ["no_such_scenario", "--param", "seed=1", "--out", "s"]),
    ("sweep", "sweep", ["paper_example1_consensus", "--param", "controller.k_heading=1,2", "--out", " "]),
    ("report", "compare", ["no_such_scenario"]),
    ("table1", "table1", ["--out", "t", "--friction", "a"]),
])
def test_a_verb_run_as_a_module_answers_as_the_verb(tmp_path, module, verb, args):
    """`python -m mjformation.sweep ARGS` is `mjformation sweep ARGS`: the same line, the same exit
    code, nothing written; a bundled scenario's name is looked up the same way."""
    import os

    as_module = run_cli(args, tmp_path, module=f"mjformation.{module}")
    code, out, err = run_cli([verb, *args], tmp_path)
    assert as_module == (code, out, err), as_module[2]
    one_error_line(code, err)
    assert os.listdir(tmp_path) == []
