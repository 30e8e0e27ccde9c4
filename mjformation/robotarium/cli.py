"""`mjformation robotarium SCRIPT.py [options] [-- SCRIPT_ARGS]`: arguments, output and exit codes.

    mjformation robotarium consensus.py                      # physics, runs/<script>/physics/<stamp>/
    mjformation robotarium consensus.py --backend both --out reports/consensus   # + comparison
    mjformation robotarium go_to_pose.py --set arena=walls --set physics.friction=0.5 -- --fast

Exit codes (SPEC §8.2): 0 the script ran to its end; 2 invalid input, or the script failed before
its first step() (one `error:` line naming SCRIPT:LINE, nothing written); 3 the script failed (or
the physics diverged) after it (partial results written, status diverged); 130 / 143 SIGINT /
SIGTERM (partial results written, status interrupted; nothing if no step() ran yet).
With `--backend both` the script runs on kinematic, then physics, into OUT/kinematic and
OUT/physics, and OUT gets comparison.json and report.md (physics vs kinematic of the same script).
"""

from __future__ import annotations

import re
import signal
import sys
from pathlib import Path

from .. import results
from ..schema import ScenarioError
from .. import signals
from .session import Settings, check_settings

EXIT_OK, EXIT_INPUT, EXIT_FAILED = 0, 2, 3
BACKENDS = ("physics", "kinematic", "both")


def add_arguments(sp) -> None:
    """The verb's arguments on parser `sp`; what follows `--` becomes `script_args` (the script's
    sys.argv[1:]), whatever it looks like, wherever the options stand."""
    sp.usage = ("%(prog)s SCRIPT.py [--backend physics|kinematic|both] [--out DIR] [--overwrite] [--render] "
                "[--seed N] [--set KEY=VALUE ...] [-- SCRIPT_ARGS ...]")
    sp.add_argument("script", metavar="SCRIPT.py", help="a Robotarium (rps) script, unmodified; "
                    "arguments for it follow -- (SCRIPT.py [options] -- ARGS)")
    sp.add_argument("--backend", choices=BACKENDS, default="physics",
                    help="physics (default), kinematic, or both (a physics vs kinematic report)")
    sp.add_argument("--out", metavar="DIR", help="run directory (both: report directory); default "
                    "runs/<script>/<backend>/<stamp>/ (both: reports/<script>/)")
    sp.add_argument("--overwrite", action="store_true", help="replace results already in --out")
    sp.add_argument("--render", action="store_true", help="render video.mp4 with the arena after the run")
    sp.add_argument("--seed", type=int, default=0, help="seed of numpy.random, random and the sensor noise (default 0)")
    sp.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="arena=open|walls, max_time=SECONDS, name=NAME, or any scenario key "
                         "(physics.friction=0.5, limits=none, physics.sensing=odometry, ...)")
    parse = sp.parse_known_args

    def parse_known_args(args=None, namespace=None):
        args = list(sys.argv[1:] if args is None else args)
        tail = []
        if "--" in args:
            cut = args.index("--")
            args, tail = args[:cut], args[cut + 1:]
        namespace, extra = parse(args, namespace)
        namespace.script_args = tail
        return namespace, extra

    sp.parse_known_args = parse_known_args  # the parent parser hands the verb's arguments here


def script_name(path: Path) -> str:
    """A scenario name from the script's file name ([A-Za-z0-9_-]+)."""
    name = re.sub(r"[^A-Za-z0-9_-]+", "-", path.stem).strip("-")
    return name or "robotarium"


def _error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return EXIT_INPUT


def run_cli(args) -> int:
    script = Path(args.script)
    if not script.is_file():
        return _error(f"{script}: no such script file")
    if script.suffix != ".py":
        return _error(f"{script}: expected a Python script (.py)")
    if args.seed < 0:
        return _error(f"--seed: must be a non-negative integer, got {args.seed}")
    try:
        settings = Settings.from_sets(args.sets, name=script_name(script))
        check_settings(settings)
        if args.backend == "both":
            return _run_both(script, args, settings)
        target = results.plan(settings.name, args.backend, args.out, args.overwrite)
    except (ScenarioError, results.RunDirError) as exc:
        return _error(str(exc))
    code, path = _run_one(script, args, settings, args.backend, target)
    if code == EXIT_OK and args.render:
        code = _render(path, args.backend)
    return code


def _run_one(script: Path, args, settings: Settings, backend: str, target) -> tuple[int, Path | None]:
    """Run the script on one backend and write its directory; returns (exit code, run directory)."""
    from .output import write
    from .runner import run_script

    try:
        run = run_script(script, args.script_args, backend, args.seed, settings)
    except (ScenarioError, results.RunDirError) as exc:  # not reached through the script: our own setup
        return _error(str(exc)), None
    r = run.robotarium
    if run.instances > 1:
        return _error(f"{script.name} created {run.instances} Robotarium objects; mjformation runs one per script"), None
    if not run.stepped:
        if run.outcome == "interrupted":
            print("interrupted before the script's first step(): nothing written", file=sys.stderr)
            return 128 + int(run.signum or signal.SIGINT), None
        if run.outcome == "failed":
            return _error(run.error), None
        what = "never created a Robotarium" if r is None else "never called step()"
        return _error(f"{script.name} ran to its end but {what}: there is nothing to simulate"), None
    session = r._session
    if run.outcome == "interrupted":
        status, error = "interrupted", None
    elif run.outcome == "failed":
        status, error = "diverged", session.error or run.error
    else:
        status, error = "complete", None
    with signals.protected() as block:  # a signal while the directory is written must not lose it
        path = write(r.result(status, error), target, r.robotarium_metrics())
        late = block.take()
    print(path)
    if late is not None and status == "complete":
        print(f"interrupted after the script completed; results in {path}", file=sys.stderr)
        return 128 + int(late), path
    if status == "interrupted":
        print(f"interrupted at t={r.iterations * r.time_step:.2f} s; partial results in {path}", file=sys.stderr)
        return 128 + int(run.signum or signal.SIGINT), path
    if status == "diverged":
        print(f"error: {error}; partial results in {path}", file=sys.stderr)
        return EXIT_FAILED, path
    return EXIT_OK, path


def _render(path: Path, backend: str) -> int:
    from .video import render

    try:
        video = render(path, ghosts="auto" if backend == "physics" else None)
    except Exception as exc:  # noqa: BLE001 - the results are safe: say how to render them later
        print(f"error: rendering failed ({type(exc).__name__}: {exc}); the results are complete in {path}",
              file=sys.stderr)
        return EXIT_INPUT
    print(video)
    return EXIT_OK


def _run_both(script: Path, args, settings: Settings) -> int:
    out = Path(args.out) if args.out else Path("reports") / settings.name
    targets = {b: results.plan(settings.name, b, out / b, args.overwrite) for b in ("kinematic", "physics")}
    for f in ("report.md", "comparison.json"):
        if (out / f).exists() and not args.overwrite:
            raise results.RunDirError(f"{out / f}: exists (use --overwrite to replace it)")
    paths = {}
    for b in ("kinematic", "physics"):
        code, paths[b] = _run_one(script, args, settings, b, targets[b])
        if code != EXIT_OK:
            return code
    from .compare import write_comparison

    report = write_comparison(paths["kinematic"], paths["physics"], out, script.name)
    print(report)
    if args.render:
        return _render(paths["physics"], "physics")
    return EXIT_OK

