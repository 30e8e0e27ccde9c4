"""The command line (SPEC §8.2): argument parsing and exit codes only; every verb calls the API.

Exit codes: 0 success; 1 internal error (a bug: traceback); 2 invalid input (one `error:` line,
nothing written); 3 the simulation diverged (partial results written); 130 / 143 interrupted by
SIGINT / SIGTERM (one line; partial results written where a run had started).

The module imports almost nothing at its top: `main` installs the signal handling first, then
imports the rest, so that a signal during start-up (importing MuJoCo, numba, matplotlib) is one
line and 128 + signum like a signal at any later moment. Messages for stderr are collected and
printed once the exit code is decided, so that a signal cannot add a second line.
"""

from __future__ import annotations

import sys

from . import signals
from .command import EXIT_DIVERGED, EXIT_INPUT, EXIT_OK, execute, input_error, make_parser, parse, resolve_scenario


class InputError(ValueError):
    """Invalid input found by the command line itself (not by a scenario)."""


def _parser():
    import argparse

    p = make_parser(
        prog="mjformation",
        description="Formation controllers for differential-drive robots: exact kinematic unicycle vs MuJoCo physics.",
    )
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB")

    def scenario_args(sp):
        sp.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file, or a bundled scenario's name")
        sp.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                        help="override a key, e.g. --set physics.friction=0.3 or --set robots.F1.pose=[0,1,0]")

    r = sub.add_parser("run", help="run a scenario and write a run directory")
    scenario_args(r)
    r.add_argument("--backend", choices=("kinematic", "physics"), default="kinematic")
    r.add_argument("--out", metavar="DIR", help="run directory (default runs/<name>/<backend>/<stamp>/)")
    r.add_argument("--overwrite", action="store_true", help="replace results already in --out")
    r.add_argument("--render", action="store_true", help="render video.mp4 after the run (and a copy in renders/)")
    r.add_argument("--plots", action="store_true", help="write the paper-style plots into the run directory")
    r.add_argument("--quiet", action="store_true", help="no progress bar")

    v = sub.add_parser("validate", help="check a scenario file and print its resolved form")
    scenario_args(v)
    v.add_argument("--backend", choices=("kinematic", "physics"),
                   help="also apply that backend's own checks (physics: whole MuJoCo steps per tick, no robots "
                        "starting inside each other); without it they are a note on stderr, not an error")
    v.add_argument("--quiet", action="store_true", help="print nothing on success")

    sub.add_parser("schema", help="print the reference of every scenario key")
    sub.add_parser("scenarios", help="list the bundled scenarios (names SCENARIO accepts), with their notes")

    e = sub.add_parser("export-mjcf", help="write the composed MuJoCo world of a scenario as one MJCF file")
    scenario_args(e)
    e.add_argument("--out", required=True, metavar="FILE.xml")

    pl = sub.add_parser("plot", help="paper-style figures of one or more runs (same axes per scenario)")
    pl.add_argument("runs", nargs="+", metavar="RUN_DIR")
    pl.add_argument("--out", required=True, metavar="DIR")
    pl.add_argument("--format", choices=("png", "svg", "pdf"), default="png")

    rd = sub.add_parser("render", help="render a run directory to an MP4 video (headless)")
    rd.add_argument("run", metavar="RUN_DIR")
    rd.add_argument("--out", metavar="FILE.mp4", help="default RUN_DIR/video.mp4")
    rd.add_argument("--size", default="640x480", metavar="WxH", help="frame size, e.g. 1280x720")
    rd.add_argument("--fps", type=float, default=30.0, help="frames per simulated second, at most 1000")
    rd.add_argument("--camera", default="follow", help="follow (top-down, zooms to the fleet), chase, top, perspective")
    rd.add_argument("--ghosts", metavar="auto|KINEMATIC_RUN_DIR",
                    help="draw the kinematic run's robots as translucent ghosts (auto: simulate it)")
    rd.add_argument("--no-trails", dest="trails", action="store_false")
    rd.add_argument("--no-edges", dest="edges", action="store_false", help="no graph edges / l-phi pairs and slots")
    rd.add_argument("--no-labels", dest="labels", action="store_false")
    rd.add_argument("--no-text", dest="text", action="store_false", help="no time/scenario/backend stamp")
    rd.add_argument("--antialias", action="store_true", help="4x multisampling (slow on a CPU)")
    rd.add_argument("--shadows", action="store_true", help="shadows and reflections (slow on a CPU)")
    rd.add_argument("--crf", type=float, default=23, help="x264 quality, 0 (lossless) to 51 (lower is better)")
    rd.add_argument("--copy-to-renders", action="store_true", help="also copy the video into ./renders/")
    rd.add_argument("--quiet", action="store_true", help="no progress bar")

    vw = sub.add_parser("view", help="replay a run in MuJoCo's interactive viewer (needs a display)")
    vw.add_argument("run", metavar="RUN_DIR")
    vw.add_argument("--speed", type=float, default=1.0, help="playback speed (1 = real time)")

    from . import report as _report, sweep as _sweep, table1 as _table1

    c = sub.add_parser("compare", help="run a scenario on both backends; write report.md/.html and comparison.json")
    _report.add_arguments(c)
    sw = sub.add_parser("sweep", help="run a parameter grid in parallel (resumable); write sweep.csv and plots")
    _sweep.add_arguments(sw)
    t1 = sub.add_parser("table1", help="the paper's Table 1 measured on both backends: friction grid, delay and loss robustness")
    _table1.add_arguments(t1)

    from .robotarium import cli as _robotarium

    rb = sub.add_parser("robotarium", help="run an unmodified Robotarium (rps) script on a backend; write a run directory")
    _robotarium.add_arguments(rb)
    rb.set_defaults(handler=_robotarium.run_cli)

    ex = sub.add_parser("export", help="export a run as CSV tables or a MATLAB .mat file")
    ex.add_argument("run", metavar="RUN_DIR")
    ex.add_argument("--format", choices=("csv", "mat"), required=True)
    ex.add_argument("--out", metavar="PATH", help="output directory (csv) or file (mat); default inside RUN_DIR")
    return p


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size: expected WIDTHxHEIGHT such as 640x480, got {text!r}") from None
    return w, h


