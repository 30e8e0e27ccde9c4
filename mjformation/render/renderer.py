"""The frames of one run's video: `FrameRenderer` (logged states → MuJoCo scenes → RGB arrays).

Frame i shows time t0 + i / fps, mapped to the nearest logged tick (`frame_ticks`); partial runs
(diverged, interrupted) are rendered up to their last finite tick. Physics runs set `qpos` from the
logged `qpos`; kinematic runs place each chassis at its logged pose and turn the wheels by the
integral of the applied command (`place_robots`), so both backends look alike. The renderer sets
up the model's copy (lighting, chassis colours), the camera path (`camera`) and the overlays'
scene slots (`overlays`), and draws each frame with them.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from .. import results
from . import overlays
from .camera import CAMERAS, fleet_camera
from .gl import RenderError, make_renderer
from .overlays import GHOST_TRAIL_Z, PALETTE, TRAIL_Z, Stamp, link_alpha, rgba

MAX_SIZE = 4096
MAX_FPS = 1000  # beyond it a video is only slower to make (an --fps of 1e6 ran 15 min in smoothing)
# video lighting (this module's model copy only): the arena's lights saturate the palette colours
HEADLIGHT = (0.3, 0.3, 0.3)  # ambient = diffuse; specular 0.05
LIGHT_DIFFUSE = (0.2, 0.1)  # the arena's "sun" and "key" lights

_Z3 = np.zeros(3)
_I9 = np.eye(3).ravel()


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


def check_fps(fps: float) -> None:
    """ValueError unless 0 < fps ≤ MAX_FPS."""
    if not 0 < fps <= MAX_FPS:
        raise ValueError(f"fps {fps:g} must lie in (0, {MAX_FPS}] frames per simulated second")



def _finite_prefix(a: np.ndarray) -> int:
    """Length of the leading part of a (T, ...) array whose rows are all finite."""
    bad = ~np.isfinite(a.reshape(len(a), -1)).all(axis=1)
    return int(np.argmax(bad)) if bad.any() else len(a)


def nearest_samples(times, t, values) -> np.ndarray:
    """values (T, ...) sampled at t (T,), at the sample nearest each of `times` (ties: the earlier)."""
    T = len(t)
    j = np.clip(np.searchsorted(t, times), 0, T - 1)
    jm = np.clip(j - 1, 0, T - 1)
    j = np.where(np.abs(t[jm] - times) <= np.abs(t[j] - times), jm, j)
    return values[j]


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



def _video_model(scenario, width: int, height: int, antialias: bool):
    """The scenario's compiled world with the video's settings (this private copy only): an
    off-screen buffer of at least width × height, multisampling only with `antialias`, and a
    dimmer lighting than the arena's, which saturates the palette colours."""
    from .. import world

    model = world.build_world(scenario).compile()
    vis = model.vis
    vis.global_.offwidth = max(int(vis.global_.offwidth), width)
    vis.global_.offheight = max(int(vis.global_.offheight), height)
    vis.quality.offsamples = 4 if antialias else 0
    vis.headlight.ambient[:] = HEADLIGHT
    vis.headlight.diffuse[:] = HEADLIGHT
    vis.headlight.specular[:] = 0.05
    for k, level in enumerate(LIGHT_DIFFUSE[: model.nlight]):
        model.light_diffuse[k] = level
    return model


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

        from .. import world

        width, height = int(width), int(height)
        if not (16 <= width <= MAX_SIZE and 16 <= height <= MAX_SIZE):
            raise ValueError(f"video size {width}x{height} must lie within 16..{MAX_SIZE} pixels")
        if width % 2 or height % 2:
            raise ValueError(f"video size {width}x{height}: H.264 yuv420p needs even width and height")
        check_fps(fps)
        self.mj = mujoco
        self.run = run
        self.width, self.height, self.fps = width, height, float(fps)
        self.scenario = run.scenario
        sc = self.scenario
        self.names = [r.name for r in sc.robots]
        if list(run.names) != self.names:
            raise results.RunDirError(f"{run.path}: results.npz names {run.names} do not match "
                                      f"scenario.yaml robots {self.names}")
        self.backend = run.backend
        self.trails, self.edges, self.labels, self.text = bool(trails), bool(edges), bool(labels), bool(text)

        model = _video_model(sc, width, height, antialias)
        vis = model.vis
        self.model = model
        self.data = mujoco.MjData(model)
        self.index = world.WorldIndex(model, self.names)
        idx = self.index
        N = idx.n
        self.colours = [PALETTE[i % len(PALETTE)] for i in range(N)]
        for i in range(N):
            model.geom_rgba[idx.chassis_geom[i]] = rgba(self.colours[i])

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
            self.ghost = nearest_samples(self.frame_time, gt[:Tg], gp[:Tg])

        # --- camera ---
        fovy = float(vis.global_.fovy)
        self.fovy = fovy
        aspect = width / height
        self.cam = mujoco.MjvCamera()
        self.fixed_cam = None
        if camera in CAMERAS:
            self.camera_path = fleet_camera(camera, self.pose, self.ghost, self.radius, self.top, fovy=fovy,
                                            aspect=aspect, margin=margin, fps=self.fps)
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
        self._trails = self._trail_segments(trail_tolerance_px, max_trail_segments) if trails else None
        n_dyn = self._count_dynamic()
        n_trail = 0 if self._trails is None else len(self._trails.segments[0])
        max_geom = model.ngeom + 16 + n_dyn + n_trail
        font = mujoco.mjtFontScale.mjFONTSCALE_100 if height < 600 else mujoco.mjtFontScale.mjFONTSCALE_150
        self.renderer = make_renderer(model, height, width, max_geom, font)
        self.scene = self.renderer.scene
        self.scene_option = mujoco.MjvOption()
        self.shadows = bool(shadows)
        self._geoms = self.scene.geoms
        self._base = None  # scene.ngeom after update_scene when the persistent slots were written
        self._trail_capacity = 0  # trail segments that fit in the scene (all, unless maxgeom is short)
        self._n_dyn = n_dyn
        self._stamp = Stamp(height) if text else None
        self._buf = np.empty((height, width, 3), dtype=np.uint8)
        self.n_frames = F
        self.ghosts = self.ghost is not None
        self.last_ngeom = 0

    # -- data preparation --
    def _wheel_angles(self, arr, T: int) -> np.ndarray:
        """Wheel hinge angles (T, N, 2) of a kinematic run: ∫ ω dt of the applied command."""
        from ..robot import wheel_speeds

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

    def _trail_segments(self, tol_px: float, max_segments: int) -> overlays.Trails:
        """The simplified trails of all robots (and ghosts): tol_px pixels at the closest camera
        zoom, doubled until the total fits max_segments (`overlays.simplify_trails`)."""
        if self.camera_path is not None:
            px = 2.0 * float(self.camera_path.distance.min()) * math.tan(math.radians(self.fovy) / 2) / self.height
        else:
            px = 0.01
        paths = [(self.pose[:, i, :2], rgba(self.colours[i]), TRAIL_Z) for i in range(len(self.names))]
        if self.ghost is not None:
            paths += [(self.ghost[:, i, :2], rgba(self.colours[i], 1.0, lighten=0.55), GHOST_TRAIL_Z)
                      for i in range(len(self.names))]
        return overlays.simplify_trails(paths, px, tol_px, max_segments)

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

    def _init(self, slot: int, gtype, colour) -> object:
        """Scene geom `slot`, reset as a decoration of type `gtype` and colour `colour` (RGBA)."""
        g = self._geoms[slot]
        self.mj.mjv_initGeom(g, gtype, _Z3, _Z3, _I9, colour)
        g.category = self.mj.mjtCatBit.mjCAT_DECOR
        g.objtype = self.mj.mjtObj.mjOBJ_UNKNOWN
        g.objid = -1
        g.segid = slot
        g.label = ""
        return g

    def _write_trails(self, base: int) -> None:
        """Write every committed trail segment once, into the slots after the dynamic ones."""
        if self._trails is None:
            return
        segments = self._trails.segments
        first = base + self._n_dyn
        self._trail_capacity = max(0, min(len(segments[0]), self.scene.maxgeom - first))
        overlays.write_trail_segments(self._init, first, segments, self._trail_capacity, self.line_width)

    def _add_overlays(self, i: int) -> None:
        """Frame i's overlays into the scene slots after the model's geoms (`_count_dynamic` of them),
        then the trail segments that have appeared by frame i."""
        scn = self.scene
        base = scn.ngeom
        if base + self._n_dyn > scn.maxgeom:
            raise RenderError(f"scene has room for {scn.maxgeom} geoms, the model alone uses {base}")
        if base != self._base:  # first frame, or the model's scene geoms changed: re-lay the slots
            self._write_trails(base)
            self._base = base
        slot, init, pose = base, self._init, self.pose[i]
        if self.trails:
            slot = overlays.draw_trail_heads(init, slot, self._trails, i, self.line_width)
        if self.edges:
            alpha = self.edge_alpha[i] if self.edge_alpha is not None else None
            slot = overlays.draw_links(init, slot, pose, self.edge_src, self.edge_dst, alpha, self.radius, self.top)
            if self.slots is not None:
                slot = overlays.draw_slots(init, slot, pose, self.slots, self.colours, self.radius,
                                           self.line_width)
        if self.ghost is not None:
            slot = overlays.draw_ghosts(init, slot, self.ghost[i], self.colours, self.box_size,
                                        self.box_local, self.z0)
        if self.labels:
            slot = overlays.draw_labels(init, slot, pose, self.top, self.names)
        n_trail = 0
        if self._trails is not None:
            appear = self._trails.segments[2]
            n_trail = min(int(np.searchsorted(appear, i, side="right")), self._trail_capacity)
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



def ghost_source(run: results.Run, ghosts):
    """(pose, t) of the kinematic run to draw as ghosts, or None."""
    if ghosts is None or ghosts is False:
        return None
    if ghosts is True or (isinstance(ghosts, str) and ghosts == "auto"):
        if run.backend == "kinematic":
            return None  # the run is its own kinematic ideal
        from ..simulate import simulate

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
    ghost = ghost_source(run, ghosts)
    with FrameRenderer(run, width=width, height=height, fps=fps,
                       ghost_pose=None if ghost is None else ghost[0],
                       ghost_t=None if ghost is None else ghost[1], **options) as fr:
        return np.stack(list(fr.frames(copy=True)))
