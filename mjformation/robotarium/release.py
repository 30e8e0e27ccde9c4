"""Which rps the user has installed, and the spellings of the API that differ between releases.

A script runs here as it would on the rps the user installed: with rps 2.1 (the current upstream
release, the one the testbed verifies against) the PyPI wheel's names (`r.time_step`, `r.axes`,
`r.call_at_scripts_end()`, positional constructor arguments) do not exist there, so they fail
here too, with a hint naming the 2.1 spelling. With the PyPI wheel installed both spellings are
accepted: its scripts never use the 2.1 names, and the 2.1 names are what runs on the testbed.
Without any rps installed the class behaves as rps 2.1.

`--set release=2.1|pypi` (Settings.release) overrides the detection.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

CURRENT, PYPI = "2.1", "pypi"
RELEASES = (CURRENT, PYPI)

# PyPI-era names and what rps 2.1 calls them
PYPI_ONLY = {
    "time_step": "Robotarium.TIME_STEP",
    "boundaries": "Robotarium.BOUNDARIES ([x_min, x_max, y_min, y_max])",
    "robot_diameter": "Robotarium.ROBOT_DIAMETER",
    "robot_radius": "Robotarium.ROBOT_DIAMETER / 2",
    "wheel_radius": "Robotarium.WHEEL_RADIUS",
    "base_length": "Robotarium.BASE_LENGTH",
    "max_linear_velocity": "Robotarium.MAX_LINEAR_VELOCITY",
    "max_angular_velocity": "Robotarium.MAX_ANGULAR_VELOCITY",
    "max_wheel_velocity": "Robotarium.MAX_WHEEL_VELOCITY",
    "figure": "r._fig (the figure exists with show_figure=True)",
    "axes": "r._axes_handle (the axes exist with show_figure=True)",
    "poses": "r.get_poses()",
    "velocities": "r.set_velocities(ids, velocities)",
    "initial_conditions": "the initial_conditions you passed",
    "call_at_scripts_end": "r.debug()",
}


def installed() -> str:
    """The installed rps release: "2.1", "pypi", or "2.1" when none is installed.

    Read from the installed package's files, without importing it (the runner answers
    `rps.robotarium` itself): rps 2.1's `robotarium_abc.py` declares ENCODER_NOISE_STD."""
    try:
        spec = importlib.util.find_spec("rps")
    except (ImportError, ValueError):
        return CURRENT
    if spec is None or not spec.submodule_search_locations:
        return CURRENT
    for folder in spec.submodule_search_locations:
        abc = Path(folder) / "robotarium_abc.py"
        try:
            text = abc.read_text(encoding="utf-8", errors="replace")
        except OSError:
            continue
        return CURRENT if "ENCODER_NOISE_STD" in text else PYPI
    return CURRENT


def missing(name: str) -> AttributeError:
    """The AttributeError of a PyPI-era name under rps 2.1, with its 2.1 spelling."""
    return AttributeError(f"'Robotarium' object has no attribute {name!r} in rps 2.1 "
                          f"(the PyPI release's name; rps 2.1: {PYPI_ONLY[name]})")
