"""Run directories (SPEC §8.3), and the files of the output verbs, written atomically; run
directories read back and validated.

A run is written under a hidden sibling name and renamed into place when complete, so a reader
never sees a half-written directory; the files of plot, export, render and export-mjcf are written
the same way, all of them or none (`write_files`). Whatever can be known before the work is checked
before it starts: an output that already holds results (refused unless `overwrite`), an unwritable
place, a name longer than the file system allows, a symbolic link that leads nowhere. A disk that
fails while a run is being written leaves nothing behind, and `RunWriteError` keeps what it can:
the Result and its metrics, in memory. `load` validates a run directory once, from the .npy headers
before any array is read, against its own scenario.yaml and metrics.json, and never imports a plugin.
"""

from __future__ import annotations

import datetime as _dt
import errno
import hashlib
import json
import math
import os
import platform
import shutil
import socket
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import yaml

from . import __version__, metrics
from .controllers.user import load_recorded_plugins, plugin_digests
from .jsontext import rounded
from .notes import note
from .runview import RunArrays

RESULT_FILES = ("results.npz", "metrics.json", "scenario.yaml")
DEFAULT_ROOT = Path("runs")
NAME_MAX = 255  # bytes in one path component, where the file system does not say (Linux, macOS)
PATH_MAX = 4096  # bytes in a whole path, likewise


class RunDirError(ValueError):
    """A run directory or output that cannot be used (exists, unwritable, a name too long, missing
    or corrupt files), in one line naming the file."""


class RunWriteError(RunDirError):
    """The run finished but its directory could not be written (a full disk): nothing was left
    on disk. `result` and `metrics` keep the run in memory (`write(err.result, target)` retries)."""

    def __init__(self, path: Path, result, metrics_: dict, exc: OSError):
        self.result, self.metrics = result, metrics_
        super().__init__(
            f"{path}: the run finished ({result.status}, {result.ticks_completed} of {result.scenario.ticks + 1} "
            f"ticks) but its directory could not be written ({exc.strerror or exc}); nothing was left on disk"
        )


def holds_results(path: Path) -> bool:
    return path.is_dir() and any((path / f).exists() for f in RESULT_FILES)


# --- names and places -----------------------------------------------------------------------------


def _abbrev(text: str, keep: int = 60) -> str:
    return text if len(text) <= keep else f"{text[:keep - 12]}…{text[-11:]}"


def _nearest_existing(path: Path) -> Path:
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _limit(directory: Path, name: str, default: int) -> int:
    """A pathconf limit of the file system `directory` (or its nearest existing ancestor) is on."""
    try:
        return int(os.pathconf(_nearest_existing(directory), name))
    except (OSError, ValueError):
        return default


def _broken_link(path: Path) -> str:
    try:
        os.stat(path)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return f"{path}: a loop of symbolic links"
    return f"{path}: a symbolic link to {os.readlink(path)!r}, which does not exist"


def check_place(path) -> Path:
    """Refuse, in one line, a path that nothing can be written at: longer than the system allows,
    a component longer than its file system allows, or a symbolic link (the path itself or one on
    its way) that leads nowhere: dangling, or a loop. Returns the path; creates nothing."""
    path = Path(path)
    size = len(os.fsencode(path))
    if size >= _limit(path.parent, "PC_PATH_MAX", PATH_MAX):
        raise RunDirError(f"{_abbrev(str(path))}: a path of {size:,} bytes, longer than this system allows")
    here = Path(path.anchor)
    for part in path.parts[1:] if path.anchor else path.parts:
        limit = _limit(here, "PC_NAME_MAX", NAME_MAX)
        here = here / part
        if len(os.fsencode(part)) > limit:
            raise RunDirError(f"{here.parent / _abbrev(part, 40)}: a name of {len(os.fsencode(part))} bytes; "
                              f"this file system allows at most {limit}")
        if os.path.islink(here) and not os.path.exists(here):
            raise RunDirError(_broken_link(here))
    return path


