"""The paper's Table 1 (consensus vs l–φ), measured instead of asserted.

    mjformation table1 --out reports/table1

runs Example 2 with consensus, with l–φ in the `apart` layout and (reported separately) in the
paper's own layout, on each backend, over a friction grid (physics; friction does not change the
kinematic run, which is run once), with the sweep machinery (`mjformation.sweep`, one sweep
directory per case and backend under OUT/sweeps/, resumable). Writes:

  table1.md   Table 1 — the paper's criteria measured at μ = 1 (or the first friction): convergence
              time of each error, final errors, control effort, wheel energy, minimum inter-robot
              distance, contacts, saturation, deviation from the kinematic run; columns consensus vs
              l–φ × backend; the paper layout in its own table; then how each degrades as friction drops
              and, unless robustness=False (`--no-robustness`), how each copes with a delayed or lossy
              radio (below)
  table1.csv  the same numbers in long form: table, case, backend, friction, delay, loss, criterion,
              value (delay and loss are empty for the perfect-network rows)

Robustness to the network. Consensus and l–φ (apart layout) on Example 2 at μ = 1, on each
backend, with the channel of `mjformation.channel` (`communication:`): a constant delay on every link
(default grid 0, 0.05, 0.1, 0.25, 0.5, 1 s, no loss) and a Bernoulli loss per message (default 0,
0.3, 0.6, 0.8, 0.9, no delay; seed 0: one draw of the losses). One sweep per case and backend
(`OUT/sweeps/robust-<case>-<backend>`, swept key `communication`; the perfect-network point is
`{delay: 0, loss: 0}`, shared by both grids). The runs last `robustness_duration` (default 40 s: the
stand-in schedule's last turn ends at 25 s, and at the scenarios' own 30 s consensus's heading
error does not settle even on a perfect network, so every delay would "fail" for a reason that is
not the network; the leader drives straight from 25 s on). A controller *converges* at a network
setting when its run is complete and every one of its SPEC §7 convergence times is not null
(consensus: heading and speed; l–φ: distance and angle of every follower). The *smallest failing*
delay (loss) is the smallest value of the grid at which it does not converge, or none up to the
largest value tried; table1.md also names the largest value below it that converges and the errors
that did not settle.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

from . import resources
from .atomic import write_files
from .sweep import read_csv, sweep
from .sweep.log import csv_cell

CASES = {  # case -> (scenario file, label)
    "consensus": ("paper_example2_consensus.yaml", "consensus"),
    "lphi-apart": ("paper_example2_lphi_apart.yaml", "l–φ (apart)"),
    "lphi-paper": ("paper_example2_lphi.yaml", "l–φ (paper layout)"),
}
ROBUST_CASES = ("consensus", "lphi-apart")
DELAYS = (0.0, 0.05, 0.1, 0.25, 0.5, 1.0)  # s
LOSSES = (0.0, 0.3, 0.6, 0.8, 0.9)
ROBUST_DURATION = 40.0  # s


def _f(x: str):
    if x in ("", None):
        return None
    try:
        v = float(x)
    except ValueError:
        return x
    return v if math.isfinite(v) else None


@dataclass(frozen=True)
class Criterion:
    """One measured criterion of one run: `key` identifies it ("status", "convergence.slowest",
    "convergence.heading", "convergence.distance.F1", "final.heading_disagreement",
    "final.distance_error.F1", "control_effort", ...; its first part is its section), `label` is
    how table1.md and table1.csv show it."""

    key: str
    label: str
    value: object

    @property
    def section(self) -> str:
        return self.key.split(".")[0]

    @property
    def error(self) -> str:
        """The error a convergence criterion is about ("heading", "distance F1")."""
        return " ".join(self.key.split(".")[1:])


GENERIC = (  # (key, label, sweep.csv column) of the criteria every case has, in Table 1 order
    ("control_effort", "control effort Σ∫(v²+w²)dt", "control_effort"),
    ("wheel_energy", "wheel energy Σ∫|τω|dt (J)", "wheel_energy"),
    ("min_separation", "minimum inter-robot distance (m)", "min_separation.distance"),
    ("contact_ticks", "robot–robot contact ticks", "robot_contacts.ticks"),
    ("saturation", "saturation fraction", "saturation_fraction.total"),
    ("deviation", "deviation from kinematic, worst robot RMS (m)", "deviation.position_deviation_rms_max"),
    ("slip_lateral", "lateral slip RMS (m/s)", "slip_lateral_rms"),
    ("slip_longitudinal", "longitudinal slip RMS (m/s)", "slip_longitudinal_rms"),
)
AGREEMENT = (("heading", "heading_disagreement", "rad"), ("speed", "speed_disagreement", "m/s"))


def _followers(row: dict) -> list[str]:
    """The followers whose metrics a sweep row holds (the l–φ pairs' followers), sorted."""
    return sorted({k.split(".")[1] for k in row if k.startswith("followers.")})


def _criteria(case: str, row: dict, backend: str) -> list[Criterion]:
    """The criteria of one run (a sweep.csv row), in Table 1 order."""
    g = lambda k: _f(row.get(k, ""))  # noqa: E731
    out = [Criterion("status", "status", row.get("status"))]
    conv = []
    if case == "consensus":
        for what, key, _ in AGREEMENT:
            conv.append(Criterion(f"convergence.{what}", f"convergence time, {what} (s)", g(f"convergence_time_{what}")))
        finals = [Criterion(f"final.{key}", f"final {what} disagreement ({unit})", g(key)) for what, key, unit in AGREEMENT]
    else:
        followers = _followers(row)
        conv = [Criterion(f"convergence.{what}.{f}", f"convergence time, {what} {f} (s)",
                          g(f"followers.{f}.convergence_time_{what}")) for f in followers for what in ("distance", "angle")]
        finals = [c for f in followers for c in (
            Criterion(f"final.distance_error.{f}", f"final distance error {f} (m)", g(f"followers.{f}.distance_error")),
            Criterion(f"final.angle_error.{f}", f"final angle error {f} (rad)", g(f"followers.{f}.angle_error")))]
    times = [c.value for c in conv]
    slowest = None if (not times or any(t is None for t in times)) else max(times)
    out += [Criterion("convergence.slowest", "convergence time, slowest error (s)", slowest), *conv, *finals]
    out += [Criterion(key, label, g(column)) for key, label, column in GENERIC]
    return out


def _by_key(criteria: list[Criterion]) -> dict[str, object]:
    return {c.key: c.value for c in criteria}


def _convergence(criteria: list[Criterion]) -> list[Criterion]:
    """The convergence criteria of each error (not the slowest)."""
    return [c for c in criteria if c.section == "convergence" and c.key != "convergence.slowest"]


def _worst_final(criteria: list[Criterion], kind: str):
    """The largest final error of `kind` ("distance_error", "angle_error") over the followers."""
    vals = [c.value for c in criteria if c.key.startswith(f"final.{kind}.") and c.value is not None]
    return max(vals) if vals else None


def _show(v) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        if v == int(v) and abs(v) < 1e6:
            return str(int(v)) if abs(v) >= 1 or v == 0 else f"{v:.3g}"
        return f"{v:.3g}"
    return str(v)


def _md_table(header: list[str], rows: list[list]) -> list[str]:
    L = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    L += ["| " + " | ".join(_show(c) if not isinstance(c, str) else c for c in r) + " |" for r in rows]
    return L


def table1(out_dir, frictions=(1.0, 0.3, 0.1, 0.05), backends=("kinematic", "physics"), workers: int = 2,
           scenarios_dir=None, cases=tuple(CASES), duration: float | None = None, dask: str | None = None,
           progress: bool = True, robustness: bool = True, delays=DELAYS, losses=LOSSES,
           robustness_duration: float | None = ROBUST_DURATION, robustness_cases=ROBUST_CASES) -> Path:
    """Run the cases × backends × frictions and write table1.md / table1.csv; returns out_dir.

    With `robustness`, also the `robustness_cases` × backends over the `delays` and `losses` grids
    (at the nominal friction; runs of `robustness_duration` s, None: the scenario's own duration).
    """
    out = Path(out_dir)
    scen = Path(scenarios_dir) if scenarios_dir else resources.scenarios_dir()
    if robustness:
        _grid(delays, losses)  # invalid grids are refused before anything runs
    frictions = [float(f) for f in frictions]
    nominal = 1.0 if 1.0 in frictions else frictions[0]
    overrides = [f"duration={duration}"] if duration is not None else []
    data: dict[tuple[str, str], dict[float, dict]] = {}
    for case in cases:
        path = scen / CASES[case][0]
        for backend in backends:
            fr = frictions if backend == "physics" else [nominal]
            d = sweep(path, [f"physics.friction={','.join(repr(f) for f in fr)}"], out / "sweeps" / f"{case}-{backend}",
                      backend=backend, workers=workers, dask=dask, progress=progress, overrides=overrides)
            rows = read_csv(d / "sweep.csv")
            data[(case, backend)] = {float(r["physics.friction"]): r for r in rows}

    long_rows = []
    md = ["# Table 1, measured", "",
          "The paper's Table 1 compares the two approaches in words: consensus — *fast convergence, low power "
          "consumption*; l–φ — *effective convergence to the desired performances*, *high power consumption "
          "with large number of robots*. Below, the same criteria measured on Example 2 (3 robots, the "
          "stand-in leader schedule), on both backends. Convergence time: as in metrics.json (— = never settles); "
          "the slowest error is the formation's convergence time. The two laws regulate different "
          "errors (consensus: heading and speed; l–φ: distance and angle), so their convergence "
          "rows are not the same quantity.", ""]

    def table(cases_here, title):
        cols = [(c, b) for c in cases_here for b in backends if (c, b) in data]
        if not cols:
            return
        crit: dict[str, dict] = {}  # label -> {(case, backend): value}
        sections: dict[str, str] = {}
        for c, b in cols:
            row = data[(c, b)].get(nominal)
            if row is None:
                continue
            for cr in _criteria(c, row, b):
                crit.setdefault(cr.label, {})[(c, b)] = cr.value
                sections[cr.label] = cr.section
                long_rows.append(["table1", c, b, nominal, None, None, cr.label, cr.value])
        order = {"status": 0, "convergence": 1, "final": 2}
        crit = dict(sorted(crit.items(), key=lambda kv: order.get(sections[kv[0]], 3)))  # stable within a section
        md.extend([f"## {title} (μ = {nominal:g})", ""])
        md.extend(_md_table(["criterion", *[f"{CASES[c][1]} · {b}" for c, b in cols]],
                            [[name, *[vals.get(cb) for cb in cols]] for name, vals in crit.items()]))
        md.append("")

    table([c for c in cases if c != "lphi-paper"], "Consensus vs l–φ")
    if "lphi-paper" in cases:
        table(["lphi-paper"], "l–φ in the paper's own layout (reported separately: the followers collide)")
    verdict = _verdict(data, nominal, backends)
    if verdict:
        md += ["Measured against the paper's claims:", ""] + [f"- {s}" for s in verdict] + [""]

    if "physics" in backends and len(frictions) > 1:
        md += ["## Degradation as friction drops (physics)", "",
               "Final error: consensus — heading disagreement (rad); l–φ — the largest final distance error (m).", ""]
        header = ["case", "μ", "status", "slowest convergence (s)", "final error", "deviation RMS, worst (m)",
                  "lateral slip RMS (m/s)", "longitudinal slip RMS (m/s)", "wheel energy (J)", "contact ticks",
                  "saturation"]
        rows = []
        for c in cases:
            for mu in frictions:
                r = data.get((c, "physics"), {}).get(mu)
                if r is None:
                    continue
                criteria = _criteria(c, r, "physics")
                crit = _by_key(criteria)
                err = crit["final.heading_disagreement"] if c == "consensus" else _worst_final(criteria, "distance_error")
                vals = [r.get("status"), crit["convergence.slowest"], err, crit["deviation"], crit["slip_lateral"],
                        crit["slip_longitudinal"], crit["wheel_energy"], crit["contact_ticks"], crit["saturation"]]
                rows.append([CASES[c][1], mu, *vals])
                for name, v in zip(header[2:], vals):
                    long_rows.append(["friction", c, "physics", mu, None, None, name, v])
        md += _md_table(header, rows) + [""]
    if robustness:
        rc = [c for c in robustness_cases if c in ROBUST_CASES]
        r_md, r_rows = _robustness(out, scen, rc, backends, nominal, delays, losses, robustness_duration,
                                   workers, dask, progress)
        md += r_md
        long_rows += r_rows
    md += [f"Runs: `{out / 'sweeps'}` (one sweep per case and backend; `sweep.csv` holds every metric).", ""]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_HEADER)
    for r in long_rows:
        w.writerow([csv_cell(x) for x in r])
    write_files([(out / "table1.md", lambda tmp: tmp.write_text("\n".join(md))),
                 (out / "table1.csv", lambda tmp: tmp.write_text(buf.getvalue()))])
    return out


