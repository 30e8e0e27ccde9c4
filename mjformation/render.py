"""MP4 videos of runs (issue 4): off-screen MuJoCo rendering of a run directory.

    from mjformation.render import render_run
    render_run("runs/paper-example-1/physics/latest", ghosts="auto", progress=True)

What a video shows
- The scenario's world (`world.build_world(scenario)`), one robot per scenario robot, chassis coloured
  by robot index with matplotlib's default cycle (C0, C1, ... as in the plots).
- Robot poses from the run: physics runs set `qpos` from the logged `qpos` (wheel angles included);
  kinematic runs set each chassis freejoint from `pose` (x, y, θ; z from the model's initial qpos)
  and turn the wheels by the integral of the applied command, so both backends look alike.
- Overlays, added to the scene after every `update_scene` (SPEC §6): trails (LINE geoms), the
  links sender → receiver as arrows (`Scenario.links`: the consensus graph, the l–φ leader →
  follower pairs), the desired slots of the controller type's `overlay` (l–φ: each follower's),
  robot labels, translucent ghosts of a kinematic run (`ghosts="auto"` simulates one; or give a
  kinematic run directory), and a text line with time, scenario name and backend stamped into
  each frame.

Link state (runs with a `communication:` channel, i.e. a `link_age` record): each edge / pair arrow
fades while its receiver's data is stale. With `age` the link's `link_age` at the frame's tick (how
old the newest message the receiver holds is) and `fresh` = the configured constant delay + jitter
+ one control tick (the age of a link that delivers every message, with one tick of slack),
alpha = 1 while age ≤ fresh, then falls linearly to `LINK_ALPHA_MIN` (0.15) at age ≥ fresh +
`LINK_FADE` (0.5 s): a link that is down, or whose messages have been lost for half a second, is
nearly transparent (`link_alpha`). Runs without communication records draw every arrow opaque,
exactly as before.

Frames: frame i shows time i / fps, mapped to the nearest logged tick; a run whose last logged tick is
at t_end has floor(t_end · fps) + 1 frames (both ends included: a 20 s run at 30 fps has 601
frames, 20.03 s of video). Partial runs (diverged, interrupted) are rendered up to their last tick.

Cameras: "follow" (default) is a top-down free camera (x right, y up) whose look-at point follows the
centre of the formation and whose distance is chosen from fovy and the aspect ratio so that every
robot's bounding disc plus `margin` stays in the frame; both are smoothed over time (a zero-phase
Gaussian; the distance is an envelope of a running maximum), and never below what the frame needs
(`follow_camera`; tested by projecting every footprint corner through `project`). "chase" is a
perspective camera behind the fleet's mean heading whose distance keeps the formation's bounding
sphere inside the view cone. A model camera name ("top", "perspective") gives that fixed camera.

Speed on a CPU (Mesa llvmpipe through EGL): anti-aliasing off (`offsamples = 0`), shadows and
reflections off, trails as LINE geoms simplified to within a fraction of a pixel (each LINE geom costs
about 9 µs of mjr_render time: thousands would dominate a frame), written once into fixed scene slots
after the model's geoms, so a frame only rewrites its few moving overlays. Frames stream into
ffmpeg (`mediapy.write_video`, H.264 yuv420p, `+faststart`, the `imageio-ffmpeg` binary: `media`), which
encodes in its own process while the next frame renders.

OpenGL: `MUJOCO_GL` defaults to "egl" here. MuJoCo reads `MUJOCO_GL` when `mujoco` is first imported,
so when it was imported before the variable was set (any `import mujoco` earlier in the process),
the EGL context class is substituted for the renderer's construction only. A context that cannot be
created raises `RenderError` saying how to render later (`mjformation render RUN_DIR`).
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import platform
import re
import shutil
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import media, results

__all__ = [
    "RenderError", "render_run", "FrameRenderer", "CameraPath", "frame_ticks", "follow_camera",
    "chase_camera", "project", "simplify_path", "copy_to_renders_dir", "PALETTE",
    "link_alpha",
]

# matplotlib's default colour cycle (tab10), the plots' colour of robot i
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")
CAMERAS = ("follow", "chase")
TRAIL_Z = 0.012  # m above the floor (friction patches stand 4 mm high)
GHOST_TRAIL_Z = 0.007  # below the robots' own trails (no z-fighting where the paths coincide)
GHOST_ALPHA = 0.3
EDGE_RGBA = (0.15, 0.15, 0.15, 1.0)
LINK_ALPHA_MIN = 0.15  # alpha of an arrow whose data is LINK_FADE or more older than fresh
LINK_FADE = 0.5  # s: how much staleness (beyond fresh) fades an arrow from 1 to LINK_ALPHA_MIN
MAX_SIZE = 4096
MAX_FPS = 1000  # beyond it a video is only slower to make (an --fps of 1e6 ran 15 min in smoothing)
# MuJoCo 4.0.1 draws an mjGEOM_ARROW of size[2] = L (as mjv_connector sets it) L/2 long (measured;
# tests/test_render.py checks the tip): the length is scaled by this to reach the receiver.
ARROW_LENGTH_SCALE = 2.0
# video lighting (this module's model copy only): the arena's lights saturate the palette colours
HEADLIGHT = (0.3, 0.3, 0.3)  # ambient = diffuse; specular 0.05
LIGHT_DIFFUSE = (0.2, 0.1)  # the arena's "sun" and "key" lights


class RenderError(RuntimeError):
    """Rendering is not possible here (no OpenGL context); the run's results are unaffected."""


# --- OpenGL context ------------------------------------------------------------------------------

_GL_LOCK = threading.Lock()


