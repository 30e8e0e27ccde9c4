"""The wheel carries the models and the bundled scenarios, and SCENARIO accepts a bundled name.

The wheel is built once (setuptools' PEP 517 backend, in a subprocess, from a copy of the source
files so that the checkout gets no build/ directory), its file list is checked, and its unpacked
contents are run from a directory outside the checkout with nothing but the wheel on PYTHONPATH.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import mujoco
import pytest
import yaml

from mjformation import cli

from helpers import ROOT, SCENARIOS, run_cli, small_consensus, write_yaml

SOURCES = ("pyproject.toml", "README.md", "mjformation", "models", "scenarios")  # what the build reads
BUNDLED = sorted(p.relative_to(SCENARIOS).with_suffix("").as_posix() for p in SCENARIOS.rglob("*.yaml"))


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """mjformation's wheel, built from a copy of the checkout's source files."""
    src = tmp_path_factory.mktemp("src")
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(ROOT / name, src / name)
    dist = tmp_path_factory.mktemp("dist")
    build = ("import sys; from setuptools import build_meta; "
             "print(build_meta.build_wheel(sys.argv[1]))")
    proc = subprocess.run([sys.executable, "-c", build, str(dist)], cwd=src, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return dist / proc.stdout.strip().splitlines()[-1]


def _names(wheel: Path) -> set[str]:
    with zipfile.ZipFile(wheel) as zf:
        return set(zf.namelist())


def test_wheel_ships_every_model_and_scenario_inside_the_package(wheel):
    names = _names(wheel)
    models = {f"mjformation/models/{p.name}" for p in (ROOT / "models").glob("*.xml")}
    scenarios = {f"mjformation/scenarios/{name}.yaml" for name in BUNDLED}
    assert {"mjformation/models/arena.xml", "mjformation/models/robot.xml"} <= models
    assert "mjformation/scenarios/paper_example1_consensus.yaml" in scenarios
    assert "mjformation/scenarios/studies/friction_example1.yaml" in scenarios
    assert models <= names, sorted(models - names)
    assert scenarios <= names, sorted(scenarios - names)
    assert not [n for n in names if n.startswith(("models/", "scenarios/"))]  # nothing at site-packages' top


def test_wheel_holds_every_module_of_the_package(wheel):
    """pyproject.toml lists the packages by hand: a new subpackage missing there fails here."""
    names = _names(wheel)
    modules = {p.relative_to(ROOT).as_posix() for p in (ROOT / "mjformation").rglob("*.py")}
    assert "mjformation/resources.py" in modules
    assert modules <= names, sorted(modules - names)
    assert "mjformation/py.typed" in names


def _outside(tmp_path: Path, site: Path, args: list[str]):
    """`python -m mjformation ARGS` with only `site` (plus the venv's dependencies) importable,
    in a working directory outside the checkout."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONWARNINGS")}
    env["PYTHONPATH"] = str(site)
    cwd = tmp_path / "elsewhere"
    cwd.mkdir(exist_ok=True)
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_unpacked_wheel_finds_its_models_and_scenarios_outside_the_checkout(wheel, tmp_path):
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(site)
    probe = ("import mjformation, mjformation.resources as r; print(mjformation.__file__); "
             "print(r.model_path('arena.xml')); print(r.find_scenario('paper_example1_consensus')); "
             "print(','.join(r.bundled_scenarios()))")
    proc = _outside(tmp_path, site, ["-c", probe])
    assert proc.returncode == 0, proc.stderr
    package, arena, scenario, names = proc.stdout.splitlines()
    for path in (package, arena, scenario):
        assert Path(path).is_relative_to(site), path
    assert Path(arena).is_file() and Path(scenario).is_file()
    assert sorted(names.split(",")) == BUNDLED

    world = tmp_path / "world.xml"  # the physics world of a bundled scenario, composed from the wheel's models
    proc = _outside(tmp_path, site, ["-m", "mjformation", "export-mjcf", "paper_example1_consensus", "--out", str(world)])
    assert proc.returncode == 0, proc.stderr
    model = mujoco.MjModel.from_xml_path(str(world))
    assert model.nu == 2 * 5  # five robots, two wheel motors each


# --- SCENARIO as a bundled name -------------------------------------------------------------------


def test_scenarios_lists_every_bundled_scenario_with_the_first_line_of_its_notes(tmp_path):
    rc, out, err = run_cli(["scenarios"], tmp_path)
    assert rc == 0, err
    lines = out.splitlines()
    assert sorted(line.split()[0] for line in lines) == BUNDLED and len(lines) == len(BUNDLED)
    first = yaml.safe_load((SCENARIOS / "paper_example1_consensus.yaml").read_text())["notes"].split()[:4]
    assert " ".join(first) in lines[BUNDLED.index("paper_example1_consensus")]


@pytest.mark.parametrize("name", ["paper_example1_consensus", "studies/friction_example1.yaml"])
def test_a_bundled_name_stands_for_its_file(tmp_path, name):
    file = SCENARIOS / (name if name.endswith(".yaml") else f"{name}.yaml")
    by_name = run_cli(["validate", name, "--set", "duration=1"], tmp_path)
    by_file = run_cli(["validate", file, "--set", "duration=1"], tmp_path)
    assert by_name[0] == 0, by_name[2]
    assert by_name == by_file
    assert list(tmp_path.iterdir()) == []


def test_run_takes_a_bundled_name(tmp_path):
    out = tmp_path / "run"
    rc, stdout, err = run_cli(["run", "paper_example1_consensus", "--set", "duration=0.1", "--out", out, "--quiet"],
                              tmp_path)
    assert rc == 0, err
    assert yaml.safe_load((out / "scenario.yaml").read_text())["name"] == "paper-example-1"


def test_an_existing_path_wins_over_a_bundled_name(tmp_path):
    write_yaml(tmp_path / "paper_example1_consensus", small_consensus())
    rc, out, err = run_cli(["validate", "paper_example1_consensus"], tmp_path)
    assert rc == 0, err
    assert yaml.safe_load(out)["name"] == "small-consensus"


@pytest.mark.parametrize("verb_args", [
    ["run", "--out", "out"],
    ["validate"],
    ["export-mjcf", "--out", "world.xml"],
    ["compare", "--out", "out"],
    ["sweep", "--param", "duration=1", "--out", "out"],
], ids=lambda a: a[0])
def test_an_unknown_name_is_one_error_line_with_the_nearest_bundled_names(tmp_path, monkeypatch, capsys, verb_args):
    monkeypatch.chdir(tmp_path)
    verb, *rest = verb_args
    assert cli.main([verb, "paper_exampl1_consensus", *rest]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: paper_exampl1_consensus: no such file"), err
    assert "paper_example1_consensus" in err.split(":", 2)[2]
    assert list(tmp_path.iterdir()) == []


def test_the_api_loads_a_bundled_scenario_by_name(tmp_path, monkeypatch):
    from mjformation import api

    monkeypatch.chdir(tmp_path)  # no file of that name here: the bundled one is meant
    sc = api.load("paper_example2_lphi_apart", ["duration=1"])
    assert sc.name == api.load(str(ROOT / "scenarios" / "paper_example2_lphi_apart.yaml")).name
    assert sc.duration == 1.0