CSV_HEADER = ["table", "case", "backend", "friction", "delay", "loss", "criterion", "value"]


# --- robustness to delay and loss -------------------------------------------------------------


def _grid(delays, losses) -> list[dict]:
    """The `communication` values swept: the perfect network {delay: 0, loss: 0} first (shared by
    both grids), then each positive delay (no loss), then each positive loss (no delay)."""
    delays = sorted({float(d) for d in delays})
    losses = sorted({float(x) for x in losses})
    if any(d < 0 for d in delays) or any(not 0 <= x <= 1 for x in losses):
        from .sweep import SweepError

        raise SweepError("robustness: delays must be >= 0 and losses in [0, 1]")
    return ([{"delay": 0.0, "loss": 0.0}] + [{"delay": d} for d in delays if d > 0]
            + [{"loss": x} for x in losses if x > 0])


def converged(case: str, row: dict) -> tuple[bool, list[str]]:
    """(converges, the errors that did not settle) of one sweep row: the run is complete and every
    SPEC §7 convergence time of the controller is not null (consensus: heading, speed; l–φ: distance
    and angle of every follower)."""
    conv = _convergence(_criteria(case, row, ""))
    never = [c.error for c in conv if c.value is None]
    ok = row.get("status") == "complete" and bool(conv) and not never
    if row.get("status") != "complete":
        never = [f"run {row.get('status')}"] + never
    return ok, never