def main(argv: list[str] | None = None, *, program: bool | None = None) -> int:
    """Run one command; returns its exit code (a usage error or --help raises SystemExit, as
    argparse does). `program`: this command is the process's own (the console script,
    `python -m mjformation`; by default, when `argv` is None, i.e. read from sys.argv): SIGINT and
    SIGTERM then stay ignored after it returns, while the interpreter shuts down."""
    return execute(lambda: _command(argv), program=argv is None if program is None else program)


def _command(argv) -> tuple[int, list[str]]:
    """Parse and dispatch; the exit code and the lines for stderr. Errors of the input become
    one `error:` line; a bug propagates (exit 1, traceback)."""
    from .render import RenderError
    from .results import RunDirError
    from .schema import ScenarioError
    from .sweep import SweepError

    args = parse(_parser(), argv)
    try:
        resolve_scenario(args)
        return _dispatch(args)
    except (ScenarioError, RunDirError, InputError, RenderError, SweepError) as exc:
        return input_error(exc, args)  # found after loading too (physics-only checks, a controller's first answer)
    except ValueError as exc:  # invalid options found by the API (render sizes, plot runs, ...)
        if args.verb in ("render", "plot", "export", "view"):
            return EXIT_INPUT, [f"error: {exc}"]
        raise


def _dispatch(args) -> tuple[int, list[str]]:
    """Run the verb; its exit code and the lines for stderr."""
    from . import api
    from .schema import ScenarioError

    verb = args.verb
    if getattr(args, "handler", None) is not None:  # verbs whose package parses and runs them
        out = args.handler(args)  # an exit code, or the exit code and the lines for stderr
        return out if isinstance(out, tuple) else (out, [])
    if verb == "schema":
        from .scenario import format_reference

        sys.stdout.write(format_reference())
        return EXIT_OK, []
    if verb == "scenarios":
        from . import resources

        sys.stdout.write(resources.listing())
        return EXIT_OK, []
    if verb == "validate":
        sc = api.load(args.scenario, args.sets)
        lines = []
        try:
            sc.check_for_physics()
        except ScenarioError as exc:
            if args.backend == "physics":
                raise
            if args.backend is None:
                lines.append(f"note: valid for the kinematic backend; --backend physics would refuse it: "
                             f"{exc.in_file(args.scenario)}")
        if not args.quiet:
            sys.stdout.write(sc.to_yaml())
        return EXIT_OK, lines
    if verb == "run":
        return _run(args)
    if verb == "export-mjcf":
        sc = api.load(args.scenario, args.sets)
        print(api.export_mjcf(sc, args.out))
        return EXIT_OK, []
    if verb == "plot":
        for path in api.plot(args.runs, args.out, fmt=args.format):
            print(path)
        return EXIT_OK, []
    if verb == "render":
        width, height = _size(args.size)
        video = api.render_run(
            args.run, out=args.out, progress=not args.quiet and sys.stderr.isatty(),
            copy_to_renders=args.copy_to_renders, width=width, height=height, fps=args.fps,
            camera=args.camera, ghosts=args.ghosts, trails=args.trails, edges=args.edges,
            labels=args.labels, text=args.text, antialias=args.antialias, shadows=args.shadows, crf=args.crf,
        )
        print(video)
        return EXIT_OK, []
    if verb == "view":
        api.view(args.run, speed=args.speed)
        return EXIT_OK, []
    if verb in ("compare", "sweep", "table1"):  # these keep their results on signals themselves
        from . import report, sweep, table1

        return {"compare": report, "sweep": sweep, "table1": table1}[verb].run_cli(args), []
    if verb == "export":
        for path in api.export(args.run, args.format, args.out):
            print(path)
        return EXIT_OK, []
    raise AssertionError(verb)


