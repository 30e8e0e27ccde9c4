"""The sweep's figures: one PNG per metric column against the first swept parameter."""

from __future__ import annotations

import difflib
import math
import re
import sys
from pathlib import Path

from ..atomic import write_files
from .grid import _canon
from .task import FINISHED


def default_metrics(base: dict, rows: list[dict]) -> list[str]:
    """The metric columns a sweep plots by default: generic ones and those of its controller type."""
    from ..controllers import type_of

    cols = set()
    for r in rows:
        cols.update(r.get("metrics", {}))
    want = ["control_effort", "saturation_fraction.total", "min_separation.distance"]
    want += type_of((base.get("controller") or {}).get("type")).sweep_metrics(cols)  # l–φ: the followers' errors
    want += ["wheel_energy", "slip_lateral_rms", "slip_longitudinal_rms", "robot_contacts.ticks",
             "deviation.position_deviation_rms_max"]
    return [c for c in want if c in cols]


def _num(v):
    if isinstance(v, bool) or v is None:
        return None
    if isinstance(v, (int, float)):
        return float(v) if math.isfinite(v) else None
    return None


def plot_sweep(out: Path, rows: list[dict], params: list[str], metrics: list[str] | None = None,
               base: dict | None = None) -> list[Path]:
    """One PNG per metric against the first swept parameter (a line per combination of the other
    parameters; seeds as points, their mean as the line). Returns the paths."""
    if not params or not rows:
        return []
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    metrics = list(metrics) if metrics else default_metrics(base or {}, rows)
    x_key, others = params[0], params[1:]
    xs_all = [r["params"].get(x_key) for r in rows]
    numeric_x = all(_num(x) is not None for x in xs_all)
    categories = list(dict.fromkeys(_canon(x) for x in xs_all))
    plots = out / "plots"
    columns = {k for r in rows for k in r.get("metrics", {})}
    for metric in (m for m in metrics if m not in columns):  # known only once the runs have given their metrics
        like = difflib.get_close_matches(metric, sorted(columns), n=1)
        hint = f" (did you mean {like[0]!r}?)" if like else ""
        print(f"note: --metric {metric!r}: no such column in {out / 'sweep.csv'}, not plotted{hint}", file=sys.stderr)
    figures = []
    for metric in (m for m in metrics if m in columns):
        fig, ax = plt.subplots(figsize=(6, 4), layout="constrained")
        groups: dict[str, list] = {}
        for r in rows:
            if r.get("status") not in FINISHED:
                continue
            y = _num(r.get("metrics", {}).get(metric))
            if y is None:
                continue
            label = ", ".join(f"{k.split('.')[-1]}={r['params'].get(k)}" for k in others)
            x = r["params"].get(x_key)
            groups.setdefault(label, []).append((float(x) if numeric_x else categories.index(_canon(x)), y))
        if not groups:
            plt.close(fig)
            continue
        for label, pts in groups.items():
            pts.sort()
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o", alpha=0.4, ms=4)
            xs = sorted(set(p[0] for p in pts))
            means = [sum(p[1] for p in pts if p[0] == x) / sum(1 for p in pts if p[0] == x) for x in xs]
            ax.plot(xs, means, "-", label=label or None)
        if not numeric_x:
            ax.set_xticks(range(len(categories)), categories)
        elif all(_num(x) and _num(x) > 0 for x in xs_all) and max(map(float, xs_all)) / min(map(float, xs_all)) >= 20:
            ax.set_xscale("log")
        ax.set_xlabel(x_key)
        ax.set_ylabel(metric)
        ax.grid(True, alpha=0.3)
        if others:
            ax.legend(fontsize=7)
        ax.set_title(f"{metric} vs {x_key}", fontsize=9)
        figures.append((plots / (re.sub(r"[^A-Za-z0-9_.-]+", "_", metric) + ".png"), fig))
    try:  # every figure or none
        return write_files([(path, lambda tmp, fig=fig: fig.savefig(tmp, dpi=110)) for path, fig in figures])
    finally:
        for _, fig in figures:
            plt.close(fig)