def transient(path, kind: str, keep_suffix: bool = False) -> Path:
    """The hidden sibling `.<name>.<kind>-<pid>` of `path` that a write goes through (a file keeps
    its suffix at the end, `.headings.partial-12.png`: its writer goes by it). Where that would be
    longer than the file system allows, the name is cut and a hash of the whole one added
    (`.<cut>~<hash>.<kind>-<pid>`): a transient fits wherever its final name fits."""
    path = Path(path)
    stem, suffix = path.name, ""
    if keep_suffix and 0 < len(path.suffix) <= 16:
        stem, suffix = path.stem, path.suffix
    tail = f".{kind}-{os.getpid()}{suffix}"
    name = f".{stem}{tail}"
    limit = _limit(path.parent, "PC_NAME_MAX", NAME_MAX)
    if len(os.fsencode(name)) <= limit:
        return path.parent / name
    digest = hashlib.sha1(os.fsencode(path.name)).hexdigest()[:10]
    budget = limit - len(os.fsencode(f".~{digest}{tail}"))
    cut = stem
    while cut and len(os.fsencode(cut)) > budget:
        cut = cut[:-1]
    return path.parent / f".{cut}~{digest}{tail}"


def _note(text: str) -> None:
    note(text)


# --- where a run goes -----------------------------------------------------------------------------


@dataclass
class Target:
    """Where a run will be written, decided (and checked) before it starts."""

    path: Path
    overwrite: bool = False
    latest: Path | None = None  # the `latest` link to update (default directories only)
    stamp: str | None = None  # default directories: the time stamp that `-n` suffixes extend


def plan(name: str, backend: str, out: str | Path | None = None, overwrite: bool = False,
         root: Path = DEFAULT_ROOT) -> Target:
    """Choose and check the output directory before the run: refuse existing results, names the file
    system cannot hold, links that lead nowhere and unwritable places. An `--out` that is a link to
    a directory means that directory."""
    if out is not None:
        path = check_place(out)
        if path.is_symlink():
            path = Path(os.path.realpath(path))
        if holds_results(path) and not overwrite:
            raise RunDirError(f"{path}: already holds results (use --overwrite to replace them)")
        if path.exists() and not path.is_dir():
            raise RunDirError(f"{path}: exists and is not a directory")
        if path.is_dir() and any(path.iterdir()) and not holds_results(path) and not overwrite:
            raise RunDirError(f"{path}: is not empty (use --overwrite to replace it)")
        target = Target(path, overwrite)
    else:
        base = check_place(root / name / backend)
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        latest = None if _not_a_link(base / "latest") else base / "latest"
        target = Target(_free_name(base, stamp), False, latest, stamp)
    _check_writable(target.path.parent, target.path.name)
    return target


def _check_writable(parent: Path, owner: str) -> None:
    """Refuse an unwritable place before a run starts. The probe file is named after the run
    (`.<owner>.probe-<pid>`), so every transient a run leaves beside itself starts `.<owner>.`."""
    probe_dir = _nearest_existing(Path(parent))
    if not probe_dir.is_dir():
        raise RunDirError(f"{probe_dir}: is not a directory, cannot write under it")
    if not os.access(probe_dir, os.W_OK | os.X_OK):
        raise RunDirError(f"{probe_dir}: is not writable")
    try:  # access() trusts permission bits; a probe file also catches read-only mounts
        probe = transient(probe_dir / owner, "probe")
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise RunDirError(f"{probe_dir}: cannot write there ({exc.strerror or exc})") from None


# --- the files of the output verbs ----------------------------------------------------------------


