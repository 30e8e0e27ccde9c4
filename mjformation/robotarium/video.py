"""MP4 videos of Robotarium runs: mjformation's renderer with the arena drawn in.

`ArenaRenderer` is `mjformation.render.FrameRenderer` plus the 3.2 × 2 m boundary (and rps's
obstacle segments of the run) as lines on the floor, with a top-down camera that keeps the whole
arena and every robot in view. `render(run_dir)` writes RUN_DIR/video.mp4 through
`render.render_run`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..render import TRAIL_Z, FrameRenderer, follow_camera, render_run
from .arena import boundary_segments

BOUNDARY_RGBA = np.array([0.1, 0.1, 0.1, 1.0], dtype=np.float32)
OBSTACLE_RGBA = np.array([0.45, 0.45, 0.45, 1.0], dtype=np.float32)
CAMERA_MARGIN = 0.15  # m of floor beyond the arena


def fit_caption(time: float, name: str, backend: str, ghosts: bool, fits: int | None) -> str:
    """The stamp of a frame within `fits` characters (None: no limit): time, run name, backend and
    ghosts; when the renderer's long form does not fit, a compact one with the name shortened."""
    text = f"t={time:.2f} s  {name}  {backend}" + (" (ghosts: kinematic)" if ghosts else "")
    if fits is None or len(text) <= fits:
        return text
    head, tail = f"t={time:.2f} s ", f" {backend}" + (" +ghosts" if ghosts else "")
    room = fits - len(head) - len(tail)
    if room < 2:
        return (head + backend)[:fits]
    return head + (name if len(name) <= room else name[:room - 1] + "…") + tail


class ArenaRenderer(FrameRenderer):
    """FrameRenderer with the Robotarium's arena boundary and obstacles (module doc)."""

    def __init__(self, run, **options):
        segments = getattr(run.scenario.controller, "obstacles", None)  # the Robotarium script's walls
        obstacles = np.asarray(segments if segments is not None else np.zeros((0, 2, 2)), dtype=float).reshape(-1, 2, 2)
        self.arena_lines = [(seg, BOUNDARY_RGBA, 2.5) for seg in boundary_segments()]
        self.arena_lines += [(seg, OBSTACLE_RGBA, 4.0) for seg in obstacles]
        super().__init__(run, **options)
        if options.get("camera", "follow") == "follow":
            corners = boundary_segments()[:, 0]  # (4, 2)
            xy = self.pose[..., :2] if self.ghost is None else np.concatenate(
                [self.pose[..., :2], self.ghost[..., :2]], axis=1)
            n = xy.shape[1]
            xy = np.concatenate([xy, np.broadcast_to(corners, (len(xy), 4, 2))], axis=1)
            rad = np.concatenate([np.resize(self.radius, n), np.zeros(4)])
            top = np.concatenate([np.resize(self.top, n), np.zeros(4)])
            self.camera_path = follow_camera(xy, rad, top, fovy=self.fovy, aspect=self.width / self.height,
                                             margin=CAMERA_MARGIN, smooth_frames=0.5 * self.fps)
            far = float(self.camera_path.distance.max()) * 2.0 + 10.0  # the far plane beyond it
            vis = self.model.vis
            vis.map.zfar = max(float(vis.map.zfar), far / max(float(self.model.stat.extent), 1e-6))

    def caption(self, i: int) -> str:
        fits = self._stamp.chars_fitting(self.width) if self._stamp is not None else None
        return fit_caption(float(self.frame_time[i]), self.scenario.name, self.backend, self.ghost is not None, fits)

    def _count_dynamic(self) -> int:
        return super()._count_dynamic() + len(self.arena_lines)

    def _add_overlays(self, i: int) -> None:
        super()._add_overlays(i)
        mj = self.mj
        LINE = mj.mjtGeom.mjGEOM_LINE
        slot = self._base + self._n_dyn - len(self.arena_lines)  # the slots reserved by _count_dynamic
        for (a, b), rgba, width in self.arena_lines:
            g = self._init(slot, LINE, rgba)
            mj.mjv_connector(g, LINE, width * self.line_width, np.array([a[0], a[1], TRAIL_Z]),
                             np.array([b[0], b[1], TRAIL_Z]))
            slot += 1


def render(run_dir, out=None, *, ghosts=None, **options) -> Path:
    """RUN_DIR/video.mp4 (or `out`) of a Robotarium run, the arena drawn; `ghosts` as render_run's."""
    return render_run(run_dir, out, ghosts=ghosts, renderer=ArenaRenderer, **options)
