"""`compare`: both reports written, the table equals the runs' metrics.json, the HTML is standalone,
the summary is derived from the numbers (the paper layout names its collision).

Headless Chromium is not installed on these machines, so the HTML is checked by parsing it
(html.parser) for external references rather than by loading it in a browser.
"""

from __future__ import annotations

import json
import math
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from mjformation import report
from mjformation.metrics import flatten_metrics as flatten

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"


def _table(md: str, heading: str) -> list[list[str]]:
    lines = md.split(f"## {heading}\n", 1)[1].splitlines()
    rows, started = [], False
    for ln in lines[1:]:  # the first table of the section
        if ln.startswith("|"):
            rows.append(ln)
            started = True
        elif started:
            break
    rows = [r for r in rows if not r.startswith("|---")]
    return [[c.strip() for c in r.strip("|").split(" | ")] for r in rows[1:]]  # drop the header row


def _cell_value(cell: str):
    if cell == report.NA:
        return None
    try:
        return float(cell)
    except ValueError:
        return cell


def _same(cell: str, value) -> bool:
    got = _cell_value(cell)
    if value is None or got is None:
        return got is None and value is None
    if isinstance(value, bool) or isinstance(value, str):
        return got == (("true" if value else "false") if isinstance(value, bool) else value)
    return math.isclose(got, float(value), rel_tol=6e-6, abs_tol=1e-300)


