"""`--set path=value` overrides, applied to raw scenario data before it is validated.

A path is dotted keys; list items are addressed by index (`robots.1.pose`) or, in lists of named
entries, by name (`robots.F1.pose`; l–φ pairs by follower name). The value is read as YAML.
"""

from __future__ import annotations

import re
from typing import Any

import yaml

from ..schema import ScenarioError, suggest
from .yamlio import Loader


def apply_set(data: dict, item: str) -> None:
    """Apply one `--set path=value` (value read as YAML) to raw scenario data, in place.

    List items are addressed by index (`robots.1.pose`) or, in lists of named entries, by name
    (`robots.F1.pose`; l–φ pairs by follower name).
    """
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError("--set", f"expected path=value, got {item!r}")
    try:
        value = yaml.load(raw, Loader=Loader) if raw.strip() else None
    except (yaml.YAMLError, RecursionError, ValueError, OverflowError):
        raise ScenarioError(f"--set {key}", f"cannot read value {raw[:60]!r} as YAML") from None
    parts = key.split(".")
    if "" in parts:
        raise ScenarioError(f"--set {key}", "empty key in the path (a leading, trailing or doubled '.')")
    node: Any = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = ".".join(parts[: depth + 1])
        if isinstance(node, dict):
            if last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
        elif isinstance(node, list):
            idx = _list_index(node, part, where)
            if last:
                node[idx] = value
            else:
                node = node[idx]
        else:
            raise ScenarioError(f"--set {key}", f"{'.'.join(parts[:depth])} is not a mapping or list")


def _list_index(items: list, part: str, where: str) -> int:
    if re.fullmatch(r"-?[0-9]+", part):  # ASCII digits only: '١' (Arabic-Indic one) is a name, not 1
        idx = int(part)
        if not -len(items) <= idx < len(items):
            raise ScenarioError(f"--set {where}", f"index {idx} is out of range (the list has {len(items)} items)")
        return idx
    for i, entry in enumerate(items):
        if isinstance(entry, dict) and part in (entry.get("name"), entry.get("follower")):
            return i
    names = [e.get("name") or e.get("follower") for e in items if isinstance(e, dict)]
    raise ScenarioError(f"--set {where}", f"no list item named {part!r}{suggest(part, [n for n in names if n])}")

