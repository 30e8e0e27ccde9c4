"""Run an unmodified Robotarium script: `rps.robotarium` is mjformation's, the rest of rps the user's.

`run_script(path, ...)` executes the file as `__main__` (runpy), with:
  - `import rps.robotarium` / `from rps.robotarium import *` answered by a meta-path finder for
    that one module name, with what rps 2.1's module provides (`Robotarium`, `ARobotarium`, `np`,
    `time`, `NDArray` and the rps.utilities helpers it imports, from the installed rps); every
    other rps module, `rps.utilities` included, is imported from the installed rps as usual;
  - `numpy.random` and `random` seeded, `sys.argv` = [SCRIPT, *args], the script's folder first on
    `sys.path`, matplotlib on the Agg backend (no window);
  - signals as plain Python shows them: the first SIGINT raises KeyboardInterrupt where the script
    is (its `except KeyboardInterrupt:` clean-up runs); SIGTERM, or any second signal, stops the
    run for good: `Hooks.stop` writes the results and ends the process (a script's bare `except:`
    cannot swallow it). A signal that arrives inside step() waits for the tick's end;
  - `os._exit(code)` in the script: the results are written first (as for `sys.exit(code)`);
    a process the script forks writes nothing (only the process that started the run does).
Afterwards every piece of process state it changed is put back: sys.argv, sys.path, the working
directory, `MPLBACKEND` and matplotlib's backend, the states of `numpy.random` and `random`,
the signal handlers and `os._exit`. The results' paths are resolved by the caller
before the script runs, so a script's `os.chdir` cannot move them.

It returns a `ScriptRun`: the Robotarium the script created (one per script), how the script
ended, and where (file:line) a failure happened. Writing and exit codes are cli.py's.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import os
import random
import re
import runpy
import signal
import sys
import threading
import traceback
import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..schema import ScenarioError
from .robotarium import ACTIVE_RUN, ARobotarium, Robotarium, RunContext
from .session import RobotariumError, Settings

MODULE = "rps.robotarium"
# what rps 2.1's rps/robotarium.py imports from rps.utilities (a star import hands them on)
RPS21_HELPERS = {
    "rps.utilities.misc": ("generate_random_poses", "generate_initial_poses", "create_at_pose", "determine_font_size"),
    "rps.utilities.barrier_certificates": ("create_uni_barrier_certificate",),
    "rps.utilities.controllers": ("create_pose_controller_hybrid",),
    "rps.utilities.sensors": ("simulate_distance_sensors",),
}


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Answers `rps.robotarium` with a module whose Robotarium is mjformation's."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname != MODULE:
            return None
        return importlib.machinery.ModuleSpec(fullname, self, origin="mjformation.robotarium")

    def create_module(self, spec):
        return None

    def exec_module(self, module: types.ModuleType) -> None:
        import time

        from numpy.typing import NDArray

        module.__doc__ = "rps.robotarium as mjformation provides it: Robotarium on mjformation's backends."
        module.Robotarium, module.ARobotarium, module.np, module.time, module.NDArray = (
            Robotarium, ARobotarium, np, time, NDArray)
        for source, names in RPS21_HELPERS.items():  # those the installed rps has
            try:
                helpers = importlib.import_module(source)
            except ImportError:
                continue
            for name in names:
                if hasattr(helpers, name):
                    setattr(module, name, getattr(helpers, name))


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
    """How a script run ended.

    outcome: "finished", "failed" (the script raised or exited non-zero), "interrupted" (a signal)
    or "exited" (the script called os._exit: `exit_code` is its status)."""

    script: Path
    robotarium: Robotarium | None
    outcome: str
    error: str | None = None  # one line: "file.py:12: ValueError: ..."
    signum: int | None = None
    trace: str | None = None  # the script's own frames of the traceback, for a script's own exception
    exit_code: int | None = None

    @property
    def stepped(self) -> bool:
        return self.robotarium is not None and self.robotarium.stepped


@dataclass
class Hooks:
    """What the caller does when the script ends the run by itself (`stop(run)` must not return:
    it writes the results and ends the process), and whether this process owns the run."""

    stop: Callable[[ScriptRun], None] | None = None
    owner: int = field(default_factory=os.getpid)

    @property
    def forked(self) -> bool:
        return os.getpid() != self.owner


def _frames(exc: BaseException, script: Path):
    """The traceback's frames from the first one in the script on, without mjformation's own at the
    end (a RobotariumError is reported where the script called the class)."""
    frames = traceback.extract_tb(exc.__traceback__)
    first = next((i for i, f in enumerate(frames) if Path(f.filename).resolve() == script), None)
    if first is None:
        return frames
    frames = frames[first:]
    package = Path(__file__).resolve().parents[1]
    while len(frames) > 1 and Path(frames[-1].filename).resolve().is_relative_to(package):
        frames = frames[:-1]
    return frames


def where(exc: BaseException, script: Path) -> str:
    """`script.py:LINE` of the innermost frame of the traceback inside the script file (else the
    innermost frame anywhere); a syntax error's own file and line."""
    if isinstance(exc, SyntaxError) and exc.filename:
        return f"{Path(exc.filename).name}:{exc.lineno}"
    frames = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in frames if Path(f.filename).resolve() == script]
    frame = (mine or frames or [None])[-1]
    if frame is None:
        return script.name
    return f"{Path(frame.filename).name}:{frame.lineno}"


