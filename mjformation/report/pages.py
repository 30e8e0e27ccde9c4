"""report.md and report.html: two views of one `Comparison` (summary, extra tables, deviation,
contact and metrics tables, figures and the video); the HTML is self-contained (figures as data:
URIs, a small video embedded, no external fetch)."""

from __future__ import annotations

import base64
import html as _html_lib
from pathlib import Path

from .comparison import Comparison, Table, relative
from .numbers import fmt

VIDEO_EMBED_MAX = 6 * 1024 * 1024  # bytes; larger videos are linked
DEV_COLS = ("position_deviation_rms", "position_deviation_final", "position_deviation_max",
            "position_deviation_t_max", "heading_deviation_final")
UNITS_NOTE = "Lengths in m, angles in rad, times in s."
DIFFERENCE_NOTE = "`difference` = physics − kinematic; — where a value is undefined or not a number."


def tables(c: Comparison) -> list[Table]:
    """The report's tables in order: the extra ones, the deviation per robot, the robot and
    obstacle contacts (when there were any) and the metrics."""
    out = list(c.tables)
    out.append(Table("Deviation of physics from kinematic, per robot", ("robot", *DEV_COLS),
                     tuple((n, *(c.deviation[n][k] for k in DEV_COLS)) for n in c.names)))
    if c.robot_contacts:
        out.append(Table("Robot–robot contacts (physics)", ("pair", "first t (s)", "last t (s)", "ticks"),
                         tuple((f"{r['pair'][0]}–{r['pair'][1]}", r["first_t"], r["last_t"], r["ticks"])
                               for r in c.robot_contacts)))
    if c.obstacle_contacts:
        out.append(Table("Robot–obstacle contacts (physics)", ("robot", "obstacle", "first t (s)", "last t (s)", "ticks"),
                         tuple((r["robot"], r["obstacle"], r["first_t"], r["last_t"], r["ticks"])
                               for r in c.obstacle_contacts)))
    out.append(Table("Metrics", ("metric", "kinematic", "physics", "difference"),
                     tuple((r["metric"], r["kinematic"], r["physics"], r["difference"]) for r in c.rows)))
    return out


def _md_cell(x) -> str:
    return fmt(x).replace("|", "\\|")


def _md_table(t: Table) -> list[str]:
    return (["| " + " | ".join(t.columns) + " |", "|---|" + "---|" * (len(t.columns) - 1)]
            + ["| " + " | ".join(_md_cell(x) for x in row) + " |" for row in t.rows])


def markdown(c: Comparison) -> str:
    """report.md of the comparison."""
    L = [f"# {c.title}", ""]
    if c.notes:
        L += [f"> {c.notes}", ""]
    L += [f"Runs: `{c.kinematic}` (kinematic, {c.status['kinematic']}) and "
          f"`{c.physics}` (physics, {c.status['physics']}). Numbers: `comparison.json`.", "",
          "## Summary", ""]
    L += [f"- {s}" for s in c.summary]
    L.append("")
    for t in tables(c):
        if t.heading.startswith("Robot–"):  # contact tables sit under the deviation table
            L += [f"{t.heading}:", "", *_md_table(t), ""]
            continue
        L += [f"## {t.heading}", "", *_md_table(t), ""]
        if t.heading.startswith("Deviation"):
            L += [UNITS_NOTE, ""]
        elif t.heading == "Metrics":
            L += [DIFFERENCE_NOTE, ""]
    L += ["## Figures", ""]
    for k in c.figures:
        L += [f"![{k}](figures/{k}.png)", ""]
    if c.video is not None:
        L += ["## Video", ""]
        if c.video.path is not None:
            L.append(f"[{Path(c.video.path).name}]({relative(c.video.path, c.out)}) — {c.video.note}")
        else:
            L.append(f"No video ({c.video.note}). Render it later: "
                     f"`mjformation render {c.physics} --ghosts {c.kinematic}`.")
    return "\n".join(L).rstrip("\n") + "\n"


_CSS = """body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:13px}th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}
th:first-child,td:first-child{text-align:left}th{background:#f3f3f3}img{max-width:100%;border:1px solid #eee;margin:.5em 0}
blockquote{color:#555;border-left:3px solid #ccc;margin:0;padding-left:1em}.hook{background:#fff6d5;padding:.5em 1em;border:1px dashed #c90}
li{margin:.3em 0}code{background:#f5f5f5;padding:0 3px}"""


def _html_table(t: Table) -> list[str]:
    """The table's lines: the heading and header row, one line per row, then the closing tag."""
    e = _html_lib.escape
    return ([f"<h2>{e(t.heading)}</h2><table><tr>" + "".join(f"<th>{e(col)}</th>" for col in t.columns) + "</tr>"]
            + ["<tr>" + "".join(f"<td>{e(fmt(x))}</td>" for x in row) + "</tr>" for row in t.rows] + ["</table>"])


def html(c: Comparison) -> str:
    """report.html of the comparison: self-contained."""
    e = _html_lib.escape
    H = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
         f"<title>{e(c.title)}</title><style>{_CSS}</style></head><body>", f"<h1>{e(c.title)}</h1>"]
    if c.notes:
        H.append(f"<blockquote>{e(c.notes)}</blockquote>")
    H.append(f"<p>Runs: <code>{e(c.kinematic)}</code> (kinematic, {e(str(c.status['kinematic']))}) and "
             f"<code>{e(c.physics)}</code> (physics, {e(str(c.status['physics']))}).</p>")
    H.append("<h2>Summary</h2><ul>" + "".join(f"<li>{e(s)}</li>" for s in c.summary) + "</ul>")
    for t in tables(c):
        H += _html_table(t)
        if t.heading == "Metrics":
            H.append("<p>difference = physics − kinematic.</p>")
    H.append("<h2>Figures</h2>")
    for k, data in c.figures.items():
        H.append(f"<figure><img alt=\"{e(k)}\" src=\"data:image/png;base64,{base64.b64encode(data).decode()}\">"
                 f"<figcaption>{e(k)}</figcaption></figure>")
    if c.video is not None:
        H.append("<h2>Video</h2>")
        path = c.video.path
        if path is not None and Path(path).is_file():
            if Path(path).stat().st_size <= VIDEO_EMBED_MAX:
                b64 = base64.b64encode(Path(path).read_bytes()).decode()
                H.append(f"<video controls width=\"800\" src=\"data:video/mp4;base64,{b64}\"></video>")
            else:
                H.append(f"<video controls width=\"800\" src=\"{e(relative(path, c.out))}\"></video>")
            H.append(f"<p>{e(c.video.note)}</p>")
        else:
            H.append(f"<p class=\"hook\">No video ({e(c.video.note)}). Render it later: "
                     f"<code>mjformation render {e(c.physics)} --ghosts {e(c.kinematic)}</code>.</p>")
    H.append("</body></html>")
    return "\n".join(H) + "\n"
