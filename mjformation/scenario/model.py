"""The scenario format as typed dataclasses (SPEC §8.1), and the checks across their keys.

Their fields, types, defaults and `doc` strings are the schema: what `schema.build` validates
and what `mjformation schema` prints. A `Scenario` is validated once, when it is built; everything
downstream can trust it. `to_dict` / `to_yaml` write it back as the resolved scenario.
"""

from __future__ import annotations

import dataclasses
import math
import re
from contextvars import ContextVar
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml

from .. import controllers
from ..channel import CommunicationSpec, ticks_of
from ..controllers.user import FreeConfig, build_free_config, find_entry_point, import_plugin
from ..geometry import footprints_overlap
from ..graph import Graph, GraphError, validate as validate_graph
from ..obstacles import Obstacle, check_obstacles, obstacle_at_start
from ..robot import DEFAULT_PRESET, PRESETS, FleetLimits, Preset
from ..safety import SafetySpec
from ..ticks import whole_ratio
from ..schema import (WORLD_EXTENT, ScenarioError, build, check_range, convert, join, option, parse_number, shorten,
                      suggest, to_plain)

SCHEMA_VERSION = 1
NAME_RE = re.compile(r"[A-Za-z0-9_-]+")
# a name becomes one component of every path the project derives from it; the longest is the
# renders/ copy `<name>-kinematic-<YYYYmmdd-HHMMSS>-<n>.mp4`: 128 + 37 bytes stays far below the
# 255 bytes a file name may have (run directories `<name>/`, transients `.<stamp>.partial-<pid>`)
MAX_NAME_LEN = 128
ROBOT_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def _positive(obj, path: str, *keys: str) -> None:
    for key in keys:
        value = getattr(obj, key)
        if value is not None and value <= 0:
            raise ScenarioError(join(path, key), f"must be positive, got {value:g}")


def _non_negative(obj, path: str, *keys: str) -> None:
    for key in keys:
        if getattr(obj, key) < 0:
            raise ScenarioError(join(path, key), f"must not be negative, got {getattr(obj, key):g}")


MAX_TICKS = 100_000_000  # 10^8 ticks: 11.6 days at 100 Hz; result arrays ≈ 7 GB per robot-decade
MAX_ROBOTS = 10_000
MAX_HEADING = 1e7  # rad: the largest |θ| of a start pose (cos, sin still good to ~1e-9 rad there)
MAX_STEPS_PER_TICK = 100_000


# --- the parts of a scenario ----------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Limits:
    max_speed: float = option(doc="forward speed limit (m/s); wheel limit ω_max = max_speed / r")
    max_accel: float = option(doc="forward acceleration limit (m/s²); per wheel α = max_accel / r")

    def check(self, path: str) -> None:
        _positive(self, path, "max_speed", "max_accel")


def _parse_limits(value: Any, path: str):
    if value == "none":
        return "none"
    if isinstance(value, str):
        raise ScenarioError(path, f"must be a mapping {{max_speed, max_accel}} or 'none', got {value!r}")
    return build(Limits, value, path)


@dataclass(frozen=True, kw_only=True)
class RobotEntry:
    name: str = option(doc="robot name [A-Za-z][A-Za-z0-9_]*, unique; order = index in results")
    pose: tuple[float, float, float] = option(doc="initial pose [x, y, θ] (m, m, rad) of the axle midpoint")
    speed: float = option(0.0, "initial forward speed (m/s): the speed state and the measured speed at t_0")
    robot: str | None = option(None, "preset of this robot (mixed fleets); default: the top-level `robot`")
    preset: Preset = dataclasses.field(default=None, init=False, repr=False, compare=False)

    def check(self, path: str) -> None:
        if not ROBOT_NAME_RE.fullmatch(self.name):
            raise ScenarioError(join(path, "name"), f"{self.name!r} is not a valid robot name ([A-Za-z][A-Za-z0-9_]*)")
        for k, (c, bound) in enumerate(zip(self.pose, (WORLD_EXTENT, WORLD_EXTENT, MAX_HEADING))):
            check_range(join(path, f"pose.{k}"), c, -bound, bound, "rad" if k == 2 else "m")
        if self.robot is not None and self.robot not in PRESETS:
            raise ScenarioError(join(path, "robot"), f"unknown preset {self.robot!r}{suggest(self.robot, PRESETS)}")