def check_output(path, directory: bool = False) -> Path:
    """Check before any work that `path` can be written (a directory to put files in if `directory`,
    else a file), or raise a RunDirError that says in one line why not: a name too long, a link to
    nowhere, a file or directory in the way, no permission, a read-only place. Creates nothing."""
    path = check_place(path)
    if directory:
        if path.exists() and not path.is_dir():
            raise RunDirError(f"{path}: exists and is not a directory")
        if not path.exists():
            try:
                _check_writable(path.parent, path.name)
            except RunDirError as exc:
                raise RunDirError(f"{path}: cannot be created ({exc})") from None
            return path
        _check_writable(path, "mjformation")
        return path
    if path.is_dir():
        raise RunDirError(f"{path}: is a directory")
    _check_writable(path.parent, path.name)
    return path


def _make_dirs(directory: Path) -> list[Path]:
    """`mkdir -p directory`; returns the directories it made, outermost first."""
    missing = []
    while not directory.exists() and directory != directory.parent:
        missing.append(directory)
        directory = directory.parent
    made = []
    for d in reversed(missing):
        try:
            d.mkdir()
        except FileExistsError:
            if not d.is_dir():
                raise RunDirError(f"{d}: exists and is not a directory") from None
            continue
        except OSError as exc:
            raise RunDirError(f"{d}: cannot be created ({exc.strerror or exc})") from None
        made.append(d)
    return made


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        try:
            path.unlink()
        except OSError:
            pass


def _remove_made(made) -> None:
    """Remove the directories a failed write made (innermost first), those that are still empty."""
    for d in reversed(made):
        try:
            d.rmdir()
        except OSError:
            pass


def write_files(files: Iterable[tuple[Path, Callable[[Path], Any]]], fsync: bool = False) -> list[Path]:
    """Write several files all or none; returns their paths. `write(tmp)` writes each under its
    transient name (directories are made as needed), and once every one is written they are renamed
    into place. A failure anywhere (a full disk, an error in a writer, a signal) removes every
    transient and every directory made for them, leaving the files that were there as they were;
    an OSError becomes one RunDirError line naming the file. With `fsync`, each file's data reaches
    the disk before the renames (for files that must survive a power cut, not only a kill)."""
    made: list[Path] = []
    pending: list[tuple[Path, Path]] = []
    path = None
    try:
        for path, write in files:
            path = Path(path)
            made += _make_dirs(path.parent)
            tmp = transient(path, "partial", keep_suffix=True)
            pending.append((tmp, path))
            write(tmp)
            if fsync:
                _fsync(tmp)
        for tmp, path in pending:
            os.replace(tmp, path)
    except BaseException as exc:
        for tmp, _ in pending:
            _remove(tmp)
        _remove_made(made)
        if isinstance(exc, OSError):
            raise RunDirError(f"{path}: cannot be written ({exc.strerror or exc}); nothing was written") from None
        raise
    return [final for _, final in pending]


def write_file(path, write: Callable[[Path], Any], fsync: bool = False) -> Path:
    """One file, written as `write_files` writes several."""
    return write_files([(Path(path), write)], fsync)[0]


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _free_name(base: Path, stamp: str) -> Path:
    """`base/<stamp>`, or the first `base/<stamp>-<n>` that neither exists nor is being written."""
    path, n = base / stamp, 1
    while path.exists() or transient(path, "partial").exists():
        path, n = base / f"{stamp}-{n}", n + 1
    return path


