"""User-defined controllers: registered functions and plugin files, on both backends."""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

from mjformation import MjformationNote, api, register_controller
from mjformation.simulate import simulate

from helpers import ROOT, consensus_scenario, one_error_line, run_cli, write_run

EX1 = ROOT / "scenarios" / "paper_example1_consensus.yaml"
DISPLACEMENT = ROOT / "examples" / "displacement_formation.yaml"


@register_controller("test_follow_heading")
def follow_heading(state, k, ctx):
    """Every robot turns towards its sender's heading (as received) at the configured speed."""
    g = ctx.links
    received = ctx.receive(k, state.pose[:, 2:3])  # (E, 1): the sender's heading per edge
    cmd = np.zeros((len(state.pose), 2))
    cmd[:, 0] = ctx.config.speed
    cmd[g.dst, 1] = ctx.config.gain * (received[:, 0] - state.pose[g.dst, 2])
    return cmd


def scenario_with(controller: dict, duration=3.0, extra=()):
    return api.load(EX1, [f"controller={json.dumps(controller)}", f"duration={duration}", *extra])


@pytest.mark.parametrize("backend", ["kinematic", "physics"])
def test_a_user_function_controller_runs_on_both_backends(backend, tmp_path):
    sc = scenario_with({"type": "test_follow_heading", "speed": 0.5, "gain": 2.0})
    out = api.run(sc, backend=backend, out=tmp_path / backend)
    assert out.result.status == "complete"
    cmd, pose = out.result.arrays["cmd"], out.result.arrays["pose"]
    np.testing.assert_allclose(cmd[:, 1:, 0], 0.5)  # followers: the configured speed
    # the leader keeps its reference law (SPEC §5.0): it turns towards θ_ref = π/4 from π/3
    assert cmd[0, 0, 1] == pytest.approx(np.pi / 4 - np.pi / 3)
    # F1 listens to L0: its yaw-rate command is gain × (θ_L0 − θ_F1)
    np.testing.assert_allclose(cmd[5, 1, 1], 2.0 * (pose[5, 0, 2] - pose[5, 1, 2]), rtol=1e-12)
    assert set(out.metrics) >= {"heading_disagreement", "control_effort", "min_separation"}
    if backend == "physics":
        assert "wheel_energy" in out.metrics


def write_plugin(tmp_path: Path, body: str) -> Path:
    plugin = tmp_path / "my_plugin.py"
    plugin.write_text(textwrap.dedent(body))
    scenario = tmp_path / "scenario.yaml"
    text = EX1.read_text().replace("controller:\n  type: consensus\n  k_heading: 1.0\n  k_speed: 1.0\n",
                                   "plugins: [my_plugin.py]\ncontroller: {type: mine}\n")
    assert "type: mine" in text
    scenario.write_text(text.replace("duration: 20.0", "duration: 2.0"))
    return scenario


def test_a_plugin_file_named_in_the_scenario_runs_from_the_command_line(tmp_path):
    scenario = write_plugin(tmp_path, """
        import numpy as np
        from mjformation import register_controller

        @register_controller("mine")
        def mine(state, k, ctx):
            cmd = np.zeros((len(state.pose), 2))
            cmd[:, 0] = 0.3
            return cmd
    """)
    rc, out, err = run_cli(["run", scenario, "--out", tmp_path / "run"], tmp_path)
    assert rc == 0, err
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["status"] == "complete"
    # the resolved scenario names the plugin by absolute path: it re-runs from its run directory
    rc, _, err = run_cli(["run", tmp_path / "run" / "scenario.yaml", "--out", tmp_path / "again"], "/")
    assert rc == 0, err


def test_a_controller_returning_the_wrong_shape_is_stopped_before_the_run(tmp_path):
    scenario = write_plugin(tmp_path, """
        import numpy as np
        from mjformation import register_controller

        @register_controller("mine")
        def mine(state, k, ctx):
            return np.zeros((len(state.pose), 3))
    """)
    rc, out, err = run_cli(["run", scenario, "--out", tmp_path / "run"], tmp_path)
    one_error_line(rc, err, "'mine'", "(5, 2)", "scenario.yaml")
    assert not (tmp_path / "run").exists() and not (tmp_path / "runs").exists()


def test_a_controller_returning_nan_mid_run_stops_with_partial_results(tmp_path):
    scenario = write_plugin(tmp_path, """
        import numpy as np
        from mjformation import register_controller

        @register_controller("mine")
        def mine(state, k, ctx):
            cmd = np.full((len(state.pose), 2), 0.2)
            if k >= 50:
                cmd[2, 1] = np.nan
            return cmd
    """)
    rc, out, err = run_cli(["run", scenario, "--out", tmp_path / "run"], tmp_path)
    assert rc == 3, err
    assert "non-finite command for F2" in err and "Traceback" not in err
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["status"] == "diverged" and m["ticks_completed"] == 50
    with np.load(tmp_path / "run" / "results.npz", allow_pickle=False) as z:
        assert z["pose"].shape == (50, 5, 3) and np.isfinite(z["pose"]).all()