def smallest_failing(points: list[tuple[float, bool]]):
    """(smallest failing value or None, largest converging value below it or None) of a grid of
    (value, converges)."""
    pts = sorted(points)
    fail = next((v for v, ok in pts if not ok), None)
    below = [v for v, ok in pts if ok and (fail is None or v < fail)]
    return fail, (max(below) if below else None)


def _robust_metrics(path: Path) -> list[str]:
    """The columns a robustness sweep plots: every l–φ follower's final distance error (the
    scenario's own pairs), or for consensus the agreement metrics and their convergence times."""
    from . import api

    followers = [p.follower for p in getattr(api.load(path).controller, "pairs", ())]
    if followers:
        return [f"followers.{f}.distance_error" for f in followers]
    return [key for _, key, _ in AGREEMENT] + [f"convergence_time_{what}" for what, _, _ in AGREEMENT]


def _robustness(out: Path, scen: Path, cases, backends, nominal, delays, losses, duration, workers, dask,
                progress) -> tuple[list[str], list[list]]:
    import json

    values = _grid(delays, losses)
    param = "communication=" + ",".join(json.dumps(v, separators=(", ", ": ")) for v in values)
    overrides = [f"physics.friction={nominal!r}"] + ([f"duration={duration!r}"] if duration is not None else [])
    data: dict[tuple[str, str], list[tuple[dict, dict]]] = {}
    for case in cases:
        for backend in backends:
            d = sweep(scen / CASES[case][0], [param], out / "sweeps" / f"robust-{case}-{backend}", backend=backend,
                      workers=workers, dask=dask, progress=progress, overrides=overrides, deviation=False,
                      metrics=_robust_metrics(scen / CASES[case][0]))
            rows = {json.dumps(json.loads(r["communication"]), sort_keys=True): r for r in read_csv(d / "sweep.csv")}
            data[(case, backend)] = [(v, rows[json.dumps(v, sort_keys=True)]) for v in values]

    T = f"{duration:g} s" if duration is not None else "the scenario's duration"
    md = [f"## Robustness to communication delay and loss (μ = {nominal:g}, runs of {T})", "",
          f"Example 2, consensus and l–φ (apart layout), on {' and '.join(backends)}, through the communication "
          "channel (`communication:`; every link — consensus edge or l–φ leader → follower pair — has the same "
          "setting): a constant delay (no loss), or a Bernoulli loss per message (no delay; seed 0, one "
          "draw of the losses). A receiver uses the newest message it has. "
          + (f"The runs last {T} instead of 30 s: the stand-in schedule's last turn ends at 25 s, and at "
             "30 s consensus's heading error does not settle even on a perfect network (Table 1 above), "
             "which would make every delay a failure for a reason that is not the network. "
             if duration is not None and duration > 30 else "")
          + "**Converges**: the run is complete and every convergence time (as in metrics.json) of the controller is "
          "not null — consensus: heading and speed; l–φ: distance and angle of each follower (the first "
          "tick after which |e| stays within max(5 % of its peak, floor) to the end, at least 1 s before "
          "the end). Note that the criterion is relative to the error's peak: a steady offset below 5 % "
          "of the initial error still counts as settled, so the final errors are listed too.", ""]
    long_rows: list[list] = []
    summary = []
    for case in cases:
        cols = [b for b in backends if (case, b) in data]
        if not cols:
            continue
        lab = CASES[case][1]
        if case == "consensus":
            header = ["network", "backend", "converges", "conv. heading (s)", "conv. speed (s)",
                      "final heading disagreement (rad)", "final speed disagreement (m/s)"]
        else:
            fs = sorted({k.split(".")[1] for _, r in data[(case, cols[0])] for k in r if k.startswith("followers.")})
            header = ["network", "backend", "converges", *[f"conv. {w} {f} (s)" for f in fs for w in ("D", "α")],
                      "final distance error, worst (m)", "final angle error, worst (rad)"]
        table_rows = []
        for k, v in enumerate(values):
            for b in cols:
                v_, r = data[(case, b)][k]
                criteria = _criteria(case, r, b)
                ok, _ = converged(case, r)
                delay, loss = float(v.get("delay", 0.0)), float(v.get("loss", 0.0))
                name = "perfect" if delay == 0 and loss == 0 else f"delay {delay:g} s" if delay else f"loss {loss:.0%}"
                conv = [c.value for c in _convergence(criteria)]
                if case == "consensus":
                    crit = _by_key(criteria)
                    finals = [crit["final.heading_disagreement"], crit["final.speed_disagreement"]]
                else:
                    finals = [_worst_final(criteria, "distance_error"), _worst_final(criteria, "angle_error")]
                table_rows.append([name, b, "yes" if ok else "**no**", *conv, *finals])
                long_rows.append(["robustness", case, b, nominal, delay, loss, "status", r.get("status")])
                long_rows.append(["robustness", case, b, nominal, delay, loss, "converged", ok])
                for c in criteria:
                    if c.section in ("convergence", "final"):
                        long_rows.append(["robustness", case, b, nominal, delay, loss, c.label, c.value])
        md += [f"### {lab}", ""] + _md_table(header, table_rows) + [""]
        for b in cols:
            pts = data[(case, b)]
            line = [lab, b]
            for what in ("delay", "loss"):
                grid = [(float(v.get(what, 0.0)), converged(case, r)) for v, r in pts
                        if float(v.get("loss" if what == "delay" else "delay", 0.0)) == 0]
                fail, below = smallest_failing([(x, ok) for x, (ok, _) in grid])
                unit = (lambda x: f"{x:g} s") if what == "delay" else (lambda x: f"{x:.0%}")
                largest = max(x for x, _ in grid)
                if fail is None:
                    text = f"none up to {unit(largest)} (the largest tried)"
                else:
                    why = next(n for x, (ok, n) in grid if x == fail)
                    text = (f"{unit(fail)} — " + ("fails even on a perfect network" if fail == 0 else
                            f"converges at {unit(below)}" if below is not None else "")
                            + f"; not settled: {', '.join(why)}")
                line.append(text)
                long_rows.append(["robustness-threshold", case, b, nominal, None, None,
                                  f"smallest failing {what}" + (" (s)" if what == "delay" else ""),
                                  "none" if fail is None else fail])
            summary.append(line)
    if summary:
        md += ["### Smallest failing delay and loss", "",
               "Found by the sweep: the smallest value of the grid at which the controller does not converge "
               f"(criterion above); delays tried: {', '.join(f'{float(d):g}' for d in sorted(set(delays)))} s; "
               f"losses tried: {', '.join(f'{float(x):.0%}' for x in sorted(set(losses)))}.", ""]
        md += _md_table(["controller", "backend", "smallest failing delay", "smallest failing loss"], summary) + [""]
    return md, long_rows


