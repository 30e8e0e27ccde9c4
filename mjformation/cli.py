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
from .command import (EXIT_DIVERGED, EXIT_INPUT, EXIT_OK, execute, input_error, make_parser, parse, resolve_scenario,
                      say)

# verbs whose work draws with OpenGL (`render.gl.configure` before MuJoCo is imported), by option
RENDERING = {"render": None, "run": "render", "compare": "no_video"}


class InputError(ValueError):
    """Invalid input found by the command line itself (not by a scenario)."""


def _parser():
    import argparse

    p = make_parser(
        prog="mjformation",
        description="Formation controllers for differential-drive robots: exact kinematic unicycle vs MuJoCo physics. "
                    "`run` defaults to the kinematic backend, `sweep`, `compare`-style studies and `robotarium` to "
                    "physics; every verb's --help gives its options.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB")

    def scenario_args(sp):
        sp.add_argument("scenario", metavar="SCENARIO", help="scenario YAML file, or a bundled scenario's name")
        sp.add_argument("--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
                        help="override a key, e.g. --set physics.friction=0.3 or --set robots.F1.pose=[0,1,0]")

    r = sub.add_parser("run", help="run a scenario and write a run directory (default backend: kinematic)")
    scenario_args(r)
    r.add_argument("--backend", choices=("kinematic", "physics"), default="kinematic",
                   help="kinematic (the default here; `sweep` defaults to physics) or physics")
    r.add_argument("--out", metavar="DIR", help="run directory (default runs/<name>/<backend>/<stamp>/)")
    r.add_argument("--overwrite", action="store_true", help="replace results already in --out")
    r.add_argument("--render", action="store_true",
                   help="render video.mp4 into the run directory after the run, and copy it to "
                        "./renders/<name>-<backend>-<the run's stamp>.mp4 (under the working directory, also with --out)")
    r.add_argument("--no-renders-copy", dest="renders_copy", action="store_false",
                   help="with --render: no copy in ./renders/")
    r.add_argument("--plots", action="store_true", help="write the paper-style plots into the run directory")
    r.add_argument("--quiet", action="store_true", help="print only the paths written, no summary")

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
    rd.add_argument("--camera", default="follow",
                    help="follow (top-down, moves and zooms to keep the fleet in view; default), chase (behind the "
                         "fleet), or a fixed camera of the world: top, perspective (they do not move)")
    rd.add_argument("--ghosts", metavar="auto|KINEMATIC_RUN_DIR",
                    help="draw the kinematic run's robots as translucent ghosts (auto: simulate it)")
    big = "default: on for small fleets, off for large ones"
    rd.add_argument("--trails", action=argparse.BooleanOptionalAction, default=None, help=f"robot trails ({big})")
    rd.add_argument("--edges", action=argparse.BooleanOptionalAction, default=None,
                    help=f"graph edges / l-phi pairs and slots ({big})")
    rd.add_argument("--labels", action=argparse.BooleanOptionalAction, default=None, help=f"name labels ({big})")
    rd.add_argument("--overwrite", action="store_true", help="replace an existing --out video")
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
    p.epilog = "synopsis:\n" + "".join("  " + sp.format_usage().removeprefix("usage: ").replace("\n", "\n  ").rstrip(" ")
                                       for sp in sub.choices.values())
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
    if args.verb in RENDERING and (RENDERING[args.verb] is None
                                   or getattr(args, RENDERING[args.verb]) == (args.verb != "compare")):
        from .render.gl import configure

        configure()  # before MuJoCo is imported: the GL backend it picks is the one the video uses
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

        say(format_reference().rstrip("\n"))
        return EXIT_OK, []
    if verb == "scenarios":
        from . import resources

        say(resources.listing().rstrip("\n"))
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
            say(sc.to_yaml().rstrip("\n"))
        return EXIT_OK, lines
    if verb == "run":
        return _run(args)
    if verb == "export-mjcf":
        sc = api.load(args.scenario, args.sets)
        say(str(api.export_mjcf(sc, args.out)))
        return EXIT_OK, []
    if verb == "plot":
        for path in api.plot(args.runs, args.out, fmt=args.format):
            say(str(path))
        return EXIT_OK, []
    if verb == "render":
        width, height = _size(args.size)
        video = api.render_run(
            args.run, out=args.out, progress=not args.quiet and sys.stderr.isatty(),
            copy_to_renders=args.copy_to_renders, width=width, height=height, fps=args.fps,
            camera=args.camera, ghosts=args.ghosts, trails=args.trails, edges=args.edges,
            labels=args.labels, text=args.text, antialias=args.antialias, shadows=args.shadows, crf=args.crf,
            overwrite=args.overwrite,
        )
        say(str(video))
        return EXIT_OK, []
    if verb == "view":
        api.view(args.run, speed=args.speed)
        return EXIT_OK, []
    if verb in ("compare", "sweep", "table1"):  # these keep their results on signals themselves
        from . import report, sweep, table1

        return {"compare": report, "sweep": sweep, "table1": table1}[verb].run_cli(args), []
    if verb == "export":
        for path in api.export(args.run, args.format, args.out):
            say(str(path))
        return EXIT_OK, []
    raise AssertionError(verb)


