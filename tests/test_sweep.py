"""Sweeps: grid parsing, parallel runs, failed rows, kill + resume, Dask = local pool, and the
friction trend on physics (a 3-point version; the 6-point one is bench/bench_sweep.py friction)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from mjformation import sweep as sw

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _gate import gate_scenario, release, wait_reached, wait_until  # noqa: E402
from helpers import HANG, ROOT, cli_env, one_error_line, run_cli  # noqa: E402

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


def test_2x2_sweep_has_the_right_rows(tmp_path):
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
    assert [t["id"] for t in sw.read_csv(out / "timings.csv")] == [r["id"] for r in rows]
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


# --- gated sweeps: runs held at a tick until the test releases them -----------------------------

GATE_AT = [100, 101, 102, 103, 5, 6, 7, 8]  # runs of 21 ticks: the first four pass, the others stop at a gate
BEFORE_GATES = 4  # the runs that finish before the first gated one starts


def gated_sweep(tmp_path: Path, workers: int) -> tuple[list[str], Path, Path]:
    """The command of an 8-run kinematic sweep whose runs 5-8 stop at their gate until
    `release(gate)`, its OUT and its gate directory. With 1 worker, runs 1-4 have finished when the
    5th reaches its gate; with 2, when both the 5th and the 6th have (the pool hands out points in
    grid order). Every later run stops at a gate too, so none can finish before the test says."""
    gate = tmp_path / "gate"
    scen = gate_scenario(tmp_path / "gated.yaml", gate, at=GATE_AT[0])
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "mjformation", "sweep", str(scen), "--param",
           "controller.at=" + ",".join(map(str, GATE_AT)), "--backend", "kinematic", "--workers", str(workers),
           "--out", str(out), "--quiet"]
    return cmd, out, gate


def start_sweep(cmd: list[str], cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def grid_ids(out: Path) -> list[str]:
    return [p["id"] for p in json.loads((out / "sweep.json").read_text())["points"]]


def log_lines(out: Path) -> list[str]:
    return (out / "rows.jsonl").read_text().splitlines()


def wait_rows(out: Path, proc, n: int) -> None:
    """Until rows.jsonl holds n rows (the gated runs cannot finish)."""
    wait_until(lambda: (out / "rows.jsonl").exists() and len(log_lines(out)) >= n, proc, f"{n} rows appeared")


def held_sweep(tmp_path: Path, workers: int):
    """A gated sweep started and waited for: its first runs recorded, `workers` runs held at their gate."""
    cmd, out, gate = gated_sweep(tmp_path, workers)
    proc = start_sweep(cmd, tmp_path)
    wait_reached(gate, proc, count=workers)
    wait_rows(out, proc, BEFORE_GATES)
    return cmd, out, gate, proc


def mtimes(out: Path, ids) -> dict:
    return {i: (out / "runs" / i / "results.npz").stat().st_mtime_ns for i in ids}


def resume_and_check(cmd: list[str], out: Path, gate: Path, cwd: Path) -> None:
    """Release the gates and run the same command: every id exactly once in rows.jsonl and
    sweep.csv, the rows kept from before untouched, and only the missing runs run."""
    before = log_lines(out)
    done = [json.loads(line)["id"] for line in before]
    ran = mtimes(out, done)
    release(gate)
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=HANG)
    assert proc.returncode == 0, proc.stderr
    after = log_lines(out)
    ids = [json.loads(line)["id"] for line in after]
    assert after[:len(before)] == before
    assert sorted(ids) == sorted(grid_ids(out)) and len(set(ids)) == len(ids)
    assert set(ids[len(before):]) == set(grid_ids(out)) - set(done)  # only what was missing was run
    assert mtimes(out, done) == ran
    rows = sw.read_csv(out / "sweep.csv")
    assert [r["id"] for r in rows] == grid_ids(out) and all(r["status"] == "complete" for r in rows)
    assert not [p for p in (out / "runs").iterdir() if p.name.startswith(".")]


def test_two_workers_run_two_points_at_once(tmp_path):
    """Both workers are held at their gates at the same time: two points run in parallel."""
    cmd, out, gate, proc = held_sweep(tmp_path, workers=2)
    held = wait_reached(gate, proc, count=2)
    assert len({p.name for p in held}) == 2  # reached-<pid>: two processes
    release(gate)
    _, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 0, err
    timings = sw.read_csv(out / "timings.csv")
    assert len(timings) == 8 and {t["pid"] for t in timings} == {p.name.split("-")[1] for p in held}


def test_sigterm_keeps_rows_and_resume_finishes_only_the_missing(tmp_path):
    cmd, out, gate, proc = held_sweep(tmp_path, workers=2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=HANG)
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == [
        f"sweep interrupted by SIGTERM: {BEFORE_GATES}/8 runs finished in {out}; run the same command again to resume"]
    assert sorted(json.loads(line)["id"] for line in log_lines(out)) == sorted(grid_ids(out)[:BEFORE_GATES])
    assert [r["id"] for r in sw.read_csv(out / "sweep.csv")] == grid_ids(out)[:BEFORE_GATES]
    resume_and_check(cmd, out, gate, tmp_path)


def test_sigkill_of_the_whole_group_then_resume(tmp_path):
    cmd, out, gate, proc = held_sweep(tmp_path, workers=2)
    os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its workers: nothing gets to clean up
    proc.communicate(timeout=HANG)
    assert sorted(json.loads(line)["id"] for line in log_lines(out)) == sorted(grid_ids(out)[:BEFORE_GATES])
    resume_and_check(cmd, out, gate, tmp_path)


def test_rerun_of_a_failed_point_replaces_its_row(tmp_path):
    """A point whose row is an error is run again on resume, and its new row replaces the old one:
    rows.jsonl never holds an id twice."""
    params = ["controller.k_heading=0.5,1,2"]
    kw = dict(backend="kinematic", workers=1, progress=False, overrides=["duration=1"])
    out = sw.sweep(EX1, params, tmp_path / "s", **kw)
    lines = log_lines(out)
    failed = json.loads(lines[1])
    lines[1] = json.dumps({**failed, "status": "error", "error": "RuntimeError: a lost worker", "metrics": {}})
    (out / "rows.jsonl").write_text("\n".join(lines) + "\n" + lines[2][:20])  # and a line cut by a kill
    sw.sweep(EX1, params, out, **kw)
    rows = [json.loads(line) for line in log_lines(out)]
    assert sorted(r["id"] for r in rows) == sorted(grid_ids(out))
    assert {r["id"]: r["status"] for r in rows} == {i: "complete" for i in grid_ids(out)}
    assert [r["id"] for r in sw.read_csv(out / "sweep.csv")] == grid_ids(out)


# --- refusals before anything runs ----------------------------------------------------------------


@pytest.mark.parametrize("args", [
    ["--param", "controller.k_heading=1", "--seeds", "100000000"],
    ["--param", "controller.k_heading=" + ",".join(str(i + 1) for i in range(1000)),
     "--param", "controller.k_speed=" + ",".join(str(i + 1) for i in range(1000))],
    ["--param", "controller.k_heading=" + ",".join(str(i + 1) for i in range(sw.MAX_RUNS + 1))],
], ids=["seeds", "1000x1000", "values"])
def test_a_grid_too_large_is_refused_before_it_is_built(tmp_path, capsys, monkeypatch, args):
    from mjformation.cli import main

    def no_grid(*a, **k):
        raise AssertionError("the grid was built")

    monkeypatch.setattr(sw, "grid", no_grid)
    out = tmp_path / "s"
    rc = main(["sweep", str(EX1), *args, "--out", str(out), "--backend", "kinematic", "--quiet"])
    err = capsys.readouterr().err
    one_error_line(rc, err, f"at most {sw.MAX_RUNS:,}")
    assert not out.exists()


def test_an_unreachable_dask_scheduler_is_one_error_line(tmp_path):
    env = cli_env(DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT="1s")  # nothing listens on port 1
    out = tmp_path / "s"
    rc, _, err = run_cli(["sweep", EX1, "--param", "controller.k_heading=1,2", "--backend", "kinematic",
                          "--dask", "tcp://127.0.0.1:1", "--out", out, "--quiet"], tmp_path, env=env)
    assert one_error_line(rc, err).startswith("error: --dask tcp://127.0.0.1:1: "), err
    assert not out.exists() and os.listdir(tmp_path) == []


_SIGNAL_AT = r"""
import os, signal, sys
import mjformation.api, mjformation.sweep
from mjformation.cli import main
moment, sig = sys.argv[1], getattr(signal, sys.argv[2])
if moment == "validating":  # the signal comes while the first grid point is being validated
    real_load, calls = mjformation.api.load, []
    def load(*args, **kw):
        calls.append(1)
        if len(calls) == 2:
            os.kill(os.getpid(), sig)
        return real_load(*args, **kw)
    mjformation.api.load = load
