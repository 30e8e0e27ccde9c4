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
  table1.csv  the same numbers in long form: table, case, backend, friction, criterion, value
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

from .sweep import read_csv, sweep

CASES = {  # case -> (scenario file, label)
    "consensus": ("paper_example2_consensus.yaml", "consensus"),
    "lphi-apart": ("paper_example2_lphi_apart.yaml", "l–φ (apart)"),
    "lphi-paper": ("paper_example2_lphi.yaml", "l–φ (paper layout)"),
}
DEFAULT_SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"


def _f(x: str):
    if x in ("", None):
        return None
    try:
        v = float(x)
    except ValueError:
        return x
    return v if math.isfinite(v) else None


def _criteria(case: str, row: dict, backend: str) -> list[tuple[str, object]]:
    """(criterion, value) rows of one run, in Table 1 order."""
    g = lambda k: _f(row.get(k, ""))  # noqa: E731
    out: list[tuple[str, object]] = [("status", row.get("status"))]
    conv = []
    if case == "consensus":
        for what, key, unit in (("heading", "heading_disagreement", "rad"), ("speed", "speed_disagreement", "m/s")):
            t = g(f"convergence_time_{what}")
            conv.append(t)
            out.append((f"convergence time, {what} (s)", t))
        out.append(("final heading disagreement (rad)", g("heading_disagreement")))
        out.append(("final speed disagreement (m/s)", g("speed_disagreement")))
    else:
        followers = sorted({k.split(".")[1] for k in row if k.startswith("followers.")})
        for f in followers:
            for what in ("distance", "angle"):
                t = g(f"followers.{f}.convergence_time_{what}")
                conv.append(t)
                out.append((f"convergence time, {what} {f} (s)", t))
        for f in followers:
            out.append((f"final distance error {f} (m)", g(f"followers.{f}.distance_error")))
            out.append((f"final angle error {f} (rad)", g(f"followers.{f}.angle_error")))
    slowest = None if (not conv or any(c is None for c in conv)) else max(conv)
    out.insert(1, ("convergence time, slowest error (s)", slowest))
    out += [
        ("control effort Σ∫(v²+w²)dt", g("control_effort")),
        ("wheel energy Σ∫|τω|dt (J)", g("wheel_energy")),
        ("minimum inter-robot distance (m)", g("min_separation.distance")),
        ("robot–robot contact ticks", g("robot_contacts.ticks")),
        ("saturation fraction", g("saturation_fraction.total")),
        ("deviation from kinematic, worst robot RMS (m)", g("deviation.position_deviation_rms_max")),
        ("lateral slip RMS (m/s)", g("slip_lateral_rms")),
        ("longitudinal slip RMS (m/s)", g("slip_longitudinal_rms")),
    ]
    return out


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
           progress: bool = True) -> Path:
    """Run the cases × backends × frictions and write table1.md / table1.csv; returns out_dir."""
    out = Path(out_dir)
    scen = Path(scenarios_dir) if scenarios_dir else DEFAULT_SCENARIOS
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
          "stand-in leader schedule), on both backends. Convergence time: SPEC §7 (— = never settles); "
          "the slowest error is the formation's convergence time. The two laws regulate different "
          "errors (consensus: heading and speed; l–φ: distance and angle), so their convergence "
          "rows are not the same quantity.", ""]

    def table(cases_here, title):
        cols = [(c, b) for c in cases_here for b in backends if (c, b) in data]
        if not cols:
            return
        crit: dict[str, dict] = {}
        for c, b in cols:
            row = data[(c, b)].get(nominal)
            if row is None:
                continue
            for name, v in _criteria(c, row, b):
                crit.setdefault(name, {})[(c, b)] = v
                long_rows.append(["table1", c, b, nominal, name, v])
        rank = lambda k: 0 if k == "status" else 1 if k.startswith("convergence") else 2 if k.startswith("final") else 3  # noqa: E731
        crit = dict(sorted(crit.items(), key=lambda kv: rank(kv[0])))  # stable: keeps order within a section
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
                crit = dict(_criteria(c, r, "physics"))
                if c == "consensus":
                    err = crit.get("final heading disagreement (rad)")
                else:
                    errs = [v for k, v in crit.items() if k.startswith("final distance error") and v is not None]
                    err = max(errs) if errs else None
                vals = [r.get("status"), crit["convergence time, slowest error (s)"], err,
                        crit["deviation from kinematic, worst robot RMS (m)"], crit["lateral slip RMS (m/s)"],
                        crit["longitudinal slip RMS (m/s)"], crit["wheel energy Σ∫|τω|dt (J)"],
                        crit["robot–robot contact ticks"], crit["saturation fraction"]]
                rows.append([CASES[c][1], mu, *vals])
                for name, v in zip(header[2:], vals):
                    long_rows.append(["friction", c, "physics", mu, name, v])
        md += _md_table(header, rows) + [""]
    md += [f"Runs: `{out / 'sweeps'}` (one sweep per case and backend; `sweep.csv` holds every metric).", ""]
    (out / "table1.md").write_text("\n".join(md))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["table", "case", "backend", "friction", "criterion", "value"])
    for r in long_rows:
        w.writerow([*r[:5], "" if r[5] is None else (repr(r[5]) if isinstance(r[5], float) else r[5])])
    (out / "table1.csv").write_text(buf.getvalue())
    return out