@dataclass(frozen=True, kw_only=True)
class Reference:
    speed: float = option(doc="reference speed V_ref (m/s)")
    heading: float = option(doc="reference heading θ_ref (rad)")
    k_heading: float | None = option(None, "heading gain; default: the consensus controller's, else 1")
    k_speed: float | None = option(None, "speed gain; default: the consensus controller's, else 1")

    def check(self, path: str) -> None:
        _positive(self, path, "k_heading", "k_speed")


@dataclass(frozen=True, kw_only=True)
class LeaderSpec:
    robot: str = option(doc="name of the fleet leader")
    reference: Reference | None = option(None, "follow a reference speed and heading (first-order laws with the gains below)")
    inputs: tuple[tuple[float, float, float], ...] | None = option(
        None, "or a schedule of rows [t_start, v, w], piecewise constant, first row at 0"
    )

    def check(self, path: str) -> None:
        if (self.reference is None) == (self.inputs is None):
            raise ScenarioError(path, "give exactly one of `reference` and `inputs`")
        if self.inputs is not None:
            if not self.inputs:
                raise ScenarioError(join(path, "inputs"), "needs at least one row")
            if self.inputs[0][0] != 0:
                raise ScenarioError(join(path, "inputs.0"), "the first row must start at t = 0")
            for i in range(1, len(self.inputs)):
                if self.inputs[i][0] <= self.inputs[i - 1][0]:
                    raise ScenarioError(join(path, f"inputs.{i}"), "t_start must be strictly increasing")


@dataclass(frozen=True, kw_only=True)
class Edge:
    sender: str
    receiver: str
    weight: float = 1.0

    def to_plain(self):
        return [self.sender, self.receiver, self.weight]


def _parse_edges(value: Any, path: str) -> tuple[Edge, ...]:
    if not isinstance(value, list):
        raise ScenarioError(path, "expected a list of [sender, receiver] or [sender, receiver, weight]")
    edges = []
    for i, item in enumerate(value):
        where = join(path, i)
        if not isinstance(item, list) or len(item) not in (2, 3):
            raise ScenarioError(where, f"expected [sender, receiver] or [sender, receiver, weight], got {item!r}")
        sender = convert(str, item[0], join(where, 0))
        receiver = convert(str, item[1], join(where, 1))
        weight = parse_number(item[2], join(where, 2)) if len(item) == 3 else 1.0
        if weight <= 0:
            raise ScenarioError(join(where, 2), f"edge weight must be positive, got {weight:g}")
        edges.append(Edge(sender=sender, receiver=receiver, weight=weight))
    return tuple(edges)


@dataclass(frozen=True, kw_only=True)
class GraphSpec:
    edges: tuple[Edge, ...] | None = option(
        None, "edges by robot name, sender -> receiver", parse=_parse_edges,
        shown="list of [sender, receiver] or [sender, receiver, weight] (optional)",
    )
    adjacency: tuple[tuple[float, ...], ...] | None = option(
        None, "or a weighted adjacency matrix, A[i][j] > 0 iff j -> i (row = receiver)"
    )

    def check(self, path: str) -> None:
        if (self.edges is None) == (self.adjacency is None):
            raise ScenarioError(path, "give exactly one of `edges` and `adjacency`")


@dataclass(frozen=True, kw_only=True)
class Patch:
    center: tuple[float, float] = option(doc="patch centre [x, y] (m)")
    size: tuple[float, float] = option(doc="patch side lengths [sx, sy] (m)")
    friction: float = option(doc="wheel–floor friction coefficient on the patch")

    def check(self, path: str) -> None:
        if min(self.size) <= 0:
            raise ScenarioError(join(path, "size"), "side lengths must be positive")
        _positive(self, path, "friction")