@pytest.mark.parametrize("make", [
    lambda: np.array([[1, 0], [2, -1], [0, 3]]),                       # ints
    lambda: np.array([[1, 0], [2, -1], [0, 3]], dtype=np.float32),     # single precision
    lambda: np.array([[1, 2, 0], [0, -1, 3]], dtype=float).T,           # a transposed view
])
def test_any_numeric_command_array_is_taken_as_float64(make):
    from mjformation.simulate import _check_command

    sc = api.load(EX1)
    raw = make()
    out = _check_command(raw, 3, 7, sc)
    assert out.dtype == np.float64 and out.flags.c_contiguous and np.array_equal(out, raw)
    exact = np.zeros((3, 2))
    assert _check_command(exact, 3, 7, sc) is exact  # the per-tick path copies nothing


@pytest.mark.parametrize("bad", [np.inf, -np.inf, np.nan])
def test_a_non_finite_command_of_any_float_type_is_refused(bad):
    from mjformation.simulate import ControllerError, _check_command

    sc = api.load(EX1)
    for dtype in (np.float64, np.float32):
        raw = np.zeros((5, 2), dtype=dtype)
        raw[3, 0] = bad
        with pytest.raises(ControllerError, match=f"non-finite command for {sc.names[3]}"):
            _check_command(raw, 5, 9, sc)


def test_an_unknown_controller_names_the_plugins_key(tmp_path):
    rc, _, err = run_cli(["validate", EX1, "--set", "controller.type=consenssus"], tmp_path)
    assert rc == 2 and "did you mean 'consensus'" in err and "plugins" in err


def formation_error(sc, pose):
    """|(p_i − p_L) − (δ_i − δ_L)| at the axle midpoints, per robot, at every tick."""
    delta = np.array([sc.controller.offsets[n] for n in sc.names])
    return np.linalg.norm((pose[:, :, :2] - pose[:, :1, :2]) - (delta - delta[0]), axis=-1)


def test_displacement_example_holds_its_offsets_where_consensus_only_aligns_headings():
    sc = api.load(DISPLACEMENT)
    kin = simulate(sc, "kinematic")
    err = formation_error(sc, kin.arrays["pose"])
    assert err[-1].max() < 1e-3  # stated tolerance: 1 mm at t = 20 s on the exact unicycle
    # the same robots, graph and leader under first-order consensus keep no shape at all
    cons = simulate(api.load(EX1))
    assert formation_error(sc, cons.arrays["pose"])[-1].max() > 1.0


def test_displacement_example_on_physics_stays_within_a_measured_bound():
    sc = api.load(DISPLACEMENT)
    phys = simulate(sc, "physics")
    assert phys.status == "complete"
    err = formation_error(sc, phys.arrays["pose"])
    assert err[-1].max() < 5e-3  # measured 0.1 mm at t = 20 s at μ = 1; bound 5 mm


# --- a user controller that fails: one line, never a traceback or a lost result ---------------------

_FAILING = """
    import numpy as np
    from mjformation import register_controller

    @register_controller("mine", uses_graph={uses_graph})
    def mine(state, k, ctx):
        n = len(state.pose)
        {body}
        return np.zeros((n, 2))
"""


@pytest.mark.parametrize("body, says", [
    ('return np.full((n, 2), "a")', "returned an array of shape (5, 2) (<U1) at tick 0, expected a float array"),
    ("return np.full((n, 2), 1 + 1j)", "returned an array of shape (5, 2) (complex128) at tick 0"),
    ("return np.ones((n, 2), dtype=bool)", "returned an array of shape (5, 2) (bool) at tick 0"),
    ('raise RuntimeError("boom")', "raised at t=0.000 s: RuntimeError: boom (my_plugin.py:8)"),
    ("raise SystemExit(0)", "raised at t=0.000 s: SystemExit: 0 (my_plugin.py:8)"),
])
def test_a_bad_first_answer_or_exception_is_one_line_and_exit_2(tmp_path, body, says):
    scenario = write_plugin(tmp_path, _FAILING.format(uses_graph=True, body=body))
    rc, out, err = run_cli(["run", scenario, "--out", tmp_path / "run", "--quiet"], tmp_path)
    assert one_error_line(rc, err).startswith(f"error: {scenario}: controller.type: controller 'mine' {says}"), err
    assert not (tmp_path / "run").exists()


