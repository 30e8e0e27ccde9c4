"""Robotarium scripts on mjformation's backends: the `rps` API with wheels, motors and friction.

    from mjformation.robotarium import Robotarium        # notebooks: the class, backend= keyword
    mjformation robotarium SCRIPT.py --backend physics   # an unmodified script (runner.py)

Modules: constants (rps's published figures of both releases), errors (its error counts and
report), session (a run on a backend, tick by tick), robotarium (the class scripts drive), arena
(walls and MuJoCo sensors in the physics world), sensors (geometric sensors and rps's noise),
replay (the scenario.yaml controller replaying a script's commands), figure (the off-screen
figure), output (run directories), video (MP4 with the arena), runner and cli (the command).
"""

from .robotarium import Robotarium
from .session import RobotariumError, Settings

__all__ = ["Robotarium", "RobotariumError", "Settings"]
