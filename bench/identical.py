"""Proof that a change kept behaviour: every array of every bundled scenario, on both backends.

    .venv/bin/python bench/identical.py --write DIR     # before the change: keep the reference
    .venv/bin/python bench/identical.py --against DIR   # after it: compare, exit 1 on any difference

Runs the bundled scenarios (the paper's, scenarios/paper_*.yaml, and the studies, scenarios/studies/)
on the kinematic and the physics backend through the public API and compares every array of
results.npz with `np.array_equal`. `--only paper` keeps to the paper scenarios.
"""

from __future__ import annotations

import argparse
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


def differences(ref: dict, new: dict) -> list[str]:
    """Names of the arrays that differ (or exist on one side only)."""
    out = [f"{key}: only in {'reference' if key in ref else 'new run'}" for key in sorted(set(ref) ^ set(new))]
    out += [key for key in sorted(set(ref) & set(new)) if not np.array_equal(ref[key], new[key])]
    return out


def main(argv=None) -> int:
    from mjformation import api

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", type=Path, help="write the reference runs into DIR")
    mode.add_argument("--against", type=Path, help="compare fresh runs with the reference in DIR")
    ap.add_argument("--only", choices=["paper"], help="only the paper scenarios")
    args = ap.parse_args(argv)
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
            diff = differences(arrays_of(args.against / label), {k: np.asarray(v) for k, v in fresh.items()})
            failed += bool(diff)
            print(f"{label}: {'identical' if not diff else 'DIFFERENT: ' + ', '.join(diff)}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
