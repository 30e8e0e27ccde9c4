"""Table 1, measured (mjformation/table1.py): the robustness rows.

One short configuration (8 s runs, a reduced delay / loss grid, μ = 1 only) on both backends; the
stated "smallest failing" values are recomputed from table1.csv.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mjformation import table1 as t1

CASES = ("consensus", "lphi-apart")
BACKENDS = ("kinematic", "physics")
DELAYS = (0.0, 0.1, 0.25)
LOSSES = (0.0, 0.3)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("table1") / "t1"
    t1.table1(out, frictions=(1.0,), backends=BACKENDS, cases=CASES, duration=8.0, progress=False,
              delays=DELAYS, losses=LOSSES, robustness_duration=8.0)
    with open(out / "table1.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return out, rows, (out / "table1.md").read_text()


def _num(x: str):
    return None if x in ("", "none") else float(x)


def test_grid_and_threshold_helpers():
    assert t1._grid([0.5, 0, 0.1], [0.3, 0]) == [{"delay": 0.0, "loss": 0.0}, {"delay": 0.1}, {"delay": 0.5},
                                                {"loss": 0.3}]
    assert t1.smallest_failing([(0.0, True), (0.1, True), (0.25, False), (0.5, True)]) == (0.25, 0.1)
    assert t1.smallest_failing([(0.0, False), (0.1, True)]) == (0.0, None)
    assert t1.smallest_failing([(0.0, True), (0.3, True)]) == (None, 0.3)


def test_robustness_rows_cover_the_grid(report):
    out, rows, md = report
    assert list(rows[0]) == t1.CSV_HEADER
    robust = [r for r in rows if r["table"] == "robustness"]
    for case in CASES:
        for b in BACKENDS:
            points = {(float(r["delay"]), float(r["loss"])) for r in robust if (r["case"], r["backend"]) == (case, b)}
            assert points == {(d, 0.0) for d in DELAYS} | {(0.0, x) for x in LOSSES}
    assert "## Robustness to communication delay and loss (μ = 1, runs of 8 s)" in md
    assert "### Smallest failing delay and loss" in md
    # the network was really applied: the delayed run's links are 0.25 s old once started
    d = out / "sweeps" / "robust-lphi-apart-kinematic"
    sweep_rows = t1.read_csv(d / "sweep.csv")
    (run_id,) = [r["id"] for r in sweep_rows if json.loads(r["communication"]) == {"delay": 0.25}]
    age = np.load(d / "runs" / run_id / "results.npz")["link_age"]
    assert age.shape[1] == 2 and age[-1].tolist() == [0.25, 0.25]


def test_smallest_failing_values_are_consistent_with_the_rows(report):
    out, rows, md = report
    robust = [r for r in rows if r["table"] == "robustness"]
    stated = {(r["case"], r["backend"], r["criterion"]): r["value"] for r in rows
              if r["table"] == "robustness-threshold"}
    summary = {}  # (controller label, backend) -> [delay text, loss text] of the md summary table
    for line in md.split("### Smallest failing delay and loss")[1].splitlines():
        if line.startswith("| "):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            summary[tuple(cells[:2])] = cells[2:]
    found = {}
    for case in CASES:
        for b in BACKENDS:
            mine = [r for r in robust if (r["case"], r["backend"]) == (case, b)]
            by_point: dict[tuple, dict] = {}
            for r in mine:
                by_point.setdefault((float(r["delay"]), float(r["loss"])), {})[r["criterion"]] = r["value"]
            conv = {}
            for p, crit in by_point.items():
                times = [v for k, v in crit.items() if k.startswith("convergence time, ") and "slowest" not in k]
                want = len(times) == (2 if case == "consensus" else 4)
                ok = want and crit["status"] == "complete" and all(v != "" for v in times)
                assert crit["converged"] == ("true" if ok else "false"), (case, b, p)
                conv[p] = ok
            for what, stated_key, col in (("delay", "smallest failing delay (s)", 0),
                                          ("loss", "smallest failing loss", 1)):
                grid = sorted((p[0] if what == "delay" else p[1], ok) for p, ok in conv.items()
                              if p[1 if what == "delay" else 0] == 0)
                fail = next((v for v, ok in grid if not ok), None)
                value = stated[(case, b, stated_key)]
                assert _num(value) == fail, (case, b, what)
                text = summary[(t1.CASES[case][1], b)][col]
                if fail is None:
                    assert text.startswith("none up to")
                else:
                    shown = f"{fail:g} s" if what == "delay" else f"{fail:.0%}"
                    assert text.startswith(f"{shown} —"), text
                found[(case, b, what)] = fail
    # the short configuration exercises every kind of answer: consensus's heading does not settle in
    # 8 s (the leader turns from 5 s on) even on a perfect network; l–φ fails at 0.25 s of delay and
    # not at all up to 30 % loss
    for b in BACKENDS:
        assert found[("consensus", b, "delay")] == 0.0 and found[("consensus", b, "loss")] == 0.0
        assert found[("lphi-apart", b, "delay")] == 0.25 and found[("lphi-apart", b, "loss")] is None
    assert "fails even on a perfect network" in md
    assert not any(math.isnan(_num(r["value"]) or 0) for r in robust if r["criterion"].startswith("final"))


def test_robustness_can_be_skipped(tmp_path):
    out = t1.table1(tmp_path / "t1", frictions=(1.0,), backends=("kinematic",), cases=("lphi-apart",),
                    duration=3.0, progress=False, robustness=False)
    md = (Path(out) / "table1.md").read_text()
    assert "Robustness" not in md
    with open(Path(out) / "table1.csv", newline="") as fh:
        assert {r["table"] for r in csv.DictReader(fh)} == {"table1"}


def test_command_line_options(tmp_path):
    from mjformation import cli

    rc = cli.main(["table1", "--out", str(tmp_path / "bad"), "--delays", "0,x", "--quiet"])
    assert rc == 2 and not (tmp_path / "bad").exists()
    rc = cli.main(["table1", "--out", str(tmp_path / "neg"), "--delays", "0,-0.1", "--quiet"])
    assert rc == 2 and not (tmp_path / "neg").exists()
