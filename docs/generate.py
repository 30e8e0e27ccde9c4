"""The generated parts of README.md and docs/: written from the code and from measured runs.

    python docs/generate.py             # rewrite every generated block (code + docs/results/)
    python docs/generate.py --check     # exit 1 naming each block that is not what it would write
    python docs/generate.py --measure   # run the measurements into docs/results/, then rewrite

A generated block sits between two marker lines in a Markdown file:

    <!-- generated: NAME -->
    ...
    <!-- end generated: NAME -->

and NAME is a key of BLOCKS. Blocks of the first kind come from the code as it is (the scenario
schema, the declaration of results.npz's arrays, the command line's help); blocks of the second
kind render the committed measurements in docs/results/ (Table 1, the studies, the README's
numbers), which `--measure` writes from fresh runs of the bundled scenarios. So the check is cheap (no run) and the
one command that re-measures also rewrites every number shown.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import re
import shutil
import sys
import tempfile
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
MARKER = re.compile(r"^<!-- generated: (?P<name>[a-z0-9-]+) -->\n(?P<body>.*?)^<!-- end generated: (?P=name) -->$",
                    re.S | re.M)

# ---------------------------------------------------------------------------------------------------
# blocks from the code


def schema_block() -> str:
    """The output of `mjformation schema`, verbatim, from a fresh interpreter: the schema lists the
    registered controller types, and a process that imported a user plugin has one more."""
    import subprocess

    proc = subprocess.run([sys.executable, "-m", "mjformation", "schema"], capture_output=True, text=True,
                          cwd=ROOT, env=dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")))
    assert proc.returncode == 0, f"mjformation schema failed: {proc.stderr}"
    return "```text\n" + proc.stdout.rstrip() + "\n```\n"


def presets_block() -> str:
    """The robot presets of mjformation/robot.py."""
    from mjformation.robot import PRESETS

    lines = ["| preset | r (m) | b (m) | mass (kg) | footprint L×W (m) | max_speed (m/s) | max_accel (m/s²) |",
             "|---|---|---|---|---|---|---|"]
    for p in PRESETS.values():
        lines.append(f"| `{p.name}` | {p.wheel_radius:g} | {p.track:g} | {p.mass:g} | {p.length:g} × {p.width:g} | "
                     f"{p.max_speed:g} | {p.max_accel:g} |")
    return "\n".join(lines) + "\n"


def example1_yaml_block() -> str:
    """The bundled scenarios/paper_example1_consensus.yaml, verbatim."""
    from mjformation.resources import find_scenario

    return "```yaml\n" + find_scenario("paper_example1_consensus").read_text(encoding="utf-8").rstrip() + "\n```\n"


def cli_block() -> str:
    """`mjformation --help` and every verb's `--help`, from the parser, at a width of 100 columns."""
    from mjformation import cli

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"  # argparse wraps at the terminal's width
    try:
        parser = cli._parser()
        verbs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices
        parts = [f"```text\n{parser.format_help().rstrip()}\n```\n"]
        parts += [f"### `{verb}`\n\n```text\n{sub.format_help().rstrip()}\n```\n" for verb, sub in verbs.items()]
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old
    return "\n".join(parts)


def arrays_block() -> str:
    """The arrays of results.npz, from their one declaration (mjformation/arrays.py)."""
    from mjformation import arrays

    return arrays.markdown_table()


# ---------------------------------------------------------------------------------------------------
# measurements: docs/results/ (written by --measure) and the blocks rendered from them

# (label, bundled scenario, overrides): the runs behind the studies table and the README's numbers
CASES = [
    ("paper_example1_consensus", "paper_example1_consensus", []),
    ("paper_example2_consensus", "paper_example2_consensus", []),
    ("paper_example2_lphi", "paper_example2_lphi", []),
    ("paper_example2_lphi_apart", "paper_example2_lphi_apart", []),
    ("paper_example2_lphi_safe", "paper_example2_lphi_safe", []),
    ("studies/friction_example1", "studies/friction_example1", []),
    ("studies/friction_example2_lphi_apart", "studies/friction_example2_lphi_apart", []),
    ("studies/ice_patch_turn", "studies/ice_patch_turn", []),
    ("studies/wheel_radius_error", "studies/wheel_radius_error", []),
    ("studies/heavy_payload", "studies/heavy_payload", []),
    ("studies/odometry_low_friction", "studies/odometry_low_friction", []),
    ("studies/burger_top_speed", "studies/burger_top_speed", []),
    ("studies/obstacle_field_consensus", "studies/obstacle_field_consensus", []),
    ("studies/obstacle_field_consensus safety=null", "studies/obstacle_field_consensus", ["safety=null"]),
    ("studies/obstacle_field_lphi", "studies/obstacle_field_lphi", []),
    ("studies/obstacle_field_lphi safety=null", "studies/obstacle_field_lphi", ["safety=null"]),
]