def _verdict(data, mu, backends) -> list[str]:
    out = []
    for b in backends:
        c, l = data.get(("consensus", b), {}).get(mu), data.get(("lphi-apart", b), {}).get(mu)
        if c is None or l is None:
            continue
        cc, cl = dict(_criteria("consensus", c, b)), dict(_criteria("lphi-apart", l, b))
        tc, tl = cc["convergence time, slowest error (s)"], cl["convergence time, slowest error (s)"]
        if tc is not None and tl is not None:
            out.append(f"{b}: 'consensus converges faster' — consensus settles at {tc:.2f} s, l–φ at {tl:.2f} s: "
                       + ("holds." if tc < tl else "does not hold here."))
        elif tc is None:
            never = [k.split(", ")[1].split(" (")[0] for k, v in cc.items()
                     if k.startswith("convergence time, ") and "slowest" not in k and v is None]
            out.append(f"{b}: 'consensus converges faster' — consensus's {', '.join(never)} error does not settle "
                       f"(SPEC §7: within 5 % of its peak from at least 1 s before the end)"
                       + (f", while l–φ's errors settle by {tl:.2f} s" if tl is not None else "") + ": does not hold here.")
        key = "wheel energy Σ∫|τω|dt (J)" if b == "physics" else "control effort Σ∫(v²+w²)dt"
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
    sp.add_argument("--quiet", action="store_true")


def run_cli(args) -> int:
    import sys

    from .sweep import SweepError, SweepInterrupted

    try:
        frictions = [float(x) for x in args.frictions.split(",")]
    except ValueError:
        raise SweepError(f"--friction {args.frictions!r}: expected numbers separated by commas") from None
    backends = tuple(b.strip() for b in args.backends.split(","))
    try:
        out = table1(args.out, frictions, backends, workers=args.workers, dask=args.dask,
                     progress=not args.quiet and sys.stderr.isatty())
    except SweepInterrupted as exc:
        print(str(exc), file=sys.stderr)
        return 128 + int(exc.signum)
    print(out / "table1.md")
    return 0


def main(argv=None) -> int:
    import argparse
    import sys

    from .results import RunDirError
    from .schema import ScenarioError
    from .sweep import SweepError

    p = argparse.ArgumentParser(prog="python -m mjformation.table1", description="the paper's Table 1, measured")
    add_arguments(p)
    try:
        return run_cli(p.parse_args(argv))
    except (SweepError, ScenarioError, RunDirError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
