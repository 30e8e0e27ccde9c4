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
from dataclasses import dataclass

import numpy as np

from .. import results
from . import overlays
from .camera import CAMERAS, fleet_camera
from ..notes import note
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


@dataclass(frozen=True)
class RobotShape:
    """What the overlays need of each robot's body (N,): the radius of its geoms' bounding disc in
    the xy plane about the chassis, the height of its highest point, its resting height, and its
    chassis box (half sizes (N, 3), centre in the chassis frame (N, 3))."""

    radius: np.ndarray
    top: np.ndarray
    z0: np.ndarray
    box_size: np.ndarray
    box_local: np.ndarray


def robot_shape(model, data, index) -> RobotShape:
    """The robots' `RobotShape`, from the model at its initial pose (runs mj_kinematics on data)."""
    import mujoco

    mujoco.mj_kinematics(model, data)
    geoms = np.flatnonzero(index.geom_robot >= 0)
    owner = index.geom_robot[geoms]
    rb = model.geom_rbound[geoms]
    reach = np.linalg.norm(data.geom_xpos[geoms, :2] - data.xpos[index.chassis, :2][owner], axis=1) + rb
    radius, top = np.zeros(index.n), np.zeros(index.n)
    np.maximum.at(radius, owner, reach)
    np.maximum.at(top, owner, data.geom_xpos[geoms, 2] + rb)
    cg = index.chassis_geom
    return RobotShape(radius, top, model.qpos0[index.free_q[:, 2]].copy(), model.geom_size[cg].copy(),
                      model.geom_pos[cg].copy())


@dataclass(frozen=True)
class Timeline:
    """The logged states at the video's frames: the finite ticks' times t (T,), the tick of every
    frame (F,) and its time, and per frame the poses (F, N, 3) and either the physics qpos
    (F, nq) or the kinematic wheel angles (F, N, 2)."""

    t: np.ndarray
    ticks: np.ndarray
    frame_time: np.ndarray
    pose: np.ndarray
    qpos: np.ndarray | None
    wheel_angle: np.ndarray | None

    @property
    def n_ticks(self) -> int:
        return len(self.t)


def timeline(run: results.Run, scenario, nq: int, fps: float) -> Timeline:
    """The run's `Timeline` at `fps` frames per simulated second, up to its last finite tick; a
    RunDirError if no tick is finite. Physics runs with a qpos of the model's size are shown from
    it, others from the poses and the wheel angles of the applied command."""
    arr = run.arrays
    pose = np.asarray(arr["pose"], dtype=float)
    T = _finite_prefix(pose)
    qpos = arr.get("qpos")
    use_qpos = qpos is not None and qpos.ndim == 2 and qpos.shape[1] == nq
    if use_qpos:
        T = min(T, _finite_prefix(np.asarray(qpos, dtype=float)))
    if T == 0:
        raise results.RunDirError(f"{run.path}: the run logged no finite pose to render")
    t = np.asarray(arr["t"], dtype=float)[:T]
    ticks = frame_ticks(t, fps)
    if use_qpos:
        return Timeline(t, ticks, t[ticks], pose[:T][ticks], np.asarray(qpos, dtype=float)[:T][ticks], None)
    return Timeline(t, ticks, t[ticks], pose[:T][ticks], None, wheel_angles(scenario, arr, T)[ticks])


def wheel_angles(scenario, arr, T: int) -> np.ndarray:
    """Wheel hinge angles (T, N, 2) of a kinematic run: ∫ ω dt of the applied command."""
    from ..robot import wheel_speeds

    r = np.array([rb.preset.wheel_radius for rb in scenario.robots])
    b = np.array([rb.preset.track for rb in scenario.robots])
    applied = np.asarray(arr["applied"], dtype=float)[:T]
    omega = wheel_speeds(applied[..., 0], applied[..., 1], r, b)  # (T, N, 2)
    dt = np.diff(np.asarray(arr["t"], dtype=float)[:T])
    ang = np.zeros_like(omega)
    if T > 1:
        ang[1:] = np.cumsum(omega[:-1] * dt[:, None, None], axis=0)
    return ang