_KEPT = ("status", "ticks_completed", "control_effort", "wheel_energy", "min_separation", "robot_contacts",
         "obstacle_contacts", "min_clearance", "saturation_fraction", "slip_lateral_rms", "heading_disagreement",
         "followers", "odometry_drift", "safety")


def measure_case(scenario: str, overrides: list[str]) -> dict:
    """One scenario on both backends (nothing written): what the tables show of it."""
    from mjformation import api
    from mjformation.report.deviation import deviation_summary

    sc = api.load(scenario, overrides)
    kin = api.run(sc, "kinematic", write=False)
    phys = api.run(sc, "physics", write=False)
    dev = deviation_summary(kin.result.arrays, phys.result.arrays)
    names = [n for n in dev if n != "position_deviation_rms_max"]
    worst = max(names, key=lambda n: dev[n]["position_deviation_rms"] or 0.0)
    return {
        "scenario": scenario, "overrides": list(overrides),
        "worst_robot": worst, "deviation_rms": dev[worst]["position_deviation_rms"],
        "deviation_max": dev[worst]["position_deviation_max"],
        "kinematic": {k: kin.metrics[k] for k in _KEPT if k in kin.metrics},
        "physics": {k: phys.metrics[k] for k in _KEPT if k in phys.metrics},
    }


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def measure(results: Path = RESULTS) -> None:
    """Run every case and Table 1; write docs/results/studies.json and docs/results/table1.md."""
    import mujoco

    from mjformation.table1 import table1

    results.mkdir(parents=True, exist_ok=True)
    cases = []
    for label, scenario, overrides in CASES:
        print(f"measuring {label}", file=sys.stderr)
        cases.append({"label": label} | measure_case(scenario, overrides))
    with tempfile.TemporaryDirectory() as tmp:
        print("measuring table1", file=sys.stderr)
        out = table1(Path(tmp) / "table1", progress=False)
        shutil.copyfile(out / "table1.md", results / "table1.md")
    meta = {"date": datetime.now(timezone.utc).strftime("%Y-%m-%d"), "machine": _machine(),
            "mujoco": mujoco.__version__, "command": "python docs/generate.py --measure"}
    (results / "studies.json").write_text(json.dumps({"meta": meta, "cases": cases}, indent=1) + "\n")


def _studies() -> dict:
    return json.loads((RESULTS / "studies.json").read_text())


def _mm(x: float | None) -> str:
    """A length in the unit that reads best: mm below 1 cm, cm below 1 m, else m."""
    if x is None:
        return "—"
    if x < 0.01:
        return f"{x * 1000:.1f} mm"
    if x < 1.0:
        return f"{x * 100:.1f} cm"
    return f"{x:.2f} m"


def _contacts(rec: dict | None) -> str:
    if not rec or not rec.get("ticks"):
        return "none"
    pairs = ", ".join("–".join(p) for p in rec["pairs"])
    return f"{rec['ticks']} ticks from {rec['first_t']:.2f} s ({pairs})"


def study_row(c: dict) -> str:
    p = c["physics"]
    label = f"`{c['scenario']}`" + (f" `--set {' '.join(c['overrides'])}`" if c["overrides"] else "")
    energy = f"{p['wheel_energy']:.1f}" if p.get("wheel_energy") is not None else "—"
    obst = _contacts(p.get("obstacle_contacts")) if "obstacle_contacts" in p else "—"
    return (f"| {label} | {_mm(c['deviation_rms'])} / {_mm(c['deviation_max'])} ({c['worst_robot']}) | "
            f"{_contacts(p.get('robot_contacts'))} | {obst} | {energy} |")


def studies_block() -> str:
    data = _studies()
    lines = ["| scenario | kinematic → physics: worst robot's position deviation, RMS / max | robot–robot contacts "
             "(physics) | obstacle contacts (physics) | wheel energy (J) |", "|---|---|---|---|---|"]
    lines += [study_row(c) for c in data["cases"]]
    m = data["meta"]
    lines += ["", f"Measured {m['date']} on {m['machine']}, MuJoCo {m['mujoco']} (`{m['command']}`)."]
    return "\n".join(lines) + "\n"


