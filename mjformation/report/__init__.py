"""Kinematic vs physics comparison of one scenario: `compare` → report.md, report.html, comparison.json.

    mjformation compare scenarios/paper_example2_lphi.yaml --out reports/ex2-lphi

runs the scenario on both backends into OUT/kinematic and OUT/physics (ordinary run directories,
SPEC §8.3) and writes into OUT:

  comparison.json  per robot `position_deviation_rms`, `position_deviation_final`,
                   `position_deviation_max` (+ its time), `heading_deviation_final` (SPEC §7,
                   comparison), every scalar metric of both runs with its difference, the robot
                   contacts by pair, and the summary sentences
  report.md        the summary, the metrics table, the deviation table, figures (figures/*.png)
  report.html      the same, self-contained: figures embedded as data: URIs, no external fetch
                   (no CDN, no remote font); the video linked by relative path or embedded when small
  figures/         PNGs: the paper-style figures of both runs overlaid (plots.figures) and the
                   deviation over time

The package: `deviation` (physics against kinematic, contacts), `numbers` (the metrics table and
its cells), `findings` (the summary's rules), `comparison` (the comparison as data, built once, and
written all or none), `pages` (report.md and report.html, views of it); this module runs the two
runs and holds the `compare` verb's arguments.
"""

from __future__ import annotations

import json
from pathlib import Path

from .. import results, signals
from ..metrics import json_safe
from .comparison import Comparison, Table, Video, build
from .deviation import (contact_record, deviation_figure, deviation_series, deviation_summary,
                        obstacle_contact_record)
from .findings import Evidence, summarize
from .numbers import NA, fmt, metric_rows
from .pages import DEV_COLS, VIDEO_EMBED_MAX, html, markdown

__all__ = ["DEV_COLS", "NA", "VIDEO_EMBED_MAX", "Comparison", "Evidence", "Table", "Video",
           "add_arguments", "build", "compare", "contact_record", "deviation_figure", "deviation_series",
           "deviation_summary", "fmt", "html", "markdown", "metric_rows", "obstacle_contact_record",
           "render_comparison", "run_cli", "summarize", "write"]

REPORT_FILES = ("report.md", "report.html", "comparison.json")


def write(c: Comparison, views: tuple[str, ...] = ("json", "md", "html")) -> list[Path]:
    """Write the comparison's figures and views into its directory, all or none: figures/<key>.png,
    comparison.json ("json"), report.md ("md"), report.html ("html"). Returns the paths."""
    text = {"json": ("comparison.json", lambda: json.dumps(json_safe(c.to_json()), indent=2, allow_nan=False) + "\n"),
            "md": ("report.md", lambda: markdown(c)), "html": ("report.html", lambda: html(c))}
    files = [(c.out / "figures" / f"{k}.png", lambda tmp, data=data: tmp.write_bytes(data))
             for k, data in c.figures.items()]
    files += [(c.out / text[v][0], lambda tmp, make=text[v][1]: tmp.write_text(make())) for v in views]
    return results.write_files(files)


def render_comparison(phys_dir: Path, kin_dir: Path, out: Path, overwrite: bool = False) -> Video:
    """The ghost video (physics robots, kinematic ghosts) at `out`; a failure to render leaves the
    report without it and says why in the note."""
    from ..render import render_run

    try:
        path = render_run(phys_dir, out=out, ghosts=kin_dir, overwrite=overwrite)
    except Exception as exc:  # noqa: BLE001 - the report stands without the video
        return Video(None, f"video not rendered: {type(exc).__name__}: {exc}")
    return Video(Path(path), "physics run with the kinematic run as ghosts")


def compare(scenario, out_dir, overrides=(), video: bool = True, overwrite: bool = False,
            progress: bool = False, paper_figures: bool = True) -> Path:
    """Run `scenario` (a path, a dict or a Scenario) on both backends into out_dir/kinematic and
    out_dir/physics and write report.md, report.html and comparison.json; returns out_dir.
    Refuses (RunDirError) an out_dir whose run directories hold results unless overwrite."""
    from .. import api

    if isinstance(scenario, (str, Path, dict)):
        sc = api.load(scenario, list(overrides))
    else:
        sc = api.load(scenario.to_dict(), list(overrides)) if overrides else scenario
    sc.check_for_physics()  # before either run: found after the kinematic one, it left half a comparison
    out = Path(out_dir)
    # both run directories and the report files are checked before either run starts
    targets = {b: results.plan(sc.name, b, out / b, overwrite) for b in ("kinematic", "physics")}
    for f in REPORT_FILES:
        if (out / f).exists() and not overwrite:
            raise results.RunDirError(f"{out / f}: exists (use --overwrite to replace it)")
    runs = {}
    for b, target in targets.items():
        outcome = api.run(sc, backend=b, out=target, progress=progress)
        if outcome.result.status == "interrupted":  # the user stopped it: partial run kept, no report
            raise signals.Interrupted(int(outcome.result.signum or 2), outcome.stop_note)
        runs[b] = results.load(outcome.path)
    kin, phys = runs["kinematic"], runs["physics"]
    clip = (render_comparison(phys.path, kin.path, out / "comparison.mp4", overwrite) if video
            else Video(None, "video not requested (video=False)"))
    write(build(kin, phys, out, title=f"{sc.name}: kinematic vs physics", identity={"scenario": sc.name},
                paper_figures=paper_figures, video=clip))
    return out


def add_arguments(sp) -> None:
    sp.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file, or a bundled scenario's name")
    sp.add_argument("--out", metavar="DIR", default=None, help="report directory (default reports/<name>/)")
    sp.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE")
    sp.add_argument("--no-video", action="store_true", help="do not render the ghost video")
    sp.add_argument("--overwrite", action="store_true", help="replace an earlier report in --out")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")


def run_cli(args) -> int:
    import sys

    from .. import api

    sc = api.load(args.scenario, args.sets)
    out = Path(args.out) if args.out else Path("reports") / sc.name
    path = compare(sc, out, video=not args.no_video, overwrite=args.overwrite,
                   progress=not args.quiet and sys.stderr.isatty())  # a signal: signals.Interrupted
    print(path / "report.html")
    return 0