@dataclass(frozen=True, kw_only=True)
class RobotOverride:
    payload: float = option(0.0, "extra mass on the chassis (kg)")
    wheel_radius_error: float = option(0.0, "real wheel radius = r · (1 + error); the controller uses r")
    motor_torque: float | None = option(None, "motor torque limit (N·m); default: the preset's")

    def check(self, path: str) -> None:
        _non_negative(self, path, "payload")
        _positive(self, path, "motor_torque")
        if not -0.5 < self.wheel_radius_error < 0.5:
            raise ScenarioError(join(path, "wheel_radius_error"), "must be within (-0.5, 0.5)")


def _parse_threads(value: Any, path: str) -> int | str:
    if value == "auto" or (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
        return value
    raise ScenarioError(path, f"must be a positive whole number or auto, got {shorten(repr(value))}")


@dataclass(frozen=True, kw_only=True)
class PhysicsSpec:
    timestep: float = option(0.002, "MuJoCo timestep (s); control_dt / timestep must be a whole number")
    friction: float = option(1.0, "wheel–floor friction coefficient μ")
    patches: tuple[Patch, ...] = option((), "floor patches of other friction (an ice patch)")
    sensing: Literal["truth", "odometry"] = option("truth", "pose from the simulator, or dead-reckoned from wheels")
    pose_noise: float = option(0.0, "standard deviation of the measured pose (m and rad), from the seed")
    encoder_noise: float = option(0.0, "standard deviation of the wheel speed readings (rad/s)")
    latency_ticks: int = option(0, "actuation latency: whole control ticks between command and motor")
    threads: Any = option(1, "MuJoCo threads stepping the world (auto: the cores this process may use); results "
                          "do not depend on it", parse=_parse_threads, shown="int | auto")
    overrides: dict[str, RobotOverride] = option(
        None, "per-robot physical changes by robot name", factory=dict
    )

    def check(self, path: str) -> None:
        _positive(self, path, "timestep", "friction")
        _non_negative(self, path, "pose_noise", "encoder_noise", "latency_ticks")
        if self.encoder_noise > 0 and self.sensing != "odometry":
            raise ScenarioError(join(path, "encoder_noise"), "only odometry reads the wheel encoders: with sensing: "
                                "truth it would have no effect (set physics.sensing: odometry)")


# set while a file is loaded (its directory: where relative plugin paths start) and while a run is
# read back (no plugin or entry point is imported): `load` and `read_back`
BASE_DIR: ContextVar[Path | None] = ContextVar("scenario_base_dir", default=None)
READ_BACK: ContextVar[bool] = ContextVar("scenario_read_back", default=False)


def _parse_plugins(value: Any, path: str) -> tuple[str, ...]:
    items = convert(tuple[str, ...], value, path)
    if READ_BACK.get():
        return items
    return tuple(import_plugin(spec, BASE_DIR.get(), join(path, i)) for i, spec in enumerate(items))


def _parse_robots(value: Any, path: str) -> tuple[RobotEntry, ...]:
    if isinstance(value, list) and len(value) > MAX_ROBOTS:
        raise ScenarioError(path, f"{len(value):,} robots: at most {MAX_ROBOTS:,} are supported")
    return convert(tuple[RobotEntry, ...], value, path)


def _parse_controller(value: Any, path: str):
    if not isinstance(value, dict):
        raise ScenarioError(path, "expected a mapping with a `type`")
    kind = value.get("type")
    if kind is None:
        raise ScenarioError(join(path, "type"), f"is required (one of {', '.join(controllers.REGISTRY)})")
    if not isinstance(kind, str):
        raise ScenarioError(join(path, "type"), f"expected a controller name, got {kind!r}")
    if kind not in controllers.REGISTRY and READ_BACK.get():
        return build_free_config(value, path)
    if kind not in controllers.REGISTRY and not find_entry_point(kind):
        raise ScenarioError(
            join(path, "type"),
            f"unknown controller {kind!r}{suggest(kind, controllers.REGISTRY)}; "
            f"known: {', '.join(controllers.REGISTRY)} (a user controller needs `plugins:` naming its module)",
        )
    config = controllers.REGISTRY[kind].config
    if config is FreeConfig:
        return build_free_config(value, path)
    for key in value:
        owners = controllers.types_with_key(key, kind) if isinstance(key, str) and key != "type" else []
        if owners and key not in {f.name for f in dataclasses.fields(config)}:
            raise ScenarioError(join(path, key), f"unknown key for controller {kind!r}: {key!r} belongs to "
                                                 f"controller type {' and '.join(map(repr, owners))}")
    return build(config, value, path)


# --- the scenario ---------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One experiment: robots, leader, graph, controller, time and physics (SPEC §8.1)."""

    schema: int = option(SCHEMA_VERSION, "version of this format")
    name: str = option(doc=f"[A-Za-z0-9_-]+, at most {MAX_NAME_LEN} characters; used in result paths")
    notes: str = option("", "free text, kept in the resolved scenario")
    seed: int = option(0, "seed of every random source (noise, communication)")
    duration: float = option(doc="simulated time (s); duration / control_dt must be a whole number")
    control_dt: float = option(0.01, "control interval (s): the zero-order hold")
    record_dt: float | None = option(
        None, "recording interval (s), a whole multiple of control_dt: results.npz holds every record_dt and "
        "the last tick; every tick is still simulated and measured (default: every tick)"
    )
    robot: str = option(DEFAULT_PRESET, f"default robot preset: {', '.join(PRESETS)}")
    plugins: tuple[str, ...] = option(
        (), "modules that register user controllers: .py files (relative to this file) or dotted names",
        parse=_parse_plugins,
    )
    limits: Any = option(
        None, "override of the presets' {max_speed, max_accel}, or `none` for the ideal unicycle",
        parse=_parse_limits,
    )
    robots: tuple[RobotEntry, ...] = option(
        doc=f"the fleet, at most {MAX_ROBOTS:,} robots; order = index in every result array", parse=_parse_robots
    )
    leader: LeaderSpec = option(doc="the fleet leader and how it moves")
    graph: GraphSpec | None = option(None, "communication graph (controllers that use one)")
    controller: Any = option(doc="the formation law: `type` and its keys (below)", parse=_parse_controller)
    physics: PhysicsSpec = option(None, "physics backend settings", factory=PhysicsSpec)
    communication: CommunicationSpec | None = option(
        None, "the radio between robots: delay, jitter, loss, bursts, link failures (default: perfect)"
    )
    obstacles: tuple[Obstacle, ...] | None = option(None, "static obstacles: boxes and cylinders on the floor")
    safety: SafetySpec | None = option(
        None, "collision-avoidance filter between controller and limits (`safety: {}`: on, every default)"
    )

    # -- validation across keys --
    def check(self, path: str) -> None:
        if self.schema != SCHEMA_VERSION:
            raise ScenarioError("schema", f"unsupported schema version {self.schema} (this is {SCHEMA_VERSION})")
        if not NAME_RE.fullmatch(self.name):
            raise ScenarioError("name", f"{shorten(self.name)!r} must match [A-Za-z0-9_-]+")
        if len(self.name) > MAX_NAME_LEN:
            raise ScenarioError(
                "name", f"{len(self.name)} characters: at most {MAX_NAME_LEN} (it names files and directories)"
            )
        if self.robot not in PRESETS:
            raise ScenarioError("robot", f"unknown preset {self.robot!r}{suggest(self.robot, PRESETS)}")
        _positive(self, "", "duration", "control_dt")
        if self.seed < 0:
            raise ScenarioError("seed", f"must be a non-negative integer, got {self.seed}")
        if self.duration / self.control_dt > MAX_TICKS:
            raise ScenarioError(
                "duration", f"{self.duration:g} s at control_dt {self.control_dt:g} s is more than "
                f"{MAX_TICKS:.0e} ticks (split the run, or raise control_dt)"
            )
        if whole_ratio(self.duration, self.control_dt) is None:
            raise ScenarioError(
                "duration", f"{self.duration:g} s is not a whole number of control ticks of {self.control_dt:g} s"
            )
        self._check_record_dt()
        if not self.robots:
            raise ScenarioError("robots", "needs at least one robot")
        seen: dict[str, int] = {}
        for i, r in enumerate(self.robots):
            if r.name in seen:
                raise ScenarioError(f"robots.{i}.name", f"duplicate robot name {r.name!r}")
            seen[r.name] = i
            object.__setattr__(r, "preset", self._preset_of(r))
            if self.limits != "none" and abs(r.speed) > r.preset.max_speed:
                raise ScenarioError(
                    f"robots.{i}.speed", f"{r.speed:g} m/s is above the {r.preset.name} max_speed {r.preset.max_speed:g} m/s"
                )
        self._check_name("leader.robot", self.leader.robot)
        if self.leader.inputs is not None:
            for i, row in enumerate(self.leader.inputs):  # rows after the end are allowed, unused
                if i and whole_ratio(row[0], self.control_dt) is None:
                    raise ScenarioError(f"leader.inputs.{i}", f"t_start {row[0]:g} s is not on a control tick")
        kind = self.controller_type
        if not kind.registered:  # a user controller read back without its plugin: its graph as given
            _ = self.links
        elif kind.uses_graph:
            if self.graph is None:
                raise ScenarioError("graph", f"is required by the {kind.name} controller")
            _ = self.links
        elif self.graph is not None:
            raise ScenarioError("graph", f"is not used with the {kind.name} controller (its pairs are the graph)")
        kind.check(self)
        self._check_physics()
        self._check_communication()
        self._check_safety()

    def _check_record_dt(self) -> None:
        if self.record_dt is None:
            return
        _positive(self, "", "record_dt")
        if self.record_dt > self.duration * (1 + 1e-9):
            raise ScenarioError("record_dt", f"{self.record_dt:g} s is longer than the run ({self.duration:g} s)")
        if whole_ratio(self.record_dt, self.control_dt) is None:
            raise ScenarioError("record_dt", f"{self.record_dt:g} s is not a whole number of control ticks of "
                                f"{self.control_dt:g} s")

    def _check_safety(self) -> None:
        """Obstacle names, and the robots the safety filter applies to."""
        check_obstacles(self.obstacles or ())
        if self.safety is not None and self.safety.robots is not None:
            for i, name in enumerate(self.safety.robots):
                self._check_name(f"safety.robots.{i}", name)

    def _check_communication(self) -> None:
        comm = self.communication
        if comm is None:
            return
        ticks_of(comm.delay, self.control_dt, "communication.delay")
        ticks_of(comm.jitter, self.control_dt, "communication.jitter")
        links = set(zip(self.links.src.tolist(), self.links.dst.tolist()))
        for i, f in enumerate(comm.failures):
            s = self._check_name(f"communication.failures.{i}.0", f.sender)
            r = self._check_name(f"communication.failures.{i}.1", f.receiver)
            if (s, r) not in links:
                raise ScenarioError(
                    f"communication.failures.{i}", f"{f.sender} -> {f.receiver} is not a link of the communication graph"
                )

    def check_robot(self, path: str, name: str) -> int:
        """The index of robot `name`; a ScenarioError at `path` (with "did you mean") if there is none."""
        return self._check_name(path, name)

    def _check_name(self, path: str, name: str) -> int:
        i = self._index.get(name) if isinstance(name, str) else None
        if i is None:
            raise ScenarioError(path, f"unknown robot {name!r}{suggest(name, self.names)}")
        return i

    def _preset_of(self, r: RobotEntry) -> Preset:
        preset = PRESETS[r.robot or self.robot]
        if isinstance(self.limits, Limits):
            preset = preset.with_limits(self.limits.max_speed, self.limits.max_accel)
        return preset

    def _check_physics(self) -> None:
        for name in self.physics.overrides:
            self._check_name(f"physics.overrides.{name}", name)
        if self.physics.latency_ticks > self.ticks:
            raise ScenarioError("physics.latency_ticks", f"{self.physics.latency_ticks} is longer than the run ({self.ticks} ticks)")

    def check_for_physics(self) -> None:
        """What the physics backend needs beyond a valid scenario: whole MuJoCo steps per tick and
        robots that do not start inside each other (their footprints would explode apart)."""
        ph = self.physics
        if self.control_dt / ph.timestep > MAX_STEPS_PER_TICK:
            raise ScenarioError(
                "physics.timestep", f"{ph.timestep:g} s gives more than {MAX_STEPS_PER_TICK:,} MuJoCo steps per control tick"
            )
        if whole_ratio(self.control_dt, ph.timestep) is None:
            raise ScenarioError(
                "physics.timestep", f"control_dt {self.control_dt:g} s is not a whole number of timesteps {ph.timestep:g} s"
            )
        pose = np.array([r.pose for r in self.robots], dtype=float)
        size = np.array([(r.preset.length, r.preset.width) for r in self.robots])
        hit = footprints_overlap(pose, size)
        if hit is not None:
            i, j = hit
            raise ScenarioError(
                f"robots.{j}.pose", f"{self.names[j]} starts overlapping {self.names[i]} (their footprints intersect)"
            )
        obstacle_at_start(self.obstacles or (), pose, size, self.names)

    # -- derived quantities --
    @cached_property
    def names(self) -> list[str]:
        return [r.name for r in self.robots]

    def index(self, name: str) -> int:
        return self._index[name]

    @cached_property
    def _index(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.names)}

    @cached_property
    def ticks(self) -> int:
        """T: the run has ticks t_k = k · control_dt for k = 0..T."""
        return whole_ratio(self.duration, self.control_dt)

    @cached_property
    def record_every(self) -> int:
        """Ticks per recorded row: record_dt / control_dt (1: every tick is recorded)."""
        return 1 if self.record_dt is None else whole_ratio(self.record_dt, self.control_dt)

    @cached_property
    def times(self) -> np.ndarray:
        return np.arange(self.ticks + 1) * self.control_dt

    @cached_property
    def nstep(self) -> int:
        """MuJoCo steps per control tick."""
        return whole_ratio(self.control_dt, self.physics.timestep)

    @cached_property
    def fleet_limits(self) -> FleetLimits:
        presets = [r.preset for r in self.robots]
        r = np.array([p.wheel_radius for p in presets])
        b = np.array([p.track for p in presets])
        if self.limits == "none":
            inf = np.full(len(presets), np.inf)
            return FleetLimits(r, b, inf, inf.copy())
        return FleetLimits(r, b, np.array([p.omega_max for p in presets]), np.array([p.alpha_wheel for p in presets]))

    @property
    def controller_type(self) -> controllers.ControllerType:
        """The registered type of `controller.type`: its law and what is specific to it."""
        return controllers.type_of(self.controller.type)

    @cached_property
    def links(self) -> Graph:
        """Who receives whose state: the links the controller type names (by default the `graph:`)."""
        return self.controller_type.links(self)

    @cached_property
    def graph_links(self) -> Graph:
        """The `graph:` as links, checked; no links when the scenario has no graph."""
        if self.graph is None:  # a user controller registered with uses_graph=False, given no graph
            return Graph.from_edges(len(self.robots), [])
        return self._consensus_graph()

    def _consensus_graph(self) -> Graph:
        spec, n = self.graph, len(self.robots)
        if spec.edges is not None:
            triples = []
            for i, e in enumerate(spec.edges):
                s = self._check_name(f"graph.edges.{i}.0", e.sender)
                r = self._check_name(f"graph.edges.{i}.1", e.receiver)
                triples.append((s, r, e.weight))
            graph, where = Graph.from_edges(n, triples), "graph.edges"
        else:
            rows = spec.adjacency
            if len(rows) != n or any(len(row) != n for row in rows):
                raise ScenarioError("graph.adjacency", f"must be a {n}×{n} matrix (one row and column per robot)")
            try:
                graph = Graph.from_adjacency(rows)
            except GraphError as exc:
                raise ScenarioError("graph.adjacency", str(exc)) from None
            where = "graph.adjacency"
        try:
            validate_graph(graph, self.index(self.leader.robot), self.names)
        except GraphError as exc:
            raise ScenarioError(where, str(exc)) from None
        return graph

    # -- writing back --
    def to_dict(self) -> dict:
        """The fully resolved scenario as plain data; loading it gives an equal Scenario."""
        data = to_plain(self)
        order = ["schema", "name", "notes", "seed", "duration", "control_dt", "record_dt", "robot", "plugins", "limits", "robots",
                 "leader", "graph", "controller", "physics", "communication", "obstacles", "safety"]
        return {k: data[k] for k in order if k in data}

    def to_yaml(self) -> str:
        """The text of `yaml.dump(to_dict(), Dumper=_Dumper, sort_keys=False, allow_unicode=True,
        width=100)`. PyYAML's representer costs seconds for the 10,000 robots of a swarm, so each
        top-level entry is written by `_block` where its data is of the plain kind `_block` writes
        as that emitter does, and by PyYAML otherwise (a top-level entry's text does not depend on
        the others)."""
        parts = []
        for key, value in self.to_dict().items():
            try:
                parts.extend(_block(key, value, ""))
            except _NotPlain:
                parts.append(yaml.dump({key: value}, Dumper=_Dumper, sort_keys=False, allow_unicode=True, width=100))
        return "".join(parts)


