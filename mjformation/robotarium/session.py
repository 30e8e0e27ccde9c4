"""One Robotarium run on a mjformation backend, iteration by iteration: the engine under `Robotarium`.

A `Session` is an ordinary mjformation run whose controller is the script: it builds the scenario
of N robots (preset `gritsbot`, control_dt = 0.033 s, the script's initial poses; `--set` items
apply to it as to any scenario), the backend (physics: the world of `build_world` plus the arena
and sensors of arena.py) and the run loop of `mjformation.simulate.Loop`, whose controller returns
the command the script set last. `step(cmd)` runs one tick: the same limits, wheel mapping and
motors as every run, the same result arrays. `finish()` gives the `Result` of the ticks done, whose
scenario replays the script's raw commands (replay.py), ready for `results.write`.

The result arrays are allocated for `max_time` of testbed time (untouched pages cost no memory):
a script that steps past it stops with an error.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .. import scenario as _scenario
from ..backends import Diverged
from ..notes import note
from ..schema import ScenarioError
from ..simulate import Loop
from . import sensors
from .constants import DISTANCE_SENSORS, REPLAY_TYPE, TIME_STEP

PRESET = "gritsbot"
PHYSICS_TIMESTEP = 0.00165  # s: 20 MuJoCo steps per 0.033 s tick (0.002 s does not divide it)
DEFAULT_MAX_TIME = 600.0  # s of testbed time
PLUGIN = "mjformation.robotarium.replay"
ARENAS = ("open", "walls")
OWN_KEYS = ("arena", "max_time", "name", "release")
FIXED_KEYS = {  # scenario keys a Robotarium run sets itself: refused in --set
    "duration": "a Robotarium run lasts as long as the script steps (its limit: --set max_time=SECONDS)",
    "control_dt": f"a Robotarium run keeps its {TIME_STEP} s tick",
}
RELEASES = ("2.1", "pypi")


class RobotariumError(ValueError):
    """A script used the Robotarium in a way rps refuses (or mjformation cannot run)."""


@dataclass(frozen=True)
class Settings:
    """mjformation's settings of a Robotarium run, besides the backend and the seed.

    arena: "open" (rps's: errors counted, nothing stops a robot) or "walls" (the boundary is
    four walls in the physics world; sensors see them on both backends).
    max_time: testbed time (s) the run may last. overrides: `--set path=value` items for the
    scenario (physics.friction=0.5, limits=none, physics.sensing=odometry, robot=burger, ...).
    name: the scenario name (result paths). release: the rps API the script is held to
    ("2.1" or "pypi"; None: the installed rps, release.py)."""

    arena: str = "open"
    max_time: float = DEFAULT_MAX_TIME
    overrides: tuple[str, ...] = ()
    name: str = "robotarium"
    release: str | None = None

    def __post_init__(self):
        if self.arena not in ARENAS:
            raise ScenarioError("arena", f"must be one of {', '.join(ARENAS)}, got {self.arena!r}")
        if not (isinstance(self.max_time, (int, float)) and math.isfinite(self.max_time)
                and self.max_time >= TIME_STEP):
            raise ScenarioError("max_time", f"must be a testbed time of at least {TIME_STEP} s, got {self.max_time!r}")
        if not _scenario.NAME_RE.fullmatch(str(self.name)):
            raise ScenarioError("name", f"{self.name!r} must match [A-Za-z0-9_-]+")
        if self.release is not None and self.release not in RELEASES:
            raise ScenarioError("release", f"must be one of {', '.join(RELEASES)}, got {self.release!r}")
        for item in self.overrides:
            key = item.partition("=")[0].strip()
            root = key.split(".")[0]
            if root in FIXED_KEYS:
                raise ScenarioError(key, FIXED_KEYS[root])

    @classmethod
    def from_sets(cls, items, name: str = "robotarium") -> "Settings":
        """Settings from `--set KEY=VALUE` items: arena, max_time and name are the Robotarium's own,
        every other item goes to the scenario."""
        own, rest = {"name": name}, []
        for item in items:
            key, sep, value = item.partition("=")
            key = key.strip()
            if key in OWN_KEYS:
                if not sep:
                    raise ScenarioError("--set", f"expected {key}=VALUE, got {item!r}")
                own[key] = float(value) if key == "max_time" and _is_number(value) else value.strip()
            else:
                rest.append(item)
        return cls(overrides=tuple(rest), **own)


def capacity(settings: Settings) -> int:
    """Iterations a run may take: max_time of testbed time."""
    return int(math.floor(settings.max_time / TIME_STEP + 1e-9))


def check_settings(settings: Settings) -> None:
    """Refuse bad `--set` items before a script runs: they must make a valid scenario (of one
    robot, as long as max_time allows: what a run's arrays are allocated for)."""
    data = scenario_data(robot_names(1), np.zeros((1, 3)), capacity(settings), 0, settings)
    build_scenario(data, settings.overrides)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def robot_names(n: int) -> list[str]:
    return [f"r{i}" for i in range(n)]


def scenario_data(names, pose: np.ndarray, ticks: int, seed: int, settings: Settings, commands=None,
                  obstacles=None) -> dict:
    """The plain scenario of a Robotarium run of `ticks` iterations; `commands`: replay rows."""
    ctrl = {"type": REPLAY_TYPE, "arena": settings.arena}
    if commands is not None:
        ctrl["commands"] = commands
    if obstacles is not None and len(obstacles):
        ctrl["obstacles"] = np.asarray(obstacles, dtype=float).tolist()
    return {
        "schema": _scenario.SCHEMA_VERSION,
        "name": settings.name,
        "notes": "A Robotarium script (mjformation robotarium): controller robotarium_replay replays the raw "
                 "commands it set at every 0.033 s iteration, open loop; the leader entry is not used.",
        "seed": int(seed),
        "duration": round(ticks * TIME_STEP, 9),
        "control_dt": TIME_STEP,
        "robot": PRESET,
        "plugins": [PLUGIN],
        "robots": [{"name": n, "pose": [float(c) for c in p]} for n, p in zip(names, pose)],
        "leader": {"robot": names[0], "inputs": [[0, 0.0, 0.0]]},
        "controller": ctrl,
        "physics": {"timestep": PHYSICS_TIMESTEP},
    }


def build_scenario(data: dict, overrides) -> _scenario.Scenario:
    return _scenario.from_dict(data, list(overrides))


class Session:
    """A Robotarium run on a backend (module doc). Poses are (N, 3) rows, commands (N, 2)."""

    def __init__(self, pose: np.ndarray, backend: str = "physics", seed: int = 0,
                 settings: Settings = Settings(), obstacles=None, distance_sensors: bool = False,
                 check_physics: bool = False):
        from .arena import boundary_segments

        pose = np.asarray(pose, dtype=float).reshape(-1, 3)
        self.n = n = len(pose)
        self.names = robot_names(n)
        self.settings, self.seed, self.backend = settings, int(seed), backend
        self.obstacles = (np.zeros((0, 2, 2)) if obstacles is None
                          else np.asarray(obstacles, dtype=float).reshape(-1, 2, 2))
        self.distance_sensors = bool(distance_sensors)
        self.capacity = capacity(settings)
        data = scenario_data(self.names, pose, self.capacity, seed, settings, obstacles=self.obstacles)
        self.scenario = sc = build_scenario(data, settings.overrides)
        if sc.control_dt != TIME_STEP or len(sc.robots) != n:
            raise ScenarioError("--set", f"a Robotarium run keeps its {TIME_STEP} s tick and the script's robots")
        self.length = np.array([r.preset.length for r in sc.robots])
        self.width = np.array([r.preset.width for r in sc.robots])
        sides, self.circles = sensors.scenario_obstacles(sc.obstacles)
        self.walls = np.concatenate([boundary_segments() if settings.arena == "walls" else np.zeros((0, 2, 2)),
                                     self.obstacles, sides])
        self.readout = None
        if settings.arena == "walls" and backend == "kinematic":
            note("arena=walls: the kinematic backend has no walls, so its robots drive through the boundary "
                 "(the distance sensors see it and rps's boundary errors are counted; on physics the walls stop them)")
        if check_physics and backend != "physics":  # the physics run of the same script would refuse it
            self._physics_world(sc)
        sim = self._backend(sc, backend)
        try:
            self.loop = Loop(sc, sim)
        except ScenarioError as exc:
            if exc.path == "duration":  # the arrays for max_time do not fit
                raise ScenarioError("max_time", exc.message) from None
            raise
        self.loop.controller = self._command
        self._cmd = np.zeros((n, 2))
        self.rng = np.random.default_rng(self.seed)
        self.status, self.error = "complete", None
        self._torn = False  # a step() raised inside the tick: the loop's last state is not a tick's
        self.started = time.perf_counter()
        self.encoders = np.zeros((2, n))
        self._wheel_angle = np.zeros((2, n))  # [left; right], for the encoders
        self._vel_prev = np.zeros((n, 2))
        self._wheel_angle[:] = self._wheel_angles()
        self._read_sensors()

    # --- construction ---------------------------------------------------------------------------
    def _backend(self, sc, backend: str):
        if backend == "kinematic":
            from ..backends.kinematic import KinematicBackend

            return KinematicBackend(sc)
        if backend != "physics":
            raise ScenarioError("--backend", f"unknown backend {backend!r} (kinematic or physics)")
        from ..backends.physics import PhysicsBackend
        from .arena import Readout

        sim = PhysicsBackend(sc, arena=self._physics_world(sc))
        self.readout = Readout(sim.model, self.names, self.distance_sensors)
        return sim

    def _physics_world(self, sc):
        """What the run's MuJoCo world adds to the scenario's (`arena.Arena`: walls, obstacles,
        sensors), after the physics backend's checks (which refuse overlapping starts and obstacles
        on a start footprint)."""
        from .arena import Arena

        sc.check_for_physics()
        return Arena.of(self.settings.arena == "walls", self.obstacles, self.distance_sensors)

    def _command(self, state, k: int) -> np.ndarray:
        return self._cmd

    # --- stepping ---------------------------------------------------------------------------------
    @property
    def iterations(self) -> int:
        """Iterations (ticks) done: step() calls that integrated."""
        return self.loop.k

    @property
    def pose(self) -> np.ndarray:
        """(N, 3) the state the script sees now (θ unwrapped); the backend's buffer."""
        return self.loop.state.pose

    def ensure_room(self) -> None:
        """Raise RobotariumError if one more step would run past max_time."""
        if self.loop.k >= self.capacity:
            raise RobotariumError(f"the script ran past max_time = {self.settings.max_time:g} s of testbed time "
                                  f"({self.capacity} iterations; raise it with --set max_time=SECONDS)")

    def step(self, cmd: np.ndarray) -> None:
        """Hold the raw commands `cmd` (N, 2) over one 0.033 s tick; raises Diverged, and
        RobotariumError past max_time."""
        self.ensure_room()
        self._cmd[:] = cmd
        self._vel_prev[:] = self.loop.state.vel
        self._torn = True  # until the tick and its sensor readings are done
        try:
            self.loop.run(1)
        except Diverged as exc:
            self.status, self.error = "diverged", str(exc)
            raise
        self._read_sensors()
        self._torn = False

    # --- sensors ----------------------------------------------------------------------------------
    def _wheel_angles(self) -> np.ndarray:
        """Wheel angles [left; right] (2, N): physics from the wheel joints, kinematic the integral
        of the applied wheel speeds (accumulated in _read_sensors)."""
        if self.readout is None:
            return self._wheel_angle
        q = self.loop.sim.data.qpos[self.loop.sim.index.wheel_q]  # (N, 2) right, left
        return q[:, ::-1].T.copy()

    def _read_sensors(self) -> None:
        loop, rng = self.loop, self.rng
        if self.readout is None:
            turned = (loop.omega_prev[:, ::-1].T * TIME_STEP) if loop.k > 0 else np.zeros((2, self.n))
            angle = self._wheel_angle + turned
            v, w = loop.state.vel[:, 0], loop.state.vel[:, 1]
            gyro, acc = sensors.unicycle_imu(v, self._vel_prev[:, 0], w, self._vel_prev[:, 1], TIME_STEP)
            theta = loop.state.pose[:, 2]
            magnetic = sensors.magnetic_field(theta)
        else:
            angle = self._wheel_angles()
            turned = angle - self._wheel_angle
            gyro, acc, magnetic, theta = self.readout.imu(loop.sim.data)
        if loop.k > 0:
            self.encoders += sensors.encoder_increment(turned, rng)
        self._wheel_angle = angle
        self.gyros, self.accelerations, self.magnetic_fields, self.orientations = sensors.with_noise(
            gyro, acc, magnetic, theta, rng)
        if self.distance_sensors:
            if self.readout is None:
                true = sensors.true_distances(loop.state.pose, self.length, self.width, self.walls, self.circles)
            else:
                true = self.readout.distances(loop.sim.data)
            self.true_distances = true
            self.distances = sensors.noisy_distances(true, rng)
        else:
            self.distances = np.full((DISTANCE_SENSORS.shape[1], self.n), np.nan)

    # --- the end ----------------------------------------------------------------------------------
    def finish(self, status: str | None = None, error: str | None = None):
        """The Result of the run so far (status complete, failed, diverged or interrupted), its
        scenario the replay of the commands. The state after the last completed step is logged
        (ticks 0..K), except after a divergence, whose last state is not a state."""
        loop = self.loop
        status = status or self.status
        error = error if error is not None else self.error
        K = loop.k
        if K == 0:
            raise RobotariumError("the script never called step(): there is no run to keep")
        if not self._torn:  # ticks 0..K logged; a step cut short (diverged, raised) leaves 0..K-1 of 0..K
            loop.scenario = self._final_scenario(K)  # T = K: logs tick K, integrates no further
            loop.run(1)
        loop.close()
        result = loop.finish(time.perf_counter() - self.started)
        logged = loop.k
        result.arrays = {key: (a if key == "names" else a[:logged]) for key, a in result.arrays.items()}
        result.scenario = self._final_scenario(K, result.arrays["cmd"])
        result.ticks_completed = logged
        result.status, result.error = status, error
        return result

    def _final_scenario(self, ticks: int, cmd=None):
        """The scenario of a run of `ticks` iterations; with the logged raw commands, their replay."""
        from .replay import command_rows

        commands = None if cmd is None else command_rows(np.asarray(cmd), TIME_STEP, self.names)
        data = scenario_data(self.names, self.scenario_pose0(), ticks, self.seed, self.settings, commands,
                             self.obstacles)
        return build_scenario(data, self.settings.overrides)

    def scenario_pose0(self) -> np.ndarray:
        return np.array([r.pose for r in self.scenario.robots], dtype=float)
