"""Video files on a pip-only machine: the ffmpeg of the `imageio-ffmpeg` wheel, no system ffmpeg.

- `mediapy_module()` is mediapy pointed at that binary, at the point of use: `render` writes its
  videos through it. Importing mjformation leaves mediapy alone (no import hook); a notebook that
  wants `mediapy.show_video(frames)` / `mediapy.write_video(...)` without a system ffmpeg calls
  `mjformation.media.mediapy_module()` (or `mediapy.set_ffmpeg(mjformation.media.ffmpeg_exe())`)
  once.
- `read_video(path)` reads a video back into frames. `mediapy.read_video` cannot be used here: it
  passes `-vsync`, an option that the wheel's ffmpeg (9.x) does not accept.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple


def ffmpeg_exe() -> str:
    """The ffmpeg binary every video of the package goes through (IMAGEIO_FFMPEG_EXE overrides it)."""
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


def use_bundled_ffmpeg(mediapy):
    """Point a `mediapy` module at `ffmpeg_exe()`; returns the module."""
    mediapy.set_ffmpeg(ffmpeg_exe())
    return mediapy


def mediapy_module():
    """`mediapy`, imported and set up to use the package's ffmpeg (what render writes with)."""
    import mediapy

    return use_bundled_ffmpeg(mediapy)


class Video(NamedTuple):
    """A video read back: `frames` (F, H, W, 3) uint8 RGB and its frame rate `fps` (0 if unknown)."""

    frames: "np.ndarray"  # noqa: F821 (numpy is imported only when a video is read)
    fps: float


def read_video(path) -> Video:
    """Every frame of a video file as one uint8 array (F, H, W, 3), with its frame rate.

    `frames, fps = read_video("runs/.../video.mp4")`. Raises FileNotFoundError for a missing file
    and ValueError for a directory or a file that ffmpeg cannot decode."""
    import imageio_ffmpeg
    import numpy as np

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such video file")
    if not path.is_file():
        raise ValueError(f"{path}: is not a file")
    reader = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24")
    try:
        try:
            meta = next(reader)
        except (OSError, RuntimeError, StopIteration) as exc:
            raise ValueError(f"{path}: not a video that ffmpeg can read ({_last_line(exc)})") from None
        width, height = meta["size"]
        frames = [np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3) for raw in reader]
    finally:
        reader.close()  # ends the ffmpeg process if the frames were not all read
    stacked = np.stack(frames) if frames else np.zeros((0, height, width, 3), dtype=np.uint8)
    return Video(stacked, float(meta.get("fps") or 0.0))


def _last_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[-1][:200] if lines else type(exc).__name__
