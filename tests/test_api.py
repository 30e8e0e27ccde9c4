"""The Python API example of docs/api.md runs as written and agrees with the command line."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from helpers import ROOT, run_cli


def readme_api_example() -> str:
    text = (ROOT / "docs/api.md").read_text()
    section = text.split("# Python API", 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.fixture(scope="module")
def api_run(tmp_path_factory):
    cwd = tmp_path_factory.mktemp("api")
    (cwd / "scenarios").symlink_to(ROOT / "scenarios")
    namespace: dict = {}
    old = Path.cwd()
    import os

    os.chdir(cwd)
    try:
        exec(compile(readme_api_example(), "README.md", "exec"), namespace)
    finally:
        os.chdir(old)
    return cwd, namespace


def test_the_readme_example_runs_and_makes_its_outputs(api_run):
    cwd, ns = api_run
    assert ns["kin"].result.status == ns["phys"].result.status == "complete"
    assert (cwd / "runs/api-demo/plots").is_dir() and any((cwd / "runs/api-demo/plots").glob("*.png"))
    assert (cwd / ns["video"]).is_file()
    frames = ns["frames"]
    assert frames.dtype == np.uint8 and frames.shape[1:] == (120, 160, 3) and len(frames) == 51
    assert ns["gap"] < 0.05  # μ = 1: physics follows the unicycle closely


@pytest.mark.parametrize("backend", ["kinematic", "physics"])
def test_api_numbers_match_the_command_lines_metrics(api_run, tmp_path, backend):
    _, ns = api_run
    out = tmp_path / backend
    rc, _, err = run_cli(["run", ROOT / "scenarios/paper_example1_consensus.yaml", "--set", "duration=10",
                          "--backend", backend, "--out", out], tmp_path)
    assert rc == 0, err
    cli = json.loads((out / "metrics.json").read_text())
    api = (ns["kin"] if backend == "kinematic" else ns["phys"]).metrics
    strip = lambda m: {k: v for k, v in m.items() if k != "provenance"}  # noqa: E731
    assert strip(cli) == strip(api)
    with np.load(out / "results.npz", allow_pickle=False) as z:
        np.testing.assert_array_equal(z["pose"], (ns["kin"] if backend == "kinematic" else ns["phys"]).result.arrays["pose"])


def test_load_accepts_a_dict_with_overrides():
    import yaml

    import mjformation.api as mjf

    data = yaml.safe_load((ROOT / "scenarios/paper_example1_consensus.yaml").read_text())
    sc = mjf.load(data, ["duration=1", "robots.F1.pose=[2, 3, 0]"])
    assert sc.ticks == 100 and sc.robots[1].pose == (2.0, 3.0, 0.0)
    out = mjf.run(sc, write=False)
    assert out.path is None and out.metrics["status"] == "complete"


@pytest.mark.parametrize("backend", ["kinematic", "physics"])
def test_run_returns_exactly_the_metrics_it_wrote(tmp_path, backend):
    """Outcome.metrics is the mapping metrics.json holds, provenance included, without reading the run back."""
    import mjformation.api as mjf

    sc = mjf.load(str(ROOT / "scenarios/paper_example2_lphi.yaml"), ["duration=2"])
    out = mjf.run(sc, backend=backend, out=tmp_path / "run")
    assert out.metrics == json.loads((out.path / "metrics.json").read_text())
    assert out.metrics == mjf.load_run(out.path).metrics
