"""The files that ship with mjformation: the MuJoCo models and the bundled scenarios.

The repository keeps them at its top level (`models/`, `scenarios/`); the wheel carries them inside
the package as `mjformation/models` and `mjformation/scenarios` (pyproject.toml maps them). Both
are found here, with `importlib.resources` for an installed package and the checkout's top level
for a source tree (an editable install or PYTHONPATH). A bundled scenario is named by its path
below `scenarios/` without `.yaml`: `paper_example1_consensus`, `studies/friction_example1`.
"""

from __future__ import annotations

import difflib
import functools
import textwrap
from importlib import resources
from pathlib import Path

import yaml

from .schema import ScenarioError

SUFFIX = ".yaml"
LISTING_WIDTH = 100  # characters of a `mjformation scenarios` line


@functools.cache
def _data_dir(kind: str) -> Path:
    """The directory of the shipped `kind` ("models" or "scenarios") on disk."""
    shipped = resources.files(__package__) / kind
    if isinstance(shipped, Path) and shipped.is_dir():  # an installed wheel (always unzipped by pip)
        return shipped
    return Path(__file__).resolve().parent.parent / kind  # a source checkout


def model_path(name: str) -> Path:
    """A MuJoCo model file shipped with the package, e.g. `model_path("robot.xml")`."""
    return _data_dir("models") / name


def scenarios_dir() -> Path:
    """The directory of the bundled scenarios."""
    return _data_dir("scenarios")


def bundled_scenarios() -> dict[str, Path]:
    """Every bundled scenario, name -> file, sorted by name (top level first, then subfolders)."""
    root = scenarios_dir()
    files = sorted(root.rglob(f"*{SUFFIX}"), key=lambda p: (len(p.relative_to(root).parts), p.relative_to(root)))
    return {p.relative_to(root).with_suffix("").as_posix(): p for p in files}


def find_scenario(name: str) -> Path:
    """The file of the bundled scenario `name` (`.yaml` optional); a ScenarioError naming the
    nearest bundled names if there is none."""
    bundled = bundled_scenarios()
    key = name[: -len(SUFFIX)] if name.endswith(SUFFIX) else name
    if key in bundled:
        return bundled[key]
    near = difflib.get_close_matches(key, list(bundled), n=3, cutoff=0.5)
    hint = f"nearest bundled: {', '.join(near)}" if near else "see `mjformation scenarios` for the bundled ones"
    raise ScenarioError("", f"no such file, nor a bundled scenario of that name ({hint})", name)


def resolve_scenario(arg: str) -> str:
    """A SCENARIO argument as a file to load: a path that exists as given, else the bundled
    scenario of that name."""
    return arg if Path(arg).exists() else str(find_scenario(arg))


def summary(path: Path) -> str:
    """The first line of a scenario file's `notes` ("" if it has none or cannot be read)."""
    try:
        notes = (yaml.safe_load(path.read_text(encoding="utf-8")) or {}).get("notes")
    except (OSError, yaml.YAMLError, AttributeError):
        return ""
    lines = str(notes or "").strip().splitlines()
    return lines[0] if lines else ""


def listing() -> str:
    """`mjformation scenarios`: one line per bundled scenario, its name and the first line of its
    notes (shortened to fit LISTING_WIDTH)."""
    bundled = bundled_scenarios()
    width = max(map(len, bundled), default=0)
    room = max(LISTING_WIDTH - width - 2, 20)
    lines = (f"{name:<{width}}  {textwrap.shorten(summary(path), room, placeholder=' ...')}".rstrip()
             for name, path in bundled.items())
    return "".join(line + "\n" for line in lines)
