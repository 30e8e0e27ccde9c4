"""`python -m mjformation.report` is `mjformation compare`: the same arguments, errors and exit codes."""

from __future__ import annotations

from ..command import run_verb
from . import add_arguments, run_cli

if __name__ == "__main__":
    raise SystemExit(run_verb("compare", add_arguments, run_cli))
