"""Video files on a pip-only machine: the ffmpeg of the `imageio-ffmpeg` wheel, no system ffmpeg.

- `mediapy` is pointed at that binary as soon as it is imported (`watch_mediapy`, called by
  `import mjformation`), so a notebook's `mediapy.show_video(frames)` / `mediapy.write_video(...)`
  work without an `apt install ffmpeg`. mediapy itself imports matplotlib and IPython (≈ 2 s), so
  importing mjformation does not import it: the set-up waits for the user's own `import mediapy`.
  A later `mediapy.set_ffmpeg(...)` of the user's wins, until a `render` (which always writes
  with the package's ffmpeg).
- `read_video(path)` reads a video back into frames. `mediapy.read_video` cannot be used here: it
  passes `-vsync`, an option that the wheel's ffmpeg (9.x) no longer accepts.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import NamedTuple

_MEDIAPY = "mediapy"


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


class _SetUpOnImport:
    """A `sys.meta_path` finder: lets the other finders find `mediapy`, then runs
    `use_bundled_ffmpeg` on the module right after its own code has run, so the set-up costs
    nothing until mediapy is imported."""

    def find_spec(self, name, path=None, target=None):
        if name != _MEDIAPY:
            return None
        for finder in sys.meta_path:
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(name, path, target)
            if spec is not None:
                break
        else:
            return None
        loader = spec.loader
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        run_module = loader.exec_module

        def exec_module(module):
            run_module(module)
            _set_up_quietly(module)

        loader.exec_module = exec_module  # this spec's own loader instance, made by its finder
        return spec


def _set_up_quietly(mediapy) -> None:
    """The import-time set-up: if the wheel has no binary for this platform, mediapy is left as it
    was (its own error names the missing ffmpeg when a video is written)."""
    try:
        use_bundled_ffmpeg(mediapy)
    except (ImportError, RuntimeError, OSError):
        pass


def watch_mediapy() -> None:
    """Make mediapy use the package's ffmpeg: now if it is already imported, else when it is."""
    if _MEDIAPY in sys.modules:
        _set_up_quietly(sys.modules[_MEDIAPY])
    elif not any(isinstance(f, _SetUpOnImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _SetUpOnImport())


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
