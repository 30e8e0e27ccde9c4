"""Sweeps: grid parsing, parallel runs, failed rows, kill + resume, Dask = local pool, and the
friction trend on physics (a 3-point version; the 6-point one is bench/bench_sweep.py friction)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mjformation import sweep as sw

ROOT = Path(__file__).resolve().parents[1]
EX1 = ROOT / "scenarios" / "paper_example1_consensus.yaml"
EX2_APART = ROOT / "scenarios" / "paper_example2_lphi_apart.yaml"


# --- parsing and ids ------------------------------------------------------------------------------


def test_split_values_respects_brackets():
    assert sw.split_values("1,[0,1,0],{a: 1, b: 2},'x,y'") == ["1", "[0,1,0]", "{a: 1, b: 2}", "'x,y'"]
    assert sw.parse_param("robots.F1.pose=[2,3,pi/2],[0,0,0]") == ("robots.F1.pose", [[2, 3, "pi/2"], [0, 0, 0]])
    assert sw.parse_param("physics.friction=1.0,0.3") == ("physics.friction", [1.0, 0.3])
    for bad in ("physics.friction", "x=[1,2", "x=1,,2", "x=1,1"):
        with pytest.raises(sw.SweepError):
            sw.parse_param(bad)


def test_grid_and_stable_ids():
    params = [sw.parse_param("a.b=1,2"), sw.parse_param("c=x,y,z")]
    pts = sw.grid(params, seeds=2, base_seed=5)
    assert len(pts) == 12 and {p.seed for p in pts} == {5, 6}
    assert len({p.id for p in pts}) == 12
    again = sw.grid([sw.parse_param("a.b=2,1"), sw.parse_param("c=z,y,x")], seeds=2, base_seed=5)
    assert {p.id for p in pts} == {p.id for p in again}  # id from the values, not the position
    assert pts[0].overrides == ["a.b=1", 'c="x"', "seed=5"]


def test_invalid_point_refused_before_anything_is_written(tmp_path):
    with pytest.raises(sw.SweepError, match="grid point"):
        sw.sweep(EX1, ["physics.friction=1.0,-1"], tmp_path / "s", backend="kinematic", progress=False)
    assert not (tmp_path / "s").exists()


# --- parallel runs, rows --------------------------------------------------------------------------


def _overlap(timings):
    iv = [(float(r["start"]), float(r["end"]), r["pid"]) for r in timings]
    return any(a[0] < b[1] and b[0] < a[1] and a[2] != b[2] for i, a in enumerate(iv) for b in iv[i + 1:])


def test_2x2_sweep_runs_in_parallel_with_right_rows(tmp_path):
    out = sw.sweep(EX1, ["controller.k_heading=0.5,1", "controller.k_speed=1,2"], tmp_path / "s",
                   backend="kinematic", workers=2, progress=False, overrides=["duration=40"])
    rows = sw.read_csv(out / "sweep.csv")
    assert len(rows) == 4
    combos = [(r["controller.k_heading"], r["controller.k_speed"]) for r in rows]
    assert combos == [("0.5", "1"), ("0.5", "2"), ("1", "1"), ("1", "2")]  # grid order
    for r in rows:
        assert r["status"] == "complete" and r["seed"] == "0" and r["error"] == ""
        m = json.loads((out / "runs" / r["id"] / "metrics.json").read_text())
        assert float(r["control_effort"]) == m["control_effort"]
        assert float(r["heading_disagreement"]) == m["heading_disagreement"]
        assert r["min_separation.pair"] == "-".join(m["min_separation"]["pair"])
    assert "wall_s" not in rows[0] and "provenance.wall_time_s" not in rows[0]
    timings = sw.read_csv(out / "timings.csv")
    assert len({t["pid"] for t in timings}) == 2
    assert _overlap(timings), timings
    assert (out / "sweep.json").is_file() and list((out / "plots").glob("*.png"))
    # a re-run has nothing left to do and changes nothing
    before = (out / "sweep.csv").read_bytes()
    sw.sweep(EX1, ["controller.k_heading=0.5,1", "controller.k_speed=1,2"], out,
             backend="kinematic", workers=2, progress=False, overrides=["duration=40"])
    assert (out / "sweep.csv").read_bytes() == before


def test_failed_run_is_a_row_and_others_succeed(tmp_path):
    out = sw.sweep(EX1, ["controller.k_heading=1,1e308"], tmp_path / "s", backend="kinematic", workers=2,
                   progress=False, overrides=["duration=2"])
    rows = {r["controller.k_heading"]: r for r in sw.read_csv(out / "sweep.csv")}
    assert rows["1"]["status"] == "complete"
    assert rows["1e308"]["status"] == "diverged" and "non-finite" in rows["1e308"]["error"]
    # an exception inside a worker is a row with status error, never a lost sweep
    task = {"id": "x", "values": {}, "seed": 0, "overrides": [], "base": {"name": "broken"}, "backend": "kinematic",
            "out": str(tmp_path / "x"), "deviation": False}
    row = sw.run_point(task)
    assert row["status"] == "error" and "ScenarioError" in row["error"]


# --- kill and resume ------------------------------------------------------------------------------

KILL_PARAMS = ["--param", "controller.k_heading=0.5,0.75,1,1.25,1.5,1.75,2,2.25"]


def _start(out: Path):
    cmd = [sys.executable, "-m", "mjformation.sweep", str(EX1), *KILL_PARAMS, "--set", "duration=30",
           "--backend", "kinematic", "--workers", "2", "--out", str(out), "--quiet"]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)


def _wait_rows(out: Path, proc, n=1, timeout=90):
    t0 = time.time()
    while time.time() - t0 < timeout:
        log = out / "rows.jsonl"
        if log.exists() and len(log.read_text().splitlines()) >= n:
            return
        if proc.poll() is not None:
            raise AssertionError(f"sweep ended early: {proc.communicate()}")
        time.sleep(0.05)
    raise AssertionError("no row appeared")


def _finished(out: Path) -> dict:
    rows = {}
    for line in (out / "rows.jsonl").read_text().splitlines():
        r = json.loads(line)
        rows[r["id"]] = r
    return {i: (out / "runs" / i / "metrics.json").stat().st_mtime_ns for i in rows}


def _resume_and_check(out: Path, first: dict):
    sw.sweep(EX1, [KILL_PARAMS[1]], out, backend="kinematic", workers=2, progress=False, overrides=["duration=30"])
    rows = sw.read_csv(out / "sweep.csv")
    assert len(rows) == 8 and all(r["status"] == "complete" for r in rows)
    for i, mtime in first.items():  # the runs finished before the kill were not rewritten
        assert (out / "runs" / i / "metrics.json").stat().st_mtime_ns == mtime
    assert not list((out / "runs").glob(".*partial*"))


def test_sigterm_keeps_rows_and_resume_finishes_only_the_missing(tmp_path):
    out = tmp_path / "s"
    proc = _start(out)
    _wait_rows(out, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == 143, err
    assert b"resume" in err
    first = _finished(out)
    assert 1 <= len(first) < 8
    assert len(sw.read_csv(out / "sweep.csv")) == len(first)
    _resume_and_check(out, first)


def test_sigkill_of_the_whole_group_then_resume(tmp_path):
    out = tmp_path / "s"
    proc = _start(out)
    _wait_rows(out, proc)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers: nothing gets to clean up
    proc.communicate(timeout=30)
    first = _finished(out)
    assert 1 <= len(first) < 8
    _resume_and_check(out, first)


# --- Dask -----------------------------------------------------------------------------------------


def test_dask_localcluster_gives_the_same_csv(tmp_path):
    args = (EX1, ["controller.k_heading=0.5,1", "controller.k_speed=1,2"])
    kw = dict(backend="kinematic", workers=2, progress=False, overrides=["duration=2"])
    a = sw.sweep(*args, tmp_path / "pool", **kw)
    b = sw.sweep(*args, tmp_path / "dask", dask="local", **kw)
    assert (a / "sweep.csv").read_bytes() == (b / "sweep.csv").read_bytes()
    assert len(sw.read_csv(b / "sweep.csv")) == 4


# --- physics: the friction trend ------------------------------------------------------------------


def test_friction_sweep_deviation_and_slip_grow_as_friction_drops(tmp_path):
    """Example 2 l–φ apart on physics over the issue's grid μ = 1, 0.5, 0.2, 0.1, 0.05, 0.02 (30 s
    each: the leader schedule needs 25 s). Worst-robot RMS deviation from the kinematic run and
    lateral slip RMS must grow as μ drops. Stated tolerance: each value ≥ 0.8 × the one at the next
    higher μ, plus 1 mm (deviation) / 0.1 mm/s (slip) absolute, and ×10 overall — F2's deviation dips
    from 1.56 m at μ = 0.1 to 1.32 m at 0.05 (0.85×, within it); slip is strictly monotone."""
    grid = [1.0, 0.5, 0.2, 0.1, 0.05, 0.02]
    out = sw.sweep(EX2_APART, ["physics.friction=" + ",".join(map(str, grid))], tmp_path / "mu", backend="physics",
                   workers=2, progress=False)
    rows = sw.read_csv(out / "sweep.csv")
    assert [float(r["physics.friction"]) for r in rows] == grid
    assert all(r["status"] == "complete" for r in rows)
    dev = [float(r["deviation.position_deviation_rms_max"]) for r in rows]
    slip = [float(r["slip_lateral_rms"]) for r in rows]
    for series, abs_tol in ((dev, 1e-3), (slip, 1e-4)):
        for hi_mu, lo_mu in zip(series, series[1:]):
            assert lo_mu >= 0.8 * hi_mu - abs_tol, series
        assert series[-1] > 10 * series[0], series
    assert dev[0] < 0.02  # at μ = 1 the physics follows the unicycle
