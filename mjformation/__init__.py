"""mjformation: formation controllers for differential-drive robots, kinematic and MuJoCo physics."""
__version__ = "0.1.0"
