"""Fixtures of the core test suite (shared functions are in helpers.py).

- `scenario_dict(name)`: a shipped scenario file (scenarios/<name>.yaml) as plain, fresh YAML data.
- `consensus_data` / `lphi_data`: fresh `small_consensus()` / `small_lphi()` dicts.
- `small_runs`: run directories of three short runs, by "kin", "phys" and "lphi".

Compiled worlds go to a cache of this test session, never to the user's (subprocesses inherit it).

The signal tests send SIGINT to the processes they start, as a terminal's Ctrl-C does. A shell
that starts the suite in the background without job control (`pytest &` in a script) makes the
suite ignore SIGINT, and an ignored signal is inherited and stays ignored (in mjformation as in
Python): the suite then takes the interpreter's own handler back, so that the processes it starts
receive SIGINT with the default disposition.
"""

from __future__ import annotations

import atexit
import copy
import os
import shutil
import signal
import tempfile
import threading

import pytest

from helpers import load_scenario_dict, small_consensus, small_lphi, write_yaml

_CACHE = tempfile.mkdtemp(prefix="mjformation-test-cache-")
os.environ["MJFORMATION_CACHE"] = _CACHE
atexit.register(shutil.rmtree, _CACHE, True)

if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def scenario_dict():
    """`scenario_dict("paper_example1_consensus")` -> a fresh plain dict of that shipped file."""
    return lambda name: copy.deepcopy(load_scenario_dict(name))


@pytest.fixture
def consensus_data():
    return small_consensus()


@pytest.fixture
def lphi_data():
    return small_lphi()


@pytest.fixture(scope="module")
def small_runs(tmp_path_factory):
    """Run directories of a kinematic consensus run, a physics one and a kinematic l–φ run (0.5 s
    each), by the keys "kin", "phys" and "lphi"."""
    from mjformation import api

    base = tmp_path_factory.mktemp("runs")
    out = {}
    for name, data, backend in (("kin", small_consensus(), "kinematic"), ("phys", small_consensus(), "physics"),
                                ("lphi", small_lphi(), "kinematic")):
        sc = api.load(write_yaml(base / f"{name}.yaml", data))
        out[name] = api.run(sc, backend=backend, out=base / name).path
    return out
