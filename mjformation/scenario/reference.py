"""The text of `mjformation schema`: every scenario key with its type, default and meaning,
generated from the dataclasses (and each registered controller type's config), so it cannot
drift from the code.
"""

from __future__ import annotations

from .. import controllers
from ..controllers.user import FreeConfig
from ..schema import reference
from . import yamlio
from .model import Limits, Scenario


def reference_rows() -> list[tuple[str, str, str, str]]:
    """Every key of the scenario format, generated from the dataclasses (for `mjformation schema`)."""
    rows = []
    for key, tp, default, doc in reference(Scenario):
        if key == "controller":
            rows.append((key, "mapping", default, doc))
            for name, kind in controllers.REGISTRY.items():
                rows.append((f"controller.type: {name}", "", "", kind.doc))
                if kind.config is FreeConfig:  # a user controller without a config dataclass
                    rows.append(("controller.<key>", "any", "", "free keys, passed to the controller as ctx.config"))
                    continue
                rows.extend(r for r in reference(kind.config, "controller") if r[0] != "controller.type")
        elif key == "limits":
            rows.append((key, "mapping | none (optional)", default, doc))
            rows.extend(reference(Limits, "limits"))
        else:
            rows.append((key, tp, default, doc))
    return rows


def format_reference() -> str:
    """The reference as printed by `mjformation schema`."""
    rows = reference_rows()
    width = max(len(r[0]) for r in rows)
    lines = [
        "mjformation scenario keys (schema 1). Numbers may be expressions of pi, + - * / ( ).",
        f"A scenario is a regular file of at most {yamlio.MAX_FILE_BYTES:,} bytes, UTF-8 YAML: anchors, aliases and "
        "merge keys (<<: *base) work; a key written twice is an error.",
        "",
    ]
    for key, tp, default, doc in rows:
        if key.startswith("controller.type:"):
            lines.append("")
            lines.append(f"{key}  —  {doc}")
            continue
        right = " · ".join(p for p in (tp, f"default {default}" if default not in ("", "required") else default, doc) if p)
        lines.append(f"{key.ljust(width)}  {right}")
    return "\n".join(lines) + "\n"