def ghost_frames(ghost_pose, ghost_t, tl: Timeline, n: int) -> np.ndarray | None:
    """Poses (F, n, 3) of another (kinematic) run at the frame times, or None without ghosts."""
    if ghost_pose is None:
        return None
    gp = np.asarray(ghost_pose, dtype=float)
    gt = np.asarray(ghost_t, dtype=float) if ghost_t is not None else tl.t[: len(gp)]
    Tg = min(_finite_prefix(gp), len(gt))
    if gp.ndim != 3 or gp.shape[1:] != (n, 3) or Tg == 0:
        raise ValueError(f"ghost poses must have shape (T, {n}, 3), got {gp.shape}")
    return nearest_samples(tl.frame_time, gt[:Tg], gp[:Tg])


def edge_alphas(scenario, arr, tl: Timeline, n_edges: int) -> np.ndarray | None:
    """Opacity (F, E) of each link's arrow from the recorded link ages (`link_alpha`), or None
    (all opaque) for a run that recorded none."""
    age = arr.get("link_age")
    if age is None or age.ndim != 2 or age.shape[1] != n_edges or len(age) < tl.n_ticks:
        return None
    comm = scenario.communication
    fresh = (float(comm.delay) + float(comm.jitter) if comm is not None else 0.0) + float(scenario.control_dt)
    return link_alpha(np.asarray(age, dtype=float)[: tl.n_ticks][tl.ticks], fresh)


def frame_speeds(arr, tl: Timeline) -> np.ndarray:
    """|forward speed| (F, N) of every robot at every frame (the recorded `vel`, else the speed
    along the logged poses)."""
    vel = arr.get("vel")
    if vel is not None and vel.ndim == 3 and len(vel) >= tl.n_ticks:
        v = np.abs(np.asarray(vel, dtype=float)[: tl.n_ticks, :, 0])
    else:
        xy = np.asarray(arr["pose"], dtype=float)[: tl.n_ticks, :, :2]
        dt = np.maximum(np.diff(tl.t), 1e-12)[:, None]
        step = np.hypot(*np.moveaxis(np.diff(xy, axis=0), -1, 0)) / dt if tl.n_ticks > 1 else np.zeros((0, xy.shape[1]))
        v = np.concatenate([step[:1] if len(step) else np.zeros((1, xy.shape[1])), step], axis=0)
    return np.nan_to_num(v[tl.ticks], nan=0.0, posinf=0.0)


def camera_path(camera: str, model, pose, ghost, shape: RobotShape, *, aspect: float, margin: float,
                fps: float):
    """(CameraPath, None) for a camera path of `CAMERAS`, or (None, camera id) for a camera of the
    model; a ValueError naming the choices for anything else."""
    import mujoco

    fovy = float(model.vis.global_.fovy)
    if camera in CAMERAS:
        return fleet_camera(camera, pose, ghost, shape.radius, shape.top, fovy=fovy, aspect=aspect,
                            margin=margin, fps=fps), None
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, str(camera))
    if cid < 0:
        cams = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"unknown camera {camera!r}: use follow, chase or a fixed model camera "
                         f"({', '.join(cams)})")
    return None, cid


def count_dynamic(layers: overlays.Layers, n: int, n_edges: int, n_slots: int, ghosts: bool) -> int:
    """Scene slots a frame's moving overlays take (the trail segments come after them)."""
    count = 0
    if layers.trails:
        count += n * (2 if ghosts else 1)  # live head segments
    if layers.edges:
        count += n_edges + 2 * n_slots  # arrows; slot disc + line to it
    if ghosts:
        count += n
    if layers.labels:
        count += n
    if layers.markers:
        count += n
    return count


def check_video(width: int, height: int, fps: float) -> None:
    """ValueError unless the frame size is even and within 16..MAX_SIZE and the fps is valid."""
    if not (16 <= width <= MAX_SIZE and 16 <= height <= MAX_SIZE):
        raise ValueError(f"video size {width}x{height} must lie within 16..{MAX_SIZE} pixels")
    if width % 2 or height % 2:
        raise ValueError(f"video size {width}x{height}: H.264 yuv420p needs even width and height")
    check_fps(fps)


def _far_plane(model, path) -> None:
    """Move the model's far clipping plane beyond the farthest camera distance of `path`."""
    far = float(path.distance.max()) * 2.0 + 10.0
    vis = model.vis
    vis.map.zfar = max(float(vis.map.zfar), far / max(float(model.stat.extent), 1e-6))


