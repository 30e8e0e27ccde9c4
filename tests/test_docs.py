"""The documentation: the site builds with warnings as errors, its generated parts are what the code
and the committed measurements say, it cites no file a user lacks, and every command and code block
of README.md and docs/ runs (shortened as docs/contributing-docs.md documents)."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
FENCE = re.compile(r"^```(?P<lang>[a-z]*)\n(?P<body>.*?)^```$", re.S | re.M)
MARK = re.compile(r"<!-- (?P<kind>not-run|tested-by): (?P<what>.+?) -->\s*$")
SHORT = "duration=0.5"  # the documented substitution: every scenario run is half a second
ROBOTARIUM_ITERATIONS = "15"


def generator():
    spec = importlib.util.spec_from_file_location("docs_generate", DOCS / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def pages() -> list[Path]:
    """README.md and every published page."""
    return generator().documents()


def blocks(path: Path) -> list[dict]:
    """The fenced blocks of a page: language, body, and the marker on the line before, if any."""
    text = path.read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        before = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        mark = MARK.search(before)
        out.append({"lang": m.group("lang"), "body": m.group("body"), "line": text[:m.start()].count("\n") + 1,
                    "mark": (mark.group("kind"), mark.group("what")) if mark else None})
    return out


def commands(body: str) -> list[list[str]]:
    """The commands of a bash block as argument lists: continuations joined, comments dropped."""
    out = []
    for line in body.replace("\\\n", " ").splitlines():
        args = shlex.split(line, comments=True)
        if args:
            out.append(args)
    return out


def shortened(args: list[str]) -> list[str]:
    """A documented `mjformation` command as the suite runs it: the verb's arguments, shorter runs."""
    if args[0] not in ("mjformation", ".venv/bin/mjformation"):
        raise AssertionError(f"a command the suite does not know how to run: {shlex.join(args)}")
    args = args[1:]
    if args[0] in ("run", "compare", "sweep"):
        args = [*args, "--set", SHORT]
    elif args[0] == "robotarium":
        script_args = args.index("--") if "--" in args else len(args)
        args = [*args[:script_args], "--", ROBOTARIUM_ITERATIONS]
    return args


def _mjformation(argv: list[str], cwd: Path, what: str) -> None:
    """One command in this process (as `python -m mjformation` would run it, without starting an
    interpreter and importing MuJoCo again for each of the docs' commands)."""
    from mjformation import cli

    out, err = io.StringIO(), io.StringIO()
    old = Path.cwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main(argv, program=False)
    finally:
        os.chdir(old)
    assert code == 0, f"{what}: mjformation {shlex.join(argv)} exited {code}\n{err.getvalue()[-3000:]}"


def _env() -> dict:
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def _workdir(tmp_path: Path) -> Path:
    for name in ("scenarios", "examples", "bench"):
        (tmp_path / name).symlink_to(ROOT / name)
    return tmp_path


