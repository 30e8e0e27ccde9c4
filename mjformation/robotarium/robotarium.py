"""`Robotarium`: the class Robotarium scripts drive, with mjformation's backends underneath.

    from mjformation.robotarium import Robotarium
    r = Robotarium(number_of_robots=4, show_figure=False, backend="physics")
    for _ in range(300):
        x = r.get_poses()                                   # 3 × N: x, y, θ (θ in [−π, π))
        r.set_velocities(np.arange(4), np.array([[0.1] * 4, [0.5] * 4]))   # 2 × N: v, w
        r.step()                                            # one 0.033 s tick on the backend
    r.debug()                                               # or r.call_at_scripts_end()
    run_dir = r.save("runs/my-script")                      # an ordinary run directory

It takes the constructor arguments of both rps releases (constants.py): the PyPI one's
(number_of_robots, show_figure, sim_in_real_time, initial_conditions, positional or by keyword)
and the current one's keywords (use_distance_sensors, obstacles, skip_initialization, show_*),
plus mjformation's: backend ("physics" or "kinematic"), seed (sensor noise), arena ("open" or
"walls"), max_time, overrides (`--set` items for the scenario) and name. Under
`mjformation robotarium` their defaults come from the command line.

Where it differs from rps (README "Robotarium scripts"): commands pass through the gritsbot
preset's wheel limits (both wheels scaled to 12.5 rad/s keeping the curvature, 2 m/s²) instead of
rps's clipping; the robots move on the backend (exact arcs or MuJoCo physics) instead of an Euler
step; the current release's drive onto the testbed before the experiment is not simulated (as
with skip_initialization=True); the figure is never shown and the run never waits for real time.
"""

from __future__ import annotations

import difflib
from contextvars import ContextVar
from dataclasses import dataclass, field

import numpy as np

from . import constants as C
from .errors import Tally, report_text
from .session import RobotariumError, Session, Settings

RPS_KEYWORDS = ("number_of_robots", "show_figure", "sim_in_real_time", "initial_conditions",
                "use_distance_sensors", "obstacles", "skip_initialization", "show_arena_boundaries",
                "show_robot_patches", "show_distance_endpoints", "show_distance_rays", "show_obstacles")
OWN_KEYWORDS = ("backend", "seed", "arena", "max_time", "overrides", "name")
INITIAL_SPACING = 0.2  # m, grid of random initial positions over INITIAL_AREA
INITIAL_AREA = (2.5, 1.5)


@dataclass
class RunContext:
    """Defaults for the Robotarium objects a script creates, and the objects it created."""

    backend: str = "physics"
    seed: int = 0
    settings: Settings = field(default_factory=Settings)
    instances: list = field(default_factory=list)


_CONTEXT: ContextVar[RunContext | None] = ContextVar("robotarium_run", default=None)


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


