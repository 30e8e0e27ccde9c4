"""Run directories written (SPEC §8.3): the place chosen and checked before the run (`plan`), the
directory written under a hidden sibling name and renamed into place when complete (`write`), so
a reader never sees a half-written run, and the `latest` link. A disk that fails while a run is
being written leaves nothing behind, and `RunWriteError` keeps what it can: the Result and its
metrics, in memory."""

from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import shutil
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .atomic import fsync_dir, make_dirs, remove, remove_made
from .places import RunDirError, check_place, check_writable, note, transient
from .provenance import metrics_of

RESULT_FILES = ("results.npz", "metrics.json", "scenario.yaml")
DEFAULT_ROOT = Path("runs")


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
    check_writable(target.path.parent, target.path.name)
    return target



def _free_name(base: Path, stamp: str) -> Path:
    """`base/<stamp>`, or the first `base/<stamp>-<n>` that neither exists nor is being written."""
    path, n = base / stamp, 1
    while path.exists() or transient(path, "partial").exists():
        path, n = base / f"{stamp}-{n}", n + 1
    return path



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
        made = make_dirs(tmp.parent)
        tmp.mkdir()
        save_npz(tmp / "results.npz", result.arrays)
        (tmp / "metrics.json").write_text(json.dumps(m, indent=2, allow_nan=False) + "\n")
        (tmp / "scenario.yaml").write_text(result.scenario.to_yaml())
        fsync_dir(tmp)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        remove_made(made)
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



def _not_a_link(link: Path) -> bool:
    """True, with a note, where `latest` is something else than a link (a directory a user made):
    it is left alone."""
    if not os.path.lexists(link) or link.is_symlink():
        return False
    note(f"{link} is not a link but a {'directory' if link.is_dir() else 'file'}: left as it is, "
          "and not pointed at this run")
    return True


def _update_link(link: Path, name: str) -> None:
    """Point the `latest` link at the new run, atomically through a temporary link."""
    if _not_a_link(link):  # made while the run was going
        return
    tmp = transient(link, "link")
    try:
        remove(tmp)
        tmp.symlink_to(name)
        os.replace(tmp, link)
    except OSError:
        remove(tmp)  # a file system without symbolic links: the run itself is complete

