"""Where `mjformation run` writes is fixed before any user code runs: a plugin that changes the
working directory, at import or while it controls, does not move the results, and the paths the
command prints are the ones the user can open from where they started it."""

from __future__ import annotations

import json
import os

import pytest

from helpers import run_cli, small_consensus, write_yaml

AT_IMPORT = """
import os, tempfile
os.chdir(tempfile.mkdtemp())
"""

WHILE_CONTROLLING = """
import os, tempfile
import numpy as np
from mjformation import register_controller

@register_controller("wander_off")
def wander_off(state, k, ctx):
    if k == 3:
        os.chdir(tempfile.mkdtemp())
    return np.zeros((len(state.pose), 2))
"""


def _scenario(tmp_path, plugin: str, own_type: bool):
    (tmp_path / "plug.py").write_text(plugin)
    data = small_consensus()
    data["plugins"] = ["plug.py"]
    if own_type:
        data["controller"] = {"type": "wander_off"}
    return write_yaml(tmp_path / "s.yaml", data)


@pytest.mark.parametrize("plugin, own_type", [(AT_IMPORT, False), (WHILE_CONTROLLING, True)],
                         ids=["chdir-at-import", "chdir-while-controlling"])
def test_a_plugin_that_changes_directory_does_not_move_the_results(tmp_path, plugin, own_type):
    scen = _scenario(tmp_path, plugin, own_type)
    rc, out, err = run_cli(["run", scen, "--out", "o/run", "--quiet"], tmp_path)
    assert rc == 0, err
    assert out.splitlines() == ["o/run"]
    assert json.loads((tmp_path / "o" / "run" / "metrics.json").read_text())["status"] == "complete"
    rc, out, err = run_cli(["run", scen, "--quiet"], tmp_path)  # the default runs/<name>/<backend>/<stamp>
    assert rc == 0, err
    shown = out.splitlines()[0]
    assert shown.startswith(os.path.join("runs", "small-consensus", "kinematic", ""))
    assert (tmp_path / shown / "results.npz").is_file()