else:  # "plotting": every run has finished
    real_plot = mjformation.sweep.plot_sweep
    def plot_sweep(*args, **kw):
        os.kill(os.getpid(), sig)
        return real_plot(*args, **kw)
    mjformation.sweep.plot_sweep = plot_sweep
sys.exit(main(sys.argv[3:]))
"""


@pytest.mark.parametrize("moment,sig", [("validating", "SIGTERM"), ("plotting", "SIGTERM"), ("plotting", "SIGINT")])
def test_a_signal_outside_the_runs_is_one_line_and_128_plus_signum(tmp_path, moment, sig):
    out = tmp_path / "s"
    proc = subprocess.run([sys.executable, "-c", _SIGNAL_AT, moment, sig, "sweep", str(EX1), "--param",
                           "controller.k_heading=1,2", "--set", "duration=1", "--backend", "kinematic",
                           "--workers", "1", "--out", str(out), "--quiet"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=HANG)
    assert proc.returncode == 128 + getattr(signal, sig), proc.stderr
    if moment == "validating":
        assert proc.stderr.strip().splitlines() == [
            f"sweep interrupted by {sig} before its runs started; run the same command again to start it"]
        assert not out.exists()
    else:
        assert proc.stderr.strip().splitlines() == [
            f"sweep interrupted by {sig}: 2/2 runs finished in {out}; run the same command again to resume"]
        assert len(sw.read_csv(out / "sweep.csv")) == 2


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