class _Dumper(getattr(yaml, "CSafeDumper", yaml.SafeDumper)):
    """Short lists of numbers and names ([x, y, θ], schedule rows, edges) on one line. LibYAML's
    emitter where PyYAML has it (the same text, ten times faster: a 10,000-robot scenario)."""


def _flow(data: list) -> bool:
    """A list written on one line: at most 8 numbers, names or flags."""
    return all(isinstance(v, (int, float, str, bool)) for v in data) and len(data) <= 8


def _represent_list(dumper, data):
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=_flow(data))


_Dumper.add_representer(list, _represent_list)

class _NotPlain(Exception):
    """Data `_block` does not write (PyYAML writes it)."""


_PLAIN = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*\Z")  # a word the emitter writes as it is, unquoted...
_RESOLVED = re.compile(r"(?:yes|no|true|false|on|off|null)\Z", re.IGNORECASE)  # ...unless it reads as a flag or null
_LINE = 80  # longer flow lines may be folded at the emitter's width (100): PyYAML writes them


def _scalar(value) -> str:
    """SafeRepresenter's text of None, a bool, int or float, or of a plain word or '' (exactly
    these types)."""
    kind = type(value)
    if kind is str:
        if value == "":
            return "''"
        if _PLAIN.match(value) and not _RESOLVED.match(value):
            return value
    elif kind is float:
        if value != value:
            return ".nan"
        if value in (math.inf, -math.inf):
            return ".inf" if value > 0 else "-.inf"
        text = repr(value).lower()  # with '.0' before an exponent that follows no point, as PyYAML
        return text.replace("e", ".0e", 1) if "." not in text and "e" in text else text
    elif kind is bool:
        return "true" if value else "false"
    elif kind is int:
        return str(value)
    elif value is None:
        return "null"
    raise _NotPlain


