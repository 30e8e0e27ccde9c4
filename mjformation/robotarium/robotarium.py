"""`Robotarium`: the class Robotarium scripts drive, with mjformation's backends underneath.

    from mjformation.robotarium import Robotarium
    r = Robotarium(number_of_robots=4, show_figure=False, backend="physics")
    for _ in range(300):
        x = r.get_poses()                                   # 3 × N: x, y, θ (θ in [−π, π))
        r.set_velocities(np.arange(4), np.array([[0.1] * 4, [0.5] * 4]))   # 2 × N: v, w
        r.step()                                            # one 0.033 s tick on the backend
    r.debug()
    run_dir = r.save("runs/my-script")                      # an ordinary run directory

The class is rps 2.1's (`ARobotarium` holds its constants, constants.py): keyword arguments
number_of_robots, show_figure, sim_in_real_time, initial_conditions, use_distance_sensors,
obstacles, skip_initialization, show_*; plus mjformation's: backend ("physics" or "kinematic"),
seed (sensor noise), arena ("open" or "walls"), max_time, overrides (`--set` items for the
scenario), name and release ("2.1" or "pypi", default the installed rps: release.py). Under
`mjformation robotarium` their defaults come from the command line. With the PyPI release the
wheel's spellings are accepted too (positional arguments, `time_step`, `call_at_scripts_end()`).

Where it differs from rps (docs/notes/rps.md): commands pass through the gritsbot preset's wheel
limits (both wheels scaled to 12.5 rad/s keeping the curvature, 2 m/s²) instead of rps's clipping
of each wheel; the robots move on the backend (exact arcs or MuJoCo physics) instead of an Euler
step; the drive onto the testbed before the experiment is not simulated (as with
skip_initialization=True); the figure is drawn with pyplot but never shown; steps are paced to
wall-clock time only when the script passes sim_in_real_time=True itself.
"""

from __future__ import annotations

import difflib
import time
from contextvars import ContextVar
from dataclasses import dataclass, field

import numpy as np

from . import constants as C
from . import release as R
from .errors import Tally, report_text
from .session import RobotariumError, Session, Settings

RPS_KEYWORDS = ("number_of_robots", "show_figure", "sim_in_real_time", "initial_conditions",
                "use_distance_sensors", "obstacles", "skip_initialization", "show_arena_boundaries",
                "show_robot_patches", "show_distance_endpoints", "show_distance_rays", "show_obstacles")
PYPI_POSITIONAL = RPS_KEYWORDS[:4]  # the PyPI constructor's positional parameters, in order
OWN_KEYWORDS = ("backend", "seed", "arena", "max_time", "overrides", "name", "release")
INITIAL_SPACING = 0.2  # m, grid of random initial positions over INITIAL_AREA
INITIAL_AREA = (2.5, 1.5)
MAX_HEADING = 1e6  # rad: an initial heading beyond this has no meaningful angle left in float64


@dataclass
class RunContext:
    """Defaults for the Robotarium a script creates, the one it created, and the stop hook.

    busy: a step() is moving the robots; a stop requested meanwhile (`defer`) waits for its end,
    so that a run is never cut inside a tick."""

    backend: str = "physics"
    seed: int = 0
    settings: Settings = field(default_factory=Settings)
    instances: list = field(default_factory=list)
    check_physics: bool = False  # --backend both: the kinematic run also checks what physics refuses
    busy: bool = False
    deferred: object = None  # a callable run when the current step() ends

    def after_step(self) -> None:
        action, self.deferred = self.deferred, None
        if action is not None:
            action()


ACTIVE_RUN: ContextVar[RunContext | None] = ContextVar("robotarium_run", default=None)