def studies_notes_block() -> str:
    """The bundled studies and the first sentence of each one's `notes`."""
    from mjformation import api
    from mjformation.resources import bundled_scenarios

    lines = ["| scenario | what it is (the first sentence of its `notes`) |", "|---|---|"]
    for name in bundled_scenarios():
        if name.startswith("studies/"):
            notes = " ".join(api.load(name).notes.split())
            first = re.split(r"(?<=[a-z0-9)])\. ", notes, maxsplit=1)[0].rstrip(".")
            lines.append(f"| `{name}` | {first}. |")
    return "\n".join(lines) + "\n"


def table1_block() -> str:
    """docs/results/table1.md as `mjformation table1` wrote it, its headings two levels down."""
    text = (RESULTS / "table1.md").read_text()
    text = "\n".join(line for line in text.splitlines() if not line.startswith("Runs: "))  # a temporary path
    text = text.replace("∫|τω|", "∫\\|τω\\|")  # the bars of |τω| inside a table cell
    text = re.sub(r"^(#+) ", lambda m: "#" * (len(m.group(1)) + 2) + " ", text, flags=re.M)
    return text.rstrip() + "\n"


def paper_claims_block() -> str:
    """The verdicts on the paper's claims that `mjformation table1` writes (docs/results/table1.md)."""
    text = (RESULTS / "table1.md").read_text()
    claims = text.split("Measured against the paper's claims:", 1)[1].split("\n## ", 1)[0]
    return "\n".join(line for line in claims.strip().splitlines() if line.startswith("- ")) + "\n"


def readme_numbers_block() -> str:
    """The README's few numbers: what changes between the backends on the paper's scenarios."""
    by = {c["label"]: c for c in _studies()["cases"]}
    lines = ["| scenario | kinematic → physics: worst robot's deviation, RMS | robot–robot contacts on physics |",
             "|---|---|---|"]
    for label in ("paper_example1_consensus", "paper_example2_consensus", "paper_example2_lphi",
                  "paper_example2_lphi_apart", "paper_example2_lphi_safe"):
        c = by[label]
        lines.append(f"| `{label}` | {_mm(c['deviation_rms'])} | {_contacts(c['physics'].get('robot_contacts'))} |")
    return "\n".join(lines) + "\n"


BLOCKS = {
    "schema": schema_block,
    "presets": presets_block,
    "example1-yaml": example1_yaml_block,
    "cli": cli_block,
    "arrays": arrays_block,
    "studies": studies_block,
    "studies-notes": studies_notes_block,
    "table1": table1_block,
    "readme-numbers": readme_numbers_block,
    "paper-claims": paper_claims_block,
}

# ---------------------------------------------------------------------------------------------------
# files


def documents() -> list[Path]:
    """README.md and the pages of docs/ (not the measurements in docs/results/, which are not pages)."""
    return [ROOT / "README.md"] + sorted(p for p in (ROOT / "docs").rglob("*.md")
                                         if "results" not in p.relative_to(ROOT / "docs").parts[:-1])


def regenerate(text: str, cache: dict) -> str:
    def fill(m):
        name = m.group("name")
        if name not in BLOCKS:
            raise SystemExit(f"error: unknown generated block {name!r} (known: {', '.join(BLOCKS)})")
        if name not in cache:
            cache[name] = BLOCKS[name]()
        return f"<!-- generated: {name} -->\n{cache[name]}<!-- end generated: {name} -->"

    return MARKER.sub(fill, text)


def stale() -> list[str]:
    """`file: block` for every generated block that differs from what would be written now."""
    cache: dict = {}
    out = []
    for path in documents():
        text = path.read_text(encoding="utf-8")
        new = regenerate(text, cache)
        if new != text:
            old_blocks = {m.group("name"): m.group("body") for m in MARKER.finditer(text)}
            new_blocks = {m.group("name"): m.group("body") for m in MARKER.finditer(new)}
            out += [f"{path.relative_to(ROOT)}: {n}" for n in new_blocks if new_blocks[n] != old_blocks.get(n)]
    return out


def write_all() -> list[Path]:
    cache: dict = {}
    changed = []
    for path in documents():
        text = path.read_text(encoding="utf-8")
        new = regenerate(text, cache)
        if new != text:
            path.write_text(new, encoding="utf-8")
            changed.append(path)
    return changed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--check", action="store_true", help="exit 1 if a generated block is out of date")
    mode.add_argument("--measure", action="store_true", help="re-run the measurements first (minutes)")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    if args.check:
        bad = stale()
        for line in bad:
            print(f"out of date: {line} (run: python docs/generate.py)")
        return 1 if bad else 0
    if args.measure:
        measure()
    for path in write_all():
        print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