def _verdict(data, mu, backends) -> list[str]:
    out = []
    for b in backends:
        c, l = data.get(("consensus", b), {}).get(mu), data.get(("lphi-apart", b), {}).get(mu)
        if c is None or l is None:
            continue
        crit_c = _criteria("consensus", c, b)
        cc, cl = _by_key(crit_c), _by_key(_criteria("lphi-apart", l, b))
        tc, tl = cc["convergence.slowest"], cl["convergence.slowest"]
        if tc is not None and tl is not None:
            out.append(f"{b}: 'consensus converges faster' — consensus settles at {tc:.2f} s, l–φ at {tl:.2f} s: "
                       + ("holds." if tc < tl else "does not hold here."))
        elif tc is None:
            never = [x.error for x in _convergence(crit_c) if x.value is None]
            out.append(f"{b}: 'consensus converges faster' — consensus's {', '.join(never)} error does not settle "
                       f"(it must stay within 5 % of its peak from at least 1 s before the end)"
                       + (f", while l–φ's errors settle by {tl:.2f} s" if tl is not None else "") + ": does not hold here.")
        key = "wheel_energy" if b == "physics" else "control_effort"
        ec, el = cc.get(key), cl.get(key)
        if ec is not None and el is not None:
            what = "wheel energy" if b == "physics" else "control effort (the kinematic stand-in for power)"
            out.append(f"{b}: 'consensus needs less power' — {what} {ec:.3g} vs {el:.3g}: "
                       + ("holds." if ec < el else "does not hold here."))
    return out