def provenance(result) -> dict:
    import mujoco

    return {
        "mjformation": __version__,
        "git_commit": _git_commit(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "backend": result.backend,
        "seed": result.scenario.seed,
        "wall_time_s": round(result.wall_time, 6),
        "host": socket.gethostname(),
        "created": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        **({"plugins": plugin_digests(result.scenario.plugins)} if result.scenario.plugins else {}),
    }


def _git_commit() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def metrics_of(result) -> dict:
    data = {
        "status": result.status,
        "ticks_completed": result.ticks_completed,
        "ticks_total": result.scenario.ticks + 1,
    }
    if result.error:
        data["error"] = result.error
    data.update(metrics.compute(result))
    data["provenance"] = provenance(result)
    return rounded(metrics.json_safe(data))


def write(result, target: Target, metrics_: dict | None = None) -> Path:
    """Write the run directory atomically; returns its final path. `metrics_`: what
    `metrics_of(result)` gave, if the caller keeps it (as `api.run` does: metrics.json holds exactly
    that mapping); computed here otherwise. Where the disk fails (full, say), everything written is
    removed, the transient and the directories made for it, and a RunWriteError keeps the Result
    and its metrics."""
    tmp = transient(target.path, "partial")
    m = metrics_of(result) if metrics_ is None else metrics_
    made: list[Path] = []
    try:
        if tmp.exists():
            shutil.rmtree(tmp)
        made = _make_dirs(tmp.parent)
        tmp.mkdir()
        save_npz(tmp / "results.npz", result.arrays)
        (tmp / "metrics.json").write_text(json.dumps(m, indent=2, allow_nan=False) + "\n")
        (tmp / "scenario.yaml").write_text(result.scenario.to_yaml())
        _fsync_dir(tmp)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_made(made)
        if isinstance(exc, OSError):
            raise RunWriteError(target.path, result, m, exc) from None
        raise
    final = _move_into_place(tmp, target)
    if target.latest is not None:
        _update_link(target.latest, final.name)
    return final


def _move_into_place(tmp: Path, target: Target) -> Path:
    """Rename the finished `tmp` to the target's name; returns the name it took.

    rename(2) is atomic and replaces an empty directory (an empty `--out` made beforehand), but
    fails on a non-empty one: another run that took the name while this one was going. A default
    directory then takes the next free `-n` name (two runs started in the same second); an
    explicit `--out` is replaced with `overwrite`, and refused otherwise. Any other failure keeps
    the complete run under its transient name, and says where.
    """
    final = target.path
    try:
        while True:
            try:
                os.rename(tmp, final)
                return final
            except OSError as exc:
                if not final.is_dir() or exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                    raise
            if target.stamp is not None:
                final = _free_name(final.parent, target.stamp)
            elif target.overwrite:
                old = transient(final, "old")
                final.rename(old)
                tmp.rename(final)
                shutil.rmtree(old, ignore_errors=True)
                return final
            else:
                raise RunDirError(f"{final}: appeared while the run was going; results kept in {tmp}")
    except OSError as exc:
        raise RunDirError(f"{final}: the run could not be moved into place ({exc.strerror or exc}); "
                          f"results kept in {tmp}") from None


def save_npz(path: Path, arrays: dict) -> None:
    """Like np.savez, but byte-for-byte reproducible: fixed zip timestamps, sorted order kept."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _not_a_link(link: Path) -> bool:
    """True, with a note, where `latest` is something else than a link (a directory a user made):
    it is left alone."""
    if not os.path.lexists(link) or link.is_symlink():
        return False
    _note(f"{link} is not a link but a {'directory' if link.is_dir() else 'file'}: left as it is, "
          "and not pointed at this run")
    return True


def _update_link(link: Path, name: str) -> None:
    """Point the `latest` link at the new run, atomically through a temporary link."""
    if _not_a_link(link):  # made while the run was going
        return
    tmp = transient(link, "link")
    try:
        _remove(tmp)
        tmp.symlink_to(name)
        os.replace(tmp, link)
    except OSError:
        _remove(tmp)  # a file system without symbolic links: the run itself is complete


@dataclass
class Run(RunArrays):
    """A run directory read back: arrays, metrics and the resolved scenario (plain data), and that
    scenario validated (`spec`, built without importing any plugin).

    Not a `simulate.Result`: a Run is what the files say, readable where the run could not be
    rebuilt (a user controller whose plugin is not importable here: `spec` then holds its keys as
    given), with the metrics as they were written (the provenance of the original run) and the
    plain scenario kept for running it again (`rerun_scenario`). The in-memory Result holds the
    live Scenario and no metrics yet. Both answer `names` and `t` alike (`runview.RunArrays`);
    the typed scenario of a Run is `load_scenario(run)`.
    """

    path: Path
    arrays: dict
    metrics: dict
    scenario: dict
    spec: Any = None

    @property
    def backend(self) -> str:
        return self.metrics.get("provenance", {}).get("backend", "kinematic")

    @property
    def status(self) -> str:
        """complete, diverged, interrupted or failed (a Robotarium script raised), as metrics.json says."""
        return self.metrics["status"]


REQUIRED_ARRAYS = ("t", "names", "pose", "cmd", "applied", "vel")
PHYSICS_REQUIRED = ("wheel_target", "wheel_speed", "wheel_torque", "slip_lat", "slip_long", "contacts", "qpos")
# The shape of one tick of every array a run writes: N robots, E links, "*" any width.
TICK_SHAPES = {
    "pose": ("N", 3), "cmd": ("N", 2), "applied": ("N", 2), "vel": ("N", 2), "saturated": ("N",),
    "link_arrived": ("E",), "link_age": ("E",), "link_delivered": ("E",),
}
PHYSICS_SHAPES = {
    "wheel_target": ("N", 2), "wheel_speed": ("N", 2), "wheel_torque": ("N", 2), "wheel_energy": ("N", 2),
    "slip_lat": ("N",), "slip_long": ("N", 2), "contacts": (), "contact_with": ("N",), "qpos": ("*",),
    "measured_pose": ("N", 3), "true_vel": ("N", 2),
}
STATUSES = ("complete", "diverged", "interrupted", "failed")  # failed: a Robotarium script raised
MAX_TEXT_BYTES = 256 * 2**20  # metrics.json, scenario.yaml: a 10,000-robot run's are a few MB


def load(path: str | Path) -> Run:
    """Read a run directory, validated once, with one RunDirError naming the file and the fault:
    missing or corrupt files, an invalid scenario.yaml, arrays whose .npy headers contradict the
    run (shapes against its robots, ticks and links, physics arrays on a kinematic run, a header
    that declares more data than the file holds), names or times other than scenario.yaml's.
    Headers are checked before any array is read; no plugin is imported."""
    path = Path(path)
    if not path.is_dir():
        raise RunDirError(f"{path}: no such run directory")
    for f in RESULT_FILES:
        if (path / f).exists() and not (path / f).is_file():  # a FIFO, a device, a directory
            raise RunDirError(f"{path / f}: not a regular file")
        if not (path / f).is_file():
            raise RunDirError(f"{path}: missing {f} (not a complete mjformation run)")
    m = _read_mapping(path / "metrics.json", json.loads)
    data = _read_mapping(path / "scenario.yaml", yaml.safe_load)
    spec = _read_back(path / "scenario.yaml", data)
    backend, ticks = _check_metrics(path / "metrics.json", m, spec)
    npz = path / "results.npz"
    headers = _npz_headers(npz)
    _check_headers(npz, headers, spec, backend, ticks)
    arrays = _read_arrays(npz, headers, spec)
    return Run(path, arrays, m, data, spec)


def _read_mapping(file: Path, parse) -> dict:
    size = file.stat().st_size
    if size > MAX_TEXT_BYTES:
        raise RunDirError(f"{file}: corrupt ({size / 2**20:,.0f} MiB, no run's is that large)")
    try:
        content = parse(file.read_text(encoding="utf-8"))
    except (OSError, ValueError, yaml.YAMLError, RecursionError) as exc:
        raise RunDirError(f"{file}: corrupt ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})") from None
    if not isinstance(content, dict):
        what = "empty" if content is None else f"a {type(content).__name__}"
        raise RunDirError(f"{file}: corrupt ({what}, not a mapping)")
    return content


def _read_back(file: Path, data: dict):
    from .schema import ScenarioError
    from .scenario import read_back

    try:
        return read_back(data)
    except ScenarioError as exc:
        raise RunDirError(f"{exc.in_file(str(file))} (not the scenario of a valid run)") from None


def _check_metrics(file: Path, m: dict, spec) -> tuple[str, int]:
    """The run's backend and the number of ticks its arrays must hold, from metrics.json."""
    provenance_ = m.get("provenance", {})
    if not isinstance(provenance_, dict):
        raise RunDirError(f"{file}: provenance is a {type(provenance_).__name__}, not a mapping")
    backend = provenance_.get("backend", "kinematic")
    if backend not in ("kinematic", "physics"):
        raise RunDirError(f"{file}: provenance.backend {backend!r} is neither kinematic nor physics")
    status = m.get("status")
    if status not in STATUSES:
        raise RunDirError(f"{file}: status {status!r} is not one of {', '.join(STATUSES)}")
    total = spec.ticks + 1
    if m.get("ticks_total", total) != total:
        raise RunDirError(f"{file}: ticks_total {m['ticks_total']!r}, but scenario.yaml's run has {total} ticks")
    done = m.get("ticks_completed", total)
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
                    raise RunDirError(f"{file}: corrupt (member {_abbrev(info.filename)!r} is not a .npy array)")
                key = info.filename[:-4]
                if key in out:
                    raise RunDirError(f"{file}: corrupt ({_abbrev(key)} is stored twice)")
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version not in _HEADER_READERS:
                        raise RunDirError(f"{file}: {_abbrev(key)}: unsupported .npy format version {version}")
                    shape, _, dtype = _HEADER_READERS[version](fh)
                    offset = fh.tell()
                if dtype.hasobject:
                    raise RunDirError(f"{file}: {_abbrev(key)}: holds Python objects, not numbers or strings")
                declared = math.prod(shape) * dtype.itemsize
                if offset + declared != info.file_size:
                    raise RunDirError(f"{file}: {_abbrev(key)}: its header declares shape {shape} of {dtype} "
                                      f"({declared:,} bytes) but the archive holds {info.file_size - offset:,}")
                out[key] = (shape, dtype)
    except RunDirError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, NotImplementedError) as exc:
        raise RunDirError(f"{file}: corrupt ({exc})") from None
    return out