def test_an_exception_mid_run_keeps_the_ticks_before_it(tmp_path):
    """Raising at tick 20 stops the run as diverged: exit 3, one line naming the exception and the
    plugin's line, and ticks 0-19 written (a user's SystemExit or error never loses a run)."""
    scenario = write_plugin(tmp_path, _FAILING.format(uses_graph=True, body="if k == 20:\n            1 / 0"))
    rc, out, err = run_cli(["run", scenario, "--out", tmp_path / "run", "--quiet"], tmp_path)
    assert rc == 3
    assert err.count("\n") == 1 and err.startswith(
        "error: controller 'mine' raised at t=0.200 s: ZeroDivisionError: division by zero (my_plugin.py:9)"), err
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["status"] == "diverged" and m["ticks_completed"] == 20
    with np.load(tmp_path / "run" / "results.npz") as z:
        assert len(z["t"]) == 20


def test_a_controller_that_uses_no_graph_runs_without_one(tmp_path):
    """uses_graph=False and no `graph:` key: the links are empty and the run does not build them."""
    scenario = write_plugin(tmp_path, _FAILING.format(uses_graph=False, body="pass"))
    text = scenario.read_text()
    start = text.index("graph:")
    end = text.index("\n", text.index("edges:", start))
    scenario.write_text(text[:start] + text[end + 1:])
    assert "graph" not in api.load(scenario).to_dict()
    rc, out, err = run_cli(["run", scenario, "--out", tmp_path / "run", "--quiet"], tmp_path)
    assert rc == 0, err
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["status"] == "complete"


# --- what a user controller adds to its runs: metrics, figures, video slots -------------------------