def _scenario_words(text: str) -> str:
    """A physics refusal in the script's terms: robot J is column J of initial_conditions."""
    return re.sub(r"\brobots\.(\d+)\.pose\b", r"initial_conditions[:, \1]", text)


def describe(exc: BaseException, script: Path) -> str:
    """One line: where, the exception type and its message (with a hint for a missing rps)."""
    if isinstance(exc, ScenarioError):
        return f"{where(exc, script)}: Robotarium(): {_scenario_words(str(exc))}"
    if isinstance(exc, SyntaxError):
        return f"{where(exc, script)}: SyntaxError: {exc.msg}"
    text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    if isinstance(exc, ModuleNotFoundError) and (exc.name or "").split(".")[0] == "rps":
        text += " (the script's rps.utilities come from the Robotarium's simulator: pip install robotarium-python-simulator)"
    return f"{where(exc, script)}: {text.splitlines()[0] if text else text}"


def own_traceback(exc: BaseException, script: Path) -> str | None:
    """The traceback of a script's own exception, its frames only (module doc); None for an error
    of the Robotarium's use or settings (RobotariumError, ScenarioError: one line says it all)."""
    if isinstance(exc, (RobotariumError, ScenarioError, SyntaxError)):
        return None
    lines = ["Traceback (most recent call last):\n", *traceback.format_list(_frames(exc, script)),
             *traceback.format_exception_only(type(exc), exc)]
    return "".join(lines).rstrip("\n")


class _ProcessState:
    """The process-wide state a script run changes, saved and put back (module doc)."""

    def __init__(self):
        self.argv, self.path = sys.argv[:], sys.path[:]
        self.cwd = os.getcwd()
        self.mplbackend = os.environ.get("MPLBACKEND")
        self.matplotlib = None
        if "matplotlib" in sys.modules:
            self.matplotlib = sys.modules["matplotlib"].get_backend()
        self.np_state, self.random_state = np.random.get_state(), random.getstate()
        self.exit = os._exit
        self.handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def restore(self) -> None:
        sys.argv = self.argv
        sys.path[:] = self.path
        try:
            os.chdir(self.cwd)
        except OSError:
            pass
        if self.mplbackend is None:
            os.environ.pop("MPLBACKEND", None)
        else:
            os.environ["MPLBACKEND"] = self.mplbackend
        if self.matplotlib is not None and "matplotlib" in sys.modules:
            try:
                sys.modules["matplotlib"].use(self.matplotlib, force=True)
            except Exception:  # noqa: BLE001 - a GUI backend that cannot start here: Agg stays
                pass
        np.random.set_state(self.np_state)
        random.setstate(self.random_state)
        os._exit = self.exit
        if threading.current_thread() is threading.main_thread():
            for sig, handler in self.handlers.items():
                signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


