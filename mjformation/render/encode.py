"""Writing a video: frames streamed into ffmpeg, and the copy into renders/.

Frames go to `mediapy.write_video` (H.264 yuv420p, `+faststart`) on the package's own ffmpeg
(`mjformation.media`), which encodes in its own process while the next frame renders. The file is
written under a temporary name and renamed into place (`results.write_file`); an ffmpeg failure
(a full disk) is one `RunDirError` line.
"""

from __future__ import annotations

import datetime as _dt
import os
import re
import shutil
from pathlib import Path

from .. import media, results


def ffmpeg():
    """mediapy, set up with the package's own ffmpeg (`media`): what every video is written with."""
    return media.mediapy_module()


def write_mp4(mediapy, out: Path, frames, *, fps: float, crf: float, preset: str) -> None:
    """Encode `frames` (an iterable of (H, W, 3) uint8 arrays) into the MP4 `out` with `mediapy`
    (`ffmpeg()`): nothing is left at `out` unless every frame was written."""
    kw = dict(fps=fps, codec="h264", crf=crf, encoded_format="yuv420p",
              ffmpeg_args=["-preset", preset, "-movflags", "+faststart"])
    results.write_file(out, lambda tmp: _encode(mediapy, tmp, frames, out, **kw))


def _encode(mediapy, tmp: Path, frames, out: Path, **kw) -> None:
    """mediapy.write_video, with ffmpeg's failure to write (a full disk) as one RunDirError line."""
    try:
        mediapy.write_video(tmp, frames, **kw)
    except RuntimeError as exc:  # mediapy: "Error writing '<tmp>': <ffmpeg's stderr>"
        text = str(exc).replace(f"Error writing '{tmp}': ", "")
        lines = dict.fromkeys(re.sub(r"\[[^\]]* @ 0x[0-9a-f]+\] ", "", ln).strip() for ln in text.splitlines())
        reason = "; ".join(ln for ln in lines if ln) or "ffmpeg failed"
        raise results.RunDirError(f"{out}: cannot be written ({reason[:300]}); nothing was written") from None


def copy_to_renders_dir(video: Path, name: str, backend: str, root: Path | None = None,
                        stamp: str | None = None) -> Path:
    """Copy a video to <root or ./renders>/<name>-<backend>-<stamp>.mp4, never overwriting
    (-1, -2, ... appended); returns the copy's path. `renders/` is relative to the working directory;
    `stamp` (YYYYmmdd-HHMMSS) defaults to now."""
    root = Path("renders") if root is None else Path(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise results.RunDirError(f"{root}: cannot be created ({exc.strerror or exc}); "
                                  f"the video is complete in {video}") from None
    stamp = stamp or _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = f"{name}-{backend}-{stamp}"
    n = 0
    while True:
        target = root / (f"{base}.mp4" if n == 0 else f"{base}-{n}.mp4")
        try:
            fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)  # claim the name
        except FileExistsError:
            n += 1
            continue
        os.close(fd)
        try:
            shutil.copyfile(video, target)
        except BaseException as exc:  # a full disk: neither the claimed name nor half a copy is left
            target.unlink(missing_ok=True)
            if isinstance(exc, OSError):
                raise results.RunDirError(f"{target}: cannot be written ({exc.strerror or exc}); "
                                          f"the video is complete in {video}") from None
            raise
        return target
