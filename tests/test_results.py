"""Run directories and metrics (SPEC §7, §8.3)."""

from __future__ import annotations

import json
import math
import os
import re

import numpy as np
import pytest
import yaml

from mjformation import api, cli, results, rundir
from mjformation.geometry import wrap
from mjformation.metrics import convergence_time
from mjformation.simulate import simulate

from helpers import SCENARIOS, run_cli, small_consensus, small_lphi, write_yaml

STAMP = re.compile(r"\d{8}-\d{6}(-\d+)?")


def no_nan_json(text):
    def refuse(name):
        raise AssertionError(f"metrics.json holds {name}")
    return json.loads(text, parse_constant=refuse)


def run_in(tmp_path, data, *args):
    path = write_yaml(tmp_path / f"{data['name']}.yaml", data)
    return cli.main(["run", str(path), "--quiet", *args])


# --- directories -------------------------------------------------------------------------------------


def test_default_directory_latest_link_and_distinct_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    data = small_consensus()
    made = []
    for _ in range(3):
        assert run_in(tmp_path, data) == 0
        made.append(tmp_path / capsys.readouterr().out.strip())
    base = tmp_path / "runs" / "small-consensus" / "kinematic"
    assert len(set(made)) == 3
    for d in made:
        assert d.parent == base and STAMP.fullmatch(d.name), d
        assert (d / "results.npz").is_file() and (d / "metrics.json").is_file() and (d / "scenario.yaml").is_file()
    latest = base / "latest"
    assert latest.is_symlink() and latest.resolve() == made[-1].resolve()
    # nothing half-written left behind
    assert sorted(p.name for p in base.iterdir()) == sorted([d.name for d in made] + ["latest"])


def test_default_directory_through_a_subprocess(tmp_path):
    path = write_yaml(tmp_path / "ok.yaml", small_lphi())
    rc, out, err = run_cli(["run", path, "--quiet"], cwd=tmp_path)
    assert rc == 0, err
    run_dir = tmp_path / out.strip()
    assert run_dir.parent == tmp_path / "runs" / "small-lphi" / "kinematic" and STAMP.fullmatch(run_dir.name)
    assert (run_dir.parent / "latest").resolve() == run_dir.resolve()
    assert "Traceback" not in err


def test_out_with_results_is_refused_unless_overwrite(tmp_path, capsys):
    out_dir = tmp_path / "out"
    data = small_consensus()
    assert run_in(tmp_path, data, "--out", str(out_dir)) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in out_dir.iterdir()}
    assert run_in(tmp_path, data, "--out", str(out_dir), "--set", "seed=5") == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and str(out_dir) in err and "--overwrite" in err
    assert {p.name: p.read_bytes() for p in out_dir.iterdir()} == before  # untouched
    assert run_in(tmp_path, data, "--out", str(out_dir), "--set", "seed=5", "--overwrite") == 0
    m = no_nan_json((out_dir / "metrics.json").read_text())
    assert m["provenance"]["seed"] == 5
    assert yaml.safe_load((out_dir / "scenario.yaml").read_text())["seed"] == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "small-consensus.yaml"]  # no temp dirs left


def test_an_empty_out_directory_made_beforehand_is_used(tmp_path, capsys):
    """`mkdir out && mjformation run S --out out`: an empty directory holds no results, so it is
    the run's directory (not refused after the whole run with its results left in a hidden
    sibling)."""
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    assert run_in(tmp_path, small_consensus(), "--out", str(out_dir)) == 0
    cap = capsys.readouterr()
    assert cap.out.strip() == str(out_dir) and cap.err == ""
    assert sorted(p.name for p in out_dir.iterdir()) == sorted(results.RESULT_FILES)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "small-consensus.yaml"]


def test_runs_planned_in_the_same_second_both_land(tmp_path, monkeypatch):
    """Two runs started in one second both plan `<stamp>`; the one that finishes second takes the
    next free `<stamp>-1` when it moves into place, instead of failing with its results hidden."""
    import datetime as dt

    class Frozen(dt.datetime):
        @classmethod
        def now(cls, tz=None):
            return dt.datetime(2026, 12, 13, 18, 0, 0)

    monkeypatch.setattr(rundir._dt, "datetime", Frozen)
    sc = api.load(write_yaml(tmp_path / "s.yaml", small_consensus()))
    first, second = (results.plan(sc.name, "kinematic", root=tmp_path / "runs") for _ in range(2))
    assert first.path == second.path and first.path.name == "20261213-180000"
    a = results.write(simulate(sc), first)
    b = results.write(simulate(api.load(tmp_path / "s.yaml", ["seed=3"])), second)
    assert (a.name, b.name) == ("20261213-180000", "20261213-180000-1")
    assert results.load(a).scenario.seed == 0 and results.load(b).scenario.seed == 3
    base = a.parent
    assert sorted(p.name for p in base.iterdir()) == ["20261213-180000", "20261213-180000-1", "latest"]
    assert (base / "latest").resolve() == b.resolve()


