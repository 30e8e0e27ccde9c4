"""Scenario files (SPEC §8.1): YAML → a validated, typed `Scenario`, and back.

    model      the Scenario dataclasses (the schema) and their checks across keys
    yamlio     reading a file: size and file-kind checks, the safe loader with merge keys
    overrides  `--set path=value` on the raw data
    reference  the `mjformation schema` text

Validation happens once, here, at the boundary; everything downstream can trust a `Scenario`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..schema import ScenarioError, build
from . import model, overrides, reference, yamlio
from .model import (BASE_DIR, MAX_NAME_LEN, MAX_ROBOTS, MAX_STEPS_PER_TICK, MAX_TICKS,
                    NAME_RE, READ_BACK, ROBOT_NAME_RE, SCHEMA_VERSION, Edge, GraphSpec, LeaderSpec, Limits,
                    Patch, PhysicsSpec, Reference, RobotEntry, RobotOverride, Scenario)
from .overrides import apply_set
from .reference import format_reference, reference_rows
from .yamlio import MAX_FILE_BYTES, MAX_MERGED, MAX_NODES, Loader, copy_bounded, read_yaml


def from_dict(data: Any, overrides: list[str] = ()) -> Scenario:
    """A validated Scenario from plain data (a parsed scenario file), after `--set` overrides."""
    if not isinstance(data, dict):
        raise ScenarioError("", "a scenario file must be a mapping of keys")
    try:
        data = copy_bounded(data)
        for item in overrides:
            apply_set(data, item)
        return build(Scenario, data)
    except RecursionError:
        raise ScenarioError("", "the scenario is nested too deeply") from None


def read_back(data: Any) -> Scenario:
    """The Scenario of a finished run (its resolved scenario.yaml), validated like any other but
    without importing a plugin or an entry point: reading a run back never runs user code. A user
    controller's keys are then kept as given (a FreeConfig)."""
    token = READ_BACK.set(True)
    try:
        return from_dict(data)
    finally:
        READ_BACK.reset(token)


def load(path: str | Path, overrides: list[str] = ()) -> Scenario:
    """Load and validate a scenario file; errors carry the file name."""
    token = BASE_DIR.set(Path(path).resolve().parent)
    try:
        return from_dict(read_yaml(path), overrides)
    except ScenarioError as exc:
        raise exc.in_file(str(path)) from None
    finally:
        BASE_DIR.reset(token)


__all__ = ["Scenario", "ScenarioError", "load", "from_dict", "read_back", "apply_set", "format_reference"]
