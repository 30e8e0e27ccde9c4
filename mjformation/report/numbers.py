"""Numbers as the comparison report writes them: the metrics table of both runs with their
differences, table cells (`fmt`), and lengths, speeds and fractions in the units that read best."""

from __future__ import annotations

import math

from ..metrics import flatten_metrics

NA = "—"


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


def _len(x: float) -> str:
    """A length in the unit that reads best."""
    ax = abs(x)
    if ax >= 1:
        return f"{x:.2f} m"
    if ax >= 0.01:
        return f"{x * 100:.1f} cm"
    if ax >= 1e-4:
        return f"{x * 1000:.1f} mm"
    return f"{x * 1e6:.1f} µm"


def _speed(x: float) -> str:
    return f"{x:.2f} m/s" if abs(x) >= 0.1 else f"{x * 1000:.1f} mm/s"


def _pct(x):
    return f"{100 * x:.1f} %"



def fmt_num(x):
    return NA if x is None else f"{x:.3g}"


def _len_or(x):
    return NA if x is None else _len(x)


def _rad_or(x):
    return NA if x is None else f"{x:.3g} rad"


def _speed_or(x):
    return NA if x is None else _speed(x)
