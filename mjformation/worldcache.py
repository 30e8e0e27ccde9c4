"""Compiled worlds kept on disk, so that a world is compiled once across runs, sweeps and trials.

MuJoCo's compiler takes time superlinear in the bodies of a world (about 2 s for 1,000 robots and
minutes for 10,000 on a small machine), while loading the compiled model back from MuJoCo's binary
format (`.mjb`, `mj_saveModel`) takes a fraction of a second. `compiled_world(scenario, arena)`
looks the world up by a digest of what its compiled structure is made of and compiles it only when
the entry is missing, unreadable or of another shape; then it writes the parameters that change no
structure into the model (`world.write_parameters`: floor, wheel and patch friction, the wheel
motors' gains, torque and speed limits, the start poses and the payloads, the last two followed by
the constants MuJoCo derives from them, `mjformation.setconst`). So a sweep over friction, gains, start poses or
payloads compiles its world once, and the model is the same, bit for bit, whichever path built it.
`arena` (`robotarium.arena.Arena`) is what a Robotarium run adds to the world (walls, obstacle
segments, sensors); a series of trials in one arena compiles it once.

The digest covers everything else that goes into the world (`world.structure_of`: every robot's
name, preset and real wheel radius, the timestep, samples per tick, patches' and obstacles'
geometry; the arena's walls, segments and sensors), the model files, the source of the modules
that compose the world, the package version and MuJoCo's version, so an entry never outlives the
code or the MuJoCo that made it.

Where: `$MJFORMATION_CACHE` if set (the value `off` disables the cache), else
`$XDG_CACHE_HOME/mjformation`, else `~/.cache/mjformation`. Entries are written to a temporary file
in the same directory and renamed into place (`os.replace`), so concurrent runs of a sweep never
read a half-written entry; a directory that cannot be written leaves the run uncached, never failed.
`compiles` counts this process's compiles (the benchmarks and tests read it).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

import mujoco

from . import __version__, world

ENV = "MJFORMATION_CACHE"
OFF = "off"
_SOURCES = ("world.py", "geoms.py", "obstacles.py", "robot.py", "worldcache.py", "setconst.py")


def cache_dir() -> Path | None:
    """The cache directory, or None when the cache is switched off."""
    value = os.environ.get(ENV)
    if value is not None:
        return None if value.strip().lower() in (OFF, "") else Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mjformation"


def _code_digest(arena=None) -> str:
    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for name in _SOURCES + (arena.SOURCES if arena is not None else ()):
        h.update((here / name).read_bytes())
    for path in (world.ROBOT_XML, world.ARENA_XML):
        h.update(Path(path).read_bytes())
    return h.hexdigest()


def digest(scenario, arena=None) -> str:
    """Hex digest naming the compiled structure of the scenario's world (decorated by `arena`)."""
    key = {"structure": world.structure_of(scenario), "code": _code_digest(arena),
           "arena": arena.key() if arena is not None else None,
           "mjformation": __version__, "mujoco": mujoco.__version__}
    return hashlib.sha256(json.dumps(key, sort_keys=True, default=repr).encode()).hexdigest()


def compose(scenario, arena=None) -> mujoco.MjSpec:
    """The scenario's world as an MjSpec (`world.build_world`), decorated by `arena`."""
    spec = world.build_world(scenario)
    if arena is not None:
        arena.apply(spec, scenario)
    return spec


def _load(path: Path, scenario) -> mujoco.MjModel | None:
    """The cached model at `path`, or None if absent, unreadable or not of this world's shape."""
    try:
        model = mujoco.MjModel.from_binary_path(str(path))
    except (OSError, ValueError, RuntimeError):
        return None
    return model if world.fits(model, scenario) else None


def _store(model: mujoco.MjModel, path: Path) -> None:
    """Write `model` to `path` atomically; a place that cannot be written is left alone."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
        os.close(fd)
        try:
            mujoco.mj_saveModel(model, tmp, None)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except OSError:
        pass


compiles = 0  # worlds this process compiled through compiled_world


def compiled_world(scenario, arena=None) -> tuple[mujoco.MjModel, bool]:
    """The scenario's compiled world (decorated by `arena`) and whether it came from the cache."""
    global compiles
    where = cache_dir()
    path = where / f"{digest(scenario, arena)}.mjb" if where is not None else None
    model = _load(path, scenario) if path is not None and path.exists() else None
    cached = model is not None
    if model is None:
        model = compose(scenario, arena).compile()
        compiles += 1
        if path is not None:
            _store(model, path)
    world.write_parameters(model, scenario)
    return model, cached
