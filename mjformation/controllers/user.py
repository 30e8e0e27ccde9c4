"""User-defined controllers: register a plain function or a small class under a name.

    import numpy as np
    from mjformation import register_controller

    @register_controller("spin")
    def spin(state, k, ctx):
        '''Every follower turns in place at `rate` (a key under `controller:`).'''
        cmd = np.zeros((len(state.pose), 2))
        cmd[:, 1] = ctx.config.rate
        return cmd              # the leader's row is replaced by its reference/schedule

A scenario names it with `controller: {type: spin, rate: 0.5}` and finds the module with
`plugins: [my_controllers.py]` (a file, relative to the scenario file, or a dotted module name) or
through the `mjformation.controllers` entry-point group of an installed package.

A function gets `(state, k, ctx)`: the FleetState (pose (N, 3), vel (N, 2)), the tick, and a
Context with the scenario, its config, the communication channel (`ctx.receive(k, message)`
gives what each link's receiver has of the senders' message, per edge of `ctx.links`), and `ctx.t(k)`.
A class is built as `cls(scenario, channel)` and called `obj(state, k)`, like the built-in laws; it
commands the leader itself (mjformation.controllers.leader.Leader does §5.0).
Without a `config` dataclass the keys under `controller:` are free and reach the function as
attributes of `ctx.config`.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import inspect
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..schema import ScenarioError, join
from .leader import Leader
from .registry import REGISTRY, ControllerType, register

ENTRY_POINT_GROUP = "mjformation.controllers"


class FreeConfig:
    """Keys under `controller:` of a controller registered without a config dataclass."""

    def __init__(self, type: str, values: dict):
        self.type = type
        self.values = dict(values)

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["values"][name]
        except KeyError:
            from ..schema import suggest

            raise AttributeError(f"controller {self.__dict__.get('type')!r} has no key {name!r}"
                                 f"{suggest(name, self.__dict__.get('values', {}))}") from None

    def __eq__(self, other) -> bool:
        return isinstance(other, FreeConfig) and (self.type, self.values) == (other.type, other.values)

    def __repr__(self) -> str:
        return f"FreeConfig(type={self.type!r}, {self.values!r})"

    def to_plain(self) -> dict:
        return {"type": self.type, **self.values}


@dataclass
class Context:
    """What a function controller may use besides the fleet state."""

    scenario: Any
    channel: Any
    leader: Leader

    @property
    def config(self):
        return self.scenario.controller

    @property
    def links(self):
        return self.scenario.links

    def t(self, k: int) -> float:
        return k * self.scenario.control_dt

    def receive(self, k: int, message: np.ndarray) -> np.ndarray:
        """Send each robot's row of `message` (N, m); get what each link's receiver has (E, m).

        The result is the channel's buffer, refilled by the next call: copy it to keep it."""
        return self.channel.exchange(k, message)


class FunctionController:
    """Adapter: a plain function of the fleet state becomes a controller; the leader keeps §5.0."""

    def __init__(self, fn, scenario, channel):
        self.fn = fn
        self.ctx = Context(scenario, channel, Leader(scenario))

    def __call__(self, state, k: int) -> np.ndarray:
        lead = self.ctx.leader
        lead.begin(k)
        cmd = self.fn(state, k, self.ctx)
        if (isinstance(cmd, np.ndarray) and cmd.ndim == 2 and cmd.shape[1] == 2 and len(cmd) > lead.index
                and cmd.dtype.kind in "fiu"):  # anything else is the loop's to refuse, with its message
            cmd = np.array(cmd, dtype=float)
            cmd[lead.index] = lead.command(state.pose[lead.index, 2], k)
        lead.end()
        return cmd


class ControllerError(ValueError):
    """A controller returned something the loop cannot use (wrong shape, NaN), or a user
    controller raised: the run stops as diverged, with the ticks before it written."""


