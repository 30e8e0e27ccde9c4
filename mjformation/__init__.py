"""mjformation: formation controllers for differential-drive robots, kinematic and MuJoCo physics.

Importing the package is cheap (no NumPy, MuJoCo, numba or matplotlib), so that the command line
can install its signal handlers right after it; `register_controller` is imported on first use.
"""
__version__ = "0.1.0"

from .media import read_video, watch_mediapy as _watch_mediapy

_watch_mediapy()  # a notebook's `import mediapy` then works on the package's own ffmpeg

__all__ = ["__version__", "read_video", "register_controller"]


def __getattr__(name: str):
    if name == "register_controller":
        from .controllers.user import register_controller

        return register_controller
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