def test_a_leader_alone_has_null_consensus_metrics(tmp_path):
    """SPEC §7: the consensus keys are always there, `null` where undefined (no follower)."""
    data = small_consensus()
    data["robots"] = data["robots"][:1]
    data["graph"] = {"edges": []}
    out_dir = tmp_path / "alone"
    assert run_in(tmp_path, data, "--out", str(out_dir)) == 0
    m = no_nan_json((out_dir / "metrics.json").read_text())
    for key in ("heading_disagreement", "speed_disagreement", "convergence_time_heading", "convergence_time_speed"):
        assert key in m and m[key] is None, key
    assert m["min_separation"] is None


@pytest.mark.parametrize("damage, says", [
    (("results.npz", "not an archive\n"), "results.npz: corrupt (not a NumPy .npz archive)"),
    (("scenario.yaml", ""), "scenario.yaml: corrupt (empty, not a mapping)"),
    (("metrics.json", "[1, 2]"), "metrics.json: corrupt (a list, not a mapping)"),
])
def test_a_damaged_run_directory_names_the_file_and_what_is_wrong(tmp_path, capsys, damage, says):
    out_dir = tmp_path / "run"
    assert run_in(tmp_path, small_consensus(), "--out", str(out_dir)) == 0
    name, text = damage
    (out_dir / name).write_text(text)
    capsys.readouterr()
    with pytest.raises(results.RunDirError) as exc:
        results.load(out_dir)
    assert str(exc.value) == f"{out_dir / says}"


# --- file contents -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def consensus_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cons") / "run"
    sc = api.load(SCENARIOS / "paper_example1_consensus.yaml", ["duration=10", "seed=3"])
    outcome = api.run(sc, out=out)
    return sc, outcome


@pytest.fixture(scope="module")
def lphi_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("lphi") / "run"
    sc = api.load(SCENARIOS / "paper_example2_lphi_apart.yaml")
    outcome = api.run(sc, out=out)
    return sc, outcome


SHAPES = {"t": lambda T, N: (T,), "names": lambda T, N: (N,), "pose": lambda T, N: (T, N, 3),
          "cmd": lambda T, N: (T, N, 2), "applied": lambda T, N: (T, N, 2), "vel": lambda T, N: (T, N, 2)}