class GuardedController:
    """A user controller, its failures made into one clear line: an exception (or SystemExit)
    while it is being built or at tick 0 is invalid input (exit 2, nothing written); later it
    stops the run as diverged (exit 3, partial results), like a NaN command."""

    def __init__(self, name: str, factory, scenario, channel):
        self.name, self.dt = name, scenario.control_dt
        try:
            self.inner = factory(scenario, channel)
        except (Exception, SystemExit) as exc:
            raise ScenarioError("controller.type", f"controller {name!r} could not be built: {_describe(exc)}") from None

    def __call__(self, state, k: int):
        try:
            return self.inner(state, k)
        except (Exception, SystemExit) as exc:
            message = f"controller {self.name!r} raised at t={k * self.dt:.3f} s: {_describe(exc)}"
            if k == 0:
                raise ScenarioError("controller.type", message) from None
            raise ControllerError(message) from None


_PACKAGE = Path(__file__).resolve().parents[1]


def _describe(exc: BaseException) -> str:
    """`ZeroDivisionError: division by zero (my_controllers.py:12)`: the type, the message and
    the innermost line of user code (not of mjformation's, such as the lookup of a misspelled
    `ctx.config` key), so the one error line says where to look."""
    text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    frames = traceback.extract_tb(exc.__traceback__)
    outside = [f for f in frames if _PACKAGE not in Path(f.filename).resolve().parents]
    if frames:
        last = (outside or frames)[-1]
        text += f" ({Path(last.filename).name}:{last.lineno})"
    return text


def register_controller(name: str, *, config: type | None = None, uses_graph: bool = True, **hooks):
    """Register a user controller under `name`: a function `fn(state, k, ctx)` or a class.

    config: an optional frozen keyword-only dataclass describing its keys (validated like the
      built-in controllers, listed by `mjformation schema`); without it the keys are free.
    uses_graph: True if the scenario must give a `graph:` (the links the controller listens on).
    hooks: what the controller adds to its runs, each optional (`registry.ControllerType`):
      metrics(scenario, arrays) -> dict of metrics.json entries (default: heading and speed
      agreement, `mjformation.metrics.agreement`); overlay(scenario) -> Overlay, desired slots drawn
      in videos; figures={key: build(scenario) -> TimeSeries}; tables(scenario, arrays) for
      `export`; sweep_metrics(columns); check(scenario); links(scenario); tracking(scenario, followers);
      summary(metrics) -> [(label, value)], its key metrics in the summary after `mjformation run`.
    A name already registered (a built-in one included) is a ValueError.
    """

    def decorate(obj):
        cfg = config if config is not None else FreeConfig
        if inspect.isclass(obj):
            build = obj
        else:
            def build(scenario, channel, _fn=obj):
                return FunctionController(_fn, scenario, channel)

        def factory(scenario, channel):
            return GuardedController(name, build, scenario, channel)

        factory.__doc__ = obj.__doc__
        factory.__module__ = obj.__module__
        register(ControllerType(name, cfg, factory, uses_graph, **hooks))
        return obj

    return decorate


def build_free_config(value: dict, path: str) -> FreeConfig:
    from ..schema import parse_number

    values = {}
    for key, item in value.items():
        if key == "type":
            continue
        if not isinstance(key, str):
            raise ScenarioError(join(path, key), "keys must be strings")
        values[key] = parse_number(item, join(path, key)) if isinstance(item, (int, float)) and not isinstance(item, bool) else item
    return FreeConfig(value["type"], values)


# --- finding user controllers ---------------------------------------------------------------------

_loaded: dict[str, object] = {}


def import_plugin(spec: str, base: Path | None, path: str) -> str:
    """Import a module that registers controllers: a .py file (relative to `base`) or a dotted name.

    Returns the spec as the resolved scenario keeps it: files as absolute paths, so that the
    scenario.yaml of a run directory re-runs from anywhere. A plugin whose import fails, or exits
    (`sys.exit` at its top level), is invalid input: a ScenarioError naming the plugin.
    """
    if spec in _loaded:
        return spec
    if spec.endswith(".py") or "/" in spec:
        candidates = [Path(spec)] if Path(spec).is_absolute() else [p / spec for p in (base, Path.cwd()) if p]
        file = next((c for c in candidates if c.is_file()), None)
        if file is None:
            raise ScenarioError(path, f"plugin file {spec!r} not found (looked in {', '.join(str(c.parent) for c in candidates)})")
        spec = str(file.resolve())
        if spec not in _loaded:
            # a module imported by name already is reused: running it again would register twice
            _loaded[spec] = _guarded_import(spec, path, lambda: _imported(Path(spec)) or _exec_file(Path(spec)))
        return spec
    _loaded[spec] = _guarded_import(spec, path, lambda: _import_dotted(spec, base))
    return spec