class Robotarium:
    """The Robotarium of rps, on mjformation's backends (module doc)."""

    # the current release's constants, as class attributes
    TIME_STEP = C.TIME_STEP
    MAX_LINEAR_VELOCITY = C.MAX_LINEAR_VELOCITY
    ROBOT_DIAMETER = C.ROBOT_DIAMETER
    WHEEL_RADIUS = C.WHEEL_RADIUS
    BASE_LENGTH = C.CURRENT.base_length
    COLLISION_DIAMETER = C.CURRENT.collision_diameter
    COLLISION_OFFSET = C.CURRENT.collision_offset
    BOUNDARIES = np.array(C.ARENA)
    CENTER_OFFSET = C.CENTER_OFFSET
    DISTANCE_SENSOR_ERROR = C.DISTANCE_ERROR
    DISTANCE_SENSOR_DROPOUT_PROB = C.DISTANCE_DROPOUT
    DISTANCE_SENSOR_OUTLIER_PROB = C.DISTANCE_OUTLIER
    DISTANCE_SENSOR_RANGE = C.DISTANCE_RANGE
    DISTANCE_SENSORS_ORIENTATION = C.DISTANCE_SENSORS
    ENCODER_COUNTS_PER_REVOLUTION = C.ENCODER_COUNTS_PER_REVOLUTION
    MOTOR_GEAR_RATIO = C.MOTOR_GEAR_RATIO
    MAX_WHEEL_VELOCITY = C.MAX_WHEEL_VELOCITY
    MAX_ANGULAR_VELOCITY = C.MAX_ANGULAR_VELOCITY

    def __init__(self, number_of_robots=-1, show_figure=True, sim_in_real_time=True,
                 initial_conditions=np.array([]), **kwargs):
        unknown = [k for k in kwargs if k not in RPS_KEYWORDS + OWN_KEYWORDS]
        if unknown:
            close = difflib.get_close_matches(unknown[0], RPS_KEYWORDS + OWN_KEYWORDS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise RobotariumError(f"Robotarium() got an unknown keyword argument {unknown[0]!r}{hint}")
        run = _CONTEXT.get()
        defaults = run or RunContext()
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
        elif initial_conditions.shape != (3, n) or not np.isfinite(initial_conditions).all():
            raise RobotariumError(f"initial_conditions must be a finite 3 × {n} array (x, y, θ per robot), "
                                  f"got shape {initial_conditions.shape}")
        obstacles = kwargs.get("obstacles")
        if obstacles is not None:
            obstacles = np.asarray(obstacles, dtype=float)
            if obstacles.ndim != 3 or obstacles.shape[1:] != (2, 2) or not np.isfinite(obstacles).all():
                raise RobotariumError(f"obstacles must be an M × 2 × 2 array of segments, got shape {obstacles.shape}")
        settings = defaults.settings
        own = {k: kwargs[k] for k in ("arena", "max_time", "name") if k in kwargs}
        if own or "overrides" in kwargs:
            settings = Settings(arena=own.get("arena", settings.arena), max_time=own.get("max_time", settings.max_time),
                                overrides=tuple(kwargs.get("overrides", settings.overrides)),
                                name=own.get("name", settings.name))
        self.backend = kwargs.get("backend", defaults.backend)
        if self.backend not in ("physics", "kinematic"):
            raise RobotariumError(f"backend must be 'physics' or 'kinematic', got {self.backend!r}")
        self.seed = int(kwargs.get("seed", defaults.seed))
        self.use_distance_sensors = bool(kwargs.get("use_distance_sensors", False))
        self._session = Session(initial_conditions.T.copy(), self.backend, self.seed, settings, obstacles,
                                self.use_distance_sensors)

        # the PyPI release's attributes
        self.number_of_robots = n
        self.show_figure = show_figure
        self.sim_in_real_time = sim_in_real_time  # accepted; a run never waits for real time
        self.initial_conditions = initial_conditions.copy()
        self.boundaries = [C.ARENA[0], C.ARENA[2], C.ARENA[1] - C.ARENA[0], C.ARENA[3] - C.ARENA[2]]
        self.time_step = C.TIME_STEP
        self.robot_diameter = C.ROBOT_DIAMETER
        self.robot_radius = C.ROBOT_DIAMETER / 2.0
        self.wheel_radius = C.WHEEL_RADIUS
        self.base_length = C.PYPI.base_length
        self.max_linear_velocity = C.MAX_LINEAR_VELOCITY
        self.max_angular_velocity = C.MAX_ANGULAR_VELOCITY
        self.max_wheel_velocity = C.MAX_WHEEL_VELOCITY
        self.obstacles = obstacles
        self.figure, self.axes = [], []
        self._arena_figure = None
        if show_figure:
            from .figure import ArenaFigure

            self._arena_figure = ArenaFigure(self._session.pose, boundary=kwargs.get("show_arena_boundaries", True),
                                             obstacles=obstacles if kwargs.get("show_obstacles", True) else None,
                                             robots=kwargs.get("show_robot_patches", True))
            self.figure, self.axes = self._arena_figure.figure, self._arena_figure.axes
            self._fig, self._axes_handle = self.figure, self.axes  # the current release's names

        self._velocities = np.zeros((2, n))
        self._tally = Tally(n)
        self._read_poses = False  # get_poses() was called since the last step()
        self._stepped_once = False
        self._result = None
        self.report = None  # the report method the script called
        if run is not None:
            run.instances.append(self)

    # --- the loop of a script ---------------------------------------------------------------------
    def get_poses(self) -> np.ndarray:
        """The robots' poses (3, N): x, y, θ with θ wrapped to [−π, π); once per step()."""
        if self._read_poses:
            raise RobotariumError("get_poses() can be called only once per step(): call step() before reading "
                                  "the poses again")
        self._check_open()
        self._read_poses = True
        return self.poses

    def set_velocities(self, ids, velocities) -> None:
        """Command robots `ids` with `velocities` (2, len(ids)): forward speed v (m/s), yaw rate
        w (rad/s). Commands are held until set again."""
        ids = np.asarray(ids, dtype=int).reshape(-1)
        v = np.asarray(velocities, dtype=float)
        if v.ndim == 1 and len(ids) == 1 and v.size == 2:
            v = v.reshape(2, 1)
        if v.ndim != 2 or v.shape != (2, len(ids)):
            raise RobotariumError(f"set_velocities: velocities must be 2 × {len(ids)} (v; w per id), got shape {v.shape}")
        if len(ids) and (ids.min() < 0 or ids.max() >= self.number_of_robots):
            raise RobotariumError(f"set_velocities: ids must lie in 0..{self.number_of_robots - 1}, got {ids.tolist()}")
        bad = ~np.isfinite(v).all(axis=0)
        if bad.any():
            raise RobotariumError(f"set_velocities: non-finite command for robot(s) {ids[bad].tolist()}: {v[:, bad].tolist()}")
        self._velocities[:, ids] = v
        self._tally.set(ids, v)

    def step(self) -> None:
        """Count this iteration's errors, then move the robots one 0.033 s tick on the backend."""
        if not self._read_poses:
            raise RobotariumError("call get_poses() before each step()")
        self._check_open()
        self._session.ensure_room()
        self._read_poses = False
        self._tally.step(self.poses)
        self._stepped_once = True
        self._session.step(self._velocities.T)
        if self._arena_figure is not None:
            self._arena_figure.update(self._session.pose)

    def _check_open(self) -> None:
        if self._result is not None:
            raise RobotariumError("this Robotarium's run is finished (result() or save() was called)")

    # --- what scripts read ------------------------------------------------------------------------
    @property
    def poses(self) -> np.ndarray:
        """The current poses (3, N), θ wrapped to [−π, π) (PyPI's attribute)."""
        p = self._session.pose.T.copy()
        p[2] = np.arctan2(np.sin(p[2]), np.cos(p[2]))
        return p

    @property
    def velocities(self) -> np.ndarray:
        """The commands held now (2, N)."""
        return self._velocities.copy()

    @property
    def iterations(self) -> int:
        return self._session.iterations

    def robot_colormap(self):
        import matplotlib

        return matplotlib.colormaps["tab20"]

    def get_distances(self) -> np.ndarray:
        """Distance sensor readings (7, N) in m, −1 where nothing is in range (or the reading was
        lost); NaN everywhere without use_distance_sensors=True, as rps."""
        return self._session.distances.copy()

    def get_distance_endpoints(self) -> np.ndarray:
        """World points (2, 7, N) the distance sensors read; NaN where they read nothing."""
        from .sensors import sensor_rays

        d = self._session.distances.T  # (N, 7)
        origin, direction = sensor_rays(self._session.pose)
        end = origin + d[..., None] * direction
        end[~(d >= 0)] = np.nan
        return end.transpose(2, 1, 0).copy()

    def get_encoders(self) -> np.ndarray:
        """Wheel encoder counts since the start (2, N) int32, rows [left; right]."""
        return self._session.encoders.astype(np.int32)

    def get_gyros(self) -> np.ndarray:
        return self._session.gyros.copy()

    def get_accelerations(self) -> np.ndarray:
        return self._session.accelerations.copy()

    def get_magnetic_fields(self) -> np.ndarray:
        return self._session.magnetic_fields.copy()

    def get_orientations(self) -> np.ndarray:
        """Heading in degrees, [0, 360), with rps's noise (N,)."""
        return self._session.orientations.copy()

    # --- the report -------------------------------------------------------------------------------
    def call_at_scripts_end(self) -> None:
        """Print the PyPI release's report: iterations, testbed time, errors."""
        self.report = C.PYPI.report
        print(report_text(self._tally, "pypi", self.backend))

    def debug(self) -> None:
        """Print the current release's report: testbed time, hard errors and actuator warnings."""
        self.report = C.CURRENT.report
        print(report_text(self._tally, "2.x", self.backend))

    def errors(self, release: str = "2.x") -> dict:
        """{boundary, collision, actuator} counted so far under `release`'s rules ("pypi" or "2.x")."""
        return self._tally.errors(release)

    # --- mjformation: the run ---------------------------------------------------------------------
    @property
    def stepped(self) -> bool:
        """True once step() has run (a failure after it keeps partial results)."""
        return self._stepped_once

    def result(self, status: str | None = None, error: str | None = None):
        """The mjformation Result of the run (ends it: no step() after)."""
        if self._result is None:
            self._result = self._session.finish(status, error)
        return self._result

    def robotarium_metrics(self) -> dict:
        """The `robotarium` block of metrics.json."""
        block = self._tally.as_metrics(self.report)
        block["backend"] = self.backend
        block["arena"] = self._session.settings.arena
        return block

    def save(self, out=None, overwrite: bool = False, status: str | None = None, error: str | None = None):
        """Write the run directory (SPEC §8.3 plus the `robotarium` block); returns its path."""
        from .output import plan, write

        target = plan(self._session.settings.name, self.backend, out, overwrite)
        return write(self.result(status, error), target, self.robotarium_metrics())
