"""Run directories read back (SPEC §8.3): the `Run` type and its validating loader.

`load` validates a run directory once, from the .npy headers before any array is read, against
its own scenario.yaml and metrics.json and the one declaration of the arrays (`mjformation.arrays`):
every array's presence (exactly those of the run's features), shape, dtype and, once read, the
values that index robots or obstacles. It never imports a plugin: `load_scenario` does, for the
readers that draw a run with its controller's own hooks.
"""

from __future__ import annotations

import json
import math
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from . import arrays as declared
from .places import RunDirError, abbrev
from .rundir import RESULT_FILES
from .runview import RunArrays

STATUSES = ("complete", "diverged", "interrupted", "failed")  # failed: a Robotarium script raised
MAX_TEXT_BYTES = 256 * 2**20  # metrics.json, scenario.yaml: a 10,000-robot run's are a few MB


@dataclass
class Run(RunArrays):
    """A run directory read back: its arrays, its metrics as written (the provenance of the
    original run) and its Scenario, validated without importing any plugin (a user controller's
    keys are then kept as given), as `simulate.Result.scenario` is typed. `scenario_text` is
    scenario.yaml as written: what running it again (`rerun_scenario`) and export start from.

    Not a `simulate.Result`: a Run is what the files say, readable where the run could not be
    rebuilt (a user controller whose plugin is not importable here). Both answer `names` and `t`
    alike (`runview.RunArrays`)."""

    path: Path
    arrays: dict
    metrics: dict
    scenario: object
    scenario_text: str

    @property
    def backend(self) -> str:
        return self.metrics["provenance"]["backend"]

    @property
    def status(self) -> str:
        """complete, diverged, interrupted or failed (a Robotarium script raised), as metrics.json says."""
        return self.metrics["status"]

    def scenario_data(self) -> dict:
        """scenario.yaml as plain data (the resolved scenario, keys as written)."""
        return _safe_load(self.scenario_text)


def load(path: str | Path) -> Run:
    """Read a run directory, validated once, with one RunDirError naming the file and the fault:
    missing or corrupt files, an invalid scenario.yaml, arrays whose .npy headers contradict the
    run (shapes against its robots, ticks and links, dtypes, arrays of a feature the run does not
    have, a header that declares more data than the file holds), indices out of range, names or
    times other than scenario.yaml's. Headers are checked before any array is read; no plugin is
    imported."""
    path = Path(path)
    if not path.is_dir():
        raise RunDirError(f"{path}: no such run directory")
    for f in RESULT_FILES:
        if (path / f).exists() and not (path / f).is_file():  # a FIFO, a device, a directory
            raise RunDirError(f"{path / f}: not a regular file")
        if not (path / f).is_file():
            raise RunDirError(f"{path}: missing {f} (not a complete mjformation run)")
    m = _read_mapping(path / "metrics.json", json.loads)
    text = _read_text(path / "scenario.yaml")
    scenario = _read_back(path / "scenario.yaml", _parse_mapping(path / "scenario.yaml", text, _safe_load))
    backend, ticks = _check_metrics(path / "metrics.json", m, scenario)
    npz = path / "results.npz"
    headers = _npz_headers(npz)
    recorded = declared.recorded_ticks(ticks, scenario.record_every)  # the ticks the arrays hold
    _check_headers(npz, headers, scenario, backend, len(recorded))
    arrays = _read_arrays(npz, headers, scenario, recorded)
    return Run(path, arrays, m, scenario, text)


