"""Where output can go: checks of a path before any work (a name too long for the file system, a
symbolic link that leads nowhere, an unwritable place), and the hidden transient names that writes
go through (`.<name>.<kind>-<pid>`), which fit wherever the final name fits."""

from __future__ import annotations

import errno
import hashlib
import os
from pathlib import Path

from . import notes

NAME_MAX = 255  # bytes in one path component, where the file system does not say (Linux, macOS)
PATH_MAX = 4096  # bytes in a whole path, likewise


class RunDirError(ValueError):
    """A run directory or output that cannot be used (exists, unwritable, a name too long, missing
    or corrupt files), in one line naming the file."""


def abbrev(text: str, keep: int = 60) -> str:
    return text if len(text) <= keep else f"{text[:keep - 12]}…{text[-11:]}"


def nearest_existing(path: Path) -> Path:
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _limit(directory: Path, name: str, default: int) -> int:
    """A pathconf limit of the file system `directory` (or its nearest existing ancestor) is on."""
    try:
        return int(os.pathconf(nearest_existing(directory), name))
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
        raise RunDirError(f"{abbrev(str(path))}: a path of {size:,} bytes, longer than this system allows")
    here = Path(path.anchor)
    for part in path.parts[1:] if path.anchor else path.parts:
        limit = _limit(here, "PC_NAME_MAX", NAME_MAX)
        here = here / part
        if len(os.fsencode(part)) > limit:
            raise RunDirError(f"{here.parent / abbrev(part, 40)}: a name of {len(os.fsencode(part))} bytes; "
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


def note(text: str) -> None:
    notes.note(text)



def check_writable(parent: Path, owner: str) -> None:
    """Refuse an unwritable place before a run starts. The probe file is named after the run
    (`.<owner>.probe-<pid>`), so every transient a run leaves beside itself starts `.<owner>.`."""
    probe_dir = nearest_existing(Path(parent))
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
                check_writable(path.parent, path.name)
            except RunDirError as exc:
                raise RunDirError(f"{path}: cannot be created ({exc})") from None
            return path
        check_writable(path, "mjformation")
        return path
    if path.is_dir():
        raise RunDirError(f"{path}: is a directory")
    check_writable(path.parent, path.name)
    return path

