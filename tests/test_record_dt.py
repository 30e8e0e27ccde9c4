"""Decimated recording (`record_dt`): the arrays are the every-tick arrays at ticks 0, R, 2R, … and
the last one, the metrics are those of every tick, the reader and the output verbs accept such a
run, the memory check counts only the recorded ticks, and bad values are one line, exit 2."""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from mjformation import api, arrays, export, plots, results
from mjformation.simulate import simulate

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import main_in_process, small_consensus, write_yaml  # noqa: E402

DT = 0.01


def _scenario(**extra) -> dict:
    """55 ticks + 1 at 10 ms: with record_dt 0.1 the rows are ticks 0, 10, …, 50 and the last, 55."""
    data = small_consensus()
    data.update(duration=0.55, control_dt=DT, **extra)
    data["communication"] = {"delay": 0.02, "loss": 0.3}
    data["safety"] = {}
    data["obstacles"] = [{"shape": "cylinder", "center": [0.6, 0.6], "radius": 0.1}]
    return data


def _without_provenance(m: dict) -> dict:
    return {k: v for k, v in m.items() if k != "provenance"}


@pytest.fixture(scope="module", params=["kinematic", "physics"])
def pair(request, tmp_path_factory):
    """(every-tick run, the same run with record_dt = 10 control_dt), as run directories."""
    base = tmp_path_factory.mktemp(f"record-{request.param}")
    out = []
    for name, extra in (("every", {}), ("tenth", {"record_dt": 10 * DT})):
        sc = api.load(write_yaml(base / f"{name}.yaml", _scenario(**extra)))
        out.append(api.run(sc, backend=request.param, out=base / name).path)
    return out


def test_the_arrays_are_the_every_tick_arrays_sliced(pair):
    full, tenth = (results.load(p) for p in pair)
    rows = arrays.recorded_ticks(56, 10)
    assert rows.tolist() == [0, 10, 20, 30, 40, 50, 55]
    assert set(full.arrays) == set(tenth.arrays)
    for key, value in full.arrays.items():
        want = value if key == "names" else value[rows]
        assert np.array_equal(tenth.arrays[key], want), key


def test_the_metrics_are_those_of_every_tick(pair):
    full, tenth = (json.loads((p / "metrics.json").read_text()) for p in pair)
    assert _without_provenance(tenth) == _without_provenance(full)
    assert "communication" in full and "safety" in full and "min_clearance" in full


def test_every_tick_is_simulated_and_the_last_is_kept():
    from mjformation.scenario import from_dict

    sc = from_dict(_scenario(record_dt=0.2))
    r = simulate(sc)
    assert r.ticks_completed == 56 and r.arrays["t"].tolist() == pytest.approx([0, 0.2, 0.4, 0.55])
    assert r.metrics is not None


def test_the_output_verbs_read_a_decimated_run(pair, tmp_path):
    run = results.load(pair[1])
    paths = export.export_run(run, "csv", tmp_path / "csv")
    rows = (tmp_path / "csv" / "robots.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[1]) for r in rows[::3]] == [0, 10, 20, 30, 40, 50, 55]  # the tick, not the row
    assert export.read_mat(export.export_run(run, "mat", tmp_path / "r.mat")[0])[0]["pose"].shape == (7, 3, 3)
    assert paths and plots.write_plots(run, tmp_path / "plots", fmt="svg", only=["trajectories", "headings"])


def test_no_scratch_file_is_left(tmp_path, monkeypatch):
    from mjformation.scenario import from_dict

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    simulate(from_dict(_scenario(record_dt=0.1)))
    assert list(tmp_path.iterdir()) == []


def test_the_memory_check_counts_the_recorded_ticks(monkeypatch):
    """A machine on which every tick would not fit, but the recorded ones do, runs."""
    import os

    from mjformation import simulate as sim
    from mjformation.scenario import from_dict
    from mjformation.schema import ScenarioError

    data = small_consensus()
    data.update(duration=10.0, control_dt=DT)
    every, tenth = from_dict(data), from_dict({**data, "record_dt": 0.1})
    series = arrays.series("always", arrays.sizes_of(every))
    have = int(2 * arrays.nbytes(series, 102) / 0.8)  # room for twice the decimated arrays, not for 1001 ticks
    real = os.sysconf
    monkeypatch.setattr(sim.os, "sysconf", lambda n: {"SC_PHYS_PAGES": 1, "SC_PAGE_SIZE": have}.get(n) or real(n))
    with pytest.raises(ScenarioError, match="1,001 ticks"):
        sim.Loop(every)
    sim.Loop(tenth).close()


def _main(argv, capsys):
    rc, _, err = main_in_process(argv, capsys)
    return rc, err


@pytest.mark.parametrize("value,says", [
    (0.015, "record_dt: 0.015 s is not a whole number of control ticks of 0.01 s"),
    (-0.1, "record_dt: must be positive, got -0.1"),
    (0, "record_dt: must be positive, got 0"),
    (1.0, "record_dt: 1 s is longer than the run (0.55 s)"),
    ("often", "record_dt"),
])
def test_bad_record_dt_is_one_line_exit_2(tmp_path, capsys, value, says):
    scen = write_yaml(tmp_path / "s.yaml", _scenario(record_dt=value))
    rc, err = _main(["run", scen, "--quiet", "--out", tmp_path / "run"], capsys)
    lines = err.splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], err
    assert not (tmp_path / "run").exists()