def _check_headers(file: Path, headers: dict, spec, backend: str, ticks: int) -> None:
    """Every array's shape and kind against the run: its ticks (metrics.json), robots and links
    (scenario.yaml) and backend; the whole must fit in memory."""
    missing = [k for k in REQUIRED_ARRAYS if k not in headers]
    if backend == "physics":
        missing += [k for k in PHYSICS_REQUIRED if k not in headers]
    if missing:
        raise RunDirError(f"{file}: missing arrays {', '.join(missing)}" + (" (of a physics run)" if backend == "physics" else ""))
    if backend == "kinematic":
        extra = [k for k in PHYSICS_SHAPES if k in headers]
        if extra:
            raise RunDirError(f"{file}: holds physics arrays ({', '.join(extra)}) but metrics.json says a kinematic run")
    N, E = len(spec.robots), len(spec.links.src)
    sizes = {"N": N, "E": E}
    expected = {"t": (ticks,), "names": (N,)}
    for key, tick in {**TICK_SHAPES, **PHYSICS_SHAPES}.items():
        if key in headers:
            shape = headers[key][0]  # "*": whatever width the array has
            expected[key] = (ticks, *(shape[i + 1] if d == "*" and i + 1 < len(shape) else sizes.get(d, d)
                                      for i, d in enumerate(tick)))
    for key, want in expected.items():
        shape, dtype = headers[key]
        if tuple(shape) != tuple(want):
            raise RunDirError(f"{file}: {key} has shape {tuple(shape)}, but the run has {ticks} ticks, {N} robots"
                              f"{f' and {E} links' if key.startswith('link_') else ''} (expected {tuple(want)})")
        kinds = "U" if key == "names" else "biuf"
        if dtype.kind not in kinds:
            raise RunDirError(f"{file}: {key} is of type {dtype}, not {'text' if key == 'names' else 'numbers'}")
    need = sum(math.prod(shape) * dtype.itemsize for shape, dtype in headers.values())
    try:
        have = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return
    if need > 0.8 * have:
        raise RunDirError(f"{file}: its arrays would need {need / 2**30:.1f} GiB, more than 80 % of this machine's "
                          f"{have / 2**30:.1f} GiB")