def add_arguments(sp) -> None:
    sp.add_argument("--out", required=True, metavar="DIR")
    sp.add_argument("--friction", dest="frictions", default="1.0,0.3,0.1,0.05", metavar="MU,MU,...",
                    help="friction grid of the physics runs (default 1.0,0.3,0.1,0.05)")
    sp.add_argument("--backends", default="kinematic,physics", metavar="B,B")
    sp.add_argument("--workers", type=int, default=2)
    sp.add_argument("--dask", default=None, metavar="local|tcp://HOST:PORT")
    sp.add_argument("--no-robustness", action="store_true",
                    help="skip the delay / loss robustness sweeps (on by default; about a minute on 2 cores)")
    sp.add_argument("--delays", default=",".join(f"{d:g}" for d in DELAYS), metavar="S,S,...",
                    help=f"constant delays of the robustness sweep in s (default {','.join(f'{d:g}' for d in DELAYS)})")
    sp.add_argument("--losses", default=",".join(f"{x:g}" for x in LOSSES), metavar="P,P,...",
                    help=f"loss probabilities of the robustness sweep (default {','.join(f'{x:g}' for x in LOSSES)})")
    sp.add_argument("--robustness-duration", type=float, default=ROBUST_DURATION, metavar="S",
                    help=f"duration of the robustness runs (default {ROBUST_DURATION:g} s; 0: the scenario's own)")
    sp.add_argument("--quiet", action="store_true")


