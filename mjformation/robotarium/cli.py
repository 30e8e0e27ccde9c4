"""`mjformation robotarium SCRIPT.py [options] [-- SCRIPT_ARGS]`: arguments, output and exit codes.

    mjformation robotarium consensus.py                      # physics, runs/<script>/physics/<stamp>/
    mjformation robotarium consensus.py --backend both --out reports/consensus   # + comparison
    mjformation robotarium go_to_pose.py --set arena=walls --set physics.friction=0.5 -- --fast

Exit codes (SPEC §8.2, mjformation.command's): 0 the script ran to its end; 2 invalid input, or
the script failed before its first completed step() (its traceback if it raised an exception of
its own, then one `error:` line naming SCRIPT:LINE; nothing written); 3 it failed after that
(partial results written, status failed; status diverged when the physics diverged); 130 / 143
SIGINT / SIGTERM (partial results written, status interrupted; nothing if no step() ran yet).
A script that exits itself (sys.exit, os._exit) with status 0 ends the run as complete, with
another status as failed. Every output path is resolved before the script runs.
With `--backend both` the script runs on kinematic (checking, before it steps, what physics would
refuse), then physics, into OUT/kinematic and OUT/physics, and OUT gets comparison.json and
report.md (physics vs kinematic of the same script).
"""

from __future__ import annotations

import os
import re
import sys
import threading
from pathlib import Path

from .. import results, signals
from ..command import EXIT_DIVERGED, EXIT_INPUT, EXIT_OK
from ..schema import ScenarioError
from .session import Settings, check_settings

BACKENDS = ("physics", "kinematic", "both")
_EXIT = os._exit  # the process's own, not the one a running script sees (runner.py)
MAX_SEED = 2**32 - 1  # numpy.random.seed's range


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
    sp.add_argument("--seed", type=int, default=0, help="seed of numpy.random, random and the sensor noise "
                    "(0 to 2**32 - 1, default 0)")
    sp.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                    help="arena=open|walls, max_time=SECONDS, name=NAME, release=2.1|pypi, or any scenario key "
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


def check_script(script: Path) -> str | None:
    """Why `script` cannot be run (None if it can)."""
    if not script.exists():
        return f"{script}: no such script file"
    if script.is_dir():
        return f"{script}: is a directory, not a script file"
    if not script.is_file():
        return f"{script}: is not a regular file (a script is a .py file)"
    if script.suffix != ".py":
        return f"{script}: expected a Python script (.py)"
    return None


class Shown:
    """How printed paths are spelled: the user's absolute --out as it is, every other path relative
    to the working directory the command started in (the script may change it)."""

    def __init__(self, absolute: bool):
        self.cwd, self.absolute = Path.cwd(), absolute

    def __call__(self, path: Path) -> str:
        return str(path) if self.absolute else os.path.relpath(path, self.cwd)


def run_cli(args) -> tuple[int, list[str]]:
    """The verb: its exit code and the lines for stderr (mjformation.command prints them)."""
    script = Path(args.script)
    problem = check_script(script)
    if problem:
        return EXIT_INPUT, [f"error: {problem}"]
    if not 0 <= args.seed <= MAX_SEED:
        return EXIT_INPUT, [f"error: --seed: must be an integer from 0 to {MAX_SEED}, got {args.seed}"]
    shown = Shown(bool(args.out) and Path(args.out).is_absolute())
    out = Path(args.out).absolute() if args.out else None
    root = results.DEFAULT_ROOT.absolute()
    try:
        settings = Settings.from_sets(args.sets, name=script_name(script))
        check_settings(settings)
        if args.backend == "both":
            return _run_both(script, args, settings, out, shown)
        target = results.plan(settings.name, args.backend, out, args.overwrite, root=root)
    except (ScenarioError, results.RunDirError) as exc:
        return EXIT_INPUT, [f"error: {exc}"]
    code, lines, path = _run_one(script, args, settings, args.backend, target, shown)
    if code == EXIT_OK and args.render:
        code, more = _render(path, args.backend, shown)
        lines += more
    return code, lines


def _run_one(script: Path, args, settings: Settings, backend: str, target, shown: Shown,
             check_physics: bool = False) -> tuple[int, list[str], Path | None]:
    """Run the script on one backend and write its directory: (exit code, stderr lines, directory)."""
    from .runner import Hooks, run_script

    before = set(threading.enumerate())
    hooks = Hooks()
    if signals.program():  # a run the script will not let stop ends the process, with its results
        hooks.stop = lambda run: _stop_for_good(run, target, backend, shown)
    try:
        run = run_script(script, args.script_args, backend, args.seed, settings, hooks, check_physics)
    except (ScenarioError, results.RunDirError) as exc:  # not reached through the script: our own setup
        return EXIT_INPUT, [f"error: {exc}"], None
    if hooks.forked:  # a process the script forked: the run belongs to its parent
        _end_process(EXIT_OK if run.outcome == "finished" else 1, [])
    code, lines, path = _keep(run, target, backend, shown)
    left = [t for t in threading.enumerate() if t not in before and t.is_alive() and not t.daemon]
    if left and signals.program():
        names = ", ".join(t.name for t in left)
        _end_process(code, lines + [f"note: the script left {len(left)} thread(s) running ({names}); "
                                    "they end with the command"])
    return code, lines, path