@pytest.fixture(scope="module")
def short_compare(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "ex1"
    report.compare(SCEN / "paper_example1_consensus.yaml", out, overrides=["duration=2"], video=False)
    return out


def test_compare_writes_reports_and_table_matches_metrics(short_compare):
    out = short_compare
    for f in ("report.md", "report.html", "comparison.json"):
        assert (out / f).is_file(), f
    km = json.loads((out / "kinematic" / "metrics.json").read_text())
    pm = json.loads((out / "physics" / "metrics.json").read_text())
    fk, fp = flatten(km), flatten(pm)
    rows = _table((out / "report.md").read_text(), "Metrics")
    seen = set()
    for metric, k, p, diff in rows:
        seen.add(metric)
        assert _same(k, fk.get(metric)), (metric, k, fk.get(metric))
        assert _same(p, fp.get(metric)), (metric, p, fp.get(metric))
        a, b = fk.get(metric), fp.get(metric)
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
            assert math.isclose(float(diff), b - a, rel_tol=1e-5, abs_tol=1e-5 * max(abs(a), abs(b), 1e-12)), metric
        else:
            assert diff == report.NA
    assert set(fk) | set(fp) == seen  # every scalar metric of both runs is in the table
    assert "wheel_energy" in seen and "slip_lateral_rms" in seen and "heading_disagreement" in seen

    cmp = json.loads((out / "comparison.json").read_text())
    kin = np.load(out / "kinematic" / "results.npz")
    phys = np.load(out / "physics" / "results.npz")
    d = np.hypot(*(phys["pose"][:, :, :2] - kin["pose"][:, :, :2]).transpose(2, 0, 1))
    for i, name in enumerate(kin["names"]):
        r = cmp["robots"][str(name)]
        assert r["position_deviation_rms"] == pytest.approx(float(np.sqrt(np.mean(d[:, i] ** 2))))
        assert r["position_deviation_final"] == pytest.approx(float(d[-1, i]))
        assert 0 <= r["heading_deviation_final"] <= math.pi
    assert cmp["summary"] and all(isinstance(s, str) for s in cmp["summary"])
    # the deviation table in report.md shows the comparison.json numbers
    for name, *cells in _table((out / "report.md").read_text(), "Deviation of physics from kinematic, per robot"):
        for col, cell in zip(report.DEV_COLS, cells):
            assert _same(cell, cmp["robots"][name][col])


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.imgs, self.tags = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for k, v in attrs:
            if k in ("src", "href", "poster", "srcset", "data") and v is not None:
                self.refs.append((tag, k, v))
                if tag == "img":
                    self.imgs.append(v)


def test_html_is_standalone(short_compare):
    text = (short_compare / "report.html").read_text()
    p = _Refs()
    p.feed(text)
    assert p.imgs, "figures are embedded"
    assert all(v.startswith("data:image/") for v in p.imgs)
    for tag, attr, v in p.refs:
        assert not v.lower().startswith(("http:", "https:", "//")), (tag, attr, v[:60])
    assert "script" not in p.tags and "link" not in p.tags
    low = text.lower()
    assert "url(http" not in low and "@import" not in low and "fonts.googleapis" not in low
    assert "No video" in text or "<video" in text  # the video is there, or a clear note of why not


def test_summary_follows_the_numbers(short_compare):
    cmp = json.loads((short_compare / "comparison.json").read_text())
    text = " ".join(cmp["summary"])
    # 2 s of Example 1 at mu = 1: no contact, the wheels hold, nothing is blamed on a collision
    assert text.startswith("No robots touched") and "collision" not in text
    assert "wheels hold" in text


def test_paper_layout_report_names_the_collision(tmp_path):
    out = report.compare(SCEN / "paper_example2_lphi.yaml", tmp_path / "paper", video=False, paper_figures=False)
    cmp = json.loads((out / "comparison.json").read_text())
    text = " ".join(cmp["summary"])
    assert "F1 and F2 touched from t=" in text
    assert "Cause: the collision" in text
    worst = max(cmp["robots"], key=lambda n: cmp["robots"][n]["position_deviation_max"])
    assert cmp["robots"][worst]["position_deviation_max"] > 0.1
    assert any(c["pair"] == ["F1", "F2"] for c in cmp["robot_contacts"])


def test_compare_refuses_existing_results(short_compare):
    from mjformation.results import RunDirError

    with pytest.raises(RunDirError):
        report.compare(SCEN / "paper_example1_consensus.yaml", short_compare, overrides=["duration=2"], video=False)


# --- the summary's rules, on numbers made for them ---------------------------------------------------


def _evidence(km=None, pm=None, dev_max=0.3, contacts=(), obstacle_contacts=(), controller="consensus"):
    from mjformation.controllers import type_of

    names = ["L", "F1"]
    dev = {n: {"position_deviation_rms": 0.1, "position_deviation_final": dev_max, "position_deviation_max": dev_max,
               "position_deviation_t_max": 4.0, "heading_deviation_final": 0.1} for n in names}
    dev["position_deviation_rms_max"] = 0.1
    base = {"status": "complete", "min_separation": {"distance": 1.0, "pair": ["L", "F1"], "t": 1.0},
            "robot_contacts": {"ticks": 0, "first_t": None, "pairs": []}, "slip_lateral_rms": 0.001,
            "slip_lateral_max": 0.2, "slip_longitudinal_rms": 0.001, "slip_longitudinal_max": 0.3}
    return report.Evidence(names, 0.01, {"status": "complete", **(km or {})}, {**base, **(pm or {})}, dev,
                           list(contacts), list(obstacle_contacts), None, {"names": np.array(names)}, type_of(controller))


def test_an_obstacle_contact_is_named_and_blamed_before_slip():
    oc = [{"robot": "L", "obstacle": "post1", "first_t": 8.05, "last_t": 10.0, "ticks": 122}]
    ev = _evidence(km={"obstacle_contacts": {"ticks": 191}},
                   pm={"obstacle_contacts": {"ticks": 122, "first_t": 8.05, "pairs": [["L", "post1"]]}},
                   obstacle_contacts=oc)
    text = " ".join(report.summarize(ev))
    assert "L pressed against post1 from t=8.05 s (122 ticks" in text and "191 ticks" in text
    assert "Cause: the obstacles" in text and "Cause: slip" not in text
    assert text.startswith("No two robots touched")
    # the same numbers without the obstacle: slip is the cause again
    plain = " ".join(report.summarize(_evidence()))
    assert "Cause: slip" in plain and "obstacle" not in plain and plain.startswith("No robots touched")


def test_clearance_when_no_robot_touches_an_obstacle():
    mc = {"distance": 0.235, "robot": "L", "obstacle": "post1", "t": 9.15}
    ev = _evidence(km={"min_clearance": mc, "obstacle_contacts": {"ticks": 0}},
                   pm={"min_clearance": mc, "obstacle_contacts": {"ticks": 0}})
    assert any(s.startswith("No robot touched an obstacle on physics; the smallest clearance is 23.5 cm between L and post1")
               for s in report.summarize(ev))


def test_the_safety_filter_is_reported_and_blamed_when_it_acts_differently():
    def guard(active, infeasible=0):
        return {"safety": {"active_fraction": {"total": active}, "infeasible_ticks": infeasible,
                           "largest_correction": {"value": 0.14, "robot": "F1", "t": 7.1},
                           "first_infeasible_t": 3.0 if infeasible else None}}
    calm = {"slip_lateral_max": 0.001, "slip_longitudinal_max": 0.001}
    ev = _evidence(km=guard(0.05), pm={**calm, **guard(0.20, infeasible=4)})
    text = " ".join(report.summarize(ev))
    assert "The safety filter changed the commands in 20.0 % of robot-ticks on physics (5.0 % on kinematic)" in text
    assert "0.14 m/s for F1 at t=7.10 s" in text and "no safe command existed in 4 ticks on physics" in text
    assert "Cause: the safety filter" in text
    same = " ".join(report.summarize(_evidence(km=guard(0.05), pm={**calm, **guard(0.05)})))
    assert "Cause: the safety filter" not in same and "Cause: the robots' dynamics" in same


def test_robot_names_keep_their_case_and_a_leaderless_script_has_no_heading_sentence():
    import mjformation.robotarium.replay  # noqa: F401 - registers the Robotarium replay type
    from mjformation.robotarium.constants import REPLAY_TYPE

    contacts = [{"pair": ["r0", "r1"], "first_t": 12.08, "last_t": 13.17, "ticks": 26}]
    agree = {"heading_disagreement": 3.14, "speed_disagreement": 0.1}
    ev = _evidence(km=agree, pm={**agree, "robot_contacts": {"ticks": 26, "first_t": 12.08}}, contacts=contacts,
                   controller=REPLAY_TYPE)
    text = report.summarize(ev)
    assert text[0].startswith("r0 and r1 touched from t=12.08 s")
    assert not any("heading disagreement" in s for s in text)
    # a consensus run's own agreement sentence comes from its type's findings hook
    assert any(s.startswith("Final heading disagreement") for s in report.summarize(_evidence(km=agree, pm=agree)))
    assert not any("heading disagreement" in s for s in report.summarize(_evidence()))  # no agreement metrics


def test_obstacle_contact_record_by_pair():
    cw = np.full((5, 2), -1)
    cw[1:4, 0] = 1
    cw[2, 1] = 0
    cw[4, 1] = 1
    rec = report.obstacle_contact_record({"names": np.array(["L", "F1"]), "t": np.arange(5) * 0.5,
                                          "obstacle_contact_with": cw}, ["post0", "post1"])
    assert rec == [{"robot": "L", "obstacle": "post1", "first_t": 0.5, "last_t": 1.5, "ticks": 3},
                   {"robot": "F1", "obstacle": "post0", "first_t": 1.0, "last_t": 1.0, "ticks": 1},
                   {"robot": "F1", "obstacle": "post1", "first_t": 2.0, "last_t": 2.0, "ticks": 1}]
    assert report.obstacle_contact_record({"names": np.array(["L"]), "t": np.zeros(1)}, ["a"]) == []


def test_markdown_html_and_json_are_views_of_one_comparison(short_compare):
    cmp = json.loads((short_compare / "comparison.json").read_text())
    md = (short_compare / "report.md").read_text()
    html = (short_compare / "report.html").read_text()
    for sentence in cmp["summary"]:
        assert f"- {sentence}" in md
        assert sentence.replace("'", "&#x27;") in html
    for name in cmp["robots"]:
        assert f"<td>{name}</td>" in html and f"| {name} |" in md
