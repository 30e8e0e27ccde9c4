"""CSV and MATLAB export of a run: reading the files back gives the results.npz arrays."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import scipy.io

from mjformation import export
from mjformation.geometry import wrap

from helpers import consensus_scenario, lphi_scenario, write_run

BASE_COLUMNS = ["t", "tick", "robot", "x", "y", "theta", "v", "w", "v_cmd", "w_cmd", "v_applied", "w_applied"]
PHYSICS_COLUMNS = ["wheel_target_R", "wheel_target_L", "wheel_speed_R", "wheel_speed_L", "wheel_torque_R",
                   "wheel_torque_L", "wheel_energy_R", "wheel_energy_L", "slip_lat", "slip_long_R", "slip_long_L"]
ROBOT_ARRAYS = {  # npz key -> its columns in robots.csv
    "pose": ["x", "y", "theta"], "vel": ["v", "w"], "cmd": ["v_cmd", "w_cmd"],
    "applied": ["v_applied", "w_applied"], "wheel_target": ["wheel_target_R", "wheel_target_L"],
    "wheel_speed": ["wheel_speed_R", "wheel_speed_L"], "wheel_torque": ["wheel_torque_R", "wheel_torque_L"],
    "wheel_energy": ["wheel_energy_R", "wheel_energy_L"], "slip_lat": ["slip_lat"], "slip_long": ["slip_long_R", "slip_long_L"],
}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    return {
        "ck": write_run(root / "ck", consensus_scenario(duration=3.0), "kinematic"),
        "lp": write_run(root / "lp", lphi_scenario(duration=3.0), "physics"),
    }


def read_table(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def robots_csv_arrays(path, names):
    """Rebuild the (T+1, N, k) arrays from the long robots.csv with the csv module only."""
    header, rows = read_table(path)
    N = len(names)
    T1 = len(rows) // N
    col = {h: j for j, h in enumerate(header)}
    assert [r[col["robot"]] for r in rows] == names * T1  # tick-major, robots in result order
    assert [int(r[col["tick"]]) for r in rows] == np.repeat(np.arange(T1), N).tolist()
    num = lambda c: np.array([float(r[col[c]]) for r in rows]).reshape(T1, N)  # noqa: E731
    out = {"t": num("t")[:, 0]}
    for key, cols in ROBOT_ARRAYS.items():
        if cols[0] in col:
            a = np.stack([num(c) for c in cols], axis=-1)
            out[key] = a[..., 0] if key == "slip_lat" else a
    return header, out


@pytest.mark.parametrize("which", ["ck", "lp"])
def test_robots_csv_reads_back_to_the_npz_arrays(runs, tmp_path, which):
    run = runs[which]
    paths = export.export_run(run, "csv", tmp_path)
    assert tmp_path / "robots.csv" in paths
    names = [str(n) for n in run.arrays["names"]]
    header, got = robots_csv_arrays(tmp_path / "robots.csv", names)
    assert header[:len(BASE_COLUMNS)] == BASE_COLUMNS
    assert header[len(BASE_COLUMNS)] == "saturated"
    if which == "lp":
        assert header[len(BASE_COLUMNS) + 1:] == PHYSICS_COLUMNS + ["contact_with"]
    else:
        assert header == BASE_COLUMNS + ["saturated"]
    col = header.index("saturated")
    _, rows = read_table(tmp_path / "robots.csv")
    flags = np.array([r[col] == "True" for r in rows]).reshape(run.arrays["saturated"].shape)
    assert {r[col] for r in rows} <= {"True", "False"}
    np.testing.assert_array_equal(flags, run.arrays["saturated"])
    np.testing.assert_array_equal(got["t"], run.arrays["t"])
    for key in ROBOT_ARRAYS:
        if key in run.arrays:
            np.testing.assert_array_equal(got[key], run.arrays[key], err_msg=key)  # exact: repr floats


def test_physics_per_tick_and_wide_tables(runs, tmp_path):
    run = runs["lp"]
    export.export_run(run, "csv", tmp_path)
    header, rows = read_table(tmp_path / "ticks.csv")
    assert header == ["t", "tick", "contacts"]
    np.testing.assert_array_equal([int(r[2]) for r in rows], run.arrays["contacts"])
    q = np.loadtxt(tmp_path / "qpos.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(q[:, 0], run.arrays["t"])
    np.testing.assert_array_equal(q[:, 2:], run.arrays["qpos"])
    assert read_table(tmp_path / "qpos.csv")[0][2:5] == ["qpos_0", "qpos_1", "qpos_2"]


def test_kinematic_export_has_no_physics_tables(runs, tmp_path):
    names = {p.name for p in export.export_run(runs["ck"], "csv", tmp_path)}
    assert names == {"robots.csv", "metrics.csv"}


def test_pairs_csv_holds_the_lphi_geometry(runs, tmp_path):
    run = runs["lp"]
    export.export_run(run, "csv", tmp_path)
    header, rows = read_table(tmp_path / "pairs.csv")
    assert header == ["t", "tick", "follower", "leader", "D", "phi", "alpha", "beta",
                      "D_d", "alpha_d", "e_D", "e_alpha"]
    p = run.arrays["pose"]
    assert [r[2] for r in rows[:2]] == ["F1", "F2"] and {r[3] for r in rows} == {"L0"}
    for r in rows[::17]:
        k, f = int(r[1]), {"F1": 1, "F2": 2}[r[2]]
        dx, dy = p[k, 0, 0] - p[k, f, 0], p[k, 0, 1] - p[k, f, 1]
        D, phi = np.hypot(dx, dy), np.arctan2(dy, dx)
        alpha = wrap(p[k, f, 2] - phi)
        D_d, a_d = float(r[8]), float(r[9])
        assert (D_d, a_d) == {1: (1.0, 0.5), 2: (1.5, -0.5)}[f]
        assert float(r[4]) == pytest.approx(D, abs=1e-12)
        assert float(r[6]) == pytest.approx(alpha, abs=1e-12)
        assert float(r[10]) == pytest.approx(D_d - D, abs=1e-12)
        assert float(r[11]) == pytest.approx(wrap(a_d - alpha), abs=1e-12)


def test_metrics_csv_is_flat(runs, tmp_path):
    run = runs["ck"]
    export.export_run(run, "csv", tmp_path)
    _, rows = read_table(tmp_path / "metrics.csv")
    m = dict(rows)
    assert m["status"] == "complete"
    assert m["provenance.backend"] == "kinematic"
    assert run.metrics["convergence_time_heading"] is None and m["convergence_time_heading"] == ""  # null
    assert float(m["saturation_fraction.per_robot.F1"]) == run.metrics["saturation_fraction"]["per_robot"]["F1"] > 0
    assert json.loads(m["min_separation.pair"]) == run.metrics["min_separation"]["pair"] == ["F2", "F3"]


@pytest.mark.parametrize("which", ["ck", "lp"])
def test_mat_reads_back_with_scipy(runs, tmp_path, which):
    run = runs[which]
    (path,) = export.export_run(run, "mat", tmp_path / "run.mat")
    assert path == tmp_path / "run.mat"
    m = scipy.io.loadmat(path)
    for key, a in run.arrays.items():
        got = m[key]
        if a.dtype.kind in "US":  # names: a cell array of char
            assert got.dtype == object
            assert [str(x[0]) for x in got.reshape(-1)] == a.tolist()
        elif a.ndim == 1:  # vectors are columns
            assert got.shape == (a.shape[0], 1)
            np.testing.assert_array_equal(got[:, 0], a)
        else:
            assert got.shape == a.shape, key
            np.testing.assert_array_equal(got, a)
    s = scipy.io.loadmat(path, simplify_cells=True)
    metrics = s["metrics"]
    assert metrics["status"] == "complete"
    assert metrics["provenance"]["backend"] == run.backend
    assert metrics["saturation_fraction"]["per_robot"]["F1"] == run.metrics["saturation_fraction"]["per_robot"]["F1"] > 0
    nulls = [k for k, v in run.metrics.items() if v is None]  # the consensus run's heading has not converged
    assert nulls or which == "lp"
    for k in nulls:
        assert np.asarray(metrics[k]).size == 0, k  # null -> []
    assert list(metrics["min_separation"]["pair"]) == run.metrics["min_separation"]["pair"]
    assert json.loads(s["metrics_json"]) == run.metrics
    assert s["scenario_yaml"] == (run.path / "scenario.yaml").read_text()


@pytest.mark.parametrize("which", ["ck", "lp"])
def test_read_mat_restores_the_npz_exactly(runs, tmp_path, which):
    run = runs[which]
    (path,) = export.export_run(run, "mat", tmp_path)
    assert path == tmp_path / "results.mat"
    arrays, metrics = export.read_mat(path)
    with np.load(run.path / "results.npz", allow_pickle=False) as z:
        assert list(arrays) == list(z.files)
        for key in z.files:
            assert arrays[key].dtype == z[key].dtype and arrays[key].shape == z[key].shape, key
            np.testing.assert_array_equal(arrays[key], z[key])
    assert metrics == run.metrics


def test_partial_run_nan_round_trips(runs, tmp_path):
    import dataclasses

    run = runs["ck"]
    pose = run.arrays["pose"].copy()
    pose[-5:] = np.nan
    cut = dataclasses.replace(run, arrays={**run.arrays, "pose": pose})
    export.export_run(cut, "csv", tmp_path / "csv")
    _, got = robots_csv_arrays(tmp_path / "csv" / "robots.csv", [str(n) for n in run.arrays["names"]])
    np.testing.assert_array_equal(got["pose"], pose)  # NaN == NaN here
    arrays, _ = export.read_mat(export.export_run(cut, "mat", tmp_path / "r.mat")[0])
    np.testing.assert_array_equal(arrays["pose"], pose)


def test_default_locations_and_run_directories(runs, tmp_path):
    import shutil

    src = runs["ck"].path
    d = tmp_path / "run"
    shutil.copytree(src, d)
    csv_paths = export.export_run(str(d), "csv")
    assert {p.parent for p in csv_paths} == {d / "export"}
    assert export.export_run(d, "mat") == [d / "results.mat"]
    assert export.export_run(d, "MAT", tmp_path / "elsewhere") == [tmp_path / "elsewhere" / "results.mat"]
    with pytest.raises(ValueError, match="format"):
        export.export_run(d, "xlsx")
