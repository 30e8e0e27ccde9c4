"""The all-or-none writer: several files written under transient names and renamed into place
once every one is complete, or none of them (SPEC §8.2). Every output of the package goes through
it: run directories' siblings, plots, exports, videos, reports, tables."""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import Any, Callable, Iterable

from .places import RunDirError, transient


def make_dirs(directory: Path) -> list[Path]:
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


def remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        try:
            path.unlink()
        except OSError:
            pass


def remove_made(made) -> None:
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
            made += make_dirs(path.parent)
            tmp = transient(path, "partial", keep_suffix=True)
            pending.append((tmp, path))
            write(tmp)
            if fsync:
                _fsync(tmp)
        for tmp, path in pending:
            os.replace(tmp, path)
    except BaseException as exc:
        for tmp, _ in pending:
            remove(tmp)
        remove_made(made)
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



def fsync_dir(path: Path) -> None:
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