def _inline(value) -> str:
    """A scalar, an empty mapping, or a `_flow` list on one line."""
    if type(value) is list and _flow(value):
        return "[" + ", ".join(_scalar(v) for v in value) + "]"
    if type(value) is dict and not value:
        return "{}"
    if type(value) in (list, dict):
        raise _NotPlain
    return _scalar(value)


def _block(key, value, indent: str) -> list[str]:
    """The lines (each ending in a line break) PyYAML's emitter writes for `key: value` in a block
    mapping at `indent`: a non-empty mapping below it two spaces further in, a block list at the
    key's own indent, one item a line ('- ' then the item's first entry for a mapping)."""
    head = f"{indent}{_scalar(key)}:"
    if type(value) is dict and value:
        return [head + "\n"] + [line for k, v in value.items() for line in _block(k, v, indent + "  ")]
    if type(value) is list and not _flow(value):
        lines = [head + "\n"]
        for item in value:
            if type(item) is dict and item:
                entries = [line for k, v in item.items() for line in _block(k, v, indent + "  ")]
                lines.append(indent + "- " + entries[0][len(indent) + 2:])
                lines.extend(entries[1:])
            else:
                lines.append(_short(f"{indent}- {_inline(item)}\n"))
        return lines
    return [_short(f"{head} {_inline(value)}\n")]


def _short(line: str) -> str:
    if len(line) > _LINE:
        raise _NotPlain
    return line