def _keep(run, target, backend: str, shown: Shown) -> tuple[int, list[str], Path | None]:
    """Write what the script ran (if it stepped) and say how it ended: (exit code, lines, directory)."""
    r = run.robotarium
    trace = [run.trace] if run.trace else []
    if not run.stepped:
        if run.outcome == "interrupted":
            return (signals.exit_status(run.signum),
                    [signals.Interrupted(run.signum, "before the script's first step(): nothing written").message], None)
        if run.outcome == "failed":
            return EXIT_INPUT, trace + [f"error: {run.error}"], None
        what = "never created a Robotarium" if r is None else "never completed a step()"
        return EXIT_INPUT, [f"error: {run.script.name} ran to its end but {what}: there is nothing to simulate"], None
    session = r.session
    if run.outcome == "interrupted":
        status, error = "interrupted", None
    elif run.outcome == "failed" or (run.outcome == "exited" and run.exit_code != 0):
        status = "diverged" if session.status == "diverged" else "failed"
        error = session.error if status == "diverged" else run.error
    else:
        status, error = "complete", None
    with signals.protected() as block:  # a signal while the directory is written must not lose it
        path = Path(_write(r, status, error, target))
        late = block.take()
    print(shown(path), flush=True)
    where = shown(path)
    if late is not None and status == "complete":
        return signals.exit_status(late), [signals.Interrupted(late, f"after the script completed; results in {where}").message], path
    if status == "interrupted":
        stage = f"at t={r.iterations * r.TIME_STEP:.2f} s; partial results in {where}"
        return signals.exit_status(run.signum), [signals.Interrupted(run.signum, stage).message], path
    if status in ("diverged", "failed"):
        return EXIT_DIVERGED, trace + [f"error: {error}; partial results in {where}"], path
    return EXIT_OK, [], path


def _write(r, status: str, error: str | None, target) -> Path:
    from .output import write

    return write(r.result(status, error), target, r.robotarium_metrics())


def _stop_for_good(run, target, backend: str, shown: Shown):
    """Write the run's results and end the process. It runs where the script is (a signal handler,
    or the script's os._exit), so an exception escaping it would reach the script, whose bare
    `except:` could swallow it and go on stepping: whatever writing or printing raises (a closed
    stdout or stderr: BrokenPipeError), the process still ends, with the status the run's end
    gives (128 + signum for a signal, the script's own status for os._exit)."""
    if run.signum is not None:
        code = signals.exit_status(run.signum)
    else:
        code = run.exit_code if isinstance(run.exit_code, int) else 1
    try:
        code, lines = _keep(run, target, backend, shown)[:2]
        _end_process(code, lines)
    finally:
        _EXIT(code)


def _end_process(code: int, lines: list[str]):
    """End the process now with `code` after printing `lines` (a script that will not stop, a
    fork's child, threads the interpreter would wait for)."""
    for line in lines:
        print(line, file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    _EXIT(code)


def _render(path: Path, backend: str, shown: Shown) -> tuple[int, list[str]]:
    from .video import render

    try:
        video = render(path, ghosts="auto" if backend == "physics" else None)
    except Exception as exc:  # noqa: BLE001 - the results are safe: say how to render them later
        return EXIT_INPUT, [f"error: rendering failed ({type(exc).__name__}: {exc}); the results are complete "
                            f"in {shown(path)}"]
    print(shown(video))
    return EXIT_OK, []


def _run_both(script: Path, args, settings: Settings, out: Path | None, shown: Shown) -> tuple[int, list[str]]:
    out = out or (Path("reports") / settings.name).absolute()
    targets = {b: results.plan(settings.name, b, out / b, args.overwrite) for b in ("kinematic", "physics")}
    for f in ("report.md", "comparison.json"):
        if (out / f).exists() and not args.overwrite:
            raise results.RunDirError(f"{out / f}: exists (use --overwrite to replace it)")
    paths, lines = {}, []
    for b in ("kinematic", "physics"):
        code, more, paths[b] = _run_one(script, args, settings, b, targets[b], shown,
                                        check_physics=b == "kinematic")
        lines += more
        if code != EXIT_OK:
            return code, lines
    from .compare import write_comparison

    report = write_comparison(paths["kinematic"], paths["physics"], out, script.name)
    print(shown(Path(report)))
    if args.render:
        code, more = _render(paths["physics"], "physics", shown)
        return code, lines + more
    return EXIT_OK, lines