def _run(args) -> tuple[int, list[str]]:
    import json
    from pathlib import Path

    from . import api

    from .results import RunDirError, RunWriteError

    sc = api.load(args.scenario, args.sets)
    with signals.protected() as block:  # a signal during the run is read from its outcome
        try:
            outcome = api.run(sc, backend=args.backend, out=args.out, overwrite=args.overwrite,
                              progress=not args.quiet and sys.stderr.isatty())
        except RunWriteError as exc:  # the disk failed after the run: its metrics are what can be kept
            sys.stdout.write(json.dumps(exc.metrics, indent=2, allow_nan=False) + "\n")
            raise RunDirError(f"{exc}; its metrics.json is on stdout") from None
        block.take()
    print(outcome.path)
    result = outcome.result
    if result.status == "interrupted":
        return 128 + int(result.signum), [f"interrupted {outcome.stop_note}"]
    if outcome.late_signal is not None:
        return 128 + int(outcome.late_signal), [f"interrupted {outcome.stop_note}"]
    if result.status == "diverged":
        return EXIT_DIVERGED, [f"error: {result.error}; partial results in {outcome.path}"]
    if args.plots:
        api.plot([outcome.path], Path(outcome.path) / "plots")
    if args.render:
        try:
            video = api.render_run(outcome.path, progress=not args.quiet and sys.stderr.isatty(),
                                   copy_to_renders=True, ghosts="auto" if args.backend == "physics" else None)
        except Exception as exc:  # the results are safe: say how to render them later
            return EXIT_INPUT, [f"error: rendering failed ({type(exc).__name__}: {exc}); the results are complete in "
                                f"{outcome.path}; render later with: mjformation render {outcome.path}"]
        print(video)
    return EXIT_OK, []


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