def run_cli(args) -> int:
    import sys

    from .sweep import SweepError, SweepInterrupted

    try:
        frictions = [float(x) for x in args.frictions.split(",")]
    except ValueError:
        raise SweepError(f"--friction {args.frictions!r}: expected numbers separated by commas") from None
    backends = tuple(b.strip() for b in args.backends.split(","))
    grids = {}
    for key in ("delays", "losses"):
        try:
            grids[key] = [float(x) for x in getattr(args, key).split(",")]
        except ValueError:
            raise SweepError(f"--{key} {getattr(args, key)!r}: expected numbers separated by commas") from None
    try:
        out = table1(args.out, frictions, backends, workers=args.workers, dask=args.dask,
                     progress=not args.quiet and sys.stderr.isatty(), robustness=not args.no_robustness,
                     delays=grids["delays"], losses=grids["losses"],
                     robustness_duration=args.robustness_duration or None)
    except SweepInterrupted as exc:
        print(str(exc), file=sys.stderr)
        return 128 + int(exc.signum)
    print(out / "table1.md")
    return 0


def main(argv=None) -> int:
    """`python -m mjformation.table1` is `mjformation table1` (same arguments, errors and exit codes)."""
    from .command import run_verb
    from .sweep import SweepError

    return run_verb("table1", add_arguments, run_cli, argv, errors=(SweepError,))


if __name__ == "__main__":
    raise SystemExit(main())
