"""`python -m mjformation.sweep` is `mjformation sweep`: the same arguments, errors and exit codes."""

from __future__ import annotations

from ..command import run_verb
from . import SweepError, add_arguments, run_cli

if __name__ == "__main__":
    raise SystemExit(run_verb("sweep", add_arguments, run_cli, errors=(SweepError,)))