def _gl_context_class():
    """The GLContext class to use, honouring MUJOCO_GL (default "egl").

    MuJoCo picks its GL backend from MUJOCO_GL when `mujoco` is first imported; setting the variable
    later changes nothing by itself. If what mujoco picked differs from what MUJOCO_GL now says
    (egl or osmesa), the matching context class is imported here and used instead.
    """
    if not os.environ.get("MUJOCO_GL"):
        os.environ["MUJOCO_GL"] = "egl"
    want = os.environ["MUJOCO_GL"].lower().strip()
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError as exc:  # pragma: no cover - a mujoco without rendering
        raise RenderError(f"this MuJoCo build has no OpenGL rendering ({exc})") from None
    picked = getattr(gl_context, "_MUJOCO_GL", want)
    cls = getattr(gl_context, "GLContext", None)
    try:
        if want != picked and platform.system() == "Linux" and want in ("egl", "osmesa"):
            if want == "egl":
                from mujoco.egl import GLContext as cls  # noqa: N813
            else:
                from mujoco.osmesa import GLContext as cls  # noqa: N813
    except Exception as exc:  # ImportError, OSError (no libEGL / libOSMesa), PyOpenGL platform clash
        raise RenderError(_gl_message(want, exc)) from None
    if cls is None:
        raise RenderError(_gl_message(want, "no OpenGL context class available"))
    module = getattr(cls, "__module__", "")
    if (module.startswith("mujoco.glfw") and platform.system() == "Linux"
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))):
        raise RenderError(_gl_message(want or "glfw", "GLFW needs a display and none is set"))
    return cls


def _gl_message(backend, exc) -> str:
    return (f"cannot create an OpenGL context for off-screen rendering (MUJOCO_GL={backend}): {exc}. "
            "The run's results are complete; render the video later on a machine with OpenGL, e.g. "
            "`MUJOCO_GL=egl mjformation render RUN_DIR` (Mesa's EGL or OSMesa work without a GPU).")


def _make_renderer(model, height: int, width: int, max_geom: int, font_scale):
    import mujoco
    from mujoco.rendering.classic import gl_context

    cls = _gl_context_class()
    with _GL_LOCK:
        old = getattr(gl_context, "GLContext", None)
        gl_context.GLContext = cls
        try:
            return mujoco.Renderer(model, height=height, width=width, max_geom=max_geom,
                                   font_scale=font_scale)
        except Exception as exc:
            raise RenderError(_gl_message(os.environ.get("MUJOCO_GL"), exc)) from None
        finally:
            gl_context.GLContext = old


# --- frames and cameras (pure functions) --------------------------------------------------------


def frame_ticks(t, fps: float) -> np.ndarray:
    """Tick index of every frame: frame i shows time t[0] + i/fps, mapped to the nearest tick.

    There are floor((t[-1] − t[0]) · fps) + 1 frames (both ends included).
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) == 0:
        raise ValueError("frame_ticks needs a non-empty 1-D array of tick times")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    n = int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    times = t[0] + np.arange(n) / fps
    hi = np.clip(np.searchsorted(t, times), 1, max(len(t) - 1, 1))
    lo = hi - 1
    if len(t) == 1:
        return np.zeros(n, dtype=np.intp)
    nearer_hi = (t[hi] - times) < (times - t[lo])
    return np.where(nearer_hi, hi, lo).astype(np.intp)


@dataclass
class CameraPath:
    """A free camera per frame: look-at point (F, 3), distance, azimuth and elevation (deg) (F,)."""

    lookat: np.ndarray
    distance: np.ndarray
    azimuth: np.ndarray
    elevation: np.ndarray

    def __len__(self) -> int:
        return len(self.distance)

    def apply(self, cam, i: int) -> None:
        """Set frame i's pose on a mujoco.MjvCamera (free camera)."""
        cam.lookat[:] = self.lookat[i]
        cam.distance = float(self.distance[i])
        cam.azimuth = float(self.azimuth[i])
        cam.elevation = float(self.elevation[i])


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0 or len(x) < 2:
        return np.array(x, dtype=float, copy=True)
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(np.asarray(x, dtype=float), sigma, axis=0, mode="nearest")


def _envelope(need: np.ndarray, sigma: float) -> np.ndarray:
    """A smooth curve >= need: Gaussian of a running maximum (radius 3σ), then max with need."""
    if sigma <= 0 or len(need) < 2:
        return need.copy()
    from scipy.ndimage import maximum_filter1d

    radius = int(math.ceil(3 * sigma))
    env = _smooth(maximum_filter1d(need, 2 * radius + 1, mode="nearest"), sigma)
    return np.maximum(env, need)


def follow_camera(xy, radius, top, *, fovy: float, aspect: float, margin: float = 0.5,
                  smooth_frames: float = 15.0, min_view: float = 3.0) -> CameraPath:
    """Top-down camera path that keeps every robot (its bounding disc + margin) in the frame.

    xy (F, N, 2) robot positions per frame; radius (N,) bounding-disc radius of each robot's geoms in
    the xy plane; top (N,) height of each robot's highest point; fovy (deg, vertical) and aspect
    (width/height) of the view. The camera looks straight down (elevation −90°, azimuth 90°: world x
    to the right, y up). A horizontal disc of radius ρ at height z, centred (x, y), projects inside
    the frame iff |x − cx| + ρ ≤ (d − z)·tan(fovy/2)·aspect and |y − cy| + ρ ≤ (d − z)·tan(fovy/2),
    so the distance each frame needs is max_i z_i + max(...). The look-at point (the centre of the
    robots' bounding box) is smoothed with a Gaussian of `smooth_frames` frames; the distance is a
    smooth envelope of the need and never below it; the narrower side of the view shows at least
    `min_view` metres of floor.
    """
    xy = np.asarray(xy, dtype=float)
    rho = np.asarray(radius, dtype=float) + margin
    top = np.asarray(top, dtype=float)
    t = math.tan(math.radians(fovy) / 2.0)
    lo = (xy - rho[None, :, None]).min(axis=1)
    hi = (xy + rho[None, :, None]).max(axis=1)
    centre = _smooth((lo + hi) / 2.0, smooth_frames)
    off = np.abs(xy - centre[:, None, :]) + rho[None, :, None]
    need = (top[None, :] + np.maximum(off[..., 0] / (t * aspect), off[..., 1] / t)).max(axis=1)
    need = np.maximum(need, 0.5 * min_view / (t * min(1.0, aspect)))
    dist = _envelope(need, smooth_frames)
    F = len(xy)
    lookat = np.column_stack([centre, np.zeros(F)])
    return CameraPath(lookat, dist, np.full(F, 90.0), np.full(F, -90.0))