def _run(args) -> tuple[int, list[str]]:
    import json
    from pathlib import Path

    from . import api, results
    from .results import RunDirError, RunWriteError
    from .schema import ScenarioError

    # Every output path is fixed before the user's code (plugins are imported by `load`) can change
    # the working directory; paths are shown as the user gave them, relative to where they stood.
    here = Path.cwd()
    sc = api.load(args.scenario, args.sets)
    target = results.plan(sc.name, args.backend, here / args.out if args.out else args.out, args.overwrite,
                          root=here / results.DEFAULT_ROOT)  # an empty --out stays empty: refused there
    shown = _shown_from(here, args.out)
    lines = []
    if args.backend == "kinematic":
        try:
            sc.check_for_physics()
        except ScenarioError as exc:  # what validate says: the run is valid here, not on physics
            lines.append(f"note: the kinematic backend runs it; --backend physics would refuse it: "
                         f"{exc.in_file(args.scenario)}")
    for line in lines:
        print(line, file=sys.stderr)
    progress = not args.quiet and sys.stderr.isatty()
    with signals.protected() as block:  # a signal during the run is read from its outcome
        try:
            outcome = api.run(sc, backend=args.backend, out=target, progress=progress)
        except RunWriteError as exc:  # the disk failed after the run: its metrics are what can be kept
            say(json.dumps(exc.metrics, indent=2, allow_nan=False))
            raise RunDirError(f"{exc}; its metrics.json is on stdout") from None
        block.take()
    result, path = outcome.result, Path(outcome.path)
    if result.status == "interrupted" or outcome.late_signal is not None:
        say(shown(path))
        return 128 + int(result.signum if result.status == "interrupted" else outcome.late_signal), [
            f"interrupted {outcome.stop_note}"]
    files = [path / name for name in ("results.npz", "metrics.json", "scenario.yaml")]
    code, errors = EXIT_OK, []
    if result.status == "diverged":
        code, errors = EXIT_DIVERGED, [f"error: {result.error}; partial results in {shown(path)}"]
    else:
        if args.plots:
            files += api.plot([path], path / "plots")
        if args.render:
            try:
                files += _render_after_run(path, sc, args, progress, outcome.metrics, here / "renders")
            except Exception as exc:  # the results are safe: say how to render them later
                code, errors = EXIT_INPUT, [_render_failed(exc, path)]
    if args.quiet:
        say(shown(path))
        for f in files[3:]:
            say(shown(f))
    else:
        from .runsummary import summary_lines

        for line in summary_lines(outcome.metrics, sc.control_dt, sc.controller_type.summary(outcome.metrics),
                                  [shown(f) for f in files]):
            say(line)
    return code, errors


def _shown_from(here, out):
    """How `run` shows a path it wrote: relative to the directory it started in when the user gave
    a relative --out (or none) and the path lies below it, else absolute."""
    import os
    from pathlib import Path

    def shown(path) -> str:
        if out is not None and Path(out).is_absolute():
            return str(path)
        rel = os.path.relpath(path, here)
        return str(path) if rel.startswith("..") else rel

    return shown


def _render_after_run(path, sc, args, progress: bool, metrics: dict, renders) -> list:
    """`run --render`: video.mp4 in the run directory and, unless --no-renders-copy, its copy in
    ./renders/ named with the run's own stamp; the files written."""
    from . import api
    from .render import copy_to_renders_dir

    video = api.render_run(path, progress=progress, ghosts="auto" if args.backend == "physics" else None)
    if not args.renders_copy:
        return [video]
    return [video, copy_to_renders_dir(video, sc.name, args.backend, root=renders, stamp=run_stamp(path, metrics))]


def run_stamp(path, metrics: dict) -> str:
    """The run's own time stamp, YYYYmmdd-HHMMSS: its directory's name where that is a stamp (the
    default runs/<name>/<backend>/<stamp>/, `-n` suffix dropped), else the time its metrics.json
    records."""
    import datetime as dt
    import re
    from pathlib import Path

    name = Path(path).name
    if re.fullmatch(r"\d{8}-\d{6}(-\d+)?", name):
        return name[:15]
    try:
        return dt.datetime.fromisoformat((metrics.get("provenance") or {}).get("created")).strftime("%Y%m%d-%H%M%S")
    except (TypeError, ValueError):
        return dt.datetime.now().strftime("%Y%m%d-%H%M%S")


def _render_failed(exc: Exception, path) -> str:
    """The one line of a render after `run` that failed. A RenderError says itself that the
    results are complete and how to render later: it is given once, with this run's directory."""
    from .render import RenderError

    if isinstance(exc, RenderError):
        return f"error: rendering failed: {str(exc).replace('RUN_DIR', str(path))}"
    return (f"error: rendering failed ({type(exc).__name__}: {exc}); the results are complete in {path}; "
            f"render later with: mjformation render {path}")


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