class FrameRenderer:
    """Renders the frames of one run; `render(i)` gives frame i as an (H, W, 3) uint8 array.

    Use as a context manager (or call `close()`): it holds an OpenGL context. What it draws is
    computed once by the functions above (robot shapes, the timeline, ghosts, the camera path,
    link opacities, which overlays); the object holds them, the model copy and the renderer.
    trails, edges, labels: None draws them for fleets of at most `large_fleet` robots and not
    beyond, where each robot instead gets a heading marker coloured by its speed
    (`overlays.fleet_defaults`); True or False forces them.
    """

    def __init__(self, run: results.Run, *, width: int = 640, height: int = 480, fps: float = 30,
                 camera: str = "follow", trails: bool | None = None, edges: bool | None = None,
                 labels: bool | None = None, ghost_pose=None, ghost_t=None, text: bool = True,
                 antialias: bool = False, shadows: bool = False, margin: float = 0.5,
                 trail_tolerance_px: float = 0.5, max_trail_segments: int = 600,
                 line_width: float | None = None, large_fleet: int = overlays.LARGE_FLEET):
        import mujoco

        from .. import world

        width, height = int(width), int(height)
        check_video(width, height, fps)
        self.mj, self.run = mujoco, run
        self.width, self.height, self.fps = width, height, float(fps)
        sc = self.scenario = results.load_scenario(run)
        self.names = [r.name for r in sc.robots]
        if list(run.names) != self.names:
            raise results.RunDirError(f"{run.path}: results.npz names {run.names} do not match "
                                      f"scenario.yaml robots {self.names}")
        self.backend = run.backend
        N = len(self.names)
        self.layers = overlays.fleet_defaults(N, trails, edges, labels, large_fleet)
        self.shadows = bool(shadows)

        self.model = model = _video_model(sc, width, height, antialias)
        self.data = mujoco.MjData(model)
        self.index = world.WorldIndex(model, self.names)
        self.colours = [PALETTE[i % len(PALETTE)] for i in range(N)]
        model.geom_rgba[self.index.chassis_geom] = np.array([rgba(c) for c in self.colours])
        self.shape = robot_shape(model, self.data, self.index)
        self.timeline = tl = timeline(run, sc, model.nq, self.fps)
        self.ghost = ghost_frames(ghost_pose, ghost_t, tl, N)

        self.cam = mujoco.MjvCamera()
        self.camera_path, self.fixed_cam = camera_path(camera, model, tl.pose, self.ghost, self.shape,
                                                       aspect=width / height, margin=margin, fps=self.fps)
        if self.fixed_cam is not None:
            self.cam.type, self.cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, self.fixed_cam
        else:
            self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            _far_plane(model, self.camera_path)

        self.line_width = float(line_width) if line_width else max(1.0, height / 240.0)
        links = sc.links
        self.edge_src = np.asarray(links.src, dtype=np.intp)
        self.edge_dst = np.asarray(links.dst, dtype=np.intp)
        self.edge_alpha = edge_alphas(sc, run.arrays, tl, len(self.edge_src))
        kind = sc.controller_type
        if not kind.registered:
            note(f"controller {kind.name!r} is not registered here (its plugin is not loaded): "
                 "the video shows its links, no desired slots")
        self.slots = kind.overlay(sc)  # desired positions of some robots (l–φ: each follower's slot)
        self.markers = overlays.speed_markers(frame_speeds(run.arrays, tl)) if self.layers.markers else None
        self._trails = self._trail_segments(trail_tolerance_px, max_trail_segments) if self.trails else None
        self._n_dyn = self._count_dynamic()
        n_trail = 0 if self._trails is None else len(self._trails.segments[0])
        font = mujoco.mjtFontScale.mjFONTSCALE_100 if height < 600 else mujoco.mjtFontScale.mjFONTSCALE_150
        self.renderer = make_renderer(model, height, width, model.ngeom + 16 + self._n_dyn + n_trail, font)
        self.scene, self.scene_option = self.renderer.scene, mujoco.MjvOption()
        self._base = None  # scene.ngeom after update_scene when the persistent slots were written
        self._trail_capacity = 0  # trail segments that fit in the scene (all, unless maxgeom is short)
        self._stamp = Stamp(height) if text else None
        self._buf = np.empty((height, width, 3), dtype=np.uint8)
        self.last_ngeom = 0

    # -- what was computed, by name --
    radius = property(lambda self: self.shape.radius, doc="bounding-disc radius of each robot (N,)")
    top = property(lambda self: self.shape.top, doc="height of each robot's highest point (N,)")
    pose = property(lambda self: self.timeline.pose, doc="poses at the frames (F, N, 3)")
    frame_time = property(lambda self: self.timeline.frame_time, doc="time of every frame (F,)")
    n_frames = property(lambda self: len(self.timeline.ticks), doc="number of frames")
    trails = property(lambda self: self.layers.trails)
    edges = property(lambda self: self.layers.edges)
    labels = property(lambda self: self.layers.labels)
    ghosts = property(lambda self: self.ghost is not None, doc="ghosts are drawn")
    fovy = property(lambda self: float(self.model.vis.global_.fovy), doc="vertical field of view (deg)")

    # -- data preparation --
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
        """Scene slots of the moving overlays (`count_dynamic`); subclasses drawing more add theirs."""
        n_slots = 0 if self.slots is None else len(self.slots.robots)
        return count_dynamic(self.layers, len(self.names), len(self.edge_src), n_slots, self.ghost is not None)

    def pixel_size(self, i: int) -> float:
        """Metres of floor per pixel at frame i's camera distance (0.01 for a fixed camera)."""
        if self.camera_path is None:
            return 0.01
        return 2.0 * float(self.camera_path.distance[i]) * math.tan(math.radians(self.fovy) / 2) / self.height

    # -- per frame --
    def set_state(self, i: int) -> None:
        """Put the robots of frame i into self.data (positions for rendering only)."""
        m, d, idx = self.model, self.data, self.index
        tl = self.timeline
        if tl.qpos is not None:
            d.qpos[:] = tl.qpos[i]
        else:
            place_robots(m, d, idx, tl.pose[i], self.shape.z0, tl.wheel_angle[i])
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
        g = self.scene.geoms[slot]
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
            shape = self.shape
            slot = overlays.draw_ghosts(init, slot, self.ghost[i], self.colours, shape.box_size,
                                        shape.box_local, shape.z0)
        if self.labels:
            slot = overlays.draw_labels(init, slot, pose, self.top, self.names)
        if self.markers is not None:
            length = overlays.marker_length(pose, self.radius, self.pixel_size(i))
            slot = overlays.draw_markers(init, slot, pose, self.markers[i], length, self.top)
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
    for line in ghost_mismatch(run, other):
        note(f"ghosts {other.path}: {line}")
    return other.arrays["pose"], other.arrays["t"]


