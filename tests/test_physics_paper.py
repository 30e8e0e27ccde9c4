"""The paper's experiments on the physics backend (SPEC §9): what real robots change.

Each scenario runs once per module. Measured on this machine (MuJoCo 4.0.1, timestep 2 ms):
  - Example 1 at μ = 1: headings within 1e-4 rad of π/4 and speeds within 1e-4 m/s of 1 m/s at
    t = 20 s; per-robot position deviation from the kinematic run at most 3.5 mm (F2–F4). At
    μ = 0.1 the wheels slip in the first turns: up to 70 mm (F3, F4), RMS up to 61 mm.
  - Example 2 l–φ, the paper's layout: F1 and F2 touch from t = 15.28 s and stay jammed to the end;
    minimum centre distance 0.43 m (F1–F2, t = 24.7 s); the pair errors never settle.
  - Example 2 l–φ apart (α_d = ±0.5): no contact; distance errors below 0.1 mm, angle errors
    below 0.1 mrad at t = 30 s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mjformation import api, metrics
from mjformation.geometry import wrap
from mjformation.report import contact_record, deviation_summary
from mjformation.robot import PRESETS
from mjformation.simulate import simulate

from helpers import SCENARIOS

EX1 = SCENARIOS / "paper_example1_consensus.yaml"
EX2L = SCENARIOS / "paper_example2_lphi.yaml"
EX2A = SCENARIOS / "paper_example2_lphi_apart.yaml"

DEVIATION_BOUND_MU1 = 0.01  # m: per-robot position deviation, physics vs kinematic, Example 1 at μ = 1


@pytest.fixture(scope="module")
def example1():
    """Example 1 on both backends; physics at μ = 1 and μ = 0.1."""
    sc = api.load(EX1)
    return {
        "kinematic": simulate(sc, "kinematic"),
        1.0: simulate(sc, "physics"),
        0.1: simulate(api.load(EX1, ["physics.friction=0.1"]), "physics"),
    }


@pytest.fixture(scope="module")
def example2():
    return {"paper": simulate(api.load(EX2L), "physics"), "apart": simulate(api.load(EX2A), "physics")}


def test_example1_on_physics_reaches_the_papers_consensus(example1):
    """Paper Figs. 7–8 on real robots: headings within 0.02 rad of π/4, speeds within 2 % of 1 m/s."""
    res = example1[1.0]
    a = res.arrays
    assert res.status == "complete" and a["t"][-1] == pytest.approx(20.0)
    assert np.max(np.abs(wrap(a["pose"][-1, :, 2] - math.pi / 4))) < 0.02
    assert np.max(np.abs(a["vel"][-1, :, 0] - 1.0)) < 0.02
    # the measured speed is the chassis's, not the command echoed back: the wheels really turn
    np.testing.assert_allclose(a["wheel_speed"][-1], 1.0 / PRESETS["p3dx"].wheel_radius, rtol=0.02)


def test_example1_physics_stays_near_the_unicycle_at_mu_1_and_not_on_ice(example1):
    kin = example1["kinematic"].arrays
    firm = deviation_summary(kin, example1[1.0].arrays)
    slick = deviation_summary(kin, example1[0.1].arrays)
    names = [str(n) for n in kin["names"]]
    worst_firm = max(firm[n]["position_deviation_max"] for n in names)
    worst_slick = max(slick[n]["position_deviation_max"] for n in names)
    assert worst_firm < DEVIATION_BOUND_MU1  # measured 3.5 mm
    assert worst_slick > 0.03 and worst_slick > 5 * worst_firm  # measured 70 mm
    assert slick["position_deviation_rms_max"] > 5 * firm["position_deviation_rms_max"]
    # the difference at μ = 0.1 is slip: the chassis moved sideways, which a unicycle never does
    lat = lambda r: np.max(np.abs(r.arrays["slip_lat"]))  # noqa: E731
    assert lat(example1[0.1]) > 10 * lat(example1[1.0])


def test_example2_paper_layout_jams_and_the_record_says_who_when_and_how_close(example2):
    """SPEC §9: the paper's layout is too tight for this robot; F1 and F2 collide near t ≈ 15.5 s."""
    res = example2["paper"]
    a = res.arrays
    assert res.status == "complete" and a["t"][-1] == pytest.approx(30.0)
    names = list(res.scenario.names)
    f1, f2 = names.index("F1"), names.index("F2")
    touching = np.flatnonzero(a["contacts"] > 0)
    assert len(touching) > 100  # a jam, not a graze
    first = a["t"][touching[0]]
    assert 14.5 < first < 16.5
    assert a["contact_with"][touching[0], f1] == f2 and a["contact_with"][touching[0], f2] == f1
    assert (a["contact_with"][:, names.index("L")] == -1).all()
    record = contact_record(a)
    assert [c["pair"] for c in record] == [["F1", "F2"]] and record[0]["first_t"] == first

    m = metrics.compute(res)
    assert m["robot_contacts"]["first_t"] == first and m["robot_contacts"]["pairs"] == [["F1", "F2"]]
    sep = m["min_separation"]
    p = PRESETS["p3dx"]
    assert sep["pair"] == ["F1", "F2"] and sep["t"] > first
    assert sep["distance"] < math.hypot(p.length, p.width)  # closer than two footprints' half-diagonals
    # jammed: the pair errors do not settle (on the kinematic backend they reach 1e-3)
    assert max(f["angle_error"] for f in m["followers"].values()) > 0.1


def test_example2_apart_layout_forms_without_contact(example2):
    res = example2["apart"]
    a = res.arrays
    assert res.status == "complete" and a["t"][-1] == pytest.approx(30.0)
    assert not a["contacts"].any() and (a["contact_with"] == -1).all()
    m = metrics.compute(res)
    assert m["robot_contacts"]["ticks"] == 0 and m["robot_contacts"]["pairs"] == []
    for name, f in m["followers"].items():
        assert f["distance_error"] < 0.02, name
        assert f["angle_error"] < 0.02, name
