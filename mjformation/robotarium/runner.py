"""Run an unmodified Robotarium script: `rps.robotarium` is mjformation's, the rest of rps the user's.

`run_script(path, ...)` executes the file as `__main__` (runpy), with:
  - `import rps.robotarium` / `from rps.robotarium import Robotarium` answered by a meta-path
    finder for that one module name (every other rps module, `rps.utilities` included, is imported
    from the installed rps as usual), removed again afterwards;
  - `numpy.random` and `random` seeded, `sys.argv` = [SCRIPT, *args], the script's folder first on
    `sys.path`, matplotlib on the Agg backend (no window);
  - SIGINT and SIGTERM raising `Interrupted` inside the script, so it stops where it is.
It returns a `ScriptRun`: the Robotarium the script created (one per script), how the script
ended, and where (file:line) a failure happened. Writing and exit codes are cli.py's.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import os
import random
import runpy
import signal
import sys
import traceback
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..schema import ScenarioError
from .. import signals
from ..signals import Interrupted
from .robotarium import _CONTEXT, Robotarium, RunContext
from .session import Settings

MODULE = "rps.robotarium"


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Answers `rps.robotarium` with a module whose Robotarium is mjformation's."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname != MODULE:
            return None
        return importlib.machinery.ModuleSpec(fullname, self, origin="mjformation.robotarium")

    def create_module(self, spec):
        return None

    def exec_module(self, module: types.ModuleType) -> None:
        module.Robotarium = Robotarium
        module.np = np
        module.__doc__ = "rps.robotarium as mjformation provides it: Robotarium on mjformation's backends."


class replaced_robotarium:
    """Within the block, `rps.robotarium` is mjformation's (module doc); restored afterwards."""

    def __enter__(self):
        self._finder = _Finder()
        self._saved = sys.modules.pop(MODULE, None)
        parent = sys.modules.get("rps")
        self._parent_attr = getattr(parent, "robotarium", None) if parent is not None else None
        sys.meta_path.insert(0, self._finder)
        return self

    def __exit__(self, *exc):
        if self._finder in sys.meta_path:
            sys.meta_path.remove(self._finder)
        sys.modules.pop(MODULE, None)
        if self._saved is not None:
            sys.modules[MODULE] = self._saved
        parent = sys.modules.get("rps")
        if parent is not None:
            if self._parent_attr is not None:
                parent.robotarium = self._parent_attr
            elif getattr(parent, "robotarium", None) is not None:
                del parent.robotarium
        return False


@dataclass
class ScriptRun:
    """How a script run ended."""

    script: Path
    robotarium: Robotarium | None
    outcome: str  # "finished", "failed" or "interrupted"
    error: str | None = None  # one line: "file.py:12: ValueError: ..."
    signum: int | None = None
    instances: int = 0

    @property
    def stepped(self) -> bool:
        return self.robotarium is not None and self.robotarium.stepped


def where(exc: BaseException, script: Path) -> str:
    """`script.py:LINE` of the innermost frame of the traceback inside the script file (else the
    innermost frame anywhere)."""
    frames = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in frames if Path(f.filename).resolve() == script]
    frame = (mine or frames or [None])[-1]
    if frame is None:
        return script.name
    return f"{Path(frame.filename).name}:{frame.lineno}"


def describe(exc: BaseException, script: Path) -> str:
    """One line: where, the exception type and its message (with a hint for a missing rps). A
    ScenarioError comes from mjformation's settings (`--set`), not from the script: its own line."""
    if isinstance(exc, ScenarioError):
        return str(exc)
    text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    if isinstance(exc, ModuleNotFoundError) and (exc.name or "").split(".")[0] == "rps":
        text += " (the script's rps.utilities come from the Robotarium's simulator: pip install robotarium-python-simulator)"
    return f"{where(exc, script)}: {text.splitlines()[0] if text else text}"


def _prepare_matplotlib() -> None:
    os.environ["MPLBACKEND"] = "Agg"
    if "matplotlib" in sys.modules:
        import matplotlib

        matplotlib.use("Agg", force=True)


def run_script(path, args=(), backend: str = "physics", seed: int = 0, settings: Settings | None = None) -> ScriptRun:
    """Execute the Robotarium script at `path` on `backend` (module doc)."""
    script = Path(path).resolve()
    context = RunContext(backend=backend, seed=seed, settings=settings or Settings())
    token = _CONTEXT.set(context)
    saved_argv, saved_path = sys.argv[:], sys.path[:]
    sys.argv = [str(path), *args]
    sys.path.insert(0, str(script.parent))
    random.seed(seed)
    np.random.seed(seed)
    _prepare_matplotlib()
    outcome, error, signum = "finished", None, None
    try:
        with replaced_robotarium(), signals.interruptible():  # a stop signal raises where the script is
            try:
                runpy.run_path(str(script), run_name="__main__")
            except SystemExit as exc:
                if exc.code not in (None, 0):
                    outcome = "failed"
                    error = f"{where(exc, script)}: the script exited with status {exc.code}"
    except (Interrupted, KeyboardInterrupt) as exc:
        outcome, signum = "interrupted", getattr(exc, "signum", signal.SIGINT)
    except Exception as exc:  # noqa: BLE001 - the script's failure is reported, not a bug of ours
        outcome, error = "failed", describe(exc, script)
    finally:
        sys.argv = saved_argv
        sys.path[:] = saved_path
        _CONTEXT.reset(token)
    made = context.instances
    return ScriptRun(script, made[0] if made else None, outcome, error, signum, len(made))
