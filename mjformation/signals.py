"""SIGINT and SIGTERM: one mechanism for the whole package (exit 128 + signum, SPEC §8.2).

Code says what a signal may do while it runs, with two kinds of region:

- `interruptible()`: a stop signal raises `Interrupted(signum)` at once. Imports, parsing, building
  a world, the tick loop, rendering: work that can be abandoned, or whose caller keeps what was
  done (the run loop keeps its completed ticks).
- `protected()`: a stop signal is only recorded. Choosing and writing a run directory: work that
  must finish. When the block ends inside an interruptible region, a recorded signal is raised
  there, the earliest safe point, with the block's `stage` (what it had done: "after the run
  completed; results in DIR") for the one line of the message. A caller that handles the signal
  itself instead (the command line's `run` reads it from api.run's `Outcome`) says so with `take()`.

A region entered after a signal was recorded raises at once if it is interruptible: a command that
was asked to stop starts no new work. Only the first signal raises by itself; later ones are
recorded, so that code unwinding from an `Interrupted` (cleaning up, writing partial results) is
not interrupted again. `check()` raises a recorded signal, for code that polls.

`command()` is the region of a whole command-line invocation: interruptible until `settle()` (the
exit code is decided), and, for the process's own command, leaving both signals ignored when it
ends, so that the interpreter's shutdown can neither die of a signal nor print a traceback.

One handler serves all regions: the outermost region installs it and puts the previous handlers
back when it ends. A signal the process ignores (SIG_IGN, as a sweep's workers ignore SIGINT)
stays ignored. Outside the main thread, where Python delivers no signals, regions do nothing.
"""

from __future__ import annotations

import signal
import threading

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """SIGINT or SIGTERM stopped the work; `signum` says which, `stage` (when known) what was
    stopped. Like KeyboardInterrupt it is not an Exception, so that no `except Exception` (a user
    controller's guard, a failed-row catch) mistakes a stop for a failure."""

    def __init__(self, signum: int, stage: str | None = None):
        super().__init__(signal.Signals(signum).name)
        self.signum, self.stage = int(signum), stage

    def __reduce__(self):
        return type(self), (self.signum, self.stage)

    @property
    def message(self) -> str:
        """The one line a command prints for it."""
        text = f"interrupted by {signal.Signals(self.signum).name}"
        return f"{text} {self.stage}" if self.stage else text


class _State:
    """The regions open in the main thread (innermost last) and the first signal they received."""

    def __init__(self):
        self.regions: list[_Region] = []
        self.signum: int | None = None
        self.previous: dict[int, object] = {}  # handlers to put back when the outermost region ends


_state = _State()


def _handle(signum, frame) -> None:
    first = _state.signum is None
    if first:
        _state.signum = signum
    if first and _state.regions and _state.regions[-1].interruptible:
        raise Interrupted(signum)


def _install() -> None:
    _state.signum, _state.previous = None, {}
    for sig in STOP_SIGNALS:
        old = signal.getsignal(sig)
        if old is signal.SIG_IGN:
            continue
        signal.signal(sig, _handle)
        _state.previous[sig] = signal.SIG_DFL if old is None else old


def _uninstall(ignore: bool) -> None:
    for sig, old in _state.previous.items():
        signal.signal(sig, signal.SIG_IGN if ignore else old)
    _state.previous = {}


def exit_status(signum: int) -> int:
    """The exit status of a command stopped by `signum` (SPEC §8.2): 128 + signum."""
    return 128 + int(signum)


def program() -> bool:
    """True inside the region of the process's own command (`command(program=True)`): code that
    must end the process itself (a script that will not stop) may do so there, never in a caller's
    process (a notebook, a test)."""
    return bool(_state.regions) and bool(getattr(_state.regions[0], "program", False))


def pending() -> int | None:
    """The first stop signal recorded by the open regions (None if none, or no region is open)."""
    return _state.signum


def check() -> None:
    """Raise Interrupted if a stop signal has been recorded (a polling point)."""
    if _state.signum is not None and _state.regions and threading.current_thread() is threading.main_thread():
        raise Interrupted(_state.signum)


class _Region:
    """A block of code and what a stop signal does in it; see the module's docstring.

    The handler may raise in the middle of this bookkeeping too (entering or leaving an
    interruptible block): a block therefore closes itself and every block opened inside it
    (by depth), so that one left half-entered or half-closed cannot outlive its enclosing one.
    """

    def __init__(self, interruptible: bool):
        self.interruptible = interruptible
        self.stage: str | None = None  # said by an Interrupted raised at the block's end
        self._active = False
        self._depth = 0
        self._taken: int | None = None

    def __enter__(self):
        self._active = threading.current_thread() is threading.main_thread()
        if not self._active:
            return self
        if not _state.regions:
            _install()
        self._depth = len(_state.regions)
        _state.regions.append(self)
        if self.interruptible and _state.signum is not None:
            self._leave()
            raise Interrupted(_state.signum)
        return self

    def __exit__(self, exc_type, exc, tb):
        if not self._active:
            return False
        signum = _state.signum
        outer = self._leave()
        if (exc_type is None and not self.interruptible and outer is not None and outer.interruptible
                and signum is not None and signum != self._taken):
            raise Interrupted(signum, self.stage)
        return False

    def take(self) -> int | None:
        """The signal recorded so far, which the caller hands on itself: the block's end does not
        raise it (a signal arriving after this call still is)."""
        self._taken = _state.signum
        return self._taken

    def _leave(self, ignore: bool = False):
        """Close this region; returns the enclosing one (None if this was the outermost, whose
        end puts the previous handlers back, or SIG_IGN with `ignore`)."""
        before = _state.signum
        del _state.regions[self._depth:]
        if _state.regions:
            return _state.regions[-1]
        _uninstall(ignore)
        arrived, _state.signum = _state.signum, None
        if arrived is not None and before is None and not ignore:
            signal.raise_signal(arrived)  # it came as the last region closed: the previous handler's now
        return None


def interruptible() -> _Region:
    """A block in which a stop signal raises Interrupted at once."""
    return _Region(interruptible=True)


def protected() -> _Region:
    """A block in which a stop signal is only recorded, and raised at its end if that is inside an
    interruptible block (unless `take()` was called)."""
    return _Region(interruptible=False)


class command(_Region):
    """The region of one command-line invocation: interruptible until `settle()`.

    program: this invocation is the process (the console script, `python -m mjformation`); at
    its end SIGINT and SIGTERM are left ignored for the interpreter's shutdown, instead of the
    previous handlers being put back.
    """

    def __init__(self, program: bool = False):
        super().__init__(interruptible=True)
        self.program = program

    def settle(self) -> None:
        """The outcome is decided: from now on a signal is only recorded."""
        self.interruptible = False

    def __exit__(self, exc_type, exc, tb):
        if self._active:
            self._leave(ignore=self.program)
        return False
