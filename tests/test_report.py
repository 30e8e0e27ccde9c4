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