def _exec_file(file: Path):
    """Execute a plugin file as a module of its own (removed again if its import fails)."""
    mod_name = f"mjformation_plugin_{file.stem}_{abs(hash(str(file)))}"
    module_spec = importlib.util.spec_from_file_location(mod_name, file)
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[mod_name] = module
    try:
        module_spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(mod_name, None)
        raise
    return module


def _import_dotted(spec: str, base: Path | None):
    """Import a plugin by module name, from `base` and the working directory too."""
    extra = [str(p) for p in (base, Path.cwd()) if p and str(p) not in sys.path]
    sys.path[:0] = extra
    try:
        return importlib.import_module(spec)
    finally:
        for p in extra:
            sys.path.remove(p)


def _guarded_import(spec: str, path: str, load):
    """`load()`, with anything the plugin's code raises or exits with (SystemExit included) made
    one ScenarioError that names the plugin and its line; a stop signal passes through."""
    try:
        return load()
    except ScenarioError:
        raise
    except (Exception, SystemExit) as exc:  # a broken plugin is the user's input: one clear line
        raise ScenarioError(path, f"cannot import plugin {spec!r}: {_describe(exc)}") from None


def _imported(file: Path):
    """The module of sys.modules loaded from `file` (resolved), if any."""
    for module in list(sys.modules.values()):
        where = getattr(module, "__file__", None)
        if where and Path(where).name == file.name and Path(where).resolve() == file:
            return module
    return None


def plugin_digests(specs) -> dict[str, str | None]:
    """The SHA-256 of each plugin file of a scenario (None for a module named by its dotted name),
    recorded with a run so that a reader can tell whether the file has changed since."""
    out = {}
    for spec in specs:
        file = Path(spec)
        out[spec] = _sha256(file) if spec.endswith(".py") and file.is_file() else None
    return out


def _sha256(file: Path) -> str:
    import hashlib

    return hashlib.sha256(file.read_bytes()).hexdigest()


def load_recorded_plugins(specs, digests: dict | None, where: str) -> bool:
    """Import the plugins a run's scenario.yaml records, to read the run back with its controller's
    hooks (figures, tables, video slots). Returns whether all were imported. A plugin file that is
    missing, or fails to import, is a note (the reader falls back to the generic hooks); a file
    whose SHA-256 differs from the one recorded with the run is imported, with a note that the
    run's figures are drawn by the file as it is now."""
    from ..notes import note

    ok = True
    for i, spec in enumerate(specs or ()):
        recorded = (digests or {}).get(spec)
        if spec.endswith(".py") and not Path(spec).is_file():
            note(f"{where}: plugin {spec!r} recorded by the run is missing here (moved?); "
                 f"its controller's own figures, tables and video slots are left out")
            ok = False
            continue
        try:
            import_plugin(spec, None, f"plugins[{i}]")
        except ScenarioError as exc:
            note(f"{where}: {exc}; its controller's own figures, tables and video slots are left out")
            ok = False
            continue
        if recorded and spec.endswith(".py") and _sha256(Path(spec)) != recorded:
            note(f"{where}: plugin {spec!r} has changed since the run (its SHA-256 differs from the one "
                 f"recorded); the run is drawn with the plugin as it is now")
    return ok


def find_entry_point(kind: str) -> bool:
    """Load `kind` from the `mjformation.controllers` entry points, if an installed package has it."""
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == kind:
            where = f"entry point {ep.name!r} ({ep.value})"
            obj = _guarded_import(where, "controller.type", ep.load)  # importing the module registers it
            if kind not in REGISTRY:
                register_controller(kind)(obj)
            return True
    return False
