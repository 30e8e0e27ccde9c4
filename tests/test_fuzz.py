"""Scenario fuzzing: mutated shipped scenarios through `validate` and a short `run`.

Every shipped scenario (scenarios/*.yaml, scenarios/studies/*.yaml) is cut to 0.05 s and mutated:
dropped and misspelt keys, wrong types, NaN/inf (strings, YAML `.nan`/`.inf`), zero and negative
times, physics timesteps that do not divide control_dt, duplicate and unknown robot names,
overlapping starts, deep nesting, huge numbers and strings, broken YAML, bad `--set`s. Each case goes
through `mjformation.cli.main` in-process (`validate`, then `run` with `--out`), and must end with
exit 0 (a complete run directory), 2 (exactly one `error:` line on stderr and nothing written) or 3
(a diverged run, written with `status: diverged`); an exception escaping `main` is a bug. A few
cases run in a real `python -m mjformation` subprocess to prove stderr carries no traceback.

Cases of their own below cover the inputs that must be refused rather than run: overflowing numbers
and times, negative seeds, unbounded tick counts and latencies, absurd timesteps, deep YAML and
enormous fleets.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import os
import random
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import yaml

from mjformation.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parent))
from helpers import ROOT, run_cli  # noqa: E402

SEED = 20260613
N_CASES = 340
DURATION = 0.05
BASE_FILES = sorted((ROOT / "scenarios").glob("*.yaml")) + sorted((ROOT / "scenarios" / "studies").glob("*.yaml"))

class Text(str):
    """A raw YAML text payload (written as is), as opposed to data to dump."""


@dataclass
class Case:
    label: str
    payload: object  # plain data, or Text
    sets: list = field(default_factory=list)
    backend: str = "kinematic"


# --- mutations ------------------------------------------------------------------------------------


def _nodes(obj, path=()):
    """Every (path, value) in nested data; paths are tuples of keys / indices."""
    yield path, obj
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _nodes(v, path + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _nodes(v, path + (i,))


def _get(obj, path):
    for p in path:
        obj = obj[p]
    return obj


def _set(obj, path, value):
    _get(obj, path[:-1])[path[-1]] = value


def _typo(rng, word: str) -> str:
    word = str(word)
    ops = ["swap", "drop", "add", "case"] if len(word) > 1 else ["add"]
    op = rng.choice(ops)
    i = rng.randrange(max(1, len(word) - 1))
    if op == "swap":
        return word[:i] + word[i + 1] + word[i] + word[i + 2:]
    if op == "drop":
        return word[:i] + word[i + 1:]
    if op == "case":
        return word.upper() if word != word.upper() else word.lower() + "x"
    return word[:i] + rng.choice("aeiouxz_") + word[i:]


BAD_VALUES = ["abc", "", [1, 2], [], {"a": 1}, {}, True, False, None, 0, -1, 1.5, 1e308, -1e308,
              "nan", "inf", "-inf", "1e999", "pi/0", "0/0", "2**10", "__import__('os')", "1+", "pi*pi*pi",
              float("nan"), float("inf"), -float("inf"), [[1, 2], [3]], "x" * 300, 2**63, -(2**63)]
NONFINITE = ["nan", "NaN", "inf", "-inf", "Infinity", "1e999", "-1e999", "1e308*10", "pi/0", "0/0",
             float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 1.7976931348623157e308, 5e-324]


def m_drop_key(rng, d):
    keys = [p for p, _ in _nodes(d) if p and isinstance(_get(d, p[:-1]), dict)]
    p = rng.choice(keys)
    del _get(d, p[:-1])[p[-1]]
    return f"drop {'.'.join(map(str, p))}"


def m_rename_key(rng, d):
    keys = [p for p, _ in _nodes(d) if p and isinstance(_get(d, p[:-1]), dict)]
    p = rng.choice(keys)
    parent = _get(d, p[:-1])
    new = _typo(rng, p[-1])
    parent[new] = parent.pop(p[-1])
    return f"rename {'.'.join(map(str, p))}->{new}"


def m_wrong_type(rng, d):
    p = rng.choice([p for p, _ in _nodes(d) if p])
    _set(d, p, copy.deepcopy(rng.choice(BAD_VALUES)))
    return f"wrong-type {'.'.join(map(str, p))}"


def m_nonfinite(rng, d):
    nums = [p for p, v in _nodes(d) if p and isinstance(v, (int, float)) and not isinstance(v, bool)]
    nums += [p for p, v in _nodes(d) if p and isinstance(v, str) and "pi" in v]
    p = rng.choice(nums)
    _set(d, p, rng.choice(NONFINITE))
    return f"nonfinite {'.'.join(map(str, p))}"


def m_time(rng, d):
    key = rng.choice(["duration", "control_dt"])
    values = {"duration": [0, -1, -0.05, 1e-300, 0.055, 0.0501, "pi/100", 1e-9, "0.01*5", 0.1],
              "control_dt": [0, -0.01, 0.003, 0.05, 0.1, 0.025, 1e-300, "pi", 0.0125, 0.005]}[key]
    d[key] = rng.choice(values)
    return f"time {key}={d[key]}"


def m_physics_timestep(rng, d):
    d.setdefault("physics", {})
    if not isinstance(d["physics"], dict):
        d["physics"] = {}
    d["physics"]["timestep"] = rng.choice([0.003, 0, -0.002, 0.02, 0.0025, 0.01, 0.004, "pi/1000", 0.0011])
    return f"physics.timestep={d['physics']['timestep']}"


def m_duplicate_robot(rng, d):
    rs = d["robots"]
    i, j = rng.sample(range(len(rs)), 2)
    rs[j]["name"] = rs[i]["name"]
    return f"duplicate robot {rs[i]['name']}"


def _name_slots(d):
    slots = [("leader", "robot")]
    g = d.get("graph")
    if isinstance(g, dict) and isinstance(g.get("edges"), list):
        slots += [("graph", "edges", i, j) for i in range(len(g["edges"])) for j in (0, 1)]
    c = d.get("controller")
    if isinstance(c, dict) and isinstance(c.get("pairs"), list):
        slots += [("controller", "pairs", i, k) for i in range(len(c["pairs"])) for k in ("follower", "leader")]
    return slots


def m_unknown_robot(rng, d):
    slot = rng.choice(_name_slots(d))
    name = rng.choice(["Nobody", "l0", "F9", "F1 ", "", "F1\n"]) if rng.random() < 0.7 else _typo(rng, _get(d, slot))
    _set(d, slot, name)
    return f"unknown robot {'.'.join(map(str, slot))}={name!r}"


def m_self_or_leader_edge(rng, d):
    names = [r["name"] for r in d["robots"]]
    lead = d["leader"]["robot"]
    if "graph" in d:
        d["graph"]["edges"].append(rng.choice([[names[1], lead], [names[1], names[1]], [lead, lead]]))
        return "edge into the leader / self-loop"
    d["controller"]["pairs"].append({"follower": rng.choice(names), "leader": rng.choice(names), "distance": 1.0,
                                     "angle": 0.0})
    return "extra pair"


def m_overlap(rng, d):
    rs = d["robots"]
    i, j = rng.sample(range(len(rs)), 2)
    x, y, th = rs[i]["pose"]
    rs[j]["pose"] = [x, y, th] if rng.random() < 0.5 else [x, f"{y} + 0.1" if isinstance(y, (int, float)) else y, 0]
    return f"overlap {rs[j]['name']} on {rs[i]['name']}"


def m_huge_number(rng, d):
    nums = [p for p, v in _nodes(d) if p and isinstance(v, (int, float)) and not isinstance(v, bool)]
    p = rng.choice(nums)
    _set(d, p, rng.choice([1e308, -1e308, 1e300, 1e30, -1e30, 1e-300, 2**62, 1e15]))
    return f"huge {'.'.join(map(str, p))}={_get(d, p)}"


def m_huge_string(rng, d):
    strs = [p for p, v in _nodes(d) if p and isinstance(v, str)]
    p = rng.choice(strs)
    _set(d, p, rng.choice(["A", "x", "é", "F1"]) * rng.choice([300, 5000, 100_000]))
    return f"huge string {'.'.join(map(str, p))}"


def m_list(rng, d):
    lists = [p for p, v in _nodes(d) if p and isinstance(v, list) and v]
    p = rng.choice(lists)
    lst = _get(d, p)
    op = rng.choice(["empty", "drop", "dup", "extra"])
    if op == "empty":
        lst.clear()
    elif op == "drop":
        lst.pop(rng.randrange(len(lst)))
    elif op == "dup":
        lst.append(copy.deepcopy(rng.choice(lst)))
    else:
        lst.append(rng.choice([0, "x", None, [0, 0, 0], {"name": "Z9", "pose": [9, 9, 0]}]))
    return f"list {op} {'.'.join(map(str, p))}"


def m_unknown_key(rng, d):
    dicts = [p for p, v in _nodes(d) if isinstance(v, dict)]
    p = rng.choice(dicts)
    _get(d, p)[rng.choice(["extra", "Duration", "k_headin", "plugins_x", 1, None])] = 1
    return f"unknown key under {'.'.join(map(str, p)) or '<top>'}"


def m_communication(rng, d):
    names = [r["name"] for r in d["robots"]]
    d["communication"] = rng.choice([
        {"loss": rng.choice([0.1, 1.0, 1.5, -0.1, "nan"])},
        {"delay": rng.choice([0.01, 0.015, -0.01, 0.04, 1.0])},
        {"jitter": rng.choice([0.02, 0.005, 0.5])},
        {"burst": {"p_enter": 0.5, "p_exit": rng.choice([0, 0.5, 2])}},
        {"failures": [[names[0], names[1], 0, rng.choice([0.02, -1, 0, "x"])]]},
        {"failures": [["Nobody", names[1], 0, 1]]},
        {"failures": [[names[1], names[0], 0, 1]]},
        {"loss": 0.3, "delay": 0.02, "jitter": 0.01},
        "perfect", [], None,
    ])
    return f"communication {d['communication']!r:.60}"


def m_physics_keys(rng, d):
    ph = d.setdefault("physics", {})
    if not isinstance(ph, dict):
        ph = d["physics"] = {}
    names = [r["name"] for r in d["robots"]]
    key, value = rng.choice([
        ("friction", rng.choice([0, -1, 1e-9, 0.05, 1e3])),
        ("sensing", rng.choice(["odometry", "gps", 1, None])),
        ("pose_noise", rng.choice([0.01, -0.1, 1.0])),
        ("encoder_noise", rng.choice([0.1, -1])),
        ("latency_ticks", rng.choice([1, 3, -1, 1.5, "2"])),
        ("patches", rng.choice([[{"center": [0, 0], "size": [1, 1], "friction": 0.05}],
                                [{"center": [0, 0], "size": [0, 1], "friction": 0.05}], [{"center": [0, 0]}]])),
        ("overrides", rng.choice([{names[1]: {"payload": 5.0}}, {"Nobody": {"payload": 1.0}},
                                  {names[1]: {"wheel_radius_error": 0.6}}, {names[1]: {"motor_torque": 0}}])),
    ])
    ph[key] = value
    return f"physics.{key}={value!r:.40}"


def m_seed(rng, d):
    d["seed"] = rng.choice([1, 2**31, 2**64, 1.5, "x", None, True])
    return f"seed={d['seed']!r}"


def m_set(rng, d):
    names = [r["name"] for r in d["robots"]]
    return rng.choice([
        "robots.0.pose.0.x=1", "robots.99.pose=[0,0,0]", f"robots.{names[-1]}.pose=[0, 0, pi]", "=1", "duration",
        "robots..name=x", "controller=[", "robots=[]", "robots.-1.name=" + names[0], "a.b.c=1", "duration=",
        "controller.type=lphy", "controller.type=consensus", "limits=none", "limits=fast", "robot=burger",
        "robot=p3dz", "control_dt=0.02", f"robots.{names[1]}.speed=0.5", f"robots.{names[1]}.speed=5",
        "leader.reference={speed: 1, heading: 0}", "leader.inputs=[[0, 0.5, 0]]", "leader.inputs=[[1, 0.5, 0]]",
        "leader.inputs=[[0, 0.5, 0], [0.025, 0.5, 0.1]]", "leader.inputs=[[0, 0.5, 0], [0.0105, 0.5, 0.1]]",
        "leader.inputs=[]", "graph=null", "schema=2", "name=a/b", "name=" + "n" * 300, "notes=[1]",
    ]), "set"


def t_text(rng, text: str) -> tuple[str, str]:
    """Mutations of the YAML text itself."""
    op = rng.choice(["truncate", "nan", "inf", "tab", "dupkey", "tag", "alias", "deep", "byte", "bigint", "date",
                     "flowbreak", "bom", "document", "unhashable"])
    if op == "truncate":
        return op, text[: rng.randrange(1, len(text))]
    if op in ("nan", "inf"):
        tokens = [t for t in ("0.01", "1.0", "0.5", "0.0", "0.2", "1.5") if t in text]
        if not tokens:
            return op, text + "\nduration: .nan\n"
        return op, text.replace(rng.choice(tokens), rng.choice([".nan", ".NaN", ".inf", "-.inf", ".Inf"]), 1)
    if op == "tab":
        return op, text.replace("\n  ", "\n\t", 1)
    if op == "dupkey":
        return op, text + "\nseed: 3\nseed: 4\n"
    if op == "tag":
        return op, text + "\nextra: !!python/object:os.system 'true'\n"
    if op == "alias":
        return op, text.replace("seed:", "anchor: &a [1, 2]\nalias: *a\nseed:", 1)
    if op == "deep":
        depth = rng.choice([50, 500])
        return op, text.replace("seed: 0", "seed: " + "[" * depth + "]" * depth, 1)
    if op == "byte":
        i = rng.randrange(len(text))
        return op, text[:i] + rng.choice(["\x00", "\x07", "\ufffe", "{", "}", ":", "&", "*", "!", "%"]) + text[i:]
    if op == "bigint":
        return op, text.replace("seed: 0", "seed: " + "9" * rng.choice([30, 300, 5000]), 1)
    if op == "date":
        return op, text.replace("seed: 0", "seed: 2020-01-01", 1)
    if op == "flowbreak":
        return op, text.replace("]", "", 1)
    if op == "bom":
        return op, "\ufeff" + text
    if op == "document":
        return op, text + "\n---\nname: second\n"
    return op, text + "\n? [1, 2]\n: 3\n"


DATA_MUTATORS = [m_drop_key, m_rename_key, m_wrong_type, m_wrong_type, m_nonfinite, m_nonfinite, m_time,
                 m_physics_timestep, m_duplicate_robot, m_unknown_robot, m_unknown_robot, m_self_or_leader_edge,
                 m_overlap, m_huge_number, m_huge_string, m_list, m_unknown_key, m_communication, m_physics_keys,
                 m_seed]


def base_scenarios() -> list[tuple[str, dict]]:
    out = []
    for path in BASE_FILES:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
        data["duration"] = DURATION
        out.append((path.stem, data))
    return out


def make_cases(n: int = N_CASES, seed: int = SEED) -> list[Case]:
    rng = random.Random(seed)
    bases = base_scenarios()
    cases = []
    for i in range(n):
        stem, base = bases[i % len(bases)]
        d = copy.deepcopy(base)
        physics = False
        r = rng.random()
        if r < 0.12:
            op, text = t_text(rng, yaml.safe_dump(d, sort_keys=False))
            cases.append(Case(f"{stem}: text {op}", Text(text)))
            continue
        if r < 0.22:
            item, label = m_set(rng, d)
            cases.append(Case(f"{stem}: --set {item[:60]}", d, [item]))
            continue
        labels = []
        for _ in range(1 if rng.random() < 0.75 else 2):
            mut = rng.choice(DATA_MUTATORS)
            try:
                labels.append(mut(rng, d))
            except (KeyError, IndexError, TypeError, ValueError, AttributeError):
                labels.append(f"{mut.__name__} (n/a)")  # an earlier mutation removed what it needs
            physics |= mut in (m_physics_timestep, m_overlap, m_physics_keys)
        backend = "physics" if (physics and rng.random() < 0.5) or rng.random() < 0.04 else "kinematic"
        cases.append(Case(f"{stem}: {'; '.join(labels)}", d, [], backend))
    return cases


# --- running a case -------------------------------------------------------------------------------


def _write(case: Case, path: Path) -> None:
    if isinstance(case.payload, Text):
        path.write_text(case.payload, encoding="utf-8")
    else:
        path.write_text(yaml.safe_dump(case.payload, sort_keys=False, allow_unicode=True), encoding="utf-8")


def call_main(argv) -> tuple[object, str, str]:
    """main(argv) in-process with captured output: (rc or the escaping exception, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in argv])
        except SystemExit as exc:  # argparse
            rc = exc.code
        except BaseException as exc:  # noqa: BLE001 - any escape is a finding
            rc = exc
    return rc, out.getvalue(), err.getvalue()


