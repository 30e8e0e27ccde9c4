"""Notes: what library code tells its user besides its results (a figure left out because a
controller's plugin is missing, a link left as it was), as Python warnings of one category.

    import warnings, mjformation
    warnings.simplefilter("ignore", mjformation.MjformationNote)   # a notebook without the notes

Library code calls `note(text)`; the command line runs every verb inside `printed()`, which shows
each note as one `note: TEXT` line on stderr (every time, not once per place as Python's default
filter would) and leaves other warnings to Python. The module imports nothing heavy: the package's
`__init__` re-exports `MjformationNote`.
"""

from __future__ import annotations

import contextlib
import sys
import warnings


class MjformationNote(UserWarning):
    """A note of mjformation's: the work went on, but its user may want to know (filter it with
    the `warnings` module)."""


def note(text: str, stacklevel: int = 2) -> None:
    """Issue `text` as a MjformationNote, attributed to the caller of the function calling `note`
    (stacklevel 2: the caller of `note`)."""
    warnings.warn(text, MjformationNote, stacklevel=stacklevel + 1)


def line(message) -> str:
    """The command line's form of a note: `note: TEXT`."""
    return f"note: {message}"


@contextlib.contextmanager
def printed():
    """Within the block, every MjformationNote is printed to stderr as `note: TEXT` (each one, also
    when the same note comes twice); other warnings are shown as Python would."""
    with warnings.catch_warnings():
        warnings.simplefilter("always", MjformationNote)
        show = warnings.showwarning

        def showwarning(message, category, filename, lineno, file=None, text=None):
            if issubclass(category, MjformationNote):
                print(line(message), file=sys.stderr)
            else:
                show(message, category, filename, lineno, file, text)

        warnings.showwarning = showwarning
        yield
