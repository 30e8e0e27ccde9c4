"""mjformation: formation controllers for differential-drive robots, kinematic and MuJoCo physics."""
__version__ = "0.1.0"

from .controllers.user import register_controller  # noqa: E402

__all__ = ["__version__", "register_controller"]