def random_poses(n: int) -> np.ndarray:
    """Random initial poses (3, n) on a 0.2 m grid over 2.5 × 1.5 m, uniform headings; drawn from
    numpy.random, so `--seed` makes them reproducible."""
    nx, ny = (int(round(extent / INITIAL_SPACING)) for extent in INITIAL_AREA)
    cells = np.random.choice(nx * ny, n, replace=False)
    x = (cells // ny - (nx - 1) / 2.0) * INITIAL_SPACING
    y = (cells % ny - (ny - 1) / 2.0) * INITIAL_SPACING
    return np.stack([x, y, np.random.rand(n) * 2.0 * np.pi - np.pi])


def _check_type(name: str, value, kind, what: str) -> None:
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise RobotariumError(f"{name} must be {what}, got {type(value).__name__} {value!r}")


def real_array(name: str, value, shape_hint: str) -> np.ndarray:
    """`value` as a float array; refuses text, objects and complex numbers (whose imaginary part
    NumPy would drop) with one line naming `name`."""
    a = np.asarray(value)
    if a.dtype.kind == "c":
        raise RobotariumError(f"{name} must be real numbers, got complex values")
    if a.dtype.kind not in "biuf":
        raise RobotariumError(f"{name} must be a numeric array ({shape_hint}), got {a.dtype} values")
    return a.astype(float)


def wrap(theta):
    """Headings wrapped to [−π, π), as rps 2.1 keeps them."""
    return np.arctan2(np.sin(theta), np.cos(theta))


class Pacer:
    """Holds each step() to one TIME_STEP of wall-clock time since the previous one, as rps does
    with sim_in_real_time=True (time.time, looked up at each call so that a test can set it)."""

    def __init__(self):
        self.last = time.time()

    def wait(self) -> None:
        while True:
            left = C.TIME_STEP - (time.time() - self.last)
            if left <= 0.0:
                break
            time.sleep(left)
        self.last = time.time()


class ARobotarium:
    """rps 2.1's abstract Robotarium: its published constants (constants.py) as class attributes."""

    TIME_STEP = C.TIME_STEP
    MAX_LINEAR_VELOCITY = C.MAX_LINEAR_VELOCITY
    ROBOT_DIAMETER = C.ROBOT_DIAMETER
    WHEEL_RADIUS = C.WHEEL_RADIUS
    BASE_LENGTH = C.BASE_LENGTH
    COLLISION_DIAMETER = C.COLLISION_DIAMETER
    COLLISION_OFFSET = C.COLLISION_OFFSET
    BOUNDARIES = np.array(C.ARENA)
    CENTER_OFFSET = C.CENTER_OFFSET
    DISTANCE_SENSOR_ERROR = C.DISTANCE_ERROR
    DISTANCE_SENSOR_DROPOUT_PROB = C.DISTANCE_DROPOUT
    DISTANCE_SENSOR_OUTLIER_PROB = C.DISTANCE_OUTLIER
    DISTANCE_SENSOR_RANGE = C.DISTANCE_RANGE
    DISTANCE_SENSORS_ORIENTATION = C.DISTANCE_SENSORS
    ENCODER_COUNTS_PER_REVOLUTION = C.ENCODER_COUNTS_PER_REVOLUTION
    MOTOR_GEAR_RATIO = C.MOTOR_GEAR_RATIO
    IMU_ORIENTATION = C.IMU_ORIENTATION
    ENCODER_NOISE_STD = C.ENCODER_NOISE_STD
    ACCELEROMETER_NOISE_STDS = C.ACCELEROMETER_NOISE_STDS
    GYRO_NOISE_STDS = C.GYRO_NOISE_STDS
    MAGNETOMETER_NOISE_STDS = C.MAGNETOMETER_NOISE_STDS
    MAGNETOMETER_Z_AVG = C.MAGNETOMETER_Z_AVG
    MAGNETOMETER_XY_AVG = C.MAGNETOMETER_XY_AVG
    ORIENTATION_NOISE_STD = C.ORIENTATION_NOISE_STD
    MAX_WHEEL_VELOCITY = C.MAX_WHEEL_VELOCITY
    MAX_ANGULAR_VELOCITY = C.MAX_ANGULAR_VELOCITY


class Robotarium(ARobotarium):
    """The Robotarium of rps, on mjformation's backends (module doc)."""

    def __init__(self, *args, **kwargs):
        run = ACTIVE_RUN.get()
        defaults = run or RunContext()
        settings = defaults.settings
        self._release = kwargs.pop("release", None) or settings.release or R.installed()
        if self._release not in R.RELEASES:
            raise RobotariumError(f"release must be one of {', '.join(R.RELEASES)}, got {self._release!r}")
        if args:
            if self._release != R.PYPI:
                raise RobotariumError(f"Robotarium() takes keyword arguments only in rps 2.1, got {len(args)} "
                                      f"positional (write Robotarium(number_of_robots=..., ...))")
            if len(args) > len(PYPI_POSITIONAL):
                raise RobotariumError(f"Robotarium() takes at most {len(PYPI_POSITIONAL)} positional arguments, "
                                      f"got {len(args)}")
            for name, value in zip(PYPI_POSITIONAL, args):
                if name in kwargs:
                    raise RobotariumError(f"Robotarium() got multiple values for argument {name!r}")
                kwargs[name] = value
        unknown = [k for k in kwargs if k not in RPS_KEYWORDS + OWN_KEYWORDS]
        if unknown:
            close = difflib.get_close_matches(unknown[0], RPS_KEYWORDS + OWN_KEYWORDS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise RobotariumError(f"Robotarium() got an unknown keyword argument {unknown[0]!r}{hint}")
        if run is not None and run.instances:
            raise RobotariumError("a second Robotarium(): mjformation runs one Robotarium per script (one run "
                                  "directory); run each trial as its own script run, e.g. with the trial as "
                                  "an argument after --")
        number_of_robots = kwargs.get("number_of_robots", -1)
        show_figure = kwargs.get("show_figure", self._release == R.PYPI)  # rps 2.1: False, PyPI: True
        sim_in_real_time = kwargs.get("sim_in_real_time", True)
        initial_conditions = kwargs.get("initial_conditions", np.array([]))
        _check_type("number_of_robots", number_of_robots, int, "an int")
        if not 1 <= number_of_robots <= C.MAX_ROBOTS:
            raise RobotariumError(f"number_of_robots must be between 1 and {C.MAX_ROBOTS}, got {number_of_robots}")
        for name, value in (("show_figure", show_figure), ("sim_in_real_time", sim_in_real_time)):
            _check_type(name, value, bool, "True or False")
        for name in ("use_distance_sensors", "skip_initialization", "show_arena_boundaries", "show_robot_patches",
                     "show_distance_endpoints", "show_distance_rays", "show_obstacles"):
            if name in kwargs:
                _check_type(name, kwargs[name], bool, "True or False")
        _check_type("initial_conditions", initial_conditions, np.ndarray, "a numpy array")
        n = number_of_robots
        if initial_conditions.size == 0:
            initial_conditions = random_poses(n)
        else:
            initial_conditions = real_array("initial_conditions", initial_conditions, f"3 × {n}")
            if initial_conditions.shape != (3, n):
                raise RobotariumError(f"initial_conditions must be a 3 × {n} array (x, y, θ per robot), "
                                      f"got shape {initial_conditions.shape}")
            bad = ~np.isfinite(initial_conditions).all(axis=0)
            if bad.any():
                raise RobotariumError(f"initial_conditions: robot(s) {np.flatnonzero(bad).tolist()} have a "
                                      f"non-finite value (NaN or inf): {initial_conditions[:, bad].T.tolist()}")
            far = np.abs(initial_conditions[2]) > MAX_HEADING
            if far.any():
                raise RobotariumError(f"initial_conditions: the heading of robot(s) {np.flatnonzero(far).tolist()} "
                                      f"is beyond ±{MAX_HEADING:g} rad, where float64 keeps no angle")
            initial_conditions = initial_conditions.copy()
            initial_conditions[2] = wrap(initial_conditions[2])
        obstacles = kwargs.get("obstacles")
        if obstacles is not None:
            obstacles = real_array("obstacles", obstacles, "M × 2 × 2")
            if obstacles.ndim != 3 or obstacles.shape[1:] != (2, 2):
                raise RobotariumError(f"obstacles must be an M × 2 × 2 array of segments, got shape {obstacles.shape}")
            bad = ~np.isfinite(obstacles).all(axis=(1, 2))
            if bad.any():
                raise RobotariumError(f"obstacles: segment(s) {np.flatnonzero(bad).tolist()} have a non-finite "
                                      "end point (NaN or inf)")
        own = {k: kwargs[k] for k in ("arena", "max_time", "name") if k in kwargs}
        if own or "overrides" in kwargs:
            settings = Settings(arena=own.get("arena", settings.arena), max_time=own.get("max_time", settings.max_time),
                                overrides=tuple(kwargs.get("overrides", settings.overrides)),
                                name=own.get("name", settings.name), release=settings.release)
        self.backend = kwargs.get("backend", defaults.backend)
        if self.backend not in ("physics", "kinematic"):
            raise RobotariumError(f"backend must be 'physics' or 'kinematic', got {self.backend!r}")
        self.seed = int(kwargs.get("seed", defaults.seed))
        self.use_distance_sensors = bool(kwargs.get("use_distance_sensors", False))
        self.session = Session(initial_conditions.T.copy(), self.backend, self.seed, settings, obstacles,
                               self.use_distance_sensors, check_physics=defaults.check_physics)
        self.number_of_robots = n
        self.show_figure = show_figure
        self.sim_in_real_time = sim_in_real_time
        self.obstacles = obstacles
        self._initial_conditions = initial_conditions.copy()
        # rps paces only when asked; here only when the script itself asks (the default: fast)
        self._pacer = Pacer() if kwargs.get("sim_in_real_time") is True else None
        self._fig = self._axes_handle = None
        self._arena_figure = None
        if show_figure:
            from .figure import ArenaFigure

            self._arena_figure = ArenaFigure(self.session.pose, boundary=kwargs.get("show_arena_boundaries", True),
                                             obstacles=obstacles if kwargs.get("show_obstacles", True) else None,
                                             robots=kwargs.get("show_robot_patches", True))
            self._fig, self._axes_handle = self._arena_figure.figure, self._arena_figure.axes

        self._velocities = np.zeros((2, n))
        self._tally = Tally(n)
        self._read_poses = False  # get_poses() was called since the last step()
        self._result = None
        self._run = run
        self.report = None  # the report method the script called
        if run is not None:
            run.instances.append(self)

    # --- the PyPI release's names (release.py) ---------------------------------------------------
    def __getattr__(self, name: str):
        if name.startswith("_") or name not in R.PYPI_ONLY:
            raise AttributeError(f"'Robotarium' object has no attribute {name!r}")
        if self.__dict__.get("_release") != R.PYPI:
            raise R.missing(name)
        values = {
            "time_step": C.TIME_STEP, "robot_diameter": C.ROBOT_DIAMETER, "robot_radius": C.ROBOT_DIAMETER / 2.0,
            "boundaries": [C.ARENA[0], C.ARENA[2], C.ARENA[1] - C.ARENA[0], C.ARENA[3] - C.ARENA[2]],
            "wheel_radius": C.WHEEL_RADIUS, "base_length": C.PYPI_BASE_LENGTH,
            "max_linear_velocity": C.MAX_LINEAR_VELOCITY, "max_angular_velocity": C.MAX_ANGULAR_VELOCITY,
            "max_wheel_velocity": C.MAX_WHEEL_VELOCITY,
            "figure": self._fig if self._fig is not None else [],
            "axes": self._axes_handle if self._axes_handle is not None else [],
            "poses": self._poses(), "velocities": self._velocities.copy(),
            "initial_conditions": self._initial_conditions.copy(),
            "call_at_scripts_end": self._call_at_scripts_end,
        }
        return values[name]

    # --- the loop of a script ---------------------------------------------------------------------
    def get_poses(self) -> np.ndarray:
        """The robots' poses (3, N): x, y, θ with θ wrapped to [−π, π); once per step()."""
        if self._read_poses:
            raise RobotariumError("get_poses() can be called only once per step(): call step() before reading "
                                  "the poses again")
        self._check_open()
        self._read_poses = True
        return self._poses()

    def set_velocities(self, ids, velocities) -> None:
        """Command robots `ids` with `velocities`: v (m/s) and w (rad/s) in two rows, assigned to
        the columns `ids` by NumPy's rules as rps 2.1 does (`velocities[:, ids] = ...`: a (2, 1)
        column serves every id, an int id takes a (2,) pair). Commands are held until set again."""
        n = self.number_of_robots
        index = np.asarray(ids)
        if index.dtype.kind not in "iu":
            what = "True/False values" if index.dtype.kind == "b" else f"{index.dtype} values"
            raise RobotariumError(f"set_velocities: ids must be integers (robot indices), got {what}: {ids!r}")
        if index.ndim > 1:
            raise RobotariumError(f"set_velocities: ids must be an int or a 1-D array of ints, got shape {index.shape}")
        listed = index.reshape(-1)
        if len(listed) and (listed.min() < -n or listed.max() >= n):
            raise RobotariumError(f"set_velocities: ids must lie in 0..{n - 1}, got {listed.tolist()}")
        v = real_array("set_velocities: velocities", velocities, "2 × len(ids)")
        if v.ndim != 2:
            raise RobotariumError(f"set_velocities: velocities must be a 2-D array (rows v and w), got shape {v.shape}")
        if v.shape[1] > n:
            raise RobotariumError(f"set_velocities: velocities has {v.shape[1]} columns, more than the "
                                  f"{n} robots")
        held = self._velocities.copy()
        try:
            held[:, index] = v
        except ValueError:
            raise RobotariumError(f"set_velocities: velocities of shape {v.shape} do not fit ids "
                                  f"{listed.tolist() if index.ndim else int(index)} (NumPy cannot broadcast "
                                  f"them to shape {held[:, index].shape})") from None
        block = held[:, listed]
        bad = ~np.isfinite(block).all(axis=0)
        if bad.any():
            raise RobotariumError(f"set_velocities: non-finite command for robot(s) {listed[bad].tolist()}: "
                                  f"{block[:, bad].tolist()}")
        self._velocities = held
        self._tally.set(listed, block)

    def step(self) -> None:
        """Count this iteration's errors, move the robots one 0.033 s tick on the backend, then (with
        sim_in_real_time=True) wait for the tick's wall-clock time."""
        if not self._read_poses:
            raise RobotariumError("call get_poses() before each step()")
        self._check_open()
        self.session.ensure_room()
        run = self._run
        if run is not None:
            run.busy = True
        try:
            self._read_poses = False
            self._tally.step(self._poses())
            self.session.step(self._velocities.T)
            if self._arena_figure is not None:
                self._arena_figure.update(self.session.pose)
        finally:
            if run is not None:
                run.busy = False
                run.after_step()
        if self._pacer is not None:
            self._pacer.wait()

    def _check_open(self) -> None:
        if self._result is not None:
            raise RobotariumError("this Robotarium's run is finished (result() or save() was called)")

    def _poses(self) -> np.ndarray:
        p = self.session.pose.T.copy()
        p[2] = wrap(p[2])
        return p

    # --- what scripts read ------------------------------------------------------------------------
    @property
    def iterations(self) -> int:
        """Iterations (step() calls) done."""
        return self.session.iterations

    @property
    def release(self) -> str:
        """The rps release whose API the object follows ("2.1" or "pypi")."""
        return self._release

    def robot_colormap(self):
        import matplotlib

        return matplotlib.colormaps["tab20"]

    def _before_first_step(self) -> bool:
        return self.session.iterations == 0

    def get_distances(self) -> np.ndarray:
        """Distance sensor readings (7, N) in m, −1 where nothing is in range (or the reading was
        lost); NaN before the first step() and without use_distance_sensors=True, as rps 2.1."""
        if self._before_first_step():
            return np.full((C.DISTANCE_SENSORS.shape[1], self.number_of_robots), np.nan)
        return self.session.distances.copy()

    def get_distance_endpoints(self) -> np.ndarray:
        """World points (2, 7, N) the distance sensors read; NaN where they read nothing."""
        from .sensors import sensor_rays

        d = self.get_distances().T  # (N, 7)
        origin, direction = sensor_rays(self.session.pose)
        with np.errstate(invalid="ignore"):
            end = origin + d[..., None] * direction
        end[~(d >= 0)] = np.nan
        return end.transpose(2, 1, 0).copy()

    def get_encoders(self) -> np.ndarray:
        """Wheel encoder counts since the start (2, N) int32, rows [left; right]."""
        return self.session.encoders.astype(np.int32)

    def _sensor(self, values: np.ndarray) -> np.ndarray:
        return np.zeros_like(values) if self._before_first_step() else values.copy()

    def get_gyros(self) -> np.ndarray:
        """Body angular velocity (3, N), rad/s, with rps's noise; zeros before the first step()."""
        return self._sensor(self.session.gyros)

    def get_accelerations(self) -> np.ndarray:
        """Accelerometer (3, N), m/s², z −9.81 at rest, with rps's noise; zeros before the first step()."""
        return self._sensor(self.session.accelerations)

    def get_magnetic_fields(self) -> np.ndarray:
        """Magnetometer (3, N), µT, with rps's noise; zeros before the first step()."""
        return self._sensor(self.session.magnetic_fields)

    def get_orientations(self) -> np.ndarray:
        """Heading in degrees, [0, 360), with rps's noise (N,); zeros before the first step()."""
        return self._sensor(self.session.orientations)

    # --- the report -------------------------------------------------------------------------------
    def _call_at_scripts_end(self) -> None:
        """The PyPI release's report: iterations, testbed time, errors."""
        self.report = C.PYPI.report
        print(report_text(self._tally, "pypi", self.backend))

    def debug(self) -> None:
        """Print rps 2.1's report: testbed time, hard errors and actuator warnings."""
        self.report = C.CURRENT.report
        print(report_text(self._tally, "2.x", self.backend))

    def errors(self, release: str = "2.x") -> dict:
        """{boundary, collision, actuator} counted so far under `release`'s rules ("pypi" or "2.x")."""
        if release not in C.RELEASES:
            raise RobotariumError(f"errors(): release must be one of {', '.join(map(repr, C.RELEASES))}, got {release!r}")
        return self._tally.errors(release)

    # --- mjformation: the run ---------------------------------------------------------------------
    @property
    def stepped(self) -> bool:
        """True once a step() has completed (a failure after it keeps partial results)."""
        return self.session.iterations > 0

    def result(self, status: str | None = None, error: str | None = None):
        """The mjformation Result of the run (ends it: no step() after). Called again with a status
        (the script failed after it), it says that status."""
        if self._result is None:
            self._result = self.session.finish(status, error)
        elif status is not None:
            self._result.status, self._result.error = status, error
        return self._result

    def robotarium_metrics(self) -> dict:
        """The `robotarium` block of metrics.json."""
        block = self._tally.as_metrics(self.report)
        block["backend"] = self.backend
        block["arena"] = self.session.settings.arena
        block["release"] = self._release
        return block

    def save(self, out=None, overwrite: bool = False, status: str | None = None, error: str | None = None):
        """Write the run directory (SPEC §8.3 plus the `robotarium` block); returns its path."""
        from .output import plan, write

        target = plan(self.session.settings.name, self.backend, out, overwrite)
        return write(self.result(status, error), target, self.robotarium_metrics())
