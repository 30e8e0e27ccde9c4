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
number formats), `findings` (the summary's rules), `pages` (report.md, report.html); this module
runs the comparison and holds the `compare` verb's arguments.
"""

from __future__ import annotations

import inspect
import io
import json
from pathlib import Path

from .. import results
from .deviation import contact_record, deviation_figure, deviation_series, deviation_summary
from .findings import summarize
from .numbers import NA, fmt, fmt_num, metric_rows
from .pages import DEV_COLS, VIDEO_EMBED_MAX, _html, _markdown, _rel

__all__ = ["DEV_COLS", "NA", "VIDEO_EMBED_MAX", "CompareInterrupted", "add_arguments", "compare", "contact_record",
           "deviation_figure", "deviation_series", "deviation_summary", "fmt", "fmt_num", "metric_rows",
           "render_comparison", "run_cli", "summarize"]


def _png(fig, dpi=100) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


# --- video hook -----------------------------------------------------------------------------------


def render_comparison(phys_dir: Path, kin_dir: Path, out: Path) -> tuple[Path | None, str]:
    """The ghost video (physics robots, kinematic ghosts) if mjformation.render is available.
    Returns (path or None, note)."""
    try:
        from .. import render
    except ImportError as exc:
        return None, f"video not rendered: mjformation.render is not available ({exc})"
    fn = getattr(render, "render_run", None)
    if fn is None:
        return None, "video not rendered: mjformation.render has no render_run"
    params = inspect.signature(fn).parameters
    kwargs = {}
    if "ghosts" in params:
        kwargs["ghosts"] = kin_dir
    elif "ghost" in params:
        kwargs["ghost"] = kin_dir
    if "out" in params:
        kwargs["out"] = out
    if "progress" in params:
        kwargs["progress"] = False
    try:
        path = fn(phys_dir, **kwargs)
    except Exception as exc:  # noqa: BLE001 - the report stands without the video
        return None, f"video not rendered: {type(exc).__name__}: {exc}"
    path = Path(path)
    note = "physics run with the kinematic run as ghosts" if ("ghosts" in kwargs or "ghost" in kwargs) \
        else "physics run only (this render_run takes no ghosts)"
    return path, note


class CompareInterrupted(Exception):
    """SIGINT/SIGTERM stopped one of the two runs (its partial directory is written)."""

    def __init__(self, signum: int, path):
        super().__init__(f"interrupted; partial results in {path}")
        self.signum, self.path = signum, path


# --- compare --------------------------------------------------------------------------------------


def comparison_fields(km: dict, pm: dict, names, dev: dict, contacts, rows, summary) -> dict:
    """What every comparison.json holds of a kinematic and a physics run: statuses, per-robot
    deviations, contacts, the metrics side by side and the summary lines."""
    return {
        "status": {"kinematic": km.get("status"), "physics": pm.get("status")},
        "robots": {n: dev[n] for n in names},
        "position_deviation_rms_max": dev["position_deviation_rms_max"],
        "robot_contacts": contacts,
        "metrics": {r["metric"]: {"kinematic": r["kinematic"], "physics": r["physics"], "difference": r["difference"]}
                    for r in rows},
        "summary": summary,
    }


def compare(scenario, out_dir, overrides=(), video: bool = True, overwrite: bool = False,
            progress: bool = False, paper_figures: bool = True) -> Path:
    """Run `scenario` (a path, a dict or a Scenario) on both backends into out_dir/kinematic and
    out_dir/physics and write report.md, report.html and comparison.json; returns out_dir.
    Refuses (RunDirError) an out_dir whose run directories hold results unless overwrite."""
    from .. import api
    from ..plots import figures

    if isinstance(scenario, (str, Path, dict)):
        sc = api.load(scenario, list(overrides))
    else:
        sc = api.load(scenario.to_dict(), list(overrides)) if overrides else scenario
    sc.check_for_physics()  # before either run: found after the kinematic one, it left half a comparison
    out = Path(out_dir)
    targets = {b: results.plan(sc.name, b, out / b, overwrite) for b in ("kinematic", "physics")}
    for f in ("report.md", "report.html", "comparison.json"):
        if (out / f).exists() and not overwrite:
            raise results.RunDirError(f"{out / f}: exists (use --overwrite to replace it)")
    del targets  # both checked before either run starts
    runs = {}
    for b in ("kinematic", "physics"):
        outcome = api.run(sc, backend=b, out=out / b, overwrite=overwrite, progress=progress)
        if outcome.result.status == "interrupted":  # the user stopped it: partial run kept, no report
            raise CompareInterrupted(int(outcome.result.signum or 2), outcome.path)
        runs[b] = results.load(outcome.path)
    kin, phys = runs["kinematic"], runs["physics"]
    km, pm = kin.metrics, phys.metrics
    dev = deviation_summary(kin.arrays, phys.arrays)
    contacts = contact_record(phys.arrays)
    summary = summarize(kin.scenario, km, pm, dev, contacts, phys.arrays, kin.arrays)
    rows = metric_rows(km, pm)

    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    figs = {"deviation": deviation_figure(kin.arrays, phys.arrays, contacts)}
    if paper_figures:  # the overlaid paper-style figures (off: only the deviation figure, faster)
        figs.update(figures([kin, phys]))
    pngs = {}
    for key, fig in figs.items():
        data = _png(fig)
        (fig_dir / f"{key}.png").write_bytes(data)
        pngs[key] = data

    video_path, video_note = (None, "video not requested (video=False)")
    if video:
        video_path, video_note = render_comparison(phys.path, kin.path, out / "comparison.mp4")

    comparison = {
        "scenario": sc.name,
        "kinematic": str(kin.path.relative_to(out)),
        "physics": str(phys.path.relative_to(out)),
        **comparison_fields(km, pm, kin.names, dev, contacts, rows, summary),
        "video": _rel(video_path, out),
        "video_note": video_note,
    }
    from ..metrics import json_safe

    texts = {"comparison.json": json.dumps(json_safe(comparison), indent=2, allow_nan=False) + "\n",
             "report.md": _markdown(sc, comparison, rows, dev, kin.names, list(pngs), video_path, video_note, out),
             "report.html": _html(sc, comparison, rows, dev, kin.names, pngs, video_path, video_note, out)}
    results.write_files([(out / name, lambda tmp, text=text: tmp.write_text(text)) for name, text in texts.items()])
    return out



def add_arguments(sp) -> None:
    sp.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file")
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
    try:
        path = compare(sc, out, video=not args.no_video, overwrite=args.overwrite,
                       progress=not args.quiet and sys.stderr.isatty())
    except CompareInterrupted as exc:
        print(str(exc), file=sys.stderr)
        return 128 + exc.signum
    print(path / "report.html")
    return 0
