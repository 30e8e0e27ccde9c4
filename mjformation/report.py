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

The summary is generated from the numbers by rules (contacts, deviation, slip, saturation, final
errors, convergence); nothing in it is canned beyond the sentence templates.
Deviation uses the true pose of the physics run (`true_pose` when the controller saw odometry or
noisy measurements) against the kinematic pose, tick by tick over the ticks both runs completed.
"""

from __future__ import annotations

import base64
import html
import inspect
import io
import json
import math
from pathlib import Path

import numpy as np

from . import results
from .geometry import wrap
from .sweep import flatten

VIDEO_EMBED_MAX = 6 * 1024 * 1024  # bytes; larger videos are linked
NA = "—"


# --- deviation ------------------------------------------------------------------------------------


def deviation_series(kin: dict, phys: dict):
    """(t, position deviation (T, N) m, heading deviation (T, N) rad) over the common ticks."""
    pk = kin["pose"]
    pp = phys.get("true_pose", phys["pose"])
    n = min(len(pk), len(pp))
    t = np.asarray(phys["t"][:n] if len(phys["t"]) >= n else kin["t"][:n], dtype=float)
    d = np.hypot(pp[:n, :, 0] - pk[:n, :, 0], pp[:n, :, 1] - pk[:n, :, 1])
    h = np.abs(wrap(pp[:n, :, 2] - pk[:n, :, 2]))
    return t, d, h


def deviation_summary(kin: dict, phys: dict) -> dict:
    """Per robot position_deviation_rms / _final / _max (+ t_max) and heading_deviation_final
    (SPEC §7), plus position_deviation_rms_max over robots. Arrays are results.npz dicts."""
    t, d, h = deviation_series(kin, phys)
    names = [str(x) for x in kin["names"]]
    out: dict = {}
    if len(t) == 0:
        return {name: {"position_deviation_rms": None, "position_deviation_final": None,
                       "position_deviation_max": None, "position_deviation_t_max": None,
                       "heading_deviation_final": None} for name in names} | {"position_deviation_rms_max": None}
    for i, name in enumerate(names):
        k = int(np.argmax(d[:, i]))
        out[name] = {
            "position_deviation_rms": float(np.sqrt(np.mean(d[:, i] ** 2))),
            "position_deviation_final": float(d[-1, i]),
            "position_deviation_max": float(d[k, i]),
            "position_deviation_t_max": float(t[k]),
            "heading_deviation_final": float(h[-1, i]),
        }
    out["position_deviation_rms_max"] = max(out[n]["position_deviation_rms"] for n in names)
    return out


def contact_record(arrays: dict) -> list[dict]:
    """Robot–robot contacts by pair from the physics record: [{pair, first_t, last_t, ticks}]."""
    names = [str(x) for x in arrays["names"]]
    key = "contact_with" if "contact_with" in arrays else "touching" if "touching" in arrays else None
    if key is None:
        return []
    cw, t = arrays[key], arrays["t"]
    seen: dict[tuple, list] = {}
    ks, i = np.nonzero(cw >= 0)
    for k, r in zip(ks.tolist(), i.tolist()):
        pair = tuple(sorted((r, int(cw[k, r]))))
        seen.setdefault(pair, set()).add(k)
    out = []
    for (a, b), ticks in sorted(seen.items()):
        ticks = sorted(ticks)
        out.append({"pair": [names[a], names[b]], "first_t": float(t[ticks[0]]), "last_t": float(t[ticks[-1]]),
                    "ticks": len(ticks)})
    return out


# --- metrics table --------------------------------------------------------------------------------


def metric_rows(km: dict, pm: dict) -> list[dict]:
    """Every scalar metric of both runs, flattened (followers.<name>.*), with the difference
    physics − kinematic where both are numbers."""
    fk, fp = flatten(km), flatten(pm)
    keys = list(fk) + [k for k in fp if k not in fk]
    rows = []
    for key in keys:
        a, b = fk.get(key), fp.get(key)
        diff = None
        if _isnum(a) and _isnum(b):
            diff = b - a
            if isinstance(a, int) and isinstance(b, int):
                diff = int(diff)
        rows.append({"metric": key, "kinematic": a, "physics": b, "difference": diff})
    return rows


def _isnum(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def fmt(x) -> str:
    """How numbers appear in the tables: ints as is, floats to 6 significant digits, None as —."""
    if x is None:
        return NA
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


# --- the summary (rules) --------------------------------------------------------------------------


def _len(x: float) -> str:
    """A length in the unit that reads best."""
    ax = abs(x)
    if ax >= 1:
        return f"{x:.2f} m"
    if ax >= 0.01:
        return f"{x * 100:.1f} cm"
    if ax >= 1e-4:
        return f"{x * 1000:.1f} mm"
    return f"{x * 1e6:.1f} µm"


def _speed(x: float) -> str:
    return f"{x:.2f} m/s" if abs(x) >= 0.1 else f"{x * 1000:.1f} mm/s"


def _pct(x):
    return f"{100 * x:.1f} %"


def summarize(sc_dict: dict, km: dict, pm: dict, dev: dict, contacts: list[dict], phys: dict,
              kin: dict | None = None) -> list[str]:
    """Plain-language sentences from the numbers (metrics of both runs, `deviation_summary`,
    `contact_record`, the physics arrays and, for the deviation-onset rule, the kinematic arrays)."""
    out: list[str] = []
    names = [r["name"] for r in sc_dict["robots"]]
    dt = float(sc_dict.get("control_dt", 0.01))
    # 1. how the physics run ended
    if pm.get("status") != "complete":
        t_end = pm.get("ticks_completed", 0) * dt
        why = f" ({pm['error']})" if pm.get("error") else ""
        out.append(f"The physics run {pm.get('status')} at t={t_end:.2f} s{why}; everything below covers the "
                   f"{t_end:.2f} s it completed.")
    # 2. contacts
    rc = pm.get("robot_contacts") or {}
    if rc.get("ticks"):
        parts = [f"{c['pair'][0]} and {c['pair'][1]} touched from t={c['first_t']:.2f} s "
                 f"({c['ticks']} ticks, until t={c['last_t']:.2f} s)" for c in contacts]
        if not parts:
            parts = [f"robots touched from t={rc.get('first_t') or 0:.2f} s ({rc['ticks']} ticks)"]
        out.append(_cap("; ".join(parts)) + ".")
    else:
        ms_k, ms_p = km.get("min_separation") or {}, pm.get("min_separation") or {}
        if ms_p:
            out.append(f"No robots touched; the closest approach is {_len(ms_p['distance'])} between "
                       f"{ms_p['pair'][0]} and {ms_p['pair'][1]} at t={ms_p['t']:.2f} s "
                       f"(kinematic: {_len(ms_k.get('distance', float('nan')))}).")
    first_contact = min((c["first_t"] for c in contacts), default=rc.get("first_t"))
    # 3. the largest deviation
    robots = [n for n in names if isinstance(dev.get(n), dict) and dev[n]["position_deviation_max"] is not None]
    worst = max(robots, key=lambda n: dev[n]["position_deviation_max"]) if robots else None
    if worst is not None:
        w = dev[worst]
        t_dev, d, _ = deviation_series(kin, phys) if kin is not None else (None, None, None)
        onset = None
        if d is not None:
            i = names.index(worst)
            thresh = max(0.5 * w["position_deviation_max"], 0.01)
            above = np.flatnonzero(d[:, i] > thresh)
            onset = float(t_dev[above[0]]) if len(above) else None
        if w["position_deviation_max"] < 0.02:
            out.append(f"The robots stay on their kinematic paths: the deviation stays under 2 cm "
                       f"(largest: {worst}'s {_len(w['position_deviation_max'])} at t={w['position_deviation_t_max']:.1f} s).")
        else:
            s = (f"The largest deviation from the kinematic run is {worst}'s {_len(w['position_deviation_max'])} "
                 f"(at t={w['position_deviation_t_max']:.1f} s; {_len(w['position_deviation_final'])} at the end, "
                 f"heading off by {w['heading_deviation_final']:.3f} rad)")
            if first_contact is not None and onset is not None:
                s += (f", after the contact (it passes half its peak at t={onset:.1f} s)" if onset >= first_contact - 0.25
                      else f", already before the first contact (half its peak at t={onset:.1f} s)")
            out.append(s + ".")
    # 4. slip
    if "slip_lateral_rms" in pm:
        lat_rms, lat_max = pm["slip_lateral_rms"], pm["slip_lateral_max"]
        lon_rms, lon_max = pm["slip_longitudinal_rms"], pm["slip_longitudinal_max"]
        where = _peak(phys, "slip_lat")
        if lat_max < 0.01:
            out.append(f"Lateral slip RMS {_speed(lat_rms)} (max {_speed(lat_max)}): the wheels hold sideways.")
        else:
            out.append(f"The wheels slide sideways: lateral slip up to {_speed(lat_max)} (RMS {_speed(lat_rms)}){where}.")
        where = _peak(phys, "slip_long")
        if lon_max < 0.02:
            out.append(f"Longitudinal slip stays under {_speed(max(lon_max, 1e-4))} (RMS {_speed(lon_rms)}): the wheels roll.")
        else:
            out.append(f"The wheels spin or skid: longitudinal slip up to {_speed(lon_max)} (RMS {_speed(lon_rms)}){where}.")
    # 5. saturation
    sk = (km.get("saturation_fraction") or {}).get("total")
    sp = (pm.get("saturation_fraction") or {}).get("total")
    if sk is not None and sp is not None:
        if abs(sp - sk) < 0.005:
            out.append(f"The limits act about as often on both backends ({_pct(sk)} vs {_pct(sp)} of robot-ticks saturated).")
        else:
            per = (pm.get("saturation_fraction") or {}).get("per_robot") or {}
            perk = (km.get("saturation_fraction") or {}).get("per_robot") or {}
            most = max(per, key=lambda n: per[n] - perk.get(n, 0.0)) if per else None
            verb = "rises" if sp > sk else "falls"
            s = f"Saturation {verb} from {_pct(sk)} to {_pct(sp)} of robot-ticks"
            if most is not None and sp > sk:
                s += f", most for {most} ({_pct(perk.get(most, 0.0))} → {_pct(per[most])})"
            out.append(s + ": the controller reacts to the physics errors with commands at the limits.")
    # 6. final errors and convergence
    if "followers" in pm or "followers" in km:
        fk, fp = km.get("followers") or {}, pm.get("followers") or {}
        for f in fp:
            a, b = fk.get(f, {}), fp[f]
            s = (f"{f}: final distance error {_len_or(a.get('distance_error'))} → {_len_or(b.get('distance_error'))}, "
                 f"angle error {_rad_or(a.get('angle_error'))} → {_rad_or(b.get('angle_error'))}")
            s += _conv(a, b, ("convergence_time_distance", "distance"), ("convergence_time_angle", "angle"))
            out.append(s + " (kinematic → physics).")
    if "heading_disagreement" in pm:
        s = (f"Final heading disagreement {_rad_or(km.get('heading_disagreement'))} → "
             f"{_rad_or(pm.get('heading_disagreement'))}, speed disagreement "
             f"{_speed_or(km.get('speed_disagreement'))} → {_speed_or(pm.get('speed_disagreement'))}")
        s += _conv(km, pm, ("convergence_time_heading", "heading"), ("convergence_time_speed", "speed"))
        out.append(s + " (kinematic → physics).")
    # 7. energy
    if pm.get("wheel_energy") is not None:
        out.append(f"The motors spent {pm['wheel_energy']:.1f} J at the wheels; control effort "
                   f"{fmt_num(km.get('control_effort'))} → {fmt_num(pm.get('control_effort'))}.")
    # 8. the cause, by rule
    big = worst is not None and dev[worst]["position_deviation_max"] >= 0.05
    if rc.get("ticks") and big:
        out.append("Cause: the collision — the robots' bodies met and pushed each other off the paths the "
                   "unicycle model predicts, which the kinematic model cannot represent.")
    elif big and "slip_lateral_max" in pm and (pm["slip_lateral_max"] >= 0.05 or pm["slip_longitudinal_max"] >= 0.1):
        out.append("Cause: slip — the demanded accelerations exceed what friction can transmit, so the wheels "
                   "slide and the robots drift from the unicycle paths.")
    elif big and sp is not None and sk is not None and sp - sk > 0.01:
        out.append("Cause: saturation — the limits cut the corrective commands more often than in the ideal model.")
    elif big:
        out.append("Cause: the robots' dynamics (mass, motor servo lag) make them lag the ideal unicycle; "
                   "no contact and little slip.")
    else:
        out.append("Verdict: on this scenario the physics reproduces the kinematic result; the differences are "
                   "the wheel servo's small tracking error.")
    return out


def fmt_num(x):
    return NA if x is None else f"{x:.3g}"


def _len_or(x):
    return NA if x is None else _len(x)


def _rad_or(x):
    return NA if x is None else f"{x:.3g} rad"


def _speed_or(x):
    return NA if x is None else _speed(x)


def _cap(s):
    return s[:1].upper() + s[1:]


def _conv(a: dict, b: dict, *keys) -> str:
    notes = []
    for key, what in keys:
        ta, tb = a.get(key), b.get(key)
        if ta is not None and tb is None:
            notes.append(f"the {what} error no longer settles (kinematic: {ta:.2f} s)")
        elif ta is None and tb is not None:
            notes.append(f"the {what} error settles only on physics ({tb:.2f} s)")
        elif ta is not None and tb is not None and abs(tb - ta) >= 0.5:
            notes.append(f"the {what} error settles at {tb:.2f} s instead of {ta:.2f} s")
    return ("; " + "; ".join(notes)) if notes else ""


def _peak(arrays: dict, key: str) -> str:
    if key not in arrays or len(arrays[key]) == 0:
        return ""
    a = np.abs(arrays[key])
    idx = np.unravel_index(int(np.argmax(a)), a.shape)
    names = [str(x) for x in arrays["names"]]
    return f", largest for {names[idx[1]]} at t={float(arrays['t'][idx[0]]):.2f} s"


# --- figures --------------------------------------------------------------------------------------


def deviation_figure(kin: dict, phys: dict, contacts: list[dict]):
    from matplotlib.figure import Figure

    t, d, h = deviation_series(kin, phys)
    names = [str(x) for x in kin["names"]]
    fig = Figure(figsize=(8, 5.5), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for i, n in enumerate(names):
        ax1.plot(t, d[:, i], label=n)
        ax2.plot(t, h[:, i], label=n)
    for c in contacts:
        for ax in (ax1, ax2):
            ax.axvspan(c["first_t"], c["last_t"], color="red", alpha=0.12)
        ax1.axvline(c["first_t"], color="red", lw=0.8, ls="--")
    ax1.set_ylabel("position deviation (m)")
    ax2.set_ylabel("heading deviation (rad)")
    ax2.set_xlabel("t (s)")
    ax1.legend(fontsize=8, ncol=min(len(names), 5))
    ax1.set_title("physics vs kinematic, per robot" + (" (red: robot–robot contact)" if contacts else ""), fontsize=9)
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    return fig


def _png(fig, dpi=100) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


# --- video hook -----------------------------------------------------------------------------------


def render_comparison(phys_dir: Path, kin_dir: Path, out: Path) -> tuple[Path | None, str]:
    """The ghost video (physics robots, kinematic ghosts) if mjformation.render is available.
    Returns (path or None, note)."""
    try:
        from . import render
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


def compare(scenario, out_dir, overrides=(), video: bool = True, overwrite: bool = False,
            progress: bool = False, paper_figures: bool = True) -> Path:
    """Run `scenario` (a path, a dict or a Scenario) on both backends into out_dir/kinematic and
    out_dir/physics and write report.md, report.html and comparison.json; returns out_dir.
    Refuses (RunDirError) an out_dir whose run directories hold results unless overwrite."""
    from . import api
    from .plots import figures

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
        "status": {"kinematic": km.get("status"), "physics": pm.get("status")},
        "robots": {n: dev[n] for n in kin.names},
        "position_deviation_rms_max": dev["position_deviation_rms_max"],
        "robot_contacts": contacts,
        "metrics": {r["metric"]: {"kinematic": r["kinematic"], "physics": r["physics"], "difference": r["difference"]}
                    for r in rows},
        "summary": summary,
        "video": _rel(video_path, out),
        "video_note": video_note,
    }
    from .metrics import json_safe

    (out / "comparison.json").write_text(json.dumps(json_safe(comparison), indent=2, allow_nan=False) + "\n")
    (out / "report.md").write_text(_markdown(sc, comparison, rows, dev, kin.names, list(pngs), video_path, video_note, out))
    (out / "report.html").write_text(_html(sc, comparison, rows, dev, kin.names, pngs, video_path, video_note, out))
    return out


def _rel(path, out):
    if path is None:
        return None
    try:
        return str(Path(path).resolve().relative_to(out.resolve()))
    except ValueError:
        return str(Path(path).resolve())


DEV_COLS = ("position_deviation_rms", "position_deviation_final", "position_deviation_max",
            "position_deviation_t_max", "heading_deviation_final")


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


def main(argv=None) -> int:
    """`python -m mjformation.report` is `mjformation compare` (same arguments, errors and exit codes)."""
    import sys

    from .cli import main as cli_main

    return cli_main(["compare", *(sys.argv[1:] if argv is None else argv)])


def add_arguments(sp) -> None:
    sp.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file")
    sp.add_argument("--out", metavar="DIR", default=None, help="report directory (default reports/<name>/)")
    sp.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE")
    sp.add_argument("--no-video", action="store_true", help="do not render the ghost video")
    sp.add_argument("--overwrite", action="store_true", help="replace an earlier report in --out")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")


def run_cli(args) -> int:
    import sys

    from . import api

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


if __name__ == "__main__":
    raise SystemExit(main())
