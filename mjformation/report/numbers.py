"""Numbers as the comparison report's tables write them: the metrics table of both runs with their
differences, and table cells (`fmt`). Numbers in sentences: `mjformation.wording`."""

from __future__ import annotations

import math

from ..metrics import flatten_metrics
from ..wording import NA


def metric_rows(km: dict, pm: dict) -> list[dict]:
    """Every scalar metric of both runs, flattened (followers.<name>.*), with the difference
    physics − kinematic where both are numbers."""
    fk, fp = flatten_metrics(km), flatten_metrics(pm)
    keys = list(fk) + [k for k in fp if k not in fk]
    rows = []
    for key in keys:
        a, b = fk.get(key), fp.get(key)
        diff = None
        if _isnum(a) and _isnum(b):
            diff = b - a
            if isinstance(a, int) and isinstance(b, int):
                diff = int(diff)
        rows.append({"metric": key, "kinematic": a, "physics": b, "difference": diff})
    return rows


def _isnum(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def fmt(x) -> str:
    """How numbers appear in the tables: ints as is, floats to 6 significant digits, None as —."""
    if x is None:
        return NA
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)
