"""Determinism: the same scenario and seed give the same results, across processes.

- kinematic: `results.npz` byte-identical from two separate processes (README promises it);
- physics: identical arrays from two separate processes (short run);
- noise (physics pose / encoder noise, communication loss and jitter) takes its randomness only from
  the scenario's seed: same seed → identical, different seed → different.
"""

from __future__ import annotations

import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import ROOT, run_cli  # noqa: E402

EXAMPLE1 = ROOT / "scenarios" / "paper_example1_consensus.yaml"
LPHI = ROOT / "scenarios" / "paper_example2_lphi_apart.yaml"
NOISE = ["physics.sensing=odometry", "physics.encoder_noise=0.5", "physics.pose_noise=0.01",
         "communication={loss: 0.3, jitter: 0.03}"]


def _runs(tmp_path, jobs):
    """Run (name, scenario, backend, sets) jobs as separate processes, two at a time; return dirs."""
    def one(job):
        name, scen, backend, sets = job
        out = tmp_path / name
        args = ["run", scen, "--backend", backend, "--out", out, "--quiet", *[a for s in sets for a in ("--set", s)]]
        rc, _, err = run_cli(args, cwd=tmp_path)
        assert rc == 0, (name, err)
        return out

    with ThreadPoolExecutor(2) as pool:
        return list(pool.map(one, jobs))


def _arrays(run_dir):
    with np.load(run_dir / "results.npz", allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]), k


def test_kinematic_results_byte_identical_across_processes(tmp_path):
    jobs = [(f"k{i}-{scen.stem}", scen, "kinematic", sets)
            for scen, sets in [(EXAMPLE1, []), (LPHI, ["communication={loss: 0.2, delay: 0.02}"])] for i in (0, 1)]
    d = _runs(tmp_path, jobs)  # ex1 twice, then lphi twice
    for a, b in ((d[0], d[1]), (d[2], d[3])):
        assert (a / "results.npz").read_bytes() == (b / "results.npz").read_bytes()
        assert (a / "scenario.yaml").read_bytes() == (b / "scenario.yaml").read_bytes()


def test_physics_arrays_identical_across_processes(tmp_path):
    d = _runs(tmp_path, [(f"p{i}", EXAMPLE1, "physics", ["duration=1"]) for i in (0, 1)])
    a, b = _arrays(d[0]), _arrays(d[1])
    _assert_same(a, b)
    assert len(a["t"]) == 101


@pytest.mark.slow
def test_noise_comes_from_the_seed_only(tmp_path):
    jobs = [("s0a", EXAMPLE1, "physics", ["duration=0.5", "seed=7", *NOISE]),
            ("s0b", EXAMPLE1, "physics", ["duration=0.5", "seed=7", *NOISE]),
            ("s1", EXAMPLE1, "physics", ["duration=0.5", "seed=8", *NOISE])]
    a, b, c = (_arrays(p) for p in _runs(tmp_path, jobs))
    _assert_same(a, b)
    # a different seed changes the measured pose (pose noise, encoder noise), the links' deliveries
    # (loss, jitter) — and, through the controller, the true motion. The run records what the
    # controller saw in `measured_pose` and the truth in `pose`.
    measured, true = "measured_pose", "pose"
    assert measured in a, sorted(a)
    assert not np.array_equal(a[measured], c[measured])
    assert not np.array_equal(a["link_delivered"], c["link_delivered"])
    assert not np.array_equal(a[true], c[true])
    assert not np.array_equal(a[measured], a[true])  # the noise is really there: measured ≠ true


def test_channel_randomness_from_seed_only_kinematic(tmp_path):
    sets = ["duration=2", "communication={loss: 0.4, jitter: 0.05, burst: {p_enter: 0.1, p_exit: 0.3}}"]
    jobs = [("c7a", EXAMPLE1, "kinematic", [*sets, "seed=7"]), ("c7b", EXAMPLE1, "kinematic", [*sets, "seed=7"]),
            ("c8", EXAMPLE1, "kinematic", [*sets, "seed=8"])]
    d = _runs(tmp_path, jobs)
    assert (d[0] / "results.npz").read_bytes() == (d[1] / "results.npz").read_bytes()
    a, c = _arrays(d[0]), _arrays(d[2])
    assert not np.array_equal(a["link_delivered"], c["link_delivered"])
    assert not np.array_equal(a["pose"], c["pose"])
