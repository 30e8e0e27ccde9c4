"""The summary `mjformation run` prints after a run: what happened, at a glance.

    complete: 2001 of 2001 ticks, 20.00 s simulated in 1.23 s wall (16.3x real time), physics
      heading disagreement   2.21e-07 rad
      robot contacts         12 ticks, first at t=3.20 s (F1-F2)
      saturation             3.9 % of robot-ticks
    files:
      runs/.../results.npz

The controller type's key metrics come from its `summary` hook (`ControllerType.summary`); every
other line is read from the run's metrics.json entries, so the summary says nothing the run's files
do not hold. A pure function of the metrics: the command line prints it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence


def summary_lines(metrics: Mapping, control_dt: float, controller_lines: Sequence[tuple[str, str]],
                  files: Sequence) -> list[str]:
    """The lines of the summary (without their newlines) of a run's `metrics` (metrics.json's
    mapping), its tick `control_dt` (s), its controller type's `(label, value)` lines and the
    `files` written."""
    done, total = int(metrics.get("ticks_completed", 0)), int(metrics.get("ticks_total", 0))
    simulated = max(done - 1, 0) * control_dt
    provenance = metrics.get("provenance") or {}
    wall = provenance.get("wall_time_s")
    head = f"{metrics.get('status', '?')}: {done} of {total} ticks, {simulated:.2f} s simulated"
    if isinstance(wall, (int, float)) and wall > 0:
        head += f" in {wall:.2f} s wall ({simulated / wall:.3g}x real time)"
    head += f", {provenance.get('backend', 'kinematic')}"
    rows = list(controller_lines) + _contacts(metrics) + _saturation(metrics)
    if metrics.get("error"):
        rows.append(("error", str(metrics["error"])))
    width = max((len(label) for label, _ in rows), default=0)
    lines = [head] + [f"  {label:<{width}}  {value}" for label, value in rows]
    return lines + ["files:"] + [f"  {f}" for f in files]


def _contacts(metrics: Mapping) -> list[tuple[str, str]]:
    """Robot-robot and robot-obstacle contacts, where the run had any."""
    out = []
    for key, label in (("robot_contacts", "robot contacts"), ("obstacle_contacts", "obstacle contacts")):
        c = metrics.get(key)
        if isinstance(c, Mapping) and isinstance(c.get("ticks"), int) and c["ticks"] > 0:
            text = f"{c['ticks']} ticks"
            if isinstance(c.get("first_t"), (int, float)):
                text += f", first at t={c['first_t']:.2f} s"
            pairs = c.get("pairs")
            if isinstance(pairs, Sequence) and pairs:
                shown = ["-".join(map(str, p)) if isinstance(p, Sequence) and not isinstance(p, str) else str(p)
                         for p in list(pairs)[:3]]
                text += f" ({', '.join(shown)}{', ...' if len(pairs) > 3 else ''})"
            out.append((label, text))
    return out


def _saturation(metrics: Mapping) -> list[tuple[str, str]]:
    """The share of robot-ticks whose command the limits changed, where any did."""
    s = metrics.get("saturation_fraction")
    total = s.get("total") if isinstance(s, Mapping) else None
    if isinstance(total, (int, float)) and total > 0:
        return [("saturation", f"{100 * total:.1f} % of robot-ticks")]
    return []
