"""The physics-vs-kinematic report of one Robotarium script (`--backend both`).

The script ran on each backend, closed loop, into OUT/kinematic and OUT/physics; the report is
mjformation.report's comparison of the two runs (deviation per robot, contacts, metric table,
summary sentences) with each run's Robotarium block (iterations and the errors rps would count)
as an extra table. Written: OUT/comparison.json, OUT/report.md, OUT/figures/deviation.png.
"""

from __future__ import annotations

from pathlib import Path

from .. import report, results
from .output import BLOCK


def write_comparison(kin_dir, phys_dir, out, script: str) -> Path:
    """Compare two run directories of `script`; returns OUT/report.md."""
    kin, phys = results.load(kin_dir), results.load(phys_dir)
    blocks = {"kinematic": kin.metrics.get(BLOCK, {}), "physics": phys.metrics.get(BLOCK, {})}
    counts = report.Table("What rps would count", ("backend", "iterations", "boundary", "collision", "actuator", "rules"),
                          tuple((b, block.get("iterations"), *(block.get("errors", {}).get(k) for k in
                                                               ("boundary", "collision", "actuator")), block.get("rules"))
                                for b, block in blocks.items()))
    c = report.build(kin, phys, out, title=f"{script}: the Robotarium script on physics vs the kinematic unicycle",
                     identity={"script": script}, paper_figures=False, extra={"robotarium": blocks}, tables=(counts,))
    report.write(c, views=("json", "md"))
    return Path(out) / "report.md"
