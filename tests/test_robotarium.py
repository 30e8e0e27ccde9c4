"""The Robotarium front end (issue 14): the gritsbot preset, the Robotarium API of both rps
releases, `mjformation robotarium SCRIPT.py`, sensors and the report."""

from __future__ import annotations

import numpy as np
import pytest

from mjformation import api
from mjformation.robot import PRESETS

GRITSBOT_SCENARIO = {
    "name": "gritsbot-consensus", "duration": 4.95, "control_dt": 0.033, "robot": "gritsbot",
    "robots": [{"name": "L0", "pose": [0, 0.3, 0.5]}, {"name": "F1", "pose": [0.3, 0.3, 0]},
               {"name": "F2", "pose": [0, 0, 3.0]}],
    "leader": {"robot": "L0", "reference": {"speed": 0.15, "heading": 0.7}},
    "graph": {"edges": [["L0", "F1"], ["L0", "F2"]]},
    "controller": {"type": "consensus"}, "physics": {"timestep": 0.00165},
}


def test_gritsbot_preset_has_the_published_figures():
    p = PRESETS["gritsbot"]
    assert (p.wheel_radius, p.track, p.length, p.width, p.max_speed) == (0.016, 0.105, 0.11, 0.11, 0.2)
    assert p.omega_max == pytest.approx(12.5)  # rps's MAX_WHEEL_VELOCITY = 0.2 / 0.016


def test_gritsbot_runs_an_ordinary_scenario_on_both_backends():
    sc = api.load(GRITSBOT_SCENARIO)
    kin = api.run(sc, backend="kinematic", write=False)
    phys = api.run(sc, backend="physics", write=False)
    assert kin.result.status == phys.result.status == "complete"
    pk, pp = kin.result.arrays["pose"], phys.result.arrays["pose"]
    assert pk.shape == pp.shape == (151, 3, 3)
    # the consensus brought the headings together on both backends ...
    assert kin.metrics["heading_disagreement"] < 0.05 and phys.metrics["heading_disagreement"] < 0.05
    # ... and a 0.25 kg GRITSbot at 0.15 m/s, μ = 1, tracks the ideal unicycle to a millimetre
    assert np.hypot(*(pp[..., :2] - pk[..., :2]).transpose(2, 0, 1)).max() < 1e-3
    assert np.abs(phys.result.arrays["wheel_speed"]).max() <= 12.5 + 1e-6