def check_outcome(verb: str, rc, stderr: str, out_dir: Path | None) -> str | None:
    """None if the outcome obeys SPEC §8.2/§8.3, else what is wrong."""
    if isinstance(rc, BaseException):
        return f"exception {type(rc).__name__}: {rc}"
    allowed = (0, 2) if verb == "validate" else (0, 2, 3)
    if rc not in allowed:
        return f"exit {rc}"
    if "Traceback" in stderr:
        return "traceback on stderr"
    if rc == 2:
        lines = [ln for ln in stderr.splitlines() if ln.strip()]
        if len(lines) != 1 or not lines[0].startswith("error: "):
            return f"exit 2 without exactly one error line: {stderr[:300]!r}"
        if out_dir is not None and (out_dir.exists() or any(out_dir.parent.glob(f".{out_dir.name}*"))):
            return "exit 2 but something was written"
    if verb == "run" and rc in (0, 3):
        files = sorted(p.name for p in out_dir.iterdir()) if out_dir.is_dir() else []
        if not {"results.npz", "metrics.json", "scenario.yaml"} <= set(files):
            return f"run exit {rc} but the run directory holds {files}"
        m = json.loads((out_dir / "metrics.json").read_text(), parse_constant=lambda c: pytest.fail(c))
        want = "complete" if rc == 0 else "diverged"
        if m["status"] != want:
            return f"exit {rc} with status {m['status']}"
    return None


