"""One verb run as its own command line, for `python -m mjformation.sweep` and the like: the verb's
module gives its arguments and dispatch, this gives the parsing and the exit codes of SPEC §8.2
(2 with one `error:` line for invalid input, 128 + signum when interrupted), without `cli`.
"""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Callable

EXIT_INPUT = 2


class Parser(argparse.ArgumentParser):
    """argparse, with a usage error as the one `error:` line of SPEC §8.2 (exit 2) instead of the
    usage text."""

    def error(self, message: str):
        self.exit(EXIT_INPUT, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def run_verb(verb: str, add_arguments: Callable, run_cli: Callable[..., int], argv: list[str] | None = None,
             errors: tuple[type[Exception], ...] = ()) -> int:
    """Parse `argv` (default sys.argv[1:]) as `mjformation VERB` does and return `run_cli(args)`'s
    exit code. A SCENARIO that is not a file is looked up among the bundled scenarios; a
    ScenarioError, RunDirError or one of `errors` is one `error:` line and 2."""
    from . import resources
    from .results import RunDirError
    from .schema import ScenarioError
    from .simulate import Interrupted

    parser = Parser(prog="mjformation")  # the verb as a subcommand: the messages of `mjformation VERB`
    add_arguments(parser.add_subparsers(dest="verb", required=True).add_parser(verb))
    args = parser.parse_args([verb, *(sys.argv[1:] if argv is None else argv)])
    if isinstance(getattr(args, "out", None), str) and not args.out.strip():
        parser.error("argument --out: an empty path (it would mean the current directory)")
    try:
        if getattr(args, "scenario", None) is not None:
            args.scenario = resources.resolve_scenario(args.scenario)  # a file, else a bundled name
        return run_cli(args)
    except (ScenarioError, RunDirError, *errors) as exc:
        if isinstance(exc, ScenarioError) and not exc.file and getattr(args, "scenario", None):
            exc = exc.in_file(args.scenario)
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 128 + signal.SIGINT
    except Interrupted as exc:
        print("interrupted", file=sys.stderr)
        return 128 + exc.signum