def _safe_load(text: str):
    """yaml.safe_load, by LibYAML's parser where PyYAML has it (a 10,000-robot scenario.yaml)."""
    return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def _read_text(file: Path) -> str:
    size = file.stat().st_size
    if size > MAX_TEXT_BYTES:
        raise RunDirError(f"{file}: corrupt ({size / 2**20:,.0f} MiB, no run's is that large)")
    try:
        return file.read_text(encoding="utf-8")
    except (OSError, ValueError) as exc:
        raise RunDirError(f"{file}: corrupt ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None


def _parse_mapping(file: Path, text: str, parse) -> dict:
    try:
        content = parse(text)
    except (ValueError, yaml.YAMLError, RecursionError) as exc:
        raise RunDirError(f"{file}: corrupt ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
    if not isinstance(content, dict):
        what = "empty" if content is None else f"a {type(content).__name__}"
        raise RunDirError(f"{file}: corrupt ({what}, not a mapping)")
    return content


def _read_mapping(file: Path, parse) -> dict:
    return _parse_mapping(file, _read_text(file), parse)


def _read_back(file: Path, data: dict):
    from .schema import ScenarioError
    from .scenario import read_back

    try:
        return read_back(data)
    except ScenarioError as exc:
        raise RunDirError(f"{exc.in_file(str(file))} (not the scenario of a valid run)") from None


def _check_metrics(file: Path, m: dict, scenario) -> tuple[str, int]:
    """The run's backend and the number of ticks its arrays must hold, from metrics.json."""
    provenance_ = m.get("provenance")
    if not isinstance(provenance_, dict):
        raise RunDirError(f"{file}: provenance is a {type(provenance_).__name__}, not a mapping")
    backend = provenance_.get("backend")
    if backend not in ("kinematic", "physics"):
        raise RunDirError(f"{file}: provenance.backend {backend!r} is neither kinematic nor physics")
    status = m.get("status")
    if status not in STATUSES:
        raise RunDirError(f"{file}: status {status!r} is not one of {', '.join(STATUSES)}")
    total = scenario.ticks + 1
    if m.get("ticks_total") != total:
        raise RunDirError(f"{file}: ticks_total {m.get('ticks_total')!r}, but scenario.yaml's run has {total} ticks")
    done = m.get("ticks_completed")
    if isinstance(done, bool) or not isinstance(done, int) or not 0 <= done <= total:
        raise RunDirError(f"{file}: ticks_completed {done!r} is not a tick count from 0 to {total}")
    if status == "complete" and done != total:
        raise RunDirError(f"{file}: status complete but {done} of {total} ticks completed")
    return backend, done


_HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}


def _npz_headers(file: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """(shape, dtype) of every array in an .npz, from its .npy header; no data is read. A header
    must declare exactly the data its member holds, so that no array is bigger than its file."""
    if not zipfile.is_zipfile(file):  # np.load would guess a pickle, and say so
        raise RunDirError(f"{file}: corrupt (not a NumPy .npz archive)")
    out = {}
    try:
        with zipfile.ZipFile(file) as zf:
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    raise RunDirError(f"{file}: corrupt (member {abbrev(info.filename)!r} is not a .npy array)")
                key = info.filename[:-4]
                if key in out:
                    raise RunDirError(f"{file}: corrupt ({abbrev(key)} is stored twice)")
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version not in _HEADER_READERS:
                        raise RunDirError(f"{file}: {abbrev(key)}: unsupported .npy format version {version}")
                    shape, _, dtype = _HEADER_READERS[version](fh)
                    offset = fh.tell()
                if dtype.hasobject:
                    raise RunDirError(f"{file}: {abbrev(key)}: holds Python objects, not numbers or strings")
                declared_ = math.prod(shape) * dtype.itemsize
                if offset + declared_ != info.file_size:
                    raise RunDirError(f"{file}: {abbrev(key)}: its header declares shape {shape} of {dtype} "
                                      f"({declared_:,} bytes) but the archive holds {info.file_size - offset:,}")
                out[key] = (shape, dtype)
    except RunDirError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, NotImplementedError) as exc:
        raise RunDirError(f"{file}: corrupt ({exc})") from None
    return out


_WITHOUT = {  # why a feature's arrays do not belong in a run
    "physics": "metrics.json says a kinematic run",
    "sensing": "the run's sensing is the truth (physics.sensing truth, no pose_noise)",
    "obstacles": "the run has no obstacles",
    "channel": "the run has no communication model",
    "safety": "the run has no safety filter",
}


def _check_headers(file: Path, headers: dict, scenario, backend: str, ticks: int) -> None:
    """Every array against the declaration (`mjformation.arrays`) and the run: present exactly
    where its feature is, its shape from the run's recorded ticks (metrics.json's ticks completed,
    scenario.yaml's record_dt), robots and links
    (scenario.yaml), its dtype as declared; the whole must fit in memory."""
    features = declared.features_of(scenario, backend)
    sizes = declared.sizes_of(scenario)
    want = declared.expected(features, sizes, ticks)
    unknown = [k for k in headers if k not in declared.BY_NAME]
    if unknown:
        raise RunDirError(f"{file}: holds arrays that no run writes ({', '.join(abbrev(k) for k in sorted(unknown))})")
    if backend == "kinematic":  # the physics backend's arrays, whichever of its features adds them
        extra = [k for k in headers if declared.BY_NAME[k].feature in declared.PHYSICS_FEATURES]
        if extra:
            raise RunDirError(f"{file}: holds physics arrays ({', '.join(extra)}) but {_WITHOUT['physics']}")
    for feature, why in _WITHOUT.items():
        extra = [k for k in headers if k not in want and declared.BY_NAME[k].feature == feature]
        if extra:
            raise RunDirError(f"{file}: holds {feature} arrays ({', '.join(extra)}) but {why}")
    missing = [k for k in want if k not in headers]
    if missing:
        raise RunDirError(f"{file}: missing arrays {', '.join(missing)}" + (" (of a physics run)" if backend == "physics" else ""))
    N, E = sizes["N"], sizes["E"]
    for key, (shape_want, spec) in want.items():
        shape, dtype = headers[key]
        if spec.shape == ("Q",) and len(shape) == 2:  # qpos: whatever width the world has
            shape_want = (ticks, shape[1])
        if tuple(shape) != tuple(shape_want):
            raise RunDirError(f"{file}: {key} has shape {tuple(shape)}, but the run has {ticks} ticks, {N} robots"
                              f"{f' and {E} links' if 'E' in spec.shape else ''} (expected {tuple(shape_want)})")
        if spec.text:
            if dtype.kind != "U":
                raise RunDirError(f"{file}: {key} is of type {dtype}, not text")
        elif dtype != declared.dtype_of(spec):
            what = "text" if dtype.kind in "US" else f"type {dtype}"
            raise RunDirError(f"{file}: {key} holds {what}, not {spec.dtype}")
    need = sum(math.prod(shape) * dtype.itemsize for shape, dtype in headers.values())
    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return
    if need > 0.8 * have:
        raise RunDirError(f"{file}: its arrays would need {need / 2**30:.1f} GiB, more than 80 % of this machine's "
                          f"{have / 2**30:.1f} GiB")


def _read_arrays(file: Path, headers: dict, scenario, recorded: np.ndarray) -> dict:
    """The arrays, `names` and `t` first: they must be scenario.yaml's robots and k · control_dt
    for the `recorded` ticks k; then the values that index robots or obstacles must be in range."""
    try:
        with np.load(file, allow_pickle=False) as z:
            names = [str(n) for n in z["names"]]
            if names != scenario.names:
                i = next(i for i, (a, b) in enumerate(zip(names, scenario.names)) if a != b)
                raise RunDirError(f"{file}: names[{i}] is {abbrev(names[i])!r} where scenario.yaml has robot "
                                  f"{abbrev(scenario.names[i])!r} (the run of another scenario?)")
            t = z["t"]
            ticks = recorded * scenario.control_dt
            bad = np.flatnonzero(~np.isclose(t, ticks, rtol=1e-9, atol=1e-9 * scenario.control_dt))
            if bad.size:
                i = int(bad[0])
                row = f"tick {i}" if scenario.record_every == 1 else f"row {i}, tick {int(recorded[i])},"
                raise RunDirError(f"{file}: t[{i}] is {float(t[i])!r} but {row} of scenario.yaml's control_dt "
                                  f"{scenario.control_dt:g} s is at {float(ticks[i])!r}")
            out = {k: z[k] for k in headers}
    except RunDirError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise RunDirError(f"{file}: corrupt ({exc})") from None
    sizes = declared.sizes_of(scenario)
    for key, values in out.items():
        fault = declared.value_fault(key, values, sizes)
        if fault is not None:
            raise RunDirError(f"{file}: {fault}")
    return out


def rerun_scenario(run: Run):
    """The Scenario to run a run's scenario again (its plugins imported), or a RunDirError."""
    from .schema import ScenarioError
    from .scenario import from_dict

    try:
        return from_dict(run.scenario_data())
    except ScenarioError as exc:
        raise RunDirError(f"{exc.in_file(str(Path(run.path or '.') / 'scenario.yaml'))}") from None


def load_scenario(run):
    """The run's Scenario with its controller's hooks: `run.scenario`, parsed again once the user
    controller plugins the run records are imported (`controllers.user.load_recorded_plugins`: a
    plugin that is missing, or has changed since the run, is a note). For a Result, or a run whose
    controller is registered here, `run.scenario` as it is."""
    sc = run.scenario
    if not isinstance(run, Run) or sc.controller_type.registered or not sc.plugins:
        return sc
    from .controllers.user import load_recorded_plugins

    if load_recorded_plugins(sc.plugins, (run.metrics.get("provenance") or {}).get("plugins"), str(run.path)):
        run.scenario = sc = _read_back(Path(run.path or ".") / "scenario.yaml", run.scenario_data())
    return sc


def controller_of(run):
    """The controller type of a run (or Result) and its Scenario, for the type's hooks (figures,
    tables): found by the run's `controller.type` in the registry (built-ins always, a user
    controller once its recorded plugin is imported, `load_scenario`). Returns (type, scenario,
    note): when its type is not registered here, the type with the generic hooks, None, and a line
    saying so, or None when the plugin's import has said why already (readers then use only the
    generic figures and tables)."""
    scenario = load_scenario(run)
    kind = scenario.controller_type
    if not kind.registered:
        return kind, None, None if scenario.plugins else (
            f"controller {scenario.controller.type!r} is not registered here: generic figures and tables only")
    return kind, scenario, None


__all__ = ["Run", "load", "load_scenario", "rerun_scenario", "controller_of", "STATUSES"]
