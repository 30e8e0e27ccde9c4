"""report.md and report.html of a comparison: summary, deviation and metrics tables, figures and
the video; the HTML is self-contained (figures as data: URIs, a small video embedded, no external
fetch)."""

from __future__ import annotations

import base64
import html
from pathlib import Path

from .numbers import fmt

VIDEO_EMBED_MAX = 6 * 1024 * 1024  # bytes; larger videos are linked
DEV_COLS = ("position_deviation_rms", "position_deviation_final", "position_deviation_max",
            "position_deviation_t_max", "heading_deviation_final")


def _rel(path, out):
    if path is None:
        return None
    try:
        return str(Path(path).resolve().relative_to(out.resolve()))
    except ValueError:
        return str(Path(path).resolve())


def _md_cell(s: str) -> str:
    return s.replace("|", "\\|")


def _markdown(sc, cmp, rows, dev, names, fig_keys, video_path, video_note, out) -> str:
    L = [f"# {sc.name}: kinematic vs physics", ""]
    if sc.notes:
        L += [f"> {sc.notes}", ""]
    L += [f"Runs: `{cmp['kinematic']}` (kinematic, {cmp['status']['kinematic']}) and "
          f"`{cmp['physics']}` (physics, {cmp['status']['physics']}). Numbers: `comparison.json`.", "",
          "## Summary", ""]
    L += [f"- {s}" for s in cmp["summary"]]
    L += ["", "## Deviation of physics from kinematic, per robot", "",
          "| robot | " + " | ".join(DEV_COLS) + " |", "|---|" + "---|" * len(DEV_COLS)]
    for n in names:
        L.append(f"| {n} | " + " | ".join(fmt(dev[n][c]) for c in DEV_COLS) + " |")
    L += ["", "Lengths in m, angles in rad, times in s.", ""]
    if cmp["robot_contacts"]:
        L += ["Robot–robot contacts (physics):", "", "| pair | first t (s) | last t (s) | ticks |", "|---|---|---|---|"]
        L += [f"| {c['pair'][0]}–{c['pair'][1]} | {fmt(c['first_t'])} | {fmt(c['last_t'])} | {c['ticks']} |"
              for c in cmp["robot_contacts"]]
        L.append("")
    L += ["## Metrics", "",
          "| metric | kinematic | physics | difference |", "|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r['metric']} | {_md_cell(fmt(r['kinematic']))} | {_md_cell(fmt(r['physics']))} | {fmt(r['difference'])} |")
    L += ["", "`difference` = physics − kinematic; — where a value is undefined or not a number.", "", "## Figures", ""]
    for k in fig_keys:
        L.append(f"![{k}](figures/{k}.png)")
        L.append("")
    L += ["## Video", ""]
    if video_path is not None:
        L.append(f"[{Path(video_path).name}]({_rel(video_path, out)}) — {video_note}")
    else:
        L.append(f"No video ({video_note}). Render it later: "
                 f"`mjformation render {cmp['physics']} --ghosts {cmp['kinematic']}`.")
    return "\n".join(L) + "\n"


_CSS = """body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:13px}th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}
th:first-child,td:first-child{text-align:left}th{background:#f3f3f3}img{max-width:100%;border:1px solid #eee;margin:.5em 0}
blockquote{color:#555;border-left:3px solid #ccc;margin:0;padding-left:1em}.hook{background:#fff6d5;padding:.5em 1em;border:1px dashed #c90}
li{margin:.3em 0}code{background:#f5f5f5;padding:0 3px}"""


def _html(sc, cmp, rows, dev, names, pngs, video_path, video_note, out) -> str:
    e = html.escape
    H = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
         f"<title>{e(sc.name)}: kinematic vs physics</title><style>{_CSS}</style></head><body>",
         f"<h1>{e(sc.name)}: kinematic vs physics</h1>"]
    if sc.notes:
        H.append(f"<blockquote>{e(sc.notes)}</blockquote>")
    H.append(f"<p>Runs: <code>{e(cmp['kinematic'])}</code> (kinematic, {e(str(cmp['status']['kinematic']))}) and "
             f"<code>{e(cmp['physics'])}</code> (physics, {e(str(cmp['status']['physics']))}).</p>")
    H.append("<h2>Summary</h2><ul>" + "".join(f"<li>{e(s)}</li>" for s in cmp["summary"]) + "</ul>")
    H.append("<h2>Deviation of physics from kinematic, per robot</h2><table><tr><th>robot</th>"
             + "".join(f"<th>{e(c)}</th>" for c in DEV_COLS) + "</tr>")
    for n in names:
        H.append(f"<tr><td>{e(n)}</td>" + "".join(f"<td>{e(fmt(dev[n][c]))}</td>" for c in DEV_COLS) + "</tr>")
    H.append("</table><h2>Metrics</h2><table><tr><th>metric</th><th>kinematic</th><th>physics</th><th>difference</th></tr>")
    for r in rows:
        H.append(f"<tr><td>{e(r['metric'])}</td><td>{e(fmt(r['kinematic']))}</td><td>{e(fmt(r['physics']))}</td>"
                 f"<td>{e(fmt(r['difference']))}</td></tr>")
    H.append("</table><p>difference = physics − kinematic.</p><h2>Figures</h2>")
    for k, data in pngs.items():
        H.append(f"<figure><img alt=\"{e(k)}\" src=\"data:image/png;base64,{base64.b64encode(data).decode()}\">"
                 f"<figcaption>{e(k)}</figcaption></figure>")
    H.append("<h2>Video</h2>")
    if video_path is not None and Path(video_path).is_file():
        size = Path(video_path).stat().st_size
        if size <= VIDEO_EMBED_MAX:
            b64 = base64.b64encode(Path(video_path).read_bytes()).decode()
            H.append(f"<video controls width=\"800\" src=\"data:video/mp4;base64,{b64}\"></video>")
        else:
            H.append(f"<video controls width=\"800\" src=\"{e(_rel(video_path, out))}\"></video>")
        H.append(f"<p>{e(video_note)}</p>")
    else:
        H.append(f"<p class=\"hook\">No video ({e(video_note)}). Render it later: "
                 f"<code>mjformation render {e(cmp['physics'])} --ghosts {e(cmp['kinematic'])}</code>.</p>")
    H.append("</body></html>")
    return "\n".join(H) + "\n"
