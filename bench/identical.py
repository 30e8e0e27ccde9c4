"""Proof that a change kept behaviour: every array of every bundled scenario, on both backends.

    .venv/bin/python bench/identical.py --write DIR     # before the change: keep the reference
    .venv/bin/python bench/identical.py --against DIR   # after it: compare, exit 1 on any difference

Runs the bundled scenarios (the paper's, scenarios/paper_*.yaml, and the studies, scenarios/studies/)
on the kinematic and the physics backend through the public API and compares every array of
results.npz with `np.array_equal`. `--only paper` keeps to the paper scenarios.

    .venv/bin/python bench/identical.py --against DIR --close paper_example2_lphi_safe=1e-6 \
        --added safety_failed

`--close NAME=ATOL` accepts the runs of scenario NAME (a glob over the run labels' scenario part,
e.g. `studies-obstacle_field_*`) where every array is within ATOL of the reference (largest
difference printed); `--added ARRAY` accepts an array that only the new runs have (a record the
change adds). Every other run must be identical.
"""

from __future__ import annotations

import argparse
import fnmatch
import sys
from pathlib import Path

import numpy as np

BACKENDS = ("kinematic", "physics")


def scenarios(only: str | None = None) -> list[tuple[str, Path]]:
    """The bundled scenarios as (label, file), sorted by name; `only="paper"` keeps paper_*.yaml."""
    from mjformation.resources import bundled_scenarios

    chosen = bundled_scenarios().items()
    if only == "paper":
        chosen = [(name, path) for name, path in chosen if name.startswith("paper_")]
    return [(name.replace("/", "-"), path) for name, path in chosen]


def arrays_of(path: Path) -> dict[str, np.ndarray]:
    with np.load(path / "results.npz", allow_pickle=False) as npz:
        return {key: npz[key] for key in npz.files}


def differences(ref: dict, new: dict, atol: float = 0.0, added=()) -> tuple[list[str], float]:
    """Names of the arrays that differ (or exist on one side only; `added` may be only in the new
    run), and the largest difference of the arrays found within `atol` (0: exact comparison)."""
    out = [f"{key}: only in {'reference' if key in ref else 'new run'}" for key in sorted(set(ref) ^ set(new))
           if key in ref or key not in added]
    worst = 0.0
    for key in sorted(set(ref) & set(new)):
        a, b = ref[key], new[key]
        if np.array_equal(a, b):
            continue
        if atol > 0 and a.shape == b.shape and a.dtype.kind in "fc" and b.dtype.kind in "fc" \
                and np.array_equal(np.isfinite(a), np.isfinite(b)):
            d = float(np.max(np.abs(np.where(np.isfinite(a), a - b, 0.0)), initial=0.0))
            if d <= atol:
                worst = max(worst, d)
                continue
            out.append(f"{key} (max |Δ| {d:.2g})")
            continue
        out.append(key)
    return out, worst


def _tolerances(items) -> list[tuple[str, float]]:
    out = []
    for item in items or ():
        name, sep, atol = item.partition("=")
        try:
            out.append((name, float(atol)))
        except ValueError:
            sep = ""
        if not sep or not out or out[-1][1] <= 0:
            raise SystemExit(f"--close {item!r}: expected NAME=ATOL with ATOL > 0")
    return out


def main(argv=None) -> int:
    from mjformation import api

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", type=Path, help="write the reference runs into DIR")
    mode.add_argument("--against", type=Path, help="compare fresh runs with the reference in DIR")
    ap.add_argument("--only", choices=["paper"], help="only the paper scenarios")
    ap.add_argument("--close", action="append", metavar="NAME=ATOL",
                    help="accept scenario NAME's runs within ATOL of the reference (repeatable; NAME may be a glob)")
    ap.add_argument("--added", action="append", default=[], metavar="ARRAY",
                    help="with --close: an array only the new runs of those scenarios have (repeatable)")
    args = ap.parse_args(argv)
    close = _tolerances(args.close)
    failed = 0
    for name, scenario in scenarios(args.only):
        for backend in BACKENDS:
            label = f"{name}-{backend}"
            if args.write:
                api.run(api.load(scenario), backend, out=args.write / label, overwrite=True)
                print(f"wrote {label}")
                continue
            if not (args.against / label).is_dir():  # a scenario added after the reference was written
                print(f"{label}: no reference in {args.against}, skipped")
                continue
            fresh = api.run(api.load(scenario), backend, write=False).result.arrays
            atol = next((a for pattern, a in close if fnmatch.fnmatchcase(name, pattern)), 0.0)
            diff, worst = differences(arrays_of(args.against / label), {k: np.asarray(v) for k, v in fresh.items()},
                                      atol, args.added if atol else ())
            failed += bool(diff)
            if diff:
                verdict = "DIFFERENT: " + ", ".join(diff)
            elif worst > 0 or atol:
                verdict = f"close (atol {atol:g}: largest difference {worst:.2g})"
            else:
                verdict = "identical"
            print(f"{label}: {verdict}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