def chase_camera(xy, heading, radius, top, *, fovy: float, aspect: float, margin: float = 0.5,
                 elevation: float = -35.0, smooth_frames: float = 30.0) -> CameraPath:
    """Perspective camera behind the fleet, looking along its (smoothed) mean heading.

    The formation's bounding sphere (about the smoothed centroid, robots' discs + margin, up to their
    tops) stays inside the view cone: d ≥ R / sin(min(vertical, horizontal half-angle)).
    """
    xy = np.asarray(xy, dtype=float)
    heading = np.asarray(heading, dtype=float)
    rho = np.asarray(radius, dtype=float) + margin
    top = np.asarray(top, dtype=float)
    F = len(xy)
    centre = _smooth(xy.mean(axis=1), smooth_frames)
    mean_dir = np.arctan2(np.sin(heading).mean(axis=1), np.cos(heading).mean(axis=1))
    az = np.degrees(_smooth(np.unwrap(mean_dir), 2.0 * smooth_frames))
    zc = 0.5 * float(top.max())
    horiz = np.linalg.norm(xy - centre[:, None, :], axis=2) + rho[None, :]
    R = np.sqrt(horiz**2 + zc**2).max(axis=1)
    half_v = math.radians(fovy) / 2.0
    half = min(half_v, math.atan(math.tan(half_v) * aspect))
    dist = _envelope(R / math.sin(half), smooth_frames)
    lookat = np.column_stack([centre, np.full(F, zc)])
    return CameraPath(lookat, dist, az, np.full(F, float(elevation)))


def project(points, lookat, distance: float, azimuth: float, elevation: float, *, fovy: float,
            width: int, height: int) -> np.ndarray:
    """Pixel coordinates (u right, v down; pixel i spans [i, i+1)) of world points (..., 3) seen by a
    MuJoCo free camera; points behind the camera give NaN."""
    p = np.asarray(points, dtype=float)
    az, el = math.radians(azimuth), math.radians(elevation)
    ca, sa, ce, se = math.cos(az), math.sin(az), math.cos(el), math.sin(el)
    fwd = np.array([ce * ca, ce * sa, se])
    up = np.array([-se * ca, -se * sa, ce])
    right = np.cross(fwd, up)
    eye = np.asarray(lookat, dtype=float) - distance * fwd
    rel = p - eye
    z = rel @ fwd
    t = math.tan(math.radians(fovy) / 2.0)
    aspect = width / height
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (rel @ right) / (z * t * aspect)
        y = (rel @ up) / (z * t)
    uv = np.stack([width / 2.0 * (1.0 + x), height / 2.0 * (1.0 - y)], axis=-1)
    uv[z <= 0] = np.nan
    return uv


def link_alpha(age, fresh: float, fade: float = LINK_FADE, floor: float = LINK_ALPHA_MIN) -> np.ndarray:
    """Opacity of a link's arrow from the age (s) of its receiver's newest message: 1 while
    age ≤ fresh, falling linearly to `floor` at age ≥ fresh + fade."""
    age = np.asarray(age, dtype=float)
    stale = np.clip((age - fresh) / fade, 0.0, 1.0) if fade > 0 else (age > fresh).astype(float)
    return 1.0 - (1.0 - floor) * stale


def simplify_path(xy, tol: float, max_run: int = 400) -> np.ndarray:
    """Vertex indices of a polyline through xy (F, 2) that stays within `tol` of every point.

    Greedy and forward: a vertex is committed at point j when the chord from the previous vertex to
    point j + 1 would pass farther than `tol` from a point in between (or after `max_run` points).
    So at any k, the chord from the last vertex ≤ k to point k is also within tol of the points
    between: the live "head" segment of a trail is as good as the committed ones. Always holds 0
    and F − 1.
    """
    xy = np.asarray(xy, dtype=float)
    n = len(xy)
    if n <= 2:
        return np.arange(n, dtype=np.intp)
    verts = [0]
    v, k = 0, 2
    tol2 = tol * tol
    while k < n:
        a, b = xy[v], xy[k]
        mid = xy[v + 1:k]
        ab = b - a
        L2 = float(ab @ ab)
        if L2 > 0:
            s = np.clip((mid - a) @ ab / L2, 0.0, 1.0)
            dev = mid - a - s[:, None] * ab
        else:
            dev = mid - a
        if (dev * dev).sum(axis=1).max() > tol2 or k - v > max_run:
            v = k - 1
            verts.append(v)
            k = v + 2
        else:
            k += 1
    if verts[-1] != n - 1:
        verts.append(n - 1)
    return np.asarray(verts, dtype=np.intp)


# --- the text line --------------------------------------------------------------------------------


