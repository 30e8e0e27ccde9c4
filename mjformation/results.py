"""Run directories (SPEC §8.3): results.npz, metrics.json and scenario.yaml, written atomically.

A run is written under a temporary sibling name and renamed into place when complete, so a reader
never sees a half-written directory. An output directory that already holds results is refused
unless `overwrite` is set; the check happens before the simulation starts.
"""

from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import platform
import shutil
import socket
import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from . import __version__, metrics

RESULT_FILES = ("results.npz", "metrics.json", "scenario.yaml")
DEFAULT_ROOT = Path("runs")


class RunDirError(ValueError):
    """A run directory that cannot be used (exists, unwritable, missing or corrupt files)."""


def holds_results(path: Path) -> bool:
    return path.is_dir() and any((path / f).exists() for f in RESULT_FILES)


@dataclass
class Target:
    """Where a run will be written, decided (and checked) before it starts."""

    path: Path
    overwrite: bool = False
    latest: Path | None = None  # the `latest` link to update (default directories only)
    stamp: str | None = None  # default directories: the time stamp that `-n` suffixes extend


def plan(name: str, backend: str, out: str | Path | None = None, overwrite: bool = False,
         root: Path = DEFAULT_ROOT) -> Target:
    """Choose and check the output directory: refuse existing results, report unwritable places."""
    if out is not None:
        path = Path(out)
        if holds_results(path) and not overwrite:
            raise RunDirError(f"{path}: already holds results (use --overwrite to replace them)")
        if path.exists() and not path.is_dir():
            raise RunDirError(f"{path}: exists and is not a directory")
        if path.is_dir() and any(path.iterdir()) and not holds_results(path) and not overwrite:
            raise RunDirError(f"{path}: is not empty (use --overwrite to replace it)")
        target = Target(path, overwrite)
    else:
        base = root / name / backend
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        target = Target(_free_name(base, stamp), False, base / "latest", stamp)
    _check_writable(target.path.parent, target.path.name)
    return target


def _check_writable(parent: Path, owner: str) -> None:
    """Refuse an unwritable place before a run starts. The probe file is named after the run
    (`.<owner>.probe-<pid>`), so every transient a run leaves beside itself starts `.<owner>.`."""
    probe_dir = parent
    while not probe_dir.exists():
        probe_dir = probe_dir.parent
    if not probe_dir.is_dir():
        raise RunDirError(f"{probe_dir}: is not a directory, cannot write under it")
    if not os.access(probe_dir, os.W_OK | os.X_OK):
        raise RunDirError(f"{probe_dir}: is not writable")
    try:  # access() trusts permission bits; a probe file also catches read-only mounts
        probe = probe_dir / f".{owner}.probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise RunDirError(f"{probe_dir}: cannot write there ({exc.strerror or exc})") from None