@pytest.mark.parametrize("which", ["consensus_run", "lphi_run"])
def test_results_npz_arrays_and_shapes(which, request):
    sc, outcome = request.getfixturevalue(which)
    T1, N = sc.ticks + 1, len(sc.robots)
    with np.load(outcome.path / "results.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for key, shape in SHAPES.items():
        assert arrays[key].shape == shape(T1, N), key
    assert arrays["names"].dtype.kind == "U" and list(arrays["names"]) == sc.names
    for key in ("t", "pose", "cmd", "applied", "vel"):
        assert arrays[key].dtype == np.float64
        np.testing.assert_array_equal(arrays[key], outcome.result.arrays[key])
    np.testing.assert_array_equal(arrays["t"], np.arange(T1) * sc.control_dt)


@pytest.mark.parametrize("which", ["consensus_run", "lphi_run"])
def test_metrics_json_status_and_provenance(which, request):
    sc, outcome = request.getfixturevalue(which)
    m = no_nan_json((outcome.path / "metrics.json").read_text())
    assert m["status"] == "complete"
    assert m["ticks_completed"] == sc.ticks + 1
    prov = m["provenance"]
    for key in ("mjformation", "mujoco", "numpy", "python", "backend", "seed", "host"):
        assert key in prov, key
    assert any(k.startswith("wall_time") for k in prov)
    assert prov["backend"] == "kinematic" and prov["seed"] == sc.seed and prov["numpy"] == np.__version__
    import platform

    assert prov["python"] == platform.python_version()
    for key in ("saturation_fraction", "control_effort", "min_separation"):
        assert key in m


def reference_convergence_time(t, e, floor):
    """SPEC §7, written out: scan back from the end for the last tick outside the band."""
    a = [abs(x) for x in e]
    band = max(0.05 * max(a), floor)
    first = len(a)
    for k in range(len(a) - 1, -1, -1):
        if a[k] > band:
            break
        first = k
    if first == len(a) or t[-1] - t[first] < 1.0 - 1e-9:
        return None
    return float(t[first])


def test_consensus_metrics_equal_recomputation(consensus_run):
    sc, outcome = consensus_run
    m = no_nan_json((outcome.path / "metrics.json").read_text())
    a = outcome.result.arrays
    t, pose, vel, applied, dt = a["t"], a["pose"], a["vel"], a["applied"], sc.control_dt
    lead = sc.index("L0")
    others = [i for i in range(len(sc.robots)) if i != lead]
    e_th = [max(abs(wrap(pose[k, i, 2] - pose[k, lead, 2])) for i in others) for k in range(len(t))]
    e_v = [max(abs(vel[k, i, 0] - vel[k, lead, 0]) for i in others) for k in range(len(t))]
    assert m["heading_disagreement"] == pytest.approx(e_th[-1], rel=1e-12, abs=1e-15)
    assert m["speed_disagreement"] == pytest.approx(e_v[-1], rel=1e-12, abs=1e-15)
    assert m["convergence_time_heading"] == reference_convergence_time(t, e_th, 1e-3)
    assert m["convergence_time_speed"] == reference_convergence_time(t, e_v, 1e-3)
    assert m["convergence_time_heading"] is not None and 0 < m["convergence_time_heading"] <= 9.0
    # the held command's exact ∫ (v² + w²) dt, summed over robots
    effort = sum((applied[k, i, 0] ** 2 + applied[k, i, 1] ** 2) * dt for k in range(len(t) - 1) for i in range(5))
    assert m["control_effort"] == pytest.approx(effort, rel=1e-12)
    sat = a["saturated"]
    assert m["saturation_fraction"]["total"] == pytest.approx(sat.mean(), rel=1e-12)
    assert m["saturation_fraction"]["total"] > 0
    for i, name in enumerate(sc.names):
        assert m["saturation_fraction"]["per_robot"][name] == pytest.approx(sat[:, i].mean(), rel=1e-12)
    best = min((math.hypot(*(pose[k, i, :2] - pose[k, j, :2])), k, i, j)
               for k in range(len(t)) for i in range(5) for j in range(i + 1, 5))
    ms = m["min_separation"]
    assert ms["distance"] == pytest.approx(best[0], rel=1e-12)
    assert sorted(ms["pair"]) == sorted([sc.names[best[2]], sc.names[best[3]]])
    assert ms["t"] == pytest.approx(t[best[1]])
    assert "followers" not in m


def test_lphi_metrics_equal_recomputation(lphi_run):
    sc, outcome = lphi_run
    m = no_nan_json((outcome.path / "metrics.json").read_text())
    t, pose = outcome.result.t, outcome.result.arrays["pose"]
    assert set(m["followers"]) == {"F1", "F2"}
    for p in sc.controller.pairs:
        f, l = sc.index(p.follower), sc.index(p.leader)
        dx, dy = pose[:, l, 0] - pose[:, f, 0], pose[:, l, 1] - pose[:, f, 1]
        e_D = p.distance - np.hypot(dx, dy)
        e_a = wrap(p.angle - wrap(pose[:, f, 2] - np.arctan2(dy, dx)))
        got = m["followers"][p.follower]
        assert got["distance_error"] == pytest.approx(abs(e_D[-1]), rel=1e-9, abs=1e-15)
        assert got["angle_error"] == pytest.approx(abs(e_a[-1]), rel=1e-9, abs=1e-15)
        assert got["convergence_time_distance"] == reference_convergence_time(t, e_D, 1e-3)
        assert got["convergence_time_angle"] == reference_convergence_time(t, e_a, 1e-3)
        assert got["convergence_time_distance"] is not None and got["convergence_time_angle"] is not None
    assert "heading_disagreement" not in m


def test_run_directory_scenario_reruns_identically(consensus_run):
    sc, outcome = consensus_run
    again = api.load(outcome.path / "scenario.yaml")
    assert again == sc
    b = simulate(again, "kinematic").arrays
    with np.load(outcome.path / "results.npz", allow_pickle=False) as z:
        for key in z.files:
            np.testing.assert_array_equal(z[key], b[key], err_msg=key)


def test_results_load_reads_a_run_back(consensus_run, tmp_path):
    sc, outcome = consensus_run
    run = results.load(outcome.path)
    assert run.names == sc.names and run.backend == "kinematic" and run.scenario.name == sc.name
    with pytest.raises(results.RunDirError):
        results.load(tmp_path / "nope")


# --- convergence time ----------------------------------------------------------------------------------


def grid(duration, dt=0.01):
    return np.arange(round(duration / dt) + 1) * dt


def test_convergence_time_of_a_pure_exponential():
    t = grid(20.0)
    for sign in (1, -1):
        e = sign * 2.0 * np.exp(-0.7 * t)
        crossing = math.log(20) / 0.7  # |e| = 0.05 · max |e|
        got = convergence_time(t, e, 1e-3)
        assert crossing <= got < crossing + 0.01 + 1e-12


def test_convergence_time_never_settles():
    t = grid(10.0)
    assert convergence_time(t, np.ones_like(t), 1e-3) is None  # never inside 5 % of its max
    e = np.exp(-t)
    e[-1] = 1.0  # leaves the band at the end
    assert convergence_time(t, e, 1e-3) is None
    assert convergence_time(t, np.sin(3 * t) + 0.01 * t, 1e-3) is None


def test_convergence_time_too_close_to_the_end():
    t = grid(10.0)
    e = np.where(t < 9.5, 1.0, 0.0)  # settles 0.5 s before the end
    assert convergence_time(t, e, 1e-3) is None
    e = np.where(t < 9.005, 1.0, 0.0)  # settles at t = 9.01, 0.99 s before the end
    assert convergence_time(t, e, 1e-3) is None
    e = np.where(t < 8.995, 1.0, 0.0)  # settles at t = 9.00, exactly 1 s before the end
    assert convergence_time(t, e, 1e-3) == pytest.approx(9.0)


def test_convergence_time_floor():
    t = grid(5.0)
    assert convergence_time(t, 1e-4 * np.exp(-t), 1e-3) == 0.0  # always within the floor
    e = 0.01 * np.exp(-t)  # 5 % of the max is 5e-4 < floor 1e-3: the floor decides
    got = convergence_time(t, e, 1e-3)
    assert math.log(10) <= got < math.log(10) + 0.01 + 1e-12


def test_metrics_are_null_not_nan_when_undefined(tmp_path, capsys):
    """A run too short to settle reports null convergence times, and the JSON has no NaN."""
    data = small_consensus()
    out_dir = tmp_path / "short"
    assert run_in(tmp_path, data, "--out", str(out_dir)) == 0
    m = no_nan_json((out_dir / "metrics.json").read_text())
    assert m["convergence_time_heading"] is None and m["convergence_time_speed"] is None
    assert os.path.getsize(out_dir / "results.npz") > 0


def test_a_run_too_big_for_memory_is_refused_before_anything_is_built(tmp_path, capsys, monkeypatch):
    """README: a run whose arrays would need more than 80 % of physical memory is refused before
    it starts — on physics before its world is composed (a minute at 1,000 robots)."""
    from mjformation import simulate as simulate_mod

    page, pages = 4096, 2**30 // 4096  # pretend the machine has 1 GiB
    monkeypatch.setattr(simulate_mod.os, "sysconf",
                        lambda name: {"SC_PAGE_SIZE": page, "SC_PHYS_PAGES": pages}[name])
    monkeypatch.setattr(simulate_mod, "make_backend", lambda *a: pytest.fail("the backend was built"))
    data = small_consensus()
    data["duration"] = 500_000.0  # 10⁷ ticks × 3 robots × 49 B ≈ 1.4 GiB of pose/cmd/applied/vel/saturated
    for backend in ("kinematic", "physics"):
        assert run_in(tmp_path, data, "--out", str(tmp_path / backend), "--backend", backend) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "duration: the result arrays of 10,000,001 ticks × 3 robots would need" in err
        assert "more than 80 % of this machine's 1.0 GiB" in err, err
        assert not (tmp_path / backend).exists()


def test_a_result_and_its_run_read_back_answer_the_shared_questions_alike(tmp_path):
    sc = api.load(small_lphi())
    out = api.run(sc, out=tmp_path / "run")
    run = api.load_run(out.path)
    assert run.names == out.result.names == sc.names
    np.testing.assert_array_equal(run.t, out.result.t)
    assert (run.status, run.backend) == (out.result.status, out.result.backend) == ("complete", "kinematic")
