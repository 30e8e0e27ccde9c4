"""The sweep's figures: one PNG per metric column against the first swept parameter, each axis
labelled with its unit (metrics: `METRIC_UNITS`; parameters: the unit the scenario reference
gives the key)."""

from __future__ import annotations

import difflib
import math
import re
from pathlib import Path

from ..notes import note
from .grid import canon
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


# The unit of a metric column, by its last path component (metrics.json, SPEC §7). Ordered: the
# first suffix that matches wins.
METRIC_UNITS = (
    ("ticks", "ticks"), ("t", "s"), ("_t", "s"), ("first_t", "s"), ("t_max", "s"), ("convergence_time", "s"),
    ("control_effort", "m²/s + rad²/s"), ("fraction", "share of robot-ticks"), ("total", "share of robot-ticks"),
    ("wheel_energy", "J"), ("slip_lateral_rms", "m/s"), ("slip_lateral_max", "m/s"),
    ("slip_longitudinal_rms", "m/s"), ("slip_longitudinal_max", "m/s"), ("speed_disagreement", "m/s"),
    ("heading_disagreement", "rad"), ("angle_error", "rad"), ("heading_deviation_final", "rad"),
    ("distance_error", "m"), ("distance", "m"), ("position_deviation_rms_max", "m"),
    ("position_deviation_rms", "m"), ("position_deviation_final", "m"), ("position_deviation_max", "m"),
)


def metric_unit(column: str) -> str | None:
    """The unit of a metric column (`METRIC_UNITS`), or None when it has none known."""
    leaf = column.split(".")[-1]
    for suffix, unit in METRIC_UNITS:
        if leaf == suffix or leaf.startswith(suffix) or leaf.endswith(suffix):
            return unit
    return None


def param_unit(path: str) -> str | None:
    """The unit of a scenario key as its reference text gives it ("… (m/s) …"), or None. List
    indices and names in the path (robots.2.speed, physics.overrides.F1.payload) match the
    reference's [] and <name> forms."""
    from ..scenario.reference import reference_rows

    docs = {key: doc for key, _, _, doc in reference_rows()}
    parts = path.split(".")
    candidates = [""]
    for part in parts:
        nxt = []
        for c in candidates:
            for form in {part, "[]" if part.isdigit() else part, "<name>"}:
                nxt.append(c + form if form == "[]" else (f"{c}.{form}" if c else form))
        candidates = nxt
    for key in candidates:
        doc = docs.get(key)
        if doc:
            m = re.search(r"\(([^()\s]{1,8})\)", doc)
            return m.group(1) if m else None
    return None


def axis_label(name: str, unit: str | None) -> str:
    """`name (unit)`, or the name alone."""
    return f"{name} ({unit})" if unit else name


def _num(v):
    if isinstance(v, bool) or v is None:
        return None
    if isinstance(v, (int, float)):
        return float(v) if math.isfinite(v) else None
    return None


def plot_sweep(out: Path, rows: list[dict], params: list[str], metrics: list[str] | None = None,
               base: dict | None = None) -> list[Path]:
    """One PNG per metric against the first swept parameter (`sweep_figure`), written into
    OUT/plots all or none. Returns the paths."""
    if not params or not rows:
        return []
    from ..results import write_files

    metrics = list(metrics) if metrics else default_metrics(base or {}, rows)
    columns = {k for r in rows for k in r.get("metrics", {})}
    for metric in (m for m in metrics if m not in columns):  # known only once the runs have given their metrics
        like = difflib.get_close_matches(metric, sorted(columns), n=1)
        hint = f" (did you mean {like[0]!r}?)" if like else ""
        note(f"--metric {metric!r}: no such column in {out / 'sweep.csv'}, not plotted{hint}")
    files = []
    for metric in (m for m in metrics if m in columns):
        fig = sweep_figure(rows, metric, params)
        if fig is not None:
            path = out / "plots" / (re.sub(r"[^A-Za-z0-9_.-]+", "_", metric) + ".png")
            files.append((path, lambda tmp, fig=fig: fig.savefig(tmp, dpi=110, format="png")))
    return write_files(files)


def sweep_figure(rows: list[dict], metric: str, params: list[str]):
    """The figure of `metric` against the first swept parameter: a line per combination of the
    other parameters through the mean over seeds, and each seed's value as a point in the line's
    colour; axes labelled with their units. None when no finished run has a number for it."""
    from matplotlib.figure import Figure

    x_key, others = params[0], params[1:]
    xs_all = [r["params"].get(x_key) for r in rows]
    numeric_x = all(_num(x) is not None for x in xs_all)
    categories = list(dict.fromkeys(canon(x) for x in xs_all))
    groups: dict[str, list] = {}
    for r in rows:
        if r.get("status") not in FINISHED:
            continue
        y = _num(r.get("metrics", {}).get(metric))
        if y is None:
            continue
        label = ", ".join(f"{k.split('.')[-1]}={r['params'].get(k)}" for k in others)
        x = r["params"].get(x_key)
        groups.setdefault(label, []).append((float(x) if numeric_x else categories.index(canon(x)), y))
    if not groups:
        return None
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.add_subplot()
    for label, pts in groups.items():
        pts.sort()
        xs = sorted(set(p[0] for p in pts))
        means = [sum(p[1] for p in pts if p[0] == x) / sum(1 for p in pts if p[0] == x) for x in xs]
        (line,) = ax.plot(xs, means, "-", label=label or None)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "o", alpha=0.4, ms=4, color=line.get_color())
    if not numeric_x:
        ax.set_xticks(range(len(categories)), categories)
    elif all(_num(x) and _num(x) > 0 for x in xs_all) and max(map(float, xs_all)) / min(map(float, xs_all)) >= 20:
        ax.set_xscale("log")
    ax.set_xlabel(axis_label(x_key, param_unit(x_key)))
    ax.set_ylabel(axis_label(metric, metric_unit(metric)))
    ax.grid(True, alpha=0.3)
    if others:
        ax.legend(fontsize=7)
    ax.set_title(f"{metric} vs {x_key}", fontsize=9)
    return fig