def test_the_displacement_example_reports_its_shape_error_plots_it_and_shows_its_slots(tmp_path):
    from mjformation import plots, render
    from mjformation.results import load

    sc = api.load(DISPLACEMENT)
    out = api.run(sc, backend="kinematic", out=tmp_path / "run")
    pose, t = out.result.arrays["pose"], out.result.arrays["t"]
    err = formation_error(sc, pose)  # the independent helper above, (T+1, N) with the leader's 0
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert list(m["formation_error"]) == ["F1", "F2", "F3", "F4"]
    for i, name in enumerate(sc.names[1:], start=1):
        assert m["formation_error"][name]["final"] == pytest.approx(err[-1, i], rel=1e-12, abs=1e-15)
        assert m["formation_error"][name]["final"] < 1e-3
        settled = m["formation_error"][name]["convergence_time"]
        assert settled is not None and 0 < settled < t[-1] - 1.0
        assert err[t >= settled, i].max() <= max(0.05 * err[:, i].max(), 1e-3) + 1e-12
    assert {"heading_disagreement", "speed_disagreement"} <= set(m)  # the agreement metrics are kept

    run = load(tmp_path / "run")
    assert "formation_errors" in plots.applicable(run)
    lines = {ln.get_label(): ln for ln in plots.PLOTS["formation_errors"](run).axes[0].get_lines()}
    for i, name in enumerate(sc.names[1:], start=1):
        np.testing.assert_allclose(lines[f"{name} [kinematic]"].get_ydata(), err[:, i], rtol=0, atol=1e-12)

    overlay = sc.controller_type.overlay(sc)
    assert overlay.robots.tolist() == [1, 2, 3, 4]
    for k in (0, len(t) // 2, -1):  # the slot is where the shape error vanishes
        np.testing.assert_allclose(np.linalg.norm(overlay.slots(pose[k]) - pose[k, 1:, :2], axis=1), err[k, 1:],
                                   rtol=0, atol=1e-12)
    with render.FrameRenderer(run, width=64, height=48, trails=False, labels=False, text=False) as fr:
        assert fr.slots.robots.tolist() == [1, 2, 3, 4]
        assert fr._n_dyn == 4 + 2 * 4  # the four graph arrows, a disc and a line per slot
        fr.render(0)


_MEASURED = []


def _count_metric(scenario, arrays):
    _MEASURED.append(scenario.name)
    return {"ticks_seen": len(arrays["t"])}


@register_controller("test_own_metrics", metrics=_count_metric)
def own_metrics(state, k, ctx):
    return np.zeros((len(state.pose), 2))


def test_a_metrics_hook_replaces_the_default_metrics(tmp_path):
    sc = scenario_with({"type": "test_own_metrics"}, duration=0.5)
    out = api.run(sc, backend="kinematic", out=tmp_path / "run")
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert m["ticks_seen"] == len(out.result.arrays["t"]) == 51 and _MEASURED == [sc.name]
    assert "heading_disagreement" not in m and "control_effort" in m  # its metrics, then the generic ones


def test_a_run_whose_controller_is_not_registered_gets_the_generic_figures_and_tables(tmp_path, capsys):
    """A run directory of a controller whose plugin cannot be found here: the generic figures and
    tables, and a note saying why; never an error."""

    from mjformation import export, plots
    from mjformation.results import load

    path = write_run(tmp_path / "run", consensus_scenario(duration=2.0)).path
    data = yaml.safe_load((path / "scenario.yaml").read_text())
    data["plugins"] = [str(tmp_path / "gone" / "their_plugin.py")]
    data["controller"] = {"type": "theirs", "gain": 1.0}
    (path / "scenario.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    run = load(path)
    with pytest.warns(MjformationNote, match="missing here"):
        assert plots.applicable(run) == ["headings", "speeds", "angular_velocities", "trajectories"]
    with pytest.warns(MjformationNote, match="missing here"):
        names = {p.name for p in export.export_run(run, "csv", tmp_path / "csv")}
    assert names == {"robots.csv", "metrics.csv"}
    with pytest.raises(ValueError, match="`controller.type: lphi`"), pytest.warns(MjformationNote, match="missing here"):
        plots.PLOTS["distances"](run)


def _plugin_run(tmp_path):
    """A run of a user controller whose plugin is a file of tmp_path: (run directory, plugin file)."""
    plugin = tmp_path / "their_plugin.py"
    plugin.write_text(textwrap.dedent(f"""
        import numpy as np
        from mjformation import register_controller
        from mjformation.controllers import TimeSeries

        def _figure(scenario):
            return TimeSeries("zero", "zero", (1,), lambda arrays: np.zeros((len(arrays["t"]), 1)))

        @register_controller("theirs_{tmp_path.name[-12:]}", figures={{"their_zero": _figure}})
        def theirs(state, k, ctx):
            cmd = np.zeros((len(state.pose), 2))
            cmd[:, 0] = ctx.config.speed
            return cmd
    """))
    data = yaml.safe_load((ROOT / "scenarios" / "paper_example1_consensus.yaml").read_text())
    data.update(duration=0.3, plugins=[str(plugin)], controller={"type": f"theirs_{tmp_path.name[-12:]}", "speed": 0.2})
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    rc, _, err = run_cli(["run", tmp_path / "s.yaml", "--out", tmp_path / "run", "--quiet"], tmp_path)
    assert rc == 0, err
    return tmp_path / "run", plugin


def test_reading_a_run_back_loads_its_recorded_plugin_and_says_when_it_changed_or_went(tmp_path):
    run, plugin = _plugin_run(tmp_path)
    rc, out, err = run_cli(["plot", run, "--out", tmp_path / "p1"], tmp_path)
    assert rc == 0 and "their_zero.png" in out and err == "", err  # the plugin's own figure
    plugin.write_text(plugin.read_text() + "# edited\n")
    rc, out, err = run_cli(["plot", run, "--out", tmp_path / "p2"], tmp_path)
    assert rc == 0 and "their_zero.png" in out and "has changed since the run" in err, err
    plugin.unlink()
    rc, out, err = run_cli(["plot", run, "--out", tmp_path / "p3"], tmp_path)
    assert rc == 0 and "their_zero.png" not in out and "missing here" in err, err


def test_an_error_in_a_plugin_names_its_line_and_the_nearest_key(tmp_path):
    plugin = tmp_path / "typo.py"
    plugin.write_text("import numpy as np\nfrom mjformation import register_controller\n\n"
                      "@register_controller('typo_ctl')\ndef typo(state, k, ctx):\n"
                      "    return np.zeros((len(state.pose), 2)) + ctx.config.sped\n")
    data = yaml.safe_load((ROOT / "scenarios" / "paper_example1_consensus.yaml").read_text())
    data.update(duration=0.1, plugins=[str(plugin)], controller={"type": "typo_ctl", "speed": 0.2})
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    rc, _, err = run_cli(["run", tmp_path / "s.yaml", "--out", tmp_path / "run"], tmp_path)
    one_error_line(rc, err, "(did you mean 'speed'?) (typo.py:6)")


def test_a_plugin_already_imported_by_name_is_not_run_again(tmp_path, monkeypatch):
    """A scenario naming a file that this process imported as a module (a script's `import
    my_controllers`) reuses that module: running it again would register its names twice."""
    import importlib

    from mjformation.controllers import REGISTRY

    (tmp_path / "test_imported_once.py").write_text(textwrap.dedent("""
        import numpy as np
        from mjformation import register_controller

        RUNS = []
        RUNS.append(1)

        @register_controller("test_imported_once")
        def once(state, k, ctx):
            return np.zeros((len(state.pose), 2))
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        module = importlib.import_module("test_imported_once")
        sc = scenario_with({"type": "test_imported_once"}, extra=[f"plugins=[{tmp_path / 'test_imported_once.py'}]"])
        assert sc.controller.type == "test_imported_once" and module.RUNS == [1]
        assert REGISTRY["test_imported_once"].factory.__module__ == "test_imported_once"
    finally:
        REGISTRY.pop("test_imported_once", None)
        sys.modules.pop("test_imported_once", None)
