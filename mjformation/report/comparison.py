"""A comparison of a kinematic and a physics run as data, built once: `Comparison`.

`build(kin, phys, out)` computes everything a report shows (per-robot deviations, contacts by
pair, the metrics side by side, the summary sentences, the figures); `pages.markdown`,
`pages.html` and `Comparison.to_json` are views of it, and `report.write` puts them on disk all or none.
The `compare` verb and the Robotarium front end (`--backend both`) build theirs the same way and
differ only in their title, the runs' identity in comparison.json and extra tables.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from .. import results
from ..obstacles import check_names
from .deviation import contact_record, deviation_figure, deviation_summary, obstacle_contact_record
from .findings import Evidence, summarize
from .numbers import metric_rows


@dataclass(frozen=True)
class Table:
    """An extra table of a report: a heading, column names and rows of cells (numbers as they
    come; the views format them)."""

    heading: str
    columns: tuple[str, ...]
    rows: tuple[tuple, ...]


@dataclass(frozen=True)
class Video:
    """The comparison's video, if any (path) and the note the report prints with it (how it was
    made, or why there is none)."""

    path: Path | None
    note: str


@dataclass(frozen=True)
class Comparison:
    """Everything the report of one kinematic-vs-physics comparison shows.

    title: the report's heading; notes: the scenario's notes or None; identity: comparison.json's
    first entries ({"scenario": name} or {"script": file}); out: the report directory;
    kinematic, physics: the run directories relative to out; status: each run's status;
    names: robots; deviation: `deviation_summary`; robot_contacts: `contact_record`;
    obstacle_contacts: `obstacle_contact_record`, None when the scenario has no obstacles;
    rows: `metric_rows`; summary: the findings' sentences; figures: {key: PNG bytes};
    video: a `Video` or None (the report has no video section); extra: more comparison.json
    entries after the run paths; tables: extra tables, shown after the summary.
    """

    title: str
    notes: str | None
    identity: Mapping
    out: Path
    kinematic: str
    physics: str
    status: Mapping
    names: tuple[str, ...]
    deviation: Mapping
    robot_contacts: list
    obstacle_contacts: list | None
    rows: list
    summary: list
    figures: Mapping[str, bytes]
    video: Video | None = None
    extra: Mapping = field(default_factory=dict)
    tables: tuple[Table, ...] = ()

    def to_json(self) -> dict:
        """comparison.json: the run paths, statuses, per-robot deviations, contacts, the metrics
        side by side and the summary (and the video, when the comparison has a video section)."""
        out = {**self.identity, "kinematic": self.kinematic, "physics": self.physics, **self.extra,
               "status": dict(self.status),
               "robots": {n: self.deviation[n] for n in self.names},
               "position_deviation_rms_max": self.deviation["position_deviation_rms_max"],
               "robot_contacts": self.robot_contacts}
        if self.obstacle_contacts is not None:
            out["obstacle_contacts"] = self.obstacle_contacts
        out["metrics"] = {r["metric"]: {"kinematic": r["kinematic"], "physics": r["physics"],
                                        "difference": r["difference"]} for r in self.rows}
        out["summary"] = self.summary
        if self.video is not None:
            out["video"] = relative(self.video.path, self.out)
            out["video_note"] = self.video.note
        return out


def png(fig, dpi: int = 100) -> bytes:
    """A matplotlib figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def relative(path, out: Path) -> str | None:
    """`path` relative to the report directory (absolute when outside it), None for None."""
    if path is None:
        return None
    try:
        return str(Path(path).resolve().relative_to(Path(out).resolve()))
    except ValueError:
        return str(Path(path).resolve())


def build(kin: results.Run, phys: results.Run, out, *, title: str, identity: Mapping,
          paper_figures: bool = True, video: Video | None = None, extra: Mapping | None = None,
          tables: tuple[Table, ...] = ()) -> Comparison:
    """The comparison of a kinematic run `kin` and a physics run `phys` of the same scenario, for a
    report in `out`: deviations, contacts, metrics, the summary and the figures (the deviation
    figure; with `paper_figures` also the runs' overlaid paper-style figures)."""
    out = Path(out)
    sc = results.load_scenario(kin)
    km, pm = kin.metrics, phys.metrics
    dev = deviation_summary(kin.arrays, phys.arrays)
    contacts = contact_record(phys.arrays)
    obstacle_contacts = obstacle_contact_record(phys.arrays, check_names(sc.obstacles)) if sc.obstacles else None
    evidence = Evidence(list(kin.names), float(sc.control_dt), km, pm, dev, contacts, obstacle_contacts or [],
                        kin.arrays, phys.arrays, sc.controller_type)
    figs = {"deviation": deviation_figure(kin.arrays, phys.arrays, contacts)}
    if paper_figures:
        from ..plots import figures

        figs.update(figures([kin, phys]))
    return Comparison(
        title=title, notes=sc.notes or None, identity=dict(identity), out=out,
        kinematic=relative(kin.path, out), physics=relative(phys.path, out),
        status={"kinematic": km.get("status"), "physics": pm.get("status")},
        names=tuple(kin.names), deviation=dev, robot_contacts=contacts, obstacle_contacts=obstacle_contacts,
        rows=metric_rows(km, pm), summary=summarize(evidence), figures={k: png(f) for k, f in figs.items()},
        video=video, extra=dict(extra or {}), tables=tuple(tables))
