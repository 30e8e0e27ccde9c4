"""The physics-vs-kinematic report of one Robotarium script (`--backend both`).

The script ran on each backend, closed loop, into OUT/kinematic and OUT/physics; the report
compares the two runs with mjformation.report's pieces (deviation per robot, robot contacts,
metric table, summary sentences) and adds each run's Robotarium block (iterations and the errors
rps would count). Written: OUT/comparison.json, OUT/report.md, OUT/figures/deviation.png.
"""

from __future__ import annotations

import json
from pathlib import Path

from .. import report, results
from ..metrics import json_safe
from .output import BLOCK


def write_comparison(kin_dir, phys_dir, out, script: str) -> Path:
    """Compare two run directories of `script`; returns OUT/report.md."""
    out = Path(out)
    kin, phys = results.load(kin_dir), results.load(phys_dir)
    km, pm = kin.metrics, phys.metrics
    dev = report.deviation_summary(kin.arrays, phys.arrays)
    contacts = report.contact_record(phys.arrays)
    summary = report.summarize(kin.scenario, km, pm, dev, contacts, phys.arrays, kin.arrays)
    rows = report.metric_rows(km, pm)
    fig = report.deviation_figure(kin.arrays, phys.arrays, contacts)
    blocks = {"kinematic": km.get(BLOCK, {}), "physics": pm.get(BLOCK, {})}
    comparison = {
        "script": script,
        "kinematic": str(Path(kin.path).resolve().relative_to(out.resolve())),
        "physics": str(Path(phys.path).resolve().relative_to(out.resolve())),
        "robotarium": blocks,
        **report.comparison_fields(km, pm, kin.names, dev, contacts, rows, summary),
    }
    results.write_files([  # the figure and the two reports, all or none
        (out / "figures" / "deviation.png", lambda tmp: fig.savefig(tmp, dpi=100)),
        (out / "comparison.json",
         lambda tmp: tmp.write_text(json.dumps(json_safe(comparison), indent=2, allow_nan=False) + "\n")),
        (out / "report.md", lambda tmp: tmp.write_text(_markdown(comparison, kin.names, dev, rows))),
    ])
    return out / "report.md"


def _markdown(cmp: dict, names, dev: dict, rows) -> str:
    L = [f"# {cmp['script']}: the Robotarium script on physics vs the kinematic unicycle", "",
         f"Runs: `{cmp['kinematic']}` (kinematic, {cmp['status']['kinematic']}) and `{cmp['physics']}` "
         f"(physics, {cmp['status']['physics']}). Numbers: `comparison.json`.", "", "## Summary", ""]
    L += [f"- {s}" for s in cmp["summary"]]
    L += ["", "## What rps would count", "", "| backend | iterations | boundary | collision | actuator | rules |",
          "|---|---|---|---|---|---|"]
    for b, block in cmp["robotarium"].items():
        e = block.get("errors", {})
        L.append(f"| {b} | {block.get('iterations')} | {e.get('boundary')} | {e.get('collision')} | "
                 f"{e.get('actuator')} | {block.get('rules')} |")
    cols = report.DEV_COLS
    L += ["", "## Deviation of physics from kinematic, per robot", "",
          "| robot | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    L += [f"| {n} | " + " | ".join(report.fmt(dev[n][c]) for c in cols) + " |" for n in names]
    L += ["", "Lengths in m, angles in rad, times in s.", "", "## Metrics", "",
          "| metric | kinematic | physics | difference |", "|---|---|---|---|"]
    L += [f"| {r['metric']} | {report.fmt(r['kinematic'])} | {report.fmt(r['physics'])} | {report.fmt(r['difference'])} |"
          for r in rows]
    L += ["", "![deviation](figures/deviation.png)", ""]
    return "\n".join(L)