def _run(args, cwd, what):
    proc = subprocess.run(args, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{what}: {shlex.join(args)} exited {proc.returncode}\n{proc.stderr[-3000:]}"
    return proc


# ---------------------------------------------------------------------------------------------------


def test_the_site_builds_with_warnings_as_errors(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                          cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    for page in ("index.html", "model/index.html", "api/index.html", "results/index.html", "scenarios/index.html"):
        assert (tmp_path / "site" / page).is_file(), page
    api = (tmp_path / "site/api/index.html").read_text(encoding="utf-8")
    assert "load_run" in api and "render_run" in api  # the reference is rendered from the docstrings


def test_generated_blocks_are_what_the_code_and_the_measurements_say():
    gen = generator()
    assert gen.stale() == [], "run: python docs/generate.py"
    for path in pages():  # every marker names a known block, and each block appears somewhere
        for m in re.finditer(r"<!-- generated: ([a-z0-9-]+) -->", path.read_text(encoding="utf-8")):
            assert m.group(1) in gen.BLOCKS, f"{path}: unknown block {m.group(1)}"
    used = {m.group(1) for p in pages() for m in re.finditer(r"<!-- generated: ([a-z0-9-]+) -->", p.read_text())}
    assert used == set(gen.BLOCKS)


def test_a_stale_block_is_detected(tmp_path, monkeypatch):
    gen = generator()
    page = tmp_path / "page.md"
    page.write_text("x\n<!-- generated: presets -->\nold table\n<!-- end generated: presets -->\n")
    monkeypatch.setattr(gen, "documents", lambda: [page])
    monkeypatch.setattr(gen, "ROOT", tmp_path)
    assert gen.stale() == ["page.md: presets"]
    gen.write_all()
    assert gen.stale() == [] and "| `p3dx` |" in page.read_text()


def test_the_schema_on_the_scenarios_page_is_the_command_output():
    out = subprocess.run([sys.executable, "-m", "mjformation", "schema"], env=_env(), capture_output=True, text=True,
                         check=True).stdout
    assert out.rstrip() in (DOCS / "scenarios.md").read_text(encoding="utf-8")


def test_the_measurement_of_a_case_gives_what_the_tables_render():
    """`--measure`'s per-scenario step, on a half-second run: its record renders as a table row."""
    gen = generator()
    case = gen.measure_case("studies/obstacle_field_lphi", ["duration=0.5", "safety=null"])
    row = gen.study_row(case)
    assert row.startswith("| `studies/obstacle_field_lphi` `--set duration=0.5 safety=null` |")
    assert case["physics"]["status"] == "complete" and case["worst_robot"] in ("L", "F1", "F2")


def test_the_studies_table_holds_the_measured_contacts():
    """Contacts and deviations in the committed table are those of docs/results/studies.json."""
    gen = generator()
    by = {c["label"]: c for c in gen._studies()["cases"]}
    lphi = by["studies/obstacle_field_lphi safety=null"]["physics"]
    text = (DOCS / "results.md").read_text(encoding="utf-8")
    assert f"{lphi['obstacle_contacts']['ticks']} ticks from" in text
    assert by["studies/obstacle_field_lphi"]["physics"]["obstacle_contacts"]["ticks"] == 0


def test_nothing_cites_files_a_user_does_not_have():
    """No ../shared/, no SPEC.md, no 'SPEC §N' in what users read: README, docs, the schema output,
    the scenario notes, Table 1's output and the controller docstring users copy."""
    from mjformation.controllers import user

    texts = {str(p.relative_to(ROOT)): p.read_text(encoding="utf-8") for p in pages()}
    for d in ("scenarios", "examples"):
        texts |= {str(p.relative_to(ROOT)): p.read_text(encoding="utf-8") for p in (ROOT / d).rglob("*")
                  if p.is_file() and p.suffix in (".yaml", ".py", ".md")}
    texts["docs/results/table1.md"] = (DOCS / "results/table1.md").read_text(encoding="utf-8")
    texts["mjformation schema"] = subprocess.run([sys.executable, "-m", "mjformation", "schema"], env=_env(),
                                                 capture_output=True, text=True, check=True).stdout
    texts["mjformation.controllers.user"] = user.__doc__
    for name, text in texts.items():
        assert not re.search(r"\.\./shared|shared/paper|SPEC\.md|SPEC §|SPEC section", text), name
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    for name in tracked:  # nowhere in the package, tests or benchmarks either
        path = ROOT / name
        if path.suffix in (".py", ".md", ".yaml", ".toml") and path != Path(__file__) and path.is_file():
            assert "../shared" not in path.read_text(encoding="utf-8", errors="replace"), name


def test_readme_set_up_commands():
    """The test command is .ci/run's last line, verbatim; the main job's install line ends in a run."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    setup = [b["body"].strip() for b in blocks(ROOT / "README.md") if b["body"].startswith("python3 -m venv")]
    assert len(setup) == 2
    main_job, tests = setup
    ci_lines = [ln for ln in (ROOT / ".ci/run").read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert ci_lines[-1] == tests
    assert main_job.startswith("python3 -m venv .venv && .venv/bin/pip install -e . && .venv/bin/mjformation run ")
    assert "source .venv/bin/activate" in readme


def test_readme_main_job_writes_plots_video_and_the_renders_copy(tmp_path):
    main_job = next(b["body"] for b in blocks(ROOT / "README.md") if b["body"].startswith("python3 -m venv"))
    run = shlex.split(main_job.split("&&")[-1])
    cwd = _workdir(tmp_path)
    _mjformation(shortened(run), cwd, "README main job")
    run_dir = cwd / "runs/paper-example-1/physics/latest"
    assert (run_dir / "results.npz").is_file() and (run_dir / "video.mp4").is_file()
    assert any((run_dir / "plots").glob("*.png"))
    assert list((cwd / "renders").glob("paper-example-1-physics-*.mp4"))


def _runnable_pages():
    return [p for p in pages() if any(b["lang"] in ("bash", "python") and b["mark"] is None for b in blocks(p))]


_DONE: set[str] = set()  # commands already run identically on an earlier page of this session


@pytest.mark.parametrize("page", _runnable_pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_command_and_code_block_of_the_page_runs(page, tmp_path):
    cwd = _workdir(tmp_path)
    for b in blocks(page):
        where = f"{page.relative_to(ROOT)}:{b['line']}"
        if b["lang"] not in ("bash", "python"):
            continue
        if b["mark"] is not None:
            kind, what = b["mark"]
            if kind == "tested-by":
                for name in what.split():
                    assert (ROOT / name).is_file(), f"{where}: {name} does not exist"
                    assert page.name in (ROOT / name).read_text(encoding="utf-8"), f"{where}: {name} does not read it"
            continue
        if b["lang"] == "python":
            _run([sys.executable, "-c", b["body"]], cwd, where)
            continue
        for args in commands(b["body"]):
            key = shlex.join(args)
            if key in _DONE:
                continue
            _mjformation(shortened(args), cwd, where)
            _DONE.add(key)


def test_every_unrun_block_says_why():
    for page in pages():
        for b in blocks(page):
            if b["mark"] is not None:
                assert len(b["mark"][1].strip()) > 5, f"{page}:{b['line']}"
            if b["lang"] not in ("bash", "python", "yaml", "text", "console", "toml"):
                raise AssertionError(f"{page}:{b['line']}: a block without a language ({b['lang']!r})")