def _prepare_matplotlib() -> None:
    os.environ["MPLBACKEND"] = "Agg"
    if "matplotlib" in sys.modules:
        import matplotlib

        matplotlib.use("Agg", force=True)


class _Signals:
    """The script's view of SIGINT and SIGTERM (module doc)."""

    def __init__(self, context: RunContext, stop: Callable[[int], None]):
        self.context, self.stop = context, stop
        self.count = 0
        self.first: int | None = None
        self.stopping = False

    def install(self) -> None:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                if signal.getsignal(sig) is not signal.SIG_IGN:
                    signal.signal(sig, self.handle)

    def handle(self, signum, frame) -> None:
        self.count += 1
        if self.first is None:
            self.first = signum
        if self.stopping:
            return
        if signum == signal.SIGINT and self.count == 1:
            action = self._keyboard_interrupt
        else:
            self.stopping = True
            action = lambda: self.stop(self.first)  # noqa: E731
        if self.context.busy:  # inside step(): at the tick's end
            self.context.deferred = action
        else:
            action()

    @staticmethod
    def _keyboard_interrupt() -> None:
        raise KeyboardInterrupt


def run_script(path, args=(), backend: str = "physics", seed: int = 0, settings: Settings | None = None,
               hooks: Hooks | None = None, check_physics: bool = False) -> ScriptRun:
    """Execute the Robotarium script at `path` on `backend` (module doc).

    check_physics: the run is the kinematic half of `--backend both`, and refuses what the physics
    half would (overlapping starts, obstacles on a start footprint) before it steps."""
    script = Path(path).resolve()
    hooks = hooks or Hooks()
    context = RunContext(backend=backend, seed=seed, settings=settings or Settings(), check_physics=check_physics)
    saved = _ProcessState()
    real_exit = saved.exit

    def made() -> Robotarium | None:
        return context.instances[0] if context.instances else None

    def stop(signum: int) -> None:
        run = ScriptRun(script, made(), "interrupted", signum=signum)
        if hooks.stop is None or hooks.forked:
            raise KeyboardInterrupt
        hooks.stop(run)

    def script_exit(code=0) -> None:
        if hooks.forked or hooks.stop is None:
            real_exit(code)
        status = code if isinstance(code, int) else 1
        hooks.stop(ScriptRun(script, made(), "exited", exit_code=status,
                             error=f"{script.name}: the script called os._exit({status})"))
        real_exit(status)

    token = ACTIVE_RUN.set(context)
    sys.argv = [str(path), *args]
    sys.path.insert(0, str(script.parent))
    random.seed(seed)
    np.random.seed(seed)
    _prepare_matplotlib()
    signals_ = _Signals(context, stop)
    outcome, error, signum, trace = "finished", None, None, None
    try:
        with replaced_robotarium():
            os._exit = script_exit
            signals_.install()
            try:
                runpy.run_path(str(script), run_name="__main__")
            except SystemExit as exc:
                if exc.code not in (None, 0):
                    outcome = "failed"
                    error = f"{where(exc, script)}: the script exited with status {exc.code}"
            finally:
                signals_.stopping = True  # from here the caller's handlers decide
    except KeyboardInterrupt as exc:
        outcome, signum = "interrupted", signals_.first or signal.SIGINT
        if signals_.first is None:  # raised by the script itself: its own exception
            outcome, error, trace = "failed", describe(exc, script), own_traceback(exc, script)
    except Exception as exc:  # noqa: BLE001 - the script's failure is reported, not a bug of ours
        outcome, error, trace = "failed", describe(exc, script), own_traceback(exc, script)
    finally:
        saved.restore()
        ACTIVE_RUN.reset(token)
    return ScriptRun(script, made(), outcome, error, signum, trace)