def output_dir(path) -> Path:
    """Create the directory an output goes into (plots, exports, videos), or raise a RunDirError
    that says in one line why it cannot be: a file in the way, no permission, a read-only place."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise RunDirError(f"{path}: exists and is not a directory") from None
    except OSError as exc:
        raise RunDirError(f"{path}: cannot be created ({exc.strerror or exc})") from None
    _check_writable(path, "mjformation")
    return path


def write_file(path: Path, write) -> Path:
    """`write(tmp)` writes the file under a hidden temporary name beside `path`, then it is renamed
    into place: a failed or interrupted write leaves neither a partial file nor the temporary."""
    path = Path(path)
    tmp = path.parent / f".{path.stem}.partial-{os.getpid()}{path.suffix}"
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _free_name(base: Path, stamp: str) -> Path:
    """`base/<stamp>`, or the first `base/<stamp>-<n>` that neither exists nor is being written."""
    path, n = base / stamp, 1
    while path.exists() or _tmp_name(path).exists():
        path, n = base / f"{stamp}-{n}", n + 1
    return path


def _tmp_name(path: Path) -> Path:
    return path.parent / f".{path.name}.partial-{os.getpid()}"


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
    return metrics.json_safe(data)


def write(result, target: Target) -> Path:
    """Write the run directory atomically; returns its final path."""
    tmp = _tmp_name(target.path)
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    save_npz(tmp / "results.npz", result.arrays)
    m = metrics_of(result)
    (tmp / "metrics.json").write_text(json.dumps(m, indent=2, allow_nan=False) + "\n")
    (tmp / "scenario.yaml").write_text(result.scenario.to_yaml())
    _fsync_dir(tmp)
    final = _move_into_place(tmp, target)
    if target.latest is not None:
        _update_link(target.latest, final.name)
    return final


def _move_into_place(tmp: Path, target: Target) -> Path:
    """Rename the finished `tmp` to the target's name; returns the name it took.

    rename(2) is atomic and replaces an empty directory (an empty `--out` made beforehand), but
    fails on a non-empty one: another run that took the name while this one was going. A default
    directory then takes the next free `-n` name (two runs started in the same second); an
    explicit `--out` is replaced with `overwrite`, and refused otherwise.
    """
    final = target.path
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
            old = final.parent / f".{final.name}.old-{os.getpid()}"
            final.rename(old)
            tmp.rename(final)
            shutil.rmtree(old, ignore_errors=True)
            return final
        else:
            raise RunDirError(f"{final}: appeared while the run was going; results kept in {tmp}")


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


def _update_link(link: Path, name: str) -> None:
    tmp = link.parent / f".latest-{os.getpid()}"
    try:
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        tmp.symlink_to(name)
        os.replace(tmp, link)
    except OSError:
        pass  # a filesystem without symlinks: the run itself is complete


@dataclass
class Run:
    """A run directory read back: arrays, metrics and the resolved scenario (plain data)."""

    path: Path
    arrays: dict
    metrics: dict
    scenario: dict

    @property
    def backend(self) -> str:
        return self.metrics.get("provenance", {}).get("backend", "kinematic")

    @property
    def names(self) -> list[str]:
        return [str(n) for n in self.arrays["names"]]


REQUIRED_ARRAYS = ("t", "names", "pose", "cmd", "applied", "vel")


def load(path: str | Path) -> Run:
    """Read a run directory, with one clear RunDirError for anything missing or corrupt."""
    path = Path(path)
    if not path.is_dir():
        raise RunDirError(f"{path}: no such run directory")
    for f in RESULT_FILES:
        if not (path / f).is_file():
            raise RunDirError(f"{path}: missing {f} (not a complete mjformation run)")
    if not zipfile.is_zipfile(path / "results.npz"):  # np.load would guess a pickle, and say so
        raise RunDirError(f"{path / 'results.npz'}: corrupt (not a NumPy .npz archive)")
    try:
        with np.load(path / "results.npz", allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise RunDirError(f"{path / 'results.npz'}: corrupt ({exc})") from None
    missing = [k for k in REQUIRED_ARRAYS if k not in arrays]
    if missing:
        raise RunDirError(f"{path / 'results.npz'}: missing arrays {', '.join(missing)}")
    try:
        m = json.loads((path / "metrics.json").read_text())
    except (OSError, ValueError) as exc:
        raise RunDirError(f"{path / 'metrics.json'}: corrupt ({exc})") from None
    try:
        sc = yaml.safe_load((path / "scenario.yaml").read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise RunDirError(f"{path / 'scenario.yaml'}: corrupt ({str(exc).splitlines()[0]})") from None
    for name, content in (("metrics.json", m), ("scenario.yaml", sc)):
        if not isinstance(content, dict):
            what = "empty" if content is None else f"a {type(content).__name__}"
            raise RunDirError(f"{path / name}: corrupt ({what}, not a mapping)")
    n = len(arrays["names"])
    if arrays["pose"].ndim != 3 or arrays["pose"].shape[1:] != (n, 3) or len(arrays["t"]) != len(arrays["pose"]):
        raise RunDirError(f"{path / 'results.npz'}: arrays have inconsistent shapes")
    return Run(path, arrays, m, sc)


def load_scenario(run: Run):
    """The validated Scenario of a run (from its resolved scenario.yaml)."""
    from .scenario import from_dict

    return from_dict(run.scenario)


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
        return type_of(None), None, f"note: {run.path}: controller {name!r}: generic figures and tables only ({exc})"
    kind = scenario.controller_type
    if not kind.registered:
        return kind, None, f"note: controller {name!r} is not registered here: generic figures and tables only"
    return kind, scenario, None


__all__ = ["Run", "RunDirError", "Target", "plan", "write", "load", "load_scenario", "controller_of"]