def run_case(case: Case, workdir: Path, i: int) -> dict:
    path = workdir / f"case{i:03d}.yaml"
    out_dir = workdir / f"out{i:03d}"
    _write(case, path)
    sets = [a for s in case.sets for a in ("--set", s)]
    record = {"case": i, "label": case.label, "backend": case.backend, "problems": [], "rc": {}}
    steps = [("validate", ["validate", "--quiet", path, *sets], None),
             ("run", ["run", path, "--out", out_dir, "--quiet", "--backend", case.backend, *sets], out_dir)]
    for verb, argv, out in steps:
        rc, _, err = call_main(argv)
        record["rc"][verb] = rc if not isinstance(rc, BaseException) else type(rc).__name__
        problem = check_outcome(verb, rc, err, out)
        if problem is not None:
            record["problems"].append(f"{verb}: {problem}")
            break
        if verb == "validate" and rc == 2 and i % 4:
            break  # invalid: `run` is checked on every fourth invalid case (it must refuse the same way)
    return record


@pytest.fixture(scope="module")
def fuzz_results(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("fuzz")
    cases = make_cases()
    start = time.perf_counter()
    cwd = os.getcwd()
    os.chdir(workdir)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory when it warns
    try:
        records = [run_case(c, workdir, i) for i, c in enumerate(cases)]
    finally:
        os.chdir(cwd)
    return cases, records, time.perf_counter() - start


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_fuzz_in_process(fuzz_results, record_property):
    cases, records, wall = fuzz_results
    n = len(records)
    by_rc: dict = {}
    for r in records:
        key = (r["rc"].get("validate"), r["rc"].get("run"))
        by_rc[key] = by_rc.get(key, 0) + 1
    print(f"fuzz: {n} cases in {wall:.1f} s; (validate, run) exit codes: {by_rc}")
    record_property("fuzz_cases", n)
    record_property("fuzz_wall_s", round(wall, 1))
    assert n >= 300
    bad = [r for r in records if r["problems"]]
    assert not bad, "\n".join(f"case {r['case']} [{r['backend']}] {r['label']}: {r['problems']}" for r in bad[:25])
    # the fuzz reaches every outcome: valid runs, refusals, and physics runs
    assert any(r["rc"].get("run") == 0 for r in records)
    assert sum(1 for r in records if r["rc"].get("validate") == 2) >= 100
    assert any(r["backend"] == "physics" and r["rc"].get("run") == 0 for r in records)


def test_fuzz_is_deterministic():
    a = [(c.label, c.payload if isinstance(c.payload, str) else yaml.safe_dump(c.payload)) for c in make_cases(40)]
    b = [(c.label, c.payload if isinstance(c.payload, str) else yaml.safe_dump(c.payload)) for c in make_cases(40)]
    assert a == b


def test_fuzz_subprocess_no_traceback(fuzz_results, tmp_path):
    """About ten clean in-process cases again through `python -m mjformation`: same exit, clean stderr."""
    cases, records, _ = fuzz_results
    clean = [r for r in records if not r["problems"]]
    picks = []
    for want in [(2, None), (2, 2), (0, 0), (0, 2), (0, 3)]:  # one of each outcome, then spread
        picks += [r for r in clean if (r["rc"].get("validate"), r["rc"].get("run")) == want][:2]
    picks += clean[:: max(1, len(clean) // 4)][:4]
    seen, chosen = set(), []
    for r in picks:
        if r["case"] not in seen:
            seen.add(r["case"])
            chosen.append(r)
    chosen = chosen[:12]
    assert len(chosen) >= 8
    for r in chosen:
        case = cases[r["case"]]
        path = tmp_path / f"s{r['case']}.yaml"
        _write(case, path)
        sets = [a for s in case.sets for a in ("--set", s)]
        verb = "run" if "run" in r["rc"] else "validate"
        out_dir = tmp_path / f"o{r['case']}"
        args = (["run", path, "--out", out_dir, "--quiet", "--backend", case.backend] if verb == "run"
                else ["validate", "--quiet", path]) + sets
        rc, _, err = run_cli(args, cwd=tmp_path)
        assert "Traceback" not in err, (case.label, err)
        assert rc == r["rc"][verb], (case.label, rc, r["rc"], err)
        problem = check_outcome(verb, rc, _strip_known_noise(err) if rc != 2 else err, out_dir if verb == "run" else None)
        assert problem is None, (case.label, problem, err)


def _strip_known_noise(err: str) -> str:
    return "\n".join(ln for ln in err.splitlines() if not ln.startswith("WARNING: Nan, Inf"))


# --- inputs that must be refused, one case each ------------------------------------------------


def _base_text(**changes) -> str:
    data = dict(base_scenarios()[0][1])
    data.update(changes)
    return yaml.safe_dump(data, sort_keys=False)


def _assert_refused(tmp_path, text: str, sets=(), verb="validate", backend="kinematic"):
    path = tmp_path / "s.yaml"
    path.write_text(text, encoding="utf-8")
    out_dir = tmp_path / "out"
    argv = (["validate", "--quiet", path] if verb == "validate"
            else ["run", path, "--out", out_dir, "--quiet", "--backend", backend])
    argv += [a for s in sets for a in ("--set", s)]
    rc, _, err = call_main(argv)
    problem = check_outcome(verb, rc, err, out_dir if verb == "run" else None)
    assert problem is None, problem
    assert rc == 2, (rc, err)


def test_bug_yaml_integer_too_large(tmp_path):
    _assert_refused(tmp_path, _base_text().replace(f"duration: {DURATION}", "duration: 1" + "0" * 400))


@pytest.mark.parametrize("item", ["duration=1e308", "communication={delay: 1e308}",
                                  "leader={robot: L0, inputs: [[0, 0.5, 0], [1e308, 0.5, 0]]}"])
def test_bug_time_overflow(tmp_path, item):
    _assert_refused(tmp_path, _base_text(), [item])


@pytest.mark.parametrize("items", [["duration=1e300"], ["duration=1e9"], ["control_dt=1e-12", "duration=1"]])
def test_bug_enormous_tick_count(tmp_path, items):
    _assert_refused(tmp_path, _base_text(), items, verb="run")


@pytest.mark.parametrize("backend,items", [("physics", ["seed=-1"]),
                                           ("kinematic", ["seed=-1", "communication={loss: 0.1}"])])
def test_bug_negative_seed(tmp_path, backend, items):
    _assert_refused(tmp_path, _base_text(), items, verb="run", backend=backend)


@pytest.mark.parametrize("ticks", ["1000000000000", "100000000000000000000000000000"])
def test_bug_huge_latency(tmp_path, ticks):
    _assert_refused(tmp_path, _base_text(), [f"physics.latency_ticks={ticks}"], verb="run", backend="physics")


def test_bug_tiny_physics_timestep(tmp_path):
    _assert_refused(tmp_path, _base_text(), ["physics.timestep=1e-300"], verb="run", backend="physics")


def test_bug_deep_yaml_nesting(tmp_path):
    _assert_refused(tmp_path, _base_text().replace("seed: 0", "seed: " + "[" * 5000 + "]" * 5000))


@pytest.mark.parametrize("where", ["file", "--set"])
def test_bug_yaml_integer_too_long_to_parse(tmp_path, where):
    big = "1" + "0" * 5000
    if where == "file":
        _assert_refused(tmp_path, _base_text().replace("seed: 0", f"seed: {big}"))
    else:
        _assert_refused(tmp_path, _base_text(), [f"seed={big}"])


@pytest.mark.slow
def test_bug_enormous_fleet_refused_or_run(tmp_path):
    """10^5 robots: within 4 GB either a clear exit-2 refusal or a complete 0.05 s run, never a
    traceback. (The timeout only guards against a hang: parsing the 5.5 MB file alone takes from
    seconds to minutes, depending on the machine and its YAML loader.)"""
    n = 100_000
    lines = ["schema: 1", "name: huge-fleet", "duration: 0.05", "control_dt: 0.01", "robots:",
             "- {name: L0, pose: [0, 0, 0]}"]
    lines += [f"- {{name: F{i}, pose: [{i}, 0, 0]}}" for i in range(1, n)]
    lines += ["leader: {robot: L0, reference: {speed: 1.0, heading: 0.5}}", "graph:", "  edges:"]
    lines += [f"  - [L0, F{i}]" for i in range(1, n)]
    lines += ["controller: {type: consensus}"]
    path = tmp_path / "huge.yaml"
    path.write_text("\n".join(lines) + "\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30)); "
            "from mjformation.cli import main; sys.exit(main(sys.argv[1:]))")
    try:
        proc = subprocess.run([sys.executable, "-c", code, "run", str(path), "--out", str(tmp_path / "o"), "--quiet"],
                              env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    except subprocess.TimeoutExpired:
        pytest.fail("10^5 robots: no answer within 600 s (a hang)")
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    if proc.returncode == 2:
        assert len(proc.stderr.strip().splitlines()) == 1 and proc.stderr.startswith("error:")
    else:
        assert proc.returncode == 0, proc.stderr[-2000:]