def test_a_decimated_run_whose_rows_are_every_tick_is_refused(pair, tmp_path):
    """scenario.yaml's record_dt says which ticks the arrays hold: an every-tick file contradicts it."""
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(pair[1], bad)
    shutil.copy(pair[0] / "results.npz", bad / "results.npz")
    with pytest.raises(results.RunDirError, match="t has shape \\(56,\\), but the run has 7 ticks"):
        results.load(bad)


def _fleet(n: int) -> dict:
    """n robots in a row 0.5 m apart, consensus along the row, 1.2 s at 10 ms (121 ticks)."""
    data = small_consensus()
    data["robots"] = [{"name": f"R{i}", "pose": [0.5 * i, 0.1 * (i % 3), 0.3 * ((i * 7) % 5 - 2)]} for i in range(n)]
    data["leader"]["robot"] = "R0"
    data["graph"] = {"edges": [[f"R{i}", f"R{i + 1}"] for i in range(n - 1)]}
    data.update(duration=1.2, control_dt=DT)
    return data


def _lphi() -> dict:
    from helpers import small_lphi

    data = small_lphi()
    data.update(duration=1.2, control_dt=DT)
    return data


def _until(scenario, ticks: int | None, fail: bool = False):
    """The Result of `scenario` on the kinematic backend, stopped after `ticks` ticks (None: all);
    with `fail`, by its controller failing at tick `ticks` (after the loop finished a block there)."""
    from mjformation.controllers.user import ControllerError
    from mjformation.simulate import Loop

    loop = Loop(scenario)
    if fail:
        law = loop.controller

        def failing(state, k):
            if k == ticks:
                raise ControllerError("stop")
            return law(state, k)

        loop.controller = failing
    try:
        while loop.run(1 if ticks is not None else 100):
            if ticks is not None and loop.k >= ticks and not fail:
                break
    except ControllerError:
        pass
    loop.close()
    return loop, loop.finish()


def _radio(data: dict) -> dict:
    return {**data, "communication": {"delay": 0.02, "jitter": 0.01, "loss": 0.3}}


@pytest.mark.parametrize("data", [_fleet(3), _fleet(70), _lphi(), _radio(_fleet(5)), _radio(_lphi())],
                         ids=["3-robots", "70-robots", "lphi", "radio", "lphi-radio"])
@pytest.mark.parametrize("stop,fail", [(None, False), (37, False), (36, True)],
                         ids=["complete", "stopped", "failed-after-a-block"])
def test_streamed_metrics_are_those_of_every_tick(monkeypatch, data, stop, fail):
    """Without a channel, a filter or obstacles the loop accumulates the metrics block by block
    (blocks of 3 ticks here, so that they cut across the recorded ticks): the metrics of every
    tick, also of a run stopped early (the last tick not a recorded one; or the controller failing
    just after a block was finished), and the arrays those of every tick sliced; with a radio too,
    whose link metrics are accumulated alike."""
    from mjformation import metrics, simulate as sim
    from mjformation.scenario import from_dict

    sizes = arrays.sizes_of(from_dict(data))
    tick = {**arrays.series("always", sizes), **(arrays.series("channel", sizes) if "communication" in data else {})}
    monkeypatch.setattr(sim, "_BLOCK_BYTES", 3 * arrays.nbytes(tick, 1))
    loop, tenth = _until(from_dict({**data, "record_dt": 10 * DT}), stop, fail)
    assert loop._streamed and loop.block == 3 and loop._scratch is None
    _, full = _until(from_dict(data), stop, fail)
    assert tenth.ticks_completed == full.ticks_completed == (stop or 121)
    assert tenth.metrics == metrics.compute(full)
    rows = arrays.recorded_ticks(full.ticks_completed, 10)
    for key, value in full.arrays.items():
        assert np.array_equal(tenth.arrays[key], value if key == "names" else value[rows]), key


def test_a_run_with_a_safety_filter_or_obstacles_keeps_every_tick_for_its_metrics():
    """The safety filter's and the obstacles' metrics read every tick's arrays: such a run is not
    streamed."""
    from mjformation.simulate import Loop
    from mjformation.scenario import from_dict

    loop = Loop(from_dict({**_scenario(record_dt=0.1)}))
    assert not loop._streamed and loop._scratch is not None
    loop.close()
    loop._scratch.remove()
