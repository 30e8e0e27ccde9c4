"""Robotarium scripts on mjformation's backends: the `rps` API with wheels, motors and friction.

    from mjformation.robotarium import Robotarium        # notebooks: the class, backend= keyword
    mjformation robotarium SCRIPT.py --backend physics   # an unmodified script (runner.py)

Modules: constants (rps's published figures, the one declaration of the GRITSbot's), release
(which rps is installed and what its API spells), errors (its error counts and report), session
(a run on a backend, tick by tick), robotarium (the class scripts drive), arena (walls and MuJoCo
sensors in the physics world), sensors (geometric sensors and rps's noise), replay (the
scenario.yaml controller replaying a script's commands), figure (the arena figure), output (run
directories), video (MP4 with the arena), runner and cli (the command).

The package imports its submodules only when asked (`Robotarium` below is looked up lazily):
`mjformation.robot` reads the GRITSbot's figures from `constants` without importing the class.
"""

__all__ = ["Robotarium", "RobotariumError", "Settings"]


def __getattr__(name: str):
    if name == "Robotarium":
        from .robotarium import Robotarium

        return Robotarium
    if name in ("RobotariumError", "Settings"):
        from . import session

        return getattr(session, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