class _Stamp:
    """A one-line text stamp: monospace glyphs rasterised once (PIL), blended with numpy."""

    def __init__(self, height: int):
        from PIL import Image, ImageDraw, ImageFont

        size = max(8, int(round(height / 30)))
        font = None
        try:
            import matplotlib

            path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSansMono.ttf"
            font = ImageFont.truetype(str(path), size)
        except Exception:  # pragma: no cover - no matplotlib font: PIL's own
            font = ImageFont.load_default()
        self._font, self._Image, self._Draw = font, Image, ImageDraw
        asc, desc = font.getmetrics()
        self.h = asc + desc
        self.pad = max(1, size // 4)
        self._glyphs: dict[str, np.ndarray] = {}

    def _glyph(self, ch: str) -> np.ndarray:
        g = self._glyphs.get(ch)
        if g is None:
            w = max(1, int(math.ceil(self._font.getlength(ch))))
            im = self._Image.new("L", (w, self.h), 0)
            self._Draw.Draw(im).text((0, 0), ch, font=self._font, fill=255)
            g = self._glyphs[ch] = np.asarray(im, dtype=np.float32) / 255.0
        return g

    def chars_fitting(self, width: int) -> int:
        """How many monospace characters fit on one line of a frame `width` pixels wide."""
        return max(1, int((width - 2 * self.pad) // max(1.0, self._font.getlength("M"))))

    def apply(self, frame: np.ndarray, text: str) -> None:
        """Draw `text` (white on a darkened band) at the frame's top-left corner, in place."""
        if not text:
            return
        mask = np.concatenate([self._glyph(c) for c in text], axis=1)
        H, W = frame.shape[:2]
        p = self.pad
        h, w = min(mask.shape[0], H - 2 * p), min(mask.shape[1], W - 2 * p)
        if h <= 0 or w <= 0:
            return
        band = frame[: h + 2 * p, : w + 2 * p]
        band[...] = (band * 0.45).astype(np.uint8)
        region = frame[p: p + h, p: p + w].astype(np.float32)
        m = mask[:h, :w, None]
        region += (255.0 - region) * m
        frame[p: p + h, p: p + w] = region.astype(np.uint8)


# --- the frame renderer -------------------------------------------------------------------------


def _rgba(hexcolour: str, alpha: float = 1.0, lighten: float = 0.0) -> np.ndarray:
    c = np.array([int(hexcolour[i: i + 2], 16) / 255.0 for i in (1, 3, 5)])
    c = c + (1.0 - c) * lighten
    return np.array([*c, alpha], dtype=np.float32)


def _yaw_mats(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([c, -s, z, s, c, z, z, z, o], axis=-1)  # row-major 3×3 per robot


def _finite_prefix(a: np.ndarray) -> int:
    """Length of the leading part of a (T, ...) array whose rows are all finite."""
    bad = ~np.isfinite(a.reshape(len(a), -1)).all(axis=1)
    return int(np.argmax(bad)) if bad.any() else len(a)


class FrameRenderer:
    """Renders the frames of one run; `render(i)` gives frame i as an (H, W, 3) uint8 array.

    Use as a context manager (or call `close()`): it holds an OpenGL context.
    """

    def __init__(self, run: results.Run, *, width: int = 640, height: int = 480, fps: float = 30,
                 camera: str = "follow", trails: bool = True, edges: bool = True,
                 labels: bool = True, ghost_pose=None, ghost_t=None, text: bool = True,
                 antialias: bool = False, shadows: bool = False, margin: float = 0.5,
                 trail_tolerance_px: float = 0.5, max_trail_segments: int = 600,
                 line_width: float | None = None):
        import mujoco

        from . import world

        width, height = int(width), int(height)
        if not (16 <= width <= MAX_SIZE and 16 <= height <= MAX_SIZE):
            raise ValueError(f"video size {width}x{height} must lie within 16..{MAX_SIZE} pixels")
        if width % 2 or height % 2:
            raise ValueError(f"video size {width}x{height}: H.264 yuv420p needs even width and height")
        _check_fps(fps)
        self.mj = mujoco
        self.run = run
        self.width, self.height, self.fps = width, height, float(fps)
        self.scenario = results.load_scenario(run)
        sc = self.scenario
        self.names = [r.name for r in sc.robots]
        if list(run.names) != self.names:
            raise results.RunDirError(f"{run.path}: results.npz names {run.names} do not match "
                                      f"scenario.yaml robots {self.names}")
        self.backend = run.backend
        self.trails, self.edges, self.labels, self.text = bool(trails), bool(edges), bool(labels), bool(text)

        # --- model (visual settings on this private copy only) ---
        model = world.build_world(sc).compile()
        vis = model.vis
        vis.global_.offwidth = max(int(vis.global_.offwidth), width)
        vis.global_.offheight = max(int(vis.global_.offheight), height)
        vis.quality.offsamples = 4 if antialias else 0
        vis.headlight.ambient[:] = HEADLIGHT
        vis.headlight.diffuse[:] = HEADLIGHT
        vis.headlight.specular[:] = 0.05
        for k, level in enumerate(LIGHT_DIFFUSE[: model.nlight]):
            model.light_diffuse[k] = level
        self.model = model
        self.data = mujoco.MjData(model)
        self.index = world.WorldIndex(model, self.names)
        idx = self.index
        N = idx.n
        self.colours = [PALETTE[i % len(PALETTE)] for i in range(N)]
        for i in range(N):
            model.geom_rgba[idx.chassis_geom[i]] = _rgba(self.colours[i])

        # --- robot geometry from the model at its initial pose ---
        d = self.data
        mujoco.mj_kinematics(model, d)
        geom_robot = idx.geom_robot
        chassis_xy = d.xpos[idx.chassis, :2]
        self.radius = np.zeros(N)
        self.top = np.zeros(N)
        for g in np.flatnonzero(geom_robot >= 0):
            i = geom_robot[g]
            rb = model.geom_rbound[g]
            self.radius[i] = max(self.radius[i], np.linalg.norm(d.geom_xpos[g, :2] - chassis_xy[i]) + rb)
            self.top[i] = max(self.top[i], d.geom_xpos[g, 2] + rb)
        self.z0 = model.qpos0[idx.free_q[:, 2]].copy()
        cg = idx.chassis_geom
        self.box_size = model.geom_size[cg].copy()
        self.box_local = model.geom_pos[cg].copy()  # in the chassis body frame

        # --- the logged states at the frame ticks ---
        arr = run.arrays
        pose = np.asarray(arr["pose"], dtype=float)
        T = _finite_prefix(pose)
        qpos = arr.get("qpos")
        self.use_qpos = qpos is not None and qpos.ndim == 2 and qpos.shape[1] == model.nq
        if self.use_qpos:
            T = min(T, _finite_prefix(np.asarray(qpos, dtype=float)))
        if T == 0:
            raise results.RunDirError(f"{run.path}: the run logged no finite pose to render")
        t = np.asarray(arr["t"], dtype=float)[:T]
        self.ticks = frame_ticks(t, self.fps)
        self.t = t
        self.frame_time = t[self.ticks]
        self.pose = pose[:T][self.ticks]  # (F, N, 3)
        if self.use_qpos:
            self.qpos = np.asarray(qpos, dtype=float)[:T][self.ticks]
        else:
            self.qpos = None
            self.wheel_angle = self._wheel_angles(arr, T)[self.ticks]
        F = len(self.ticks)

        # --- ghosts: poses of another (kinematic) run at the frame times ---
        self.ghost = None
        if ghost_pose is not None:
            gp = np.asarray(ghost_pose, dtype=float)
            gt = np.asarray(ghost_t, dtype=float) if ghost_t is not None else t[: len(gp)]
            Tg = min(_finite_prefix(gp), len(gt))
            if gp.ndim != 3 or gp.shape[1:] != (N, 3) or Tg == 0:
                raise ValueError(f"ghost poses must have shape (T, {N}, 3), got {gp.shape}")
            gt, gp = gt[:Tg], gp[:Tg]
            j = np.clip(np.searchsorted(gt, self.frame_time), 0, Tg - 1)
            jm = np.clip(j - 1, 0, Tg - 1)
            j = np.where(np.abs(gt[jm] - self.frame_time) <= np.abs(gt[j] - self.frame_time), jm, j)
            self.ghost = gp[j]

        # --- camera ---
        fovy = float(vis.global_.fovy)
        self.fovy = fovy
        aspect = width / height
        self.cam = mujoco.MjvCamera()
        self.fixed_cam = None
        if camera == "follow":
            xy = self.pose[..., :2] if self.ghost is None else np.concatenate(
                [self.pose[..., :2], self.ghost[..., :2]], axis=1)
            rad = self.radius if self.ghost is None else np.concatenate([self.radius, self.radius])
            top = self.top if self.ghost is None else np.concatenate([self.top, self.top])
            self.camera_path = follow_camera(xy, rad, top, fovy=fovy, aspect=aspect, margin=margin,
                                             smooth_frames=0.5 * self.fps)
        elif camera == "chase":
            self.camera_path = chase_camera(self.pose[..., :2], self.pose[..., 2], self.radius,
                                            self.top, fovy=fovy, aspect=aspect, margin=margin,
                                            smooth_frames=1.0 * self.fps)
        else:
            cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, str(camera))
            if cid < 0:
                cams = [model.camera(i).name for i in range(model.ncam)]
                raise ValueError(f"unknown camera {camera!r}: use follow, chase or a model camera "
                                 f"({', '.join(cams)})")
            self.camera_path = None
            self.fixed_cam = cid
            self.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self.cam.fixedcamid = cid
        if self.camera_path is not None:
            self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            # far clipping plane beyond the farthest camera distance
            far = float(self.camera_path.distance.max()) * 2.0 + 10.0
            extent = max(float(model.stat.extent), 1e-6)
            vis.map.zfar = max(float(vis.map.zfar), far / extent)

        # --- overlays: which, and how many scene slots ---
        self.line_width = float(line_width) if line_width else max(1.0, height / 240.0)
        links = sc.links
        self.edge_src = np.asarray(links.src, dtype=np.intp)
        self.edge_dst = np.asarray(links.dst, dtype=np.intp)
        self.edge_alpha = None  # (F, E) arrow opacity from the link ages, or None: all opaque
        age = arr.get("link_age")
        if age is not None and age.ndim == 2 and age.shape[1] == len(self.edge_src) and len(age) >= T:
            comm = sc.communication
            fresh = (float(comm.delay) + float(comm.jitter) if comm is not None else 0.0) + float(sc.control_dt)
            self.edge_alpha = link_alpha(np.asarray(age, dtype=float)[:T][self.ticks], fresh)
        kind = sc.controller_type
        if not kind.registered:
            print(f"note: controller {kind.name!r} is not registered here (its plugin is not loaded): "
                  "the video shows its links, no desired slots", file=sys.stderr)
        self.slots = kind.overlay(sc)  # desired positions of some robots (l–φ: each follower's slot)
        self._segments = self._trail_segments(trail_tolerance_px, max_trail_segments) if trails else None
        n_dyn = self._count_dynamic()
        n_trail = 0 if self._segments is None else len(self._segments[0])
        max_geom = model.ngeom + 16 + n_dyn + n_trail
        font = mujoco.mjtFontScale.mjFONTSCALE_100 if height < 600 else mujoco.mjtFontScale.mjFONTSCALE_150
        self.renderer = _make_renderer(model, height, width, max_geom, font)
        self.scene = self.renderer.scene
        self.scene_option = mujoco.MjvOption()
        self.shadows = bool(shadows)
        self._geoms = self.scene.geoms
        self._base = None  # scene.ngeom after update_scene when the persistent slots were written
        self._trail_capacity = 0  # trail segments that fit in the scene (all, unless maxgeom is short)
        self._n_dyn = n_dyn
        self._stamp = _Stamp(height) if text else None
        self._buf = np.empty((height, width, 3), dtype=np.uint8)
        self.n_frames = F
        self.ghosts = self.ghost is not None
        self.last_ngeom = 0

    # -- data preparation --
    def _wheel_angles(self, arr, T: int) -> np.ndarray:
        """Wheel hinge angles (T, N, 2) of a kinematic run: ∫ ω dt of the applied command."""
        from .robot import wheel_speeds

        sc = self.scenario
        r = np.array([rb.preset.wheel_radius for rb in sc.robots])
        b = np.array([rb.preset.track for rb in sc.robots])
        applied = np.asarray(arr["applied"], dtype=float)[:T]
        omega = wheel_speeds(applied[..., 0], applied[..., 1], r, b)  # (T, N, 2)
        dt = np.diff(np.asarray(arr["t"], dtype=float)[:T])
        ang = np.zeros_like(omega)
        if T > 1:
            ang[1:] = np.cumsum(omega[:-1] * dt[:, None, None], axis=0)
        return ang

    def _trail_segments(self, tol_px: float, max_segments: int):
        """Committed trail segments of all robots (and ghosts), ordered by the frame they appear.

        Returns (start (S, 3), end (S, 3), appear (S,), rgba (S, 4)) and, per path, the vertex
        frames, for the live head segments. Tolerance: tol_px pixels at the closest camera zoom,
        doubled until the total fits max_segments.
        """
        if self.camera_path is not None:
            px = 2.0 * float(self.camera_path.distance.min()) * math.tan(math.radians(self.fovy) / 2) / self.height
        else:
            px = 0.01
        paths = [(self.pose[:, i, :2], _rgba(self.colours[i]), TRAIL_Z) for i in range(len(self.names))]
        if self.ghost is not None:
            paths += [(self.ghost[:, i, :2], _rgba(self.colours[i], 1.0, lighten=0.55), GHOST_TRAIL_Z)
                      for i in range(len(self.names))]
        tol = max(tol_px * px, 1e-4)
        for _ in range(30):
            verts = [simplify_path(p, tol) for p, _, _ in paths]
            if sum(len(v) - 1 for v in verts) <= max_segments:
                break
            tol *= 2.0
        starts, ends, appear, rgba = [], [], [], []
        for (p, col, z), v in zip(paths, verts):
            if len(v) < 2:
                continue
            zz = np.full((len(v) - 1, 1), z)
            starts.append(np.hstack([p[v[:-1]], zz]))
            ends.append(np.hstack([p[v[1:]], zz]))
            appear.append(v[1:])
            rgba.append(np.repeat(col[None], len(v) - 1, axis=0))
        self._trail_verts = verts
        self._trail_paths = [p for p, _, _ in paths]
        self._trail_rgba = [c for _, c, _ in paths]
        self._trail_z = [z for _, _, z in paths]
        if not starts:
            return (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.intp), np.zeros((0, 4), np.float32))
        s, e, a, c = (np.concatenate(x) for x in (starts, ends, appear, rgba))
        order = np.argsort(a, kind="stable")
        return s[order], e[order], a[order], c[order]

    def _count_dynamic(self) -> int:
        N = len(self.names)
        n = 0
        if self.trails:
            n += N * (2 if self.ghost is not None else 1)  # live head segments
        if self.edges:
            n += len(self.edge_src)
            if self.slots is not None:
                n += 2 * len(self.slots.robots)  # slot disc + line to it
        if self.ghost is not None:
            n += N
        if self.labels:
            n += N
        return n

    # -- per frame --
    def set_state(self, i: int) -> None:
        """Put the robots of frame i into self.data (positions for rendering only)."""
        m, d, idx = self.model, self.data, self.index
        if self.qpos is not None:
            d.qpos[:] = self.qpos[i]
        else:
            place_robots(m, d, idx, self.pose[i], self.z0, self.wheel_angle[i])
        self.mj.mj_kinematics(m, d)
        self.mj.mj_camlight(m, d)

    def _update_scene(self, i: int) -> None:
        mj = self.mj
        if self.camera_path is not None:
            self.camera_path.apply(self.cam, i)
        mj.mjv_updateScene(self.model, self.data, self.scene_option, None, self.cam,
                           mj.mjtCatBit.mjCAT_ALL, self.scene)
        flags = self.scene.flags
        flags[mj.mjtRndFlag.mjRND_SHADOW] = self.shadows
        flags[mj.mjtRndFlag.mjRND_REFLECTION] = self.shadows
        self._add_overlays(i)

    def _init(self, slot: int, gtype, rgba) -> object:
        g = self._geoms[slot]
        self.mj.mjv_initGeom(g, gtype, _Z3, _Z3, _I9, rgba)
        g.category = self.mj.mjtCatBit.mjCAT_DECOR
        g.objtype = self.mj.mjtObj.mjOBJ_UNKNOWN
        g.objid = -1
        g.segid = slot
        g.label = ""
        return g

    def _write_trails(self, base: int) -> None:
        """Write every committed trail segment once, into the slots after the dynamic ones."""
        if self._segments is None:
            return
        mj = self.mj
        LINE = mj.mjtGeom.mjGEOM_LINE
        start, end, _, rgba = self._segments
        first = base + self._n_dyn
        self._trail_capacity = max(0, min(len(start), self.scene.maxgeom - first))
        for j in range(self._trail_capacity):
            g = self._init(first + j, LINE, rgba[j])
            mj.mjv_connector(g, LINE, self.line_width, start[j], end[j])

    def _add_overlays(self, i: int) -> None:
        mj, scn = self.mj, self.scene
        base = scn.ngeom
        if base + self._n_dyn > scn.maxgeom:
            raise RenderError(f"scene has room for {scn.maxgeom} geoms, the model alone uses {base}")
        if base != self._base:  # first frame, or the model's scene geoms changed: re-lay the slots
            self._write_trails(base)
            self._base = base
        slot = base
        G = mj.mjtGeom
        pose = self.pose[i]
        N = len(pose)
        lw = self.line_width
        # live trail heads: last committed vertex -> current position
        if self.trails:
            for path, verts, col, tz in zip(self._trail_paths, self._trail_verts, self._trail_rgba,
                                            self._trail_z):
                v = verts[np.searchsorted(verts, i, side="right") - 1]
                g = self._init(slot, G.mjGEOM_LINE, col)
                mj.mjv_connector(g, G.mjGEOM_LINE, lw, _at(path[v], tz), _at(path[i], tz))
                slot += 1
        if self.edges:
            z = float(self.top.max()) + 0.05
            w = max(0.03, 0.12 * float(self.radius.mean()))
            alpha = self.edge_alpha[i] if self.edge_alpha is not None else None
            for e, (s, r) in enumerate(zip(self.edge_src, self.edge_dst)):
                a, b = pose[s, :2], pose[r, :2]
                u = b - a
                L = float(np.hypot(*u))
                if alpha is None or alpha[e] >= 1.0:
                    g = self._init(slot, G.mjGEOM_ARROW, _EDGE)
                else:
                    g = self._init(slot, G.mjGEOM_ARROW, np.array([*EDGE_RGBA[:3], alpha[e]], dtype=np.float32))
                    g.transparent = 1
                slot += 1
                if L <= self.radius[s] + self.radius[r] + 1e-3:
                    g.type = G.mjGEOM_NONE
                    continue
                u = u / L
                mj.mjv_connector(g, G.mjGEOM_ARROW, w, _at(a + u * self.radius[s], z),
                                 _at(b - u * self.radius[r] * 0.9, z))
                g.size[2] *= ARROW_LENGTH_SCALE
            if self.slots is not None:
                f = self.slots.robots
                goal = self.slots.slots(pose)
                for k in range(len(f)):
                    col = _rgba(self.colours[f[k]], 0.45)
                    g = self._init(slot, G.mjGEOM_CYLINDER, col)
                    g.size[:] = [0.6 * self.radius[f[k]], 0.6 * self.radius[f[k]], 0.004]
                    g.pos[:] = _at(goal[k], TRAIL_Z + 0.004)
                    g.transparent = 1
                    slot += 1
                    g = self._init(slot, G.mjGEOM_LINE, _rgba(self.colours[f[k]]))
                    mj.mjv_connector(g, G.mjGEOM_LINE, lw, _at(pose[f[k], :2], TRAIL_Z + 0.01),
                                     _at(goal[k], TRAIL_Z + 0.01))
                    slot += 1
        if self.ghost is not None:
            gp = self.ghost[i]
            mats = _yaw_mats(gp[:, 2])
            for k in range(N):
                col = _rgba(self.colours[k], GHOST_ALPHA, lighten=0.3)
                g = self._init(slot, G.mjGEOM_BOX, col)
                R = mats[k].reshape(3, 3)
                g.size[:] = self.box_size[k] * 1.04
                g.pos[:] = np.array([gp[k, 0], gp[k, 1], self.z0[k]]) + R @ self.box_local[k]
                g.mat[:] = R
                g.transparent = 1
                g.camdist = 0.0
                slot += 1
        if self.labels:
            for k in range(N):
                g = self._init(slot, G.mjGEOM_LABEL, _WHITE)
                g.pos[:] = _at(pose[k, :2], self.top[k] + 0.05)
                g.label = self.names[k]
                slot += 1
        n_trail = 0
        if self._segments is not None:
            n_trail = min(int(np.searchsorted(self._segments[2], i, side="right")), self._trail_capacity)
        scn.ngeom = base + self._n_dyn + n_trail
        self.last_ngeom = scn.ngeom

    def render(self, i: int, out: np.ndarray | None = None) -> np.ndarray:
        """Frame i as (H, W, 3) uint8. With `out`, renders into it (no allocation) and returns it."""
        if not 0 <= i < self.n_frames:
            raise IndexError(f"frame {i} outside 0..{self.n_frames - 1}")
        self.set_state(i)
        self._update_scene(i)
        buf = self.renderer.render(out=out if out is not None else np.empty_like(self._buf))
        if self._stamp is not None:
            self._stamp.apply(buf, self.caption(i))
        return buf

    def caption(self, i: int) -> str:
        """Time, scenario and backend; a long scenario name is shortened with … to fit the frame."""
        extra = " (ghosts: kinematic)" if self.ghost is not None else ""
        head, name, tail = f"t={self.frame_time[i]:.2f} s  ", self.scenario.name, f"  {self.backend}{extra}"
        fits = self._stamp.chars_fitting(self.width) if self._stamp is not None else None
        if fits is not None and len(head) + len(name) + len(tail) > fits:
            keep = max(1, fits - len(head) - len(tail) - 1)
            name = name[:keep] + "…"
        return head + name + tail

    def segmentation(self, i: int) -> np.ndarray:
        """Robot index of every pixel of frame i (H, W), −1 where no robot geom is seen."""
        mj = self.mj
        self.set_state(i)
        self._update_scene(i)
        self.renderer.enable_segmentation_rendering()
        try:
            seg = self.renderer.render()
        finally:
            self.renderer.disable_segmentation_rendering()
        objid, objtype = seg[..., 0], seg[..., 1]
        is_geom = (objtype == int(mj.mjtObj.mjOBJ_GEOM)) & (objid >= 0)
        out = np.full(objid.shape, -1, dtype=np.intp)
        out[is_geom] = self.index.geom_robot[objid[is_geom]]
        return out

    def frames(self, copy: bool = True):
        """Every frame in order; with copy=False one buffer is reused (valid until the next)."""
        for i in range(self.n_frames):
            f = self.render(i, out=self._buf)
            yield f.copy() if copy else f

    def close(self) -> None:
        r = getattr(self, "renderer", None)
        if r is not None:
            r.close()
            self.renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


_Z3 = np.zeros(3)
_I9 = np.eye(3).ravel()
_EDGE = np.array(EDGE_RGBA, dtype=np.float32)
_WHITE = np.array([1, 1, 1, 1], dtype=np.float32)


def place_robots(model, data, index, pose: np.ndarray, z0: np.ndarray, wheel_angle=None) -> None:
    """Set every robot's freejoint to the planar pose (x, y, θ) at its resting height z0 (N,),
    and the wheel hinges to `wheel_angle` (N, 2) if given: how a kinematic run is shown."""
    data.qpos[:] = model.qpos0
    fq = index.free_q
    data.qpos[fq[:, 0]] = pose[:, 0]
    data.qpos[fq[:, 1]] = pose[:, 1]
    data.qpos[fq[:, 2]] = z0
    half = 0.5 * pose[:, 2]
    data.qpos[fq[:, 3]] = np.cos(half)
    data.qpos[fq[:, 4]] = 0.0
    data.qpos[fq[:, 5]] = 0.0
    data.qpos[fq[:, 6]] = np.sin(half)
    if wheel_angle is not None:
        data.qpos[index.wheel_q] = wheel_angle


def _at(xy, z: float) -> np.ndarray:
    return np.array([xy[0], xy[1], z], dtype=float)


# --- videos ---------------------------------------------------------------------------------------


def _check_fps(fps: float) -> None:
    if not 0 < fps <= MAX_FPS:
        raise ValueError(f"fps {fps:g} must lie in (0, {MAX_FPS}] frames per simulated second")


def _ghost_source(run: results.Run, ghosts):
    """(pose, t) of the kinematic run to draw as ghosts, or None."""
    if ghosts is None or ghosts is False:
        return None
    if ghosts is True or (isinstance(ghosts, str) and ghosts == "auto"):
        if run.backend == "kinematic":
            return None  # the run is its own kinematic ideal
        from .simulate import simulate

        sim = simulate(results.rerun_scenario(run), "kinematic")  # runs its controller: plugins and all
        return sim.arrays["pose"], sim.arrays["t"]
    other = results.load(ghosts)
    if other.backend != "kinematic":  # the video is stamped "ghosts: kinematic"
        raise results.RunDirError(f"{other.path}: a {other.backend} run; ghosts are a kinematic run of the same robots")
    if [str(n) for n in other.arrays["names"]] != run.names:
        raise results.RunDirError(f"{other.path}: its robots {other.names} are not this run's {run.names}")
    return other.arrays["pose"], other.arrays["t"]


def frames(run_dir, *, width: int = 640, height: int = 480, fps: float = 30, ghosts=None, **options) -> np.ndarray:
    """Every frame of a run's video as one uint8 array (F, H, W, 3), without encoding (notebooks:
    `mediapy.show_video(frames(run_dir), fps=fps)`). Options as for render_run's frames."""
    run = results.load(run_dir)
    ghost = _ghost_source(run, ghosts)
    with FrameRenderer(run, width=width, height=height, fps=fps,
                       ghost_pose=None if ghost is None else ghost[0],
                       ghost_t=None if ghost is None else ghost[1], **options) as fr:
        return np.stack(list(fr.frames(copy=True)))


def copy_to_renders_dir(video: Path, name: str, backend: str, root: Path | None = None) -> Path:
    """Copy a video to <root or ./renders>/<name>-<backend>-<YYYYmmdd-HHMMSS>.mp4, never overwriting
    (-1, -2, ... appended); returns the copy's path. `renders/` is relative to the working directory."""
    root = Path("renders") if root is None else Path(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise results.RunDirError(f"{root}: cannot be created ({exc.strerror or exc}); "
                                  f"the video is complete in {video}") from None
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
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


def _ffmpeg():
    """mediapy, set up with the package's own ffmpeg (`media`): what every video is written with."""
    return media.mediapy_module()


def _encode(mediapy, tmp: Path, frames, out: Path, **kw) -> None:
    """mediapy.write_video, with ffmpeg's failure to write (a full disk) as one RunDirError line."""
    try:
        mediapy.write_video(tmp, frames, **kw)
    except RuntimeError as exc:  # mediapy: "Error writing '<tmp>': <ffmpeg's stderr>"
        text = str(exc).replace(f"Error writing '{tmp}': ", "")
        lines = dict.fromkeys(re.sub(r"\[[^\]]* @ 0x[0-9a-f]+\] ", "", ln).strip() for ln in text.splitlines())
        reason = "; ".join(ln for ln in lines if ln) or "ffmpeg failed"
        raise results.RunDirError(f"{out}: cannot be written ({reason[:300]}); nothing was written") from None


def render_run(run_dir, out=None, *, progress: bool = False, copy_to_renders: bool = False,
               width: int = 640, height: int = 480, fps: float = 30, camera: str = "follow",
               trails: bool = True, edges: bool = True, labels: bool = True, ghosts=None,
               text: bool = True, antialias: bool = False, shadows: bool = False,
               margin: float = 0.5, crf: float = 23, preset: str = "veryfast",
               renders_dir=None, renderer: type | None = None) -> Path:
    """Render a run directory to an MP4 (H.264, yuv420p, plays in a browser); returns its path.

    out: the video file (default <run_dir>/video.mp4; written under a temporary name and renamed
    into place). ghosts: None, "auto" or True (simulate the kinematic run of the same scenario, in
    memory; nothing for a kinematic run) or a kinematic run directory of the same robots. camera: "follow", "chase" or a model camera name.
    antialias / shadows: MuJoCo's 4× multisampling and shadows + reflections (slow on a CPU).
    crf / preset: x264 quality and speed. copy_to_renders: also copy the video to
    `renders/<name>-<backend>-<YYYYmmdd-HHMMSS>.mp4` under the current working directory (or
    `renders_dir`), never overwriting. renderer: a FrameRenderer subclass drawing more (default
    FrameRenderer).
    Raises results.RunDirError for a missing or corrupt run directory, RenderError when no OpenGL
    context can be made, ValueError for invalid options.
    """
    run = results.load(run_dir)
    out = Path(out) if out is not None else Path(run.path) / "video.mp4"
    if out.suffix.lower() != ".mp4":
        raise ValueError(f"{out}: the video file must end in .mp4")
    _check_fps(fps)
    if not 0 <= crf <= 51:
        raise ValueError(f"crf {crf:g}: x264's quality scale runs from 0 (lossless) to 51")
    results.check_output(out)  # before the ghosts are simulated and the frames drawn
    ghost = _ghost_source(run, ghosts)
    mediapy = _ffmpeg()
    with (renderer or FrameRenderer)(run, width=width, height=height, fps=fps, camera=camera, trails=trails,
                       edges=edges, labels=labels, ghost_pose=None if ghost is None else ghost[0],
                       ghost_t=None if ghost is None else ghost[1], text=text, antialias=antialias,
                       shadows=shadows, margin=margin) as fr:
        frames = fr.frames(copy=False)  # write_video copies each frame (tobytes) before the next
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=fr.n_frames, unit="frame", desc=f"render {fr.scenario.name}",
                       leave=False, dynamic_ncols=True)

            def counted(it):
                for f in it:
                    yield f
                    bar.update(1)

            frames = counted(frames)
        try:
            kw = dict(fps=fr.fps, codec="h264", crf=crf, encoded_format="yuv420p",
                      ffmpeg_args=["-preset", preset, "-movflags", "+faststart"])
            results.write_file(out, lambda tmp: _encode(mediapy, tmp, frames, out, **kw))
        finally:
            if bar is not None:
                bar.close()
        if copy_to_renders:
            copy_to_renders_dir(out, fr.scenario.name, fr.backend, renders_dir)
    return out
