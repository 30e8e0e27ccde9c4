"""mjformation: formation controllers for differential-drive robots, kinematic and MuJoCo physics.

Importing the package is cheap (no NumPy, MuJoCo, numba or matplotlib), so that the command line
can install its signal handlers right after it; `register_controller` is imported on first use.
Importing it changes nothing outside the package (no environment variable, no import hook, no
other package's attribute): what rendering needs is set up by the code that renders.

`MjformationNote` is the warning category of the package's notes (`mjformation.notes`).
"""
__version__ = "0.1.0"

from .media import read_video
from .notes import MjformationNote

__all__ = ["MjformationNote", "__version__", "read_video", "register_controller"]


def __getattr__(name: str):
    if name == "register_controller":
        from .controllers.user import register_controller

        return register_controller
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