def _read_arrays(file: Path, headers: dict, spec) -> dict:
    """The arrays, `names` and `t` first: they must be scenario.yaml's robots and k · control_dt."""
    try:
        with np.load(file, allow_pickle=False) as z:
            names = [str(n) for n in z["names"]]
            if names != spec.names:
                i = next(i for i, (a, b) in enumerate(zip(names, spec.names)) if a != b)
                raise RunDirError(f"{file}: names[{i}] is {_abbrev(names[i])!r} where scenario.yaml has robot "
                                  f"{_abbrev(spec.names[i])!r} (the run of another scenario?)")
            t = z["t"]
            ticks = np.arange(len(t)) * spec.control_dt
            bad = np.flatnonzero(~np.isclose(t, ticks, rtol=1e-9, atol=1e-9 * spec.control_dt))
            if bad.size:
                k = int(bad[0])
                raise RunDirError(f"{file}: t[{k}] is {float(t[k])!r} but tick {k} of scenario.yaml's control_dt "
                                  f"{spec.control_dt:g} s is at {float(ticks[k])!r}")
            return {k: z[k] for k in headers}
    except RunDirError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise RunDirError(f"{file}: corrupt ({exc})") from None


def load_scenario(run: Run):
    """The validated Scenario of a run (from its resolved scenario.yaml): for reading the run
    (drawing it, naming its links), not for running it again. A user controller's plugin that the
    run records is imported here, so that its hooks draw the run (`load` itself imports none);
    one that is missing or has changed is a note (`controllers.user.load_recorded_plugins`)."""
    spec = run.spec if run.spec is not None else _read_back(Path(run.path or ".") / "scenario.yaml", run.scenario)
    if not spec.controller_type.registered and load_recorded_plugins(
            (run.scenario or {}).get("plugins"), (run.metrics.get("provenance") or {}).get("plugins"), str(run.path)):
        spec = run.spec = _read_back(Path(run.path or ".") / "scenario.yaml", run.scenario)  # with its hooks
    return spec