def ghost_mismatch(run: results.Run, other: results.Run) -> list[str]:
    """How the ghost run `other` differs from `run` in what makes it its kinematic ideal: the
    controller, the control period, the simulated time; [] when it is the same scenario's."""
    a, b = results.load_scenario(run), results.load_scenario(other)
    out = []
    if a.controller.type != b.controller.type:
        out.append(f"its controller is {b.controller.type!r}, this run's {a.controller.type!r}")
    if a.control_dt != b.control_dt:
        out.append(f"its control_dt is {b.control_dt:g} s, this run's {a.control_dt:g} s")
    ta, tb = float(run.arrays["t"][-1]), float(other.arrays["t"][-1])
    if abs(ta - tb) > 0.5 * float(a.control_dt):
        out.append(f"it covers {tb:g} s, this run {ta:g} s (the ghosts stop where it ends)")
    if a.name != b.name:
        out.append(f"it is a run of scenario {b.name!r}, this one of {a.name!r}")
    return out


def frames(run_dir, *, width: int = 640, height: int = 480, fps: float = 30, ghosts=None, **options) -> np.ndarray:
    """Every frame of a run's video as one uint8 array (F, H, W, 3), without encoding (notebooks:
    `mediapy.show_video(frames(run_dir), fps=fps)`). Options as for render_run's frames."""
    run = results.load(run_dir)
    ghost = ghost_source(run, ghosts)
    with FrameRenderer(run, width=width, height=height, fps=fps,
                       ghost_pose=None if ghost is None else ghost[0],
                       ghost_t=None if ghost is None else ghost[1], **options) as fr:
        return np.stack(list(fr.frames(copy=True)))
