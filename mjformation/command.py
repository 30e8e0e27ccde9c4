"""Running one command line: the parser's one-line usage errors, the signal region of a whole
invocation, and the exit codes of SPEC §8.2. `cli.main` runs every verb through it, and
`python -m mjformation.sweep` (report, table1) runs its one verb through it, without `cli`.

An invocation is interruptible until its exit code is decided (`signals.command`); its messages
for stderr are collected and printed once, so that a signal cannot add a second line. Library
notes (`notes.MjformationNote` warnings) are printed as `note:` lines as they come. A closed
stdout (`mjformation run ... | head`) is not an error: what would have gone there is dropped and
the exit code is the command's own.
"""

from __future__ import annotations

import difflib
import os
import re
import sys
from typing import Callable

from . import notes, signals

EXIT_OK, EXIT_BUG, EXIT_INPUT, EXIT_DIVERGED = 0, 1, 2, 3


class ParserExit(Exception):
    """argparse has finished (help printed, or a usage error): its exit status and message."""

    def __init__(self, status: int, message: str | None):
        super().__init__(message)
        self.status, self.message = status, message


def make_parser(**kwargs):
    """An argparse parser whose usage error is the one `error:` line of SPEC §8.2 (exit 2) instead
    of the usage text; its verbs' parsers are of its class too. Its message is printed by `execute`.
    (argparse is imported here, not at the top: `cli` imports this module before main has put the
    signal handling in place.)"""
    import argparse

    class Parser(argparse.ArgumentParser):
        def error(self, message: str):
            self.exit(EXIT_INPUT, f"error: {self.prog}: {message}{_nearest_choice(message)} (see {self.prog} --help)")

        def exit(self, status: int = 0, message: str | None = None):
            raise ParserExit(status, message)

    return Parser(**kwargs)


def _nearest_choice(message: str) -> str:
    """`; did you mean 'run'?` for argparse's "invalid choice: 'rn' (choose from ...)"."""
    found = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
    if not found:
        return ""
    choices = re.findall(r"'([^']*)'", found.group(2)) or [c.strip() for c in found.group(2).split(",")]
    near = difflib.get_close_matches(found.group(1), choices, n=1, cutoff=0.5)
    return f"; did you mean {near[0]!r}?" if near else ""


def say(text: str = "") -> None:
    """Print a line on stdout. A closed stdout (the reader of a pipe has gone) drops it, and every
    later line, instead of raising: the command's results are written whether it is read or not."""
    try:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()
    except BrokenPipeError:
        _drop_stdout()


def _drop_stdout() -> None:
    """Point the process's stdout at /dev/null: nothing more reaches the closed pipe, and the
    interpreter's last flush at exit cannot fail."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


def execute(work: Callable[[], tuple[int, list[str]]], program: bool) -> int:
    """Run `work()` (exit code and stderr lines) as one invocation; returns the exit code (a usage
    error or --help raises SystemExit, as argparse does). `program`: the invocation is the
    process's own, so SIGINT and SIGTERM stay ignored after it, while the interpreter shuts down."""
    with signals.command(program=program) as command, notes.printed():
        usage = False
        try:
            try:
                code, lines = work()
            except BrokenPipeError:  # a verb's own print on a closed stdout, after its results
                _drop_stdout()
                code, lines = EXIT_OK, []
            command.settle()
        except signals.Interrupted as exc:
            command.settle()
            code, lines = signals.exit_status(exc.signum), [exc.message]
        except KeyboardInterrupt:  # raised by user code itself: a signal is an Interrupted here
            command.settle()
            code, lines = signals.exit_status(2), ["interrupted by SIGINT"]
        except ParserExit as exc:
            command.settle()
            code, lines, usage = exc.status, [exc.message.rstrip("\n")] if exc.message else [], True
        for line in lines:
            print(line, file=sys.stderr)
        if usage:
            raise SystemExit(code)
    return code


def parse(parser, argv: list[str] | None):
    """`parser.parse_args(argv)`, refusing an empty `--out` (a usage error). An unknown option is
    refused by the verb's own parser, so that its message names the verb."""
    args, extra = parser.parse_known_args(argv)
    if extra:
        verb_parser(parser, getattr(args, "verb", None)).error(f"unrecognized arguments: {' '.join(extra)}")
    if isinstance(getattr(args, "out", None), str) and not args.out.strip():
        parser.error("argument --out: an empty path (it would mean the current directory)")
    return args


def verb_parser(parser, verb: str | None):
    """The subparser of `verb` (the parser itself when it has none)."""
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and verb in action.choices:
            return action.choices[verb]
    return parser


def resolve_scenario(args) -> None:
    """A SCENARIO argument that is not a file names a bundled scenario (a ScenarioError if neither)."""
    from . import resources

    if getattr(args, "scenario", None) is not None:
        args.scenario = resources.resolve_scenario(args.scenario)


def input_error(exc: Exception, args) -> tuple[int, list[str]]:
    """Invalid input as its one `error:` line (a ScenarioError found after loading names the file)."""
    from .schema import ScenarioError

    if isinstance(exc, ScenarioError) and not exc.file and getattr(args, "scenario", None):
        exc = exc.in_file(args.scenario)
    return EXIT_INPUT, [f"error: {exc}"]


def run_verb(verb: str, add_arguments: Callable, run_cli: Callable[..., int], argv: list[str] | None = None,
             errors: tuple[type[Exception], ...] = ()) -> int:
    """`mjformation VERB ARGV...` for one verb given by its module: the same parsing, messages and
    exit codes; a ScenarioError, RunDirError or one of `errors` is one `error:` line and 2."""

    def work() -> tuple[int, list[str]]:
        from .results import RunDirError
        from .schema import ScenarioError

        parser = make_parser(prog="mjformation")  # the verb as a subcommand: the messages of `mjformation VERB`
        add_arguments(parser.add_subparsers(dest="verb", required=True).add_parser(verb))
        args = None
        try:
            args = parse(parser, [verb, *(sys.argv[1:] if argv is None else argv)])
            resolve_scenario(args)
            return run_cli(args), []
        except (ScenarioError, RunDirError, *errors) as exc:
            return input_error(exc, args)

    return execute(work, program=argv is None)