def rerun_scenario(run: Run):
    """The Scenario to run a run's scenario again (its plugins imported), or a RunDirError."""
    from .schema import ScenarioError
    from .scenario import from_dict

    try:
        return from_dict(run.scenario)
    except ScenarioError as exc:
        raise RunDirError(f"{exc.in_file(str(Path(run.path or '.') / 'scenario.yaml'))}") from None


def controller_of(run: Run):
    """The controller type of a run and its validated Scenario, for the type's hooks (figures,
    tables): found by the run's `controller.type` in the registry (built-ins always, a user
    controller once its plugin is imported). Returns (type, scenario, note): when the scenario no
    longer loads or its type is not registered here, a stand-in with the generic hooks, None, and
    a line saying so (readers then use only the generic figures and tables)."""
    from .controllers import type_of

    name = ((run.scenario or {}).get("controller") or {}).get("type")
    if name is None:  # no controller named: nothing specific to show
        return type_of(None), None, None
    try:
        scenario = load_scenario(run)  # imports the plugins it names, where they can be found
    except ValueError as exc:
        return type_of(None), None, f"{run.path}: controller {name!r}: generic figures and tables only ({exc})"
    kind = scenario.controller_type
    if not kind.registered:  # a recorded plugin that could not be imported has said why already
        recorded = (run.scenario or {}).get("plugins")
        return kind, None, None if recorded else f"controller {name!r} is not registered here: generic figures and tables only"
    return kind, scenario, None


__all__ = ["Run", "RunDirError", "RunWriteError", "Target", "plan", "write", "load", "load_scenario",
           "rerun_scenario", "controller_of", "check_place", "check_output", "write_files", "write_file", "transient"]
