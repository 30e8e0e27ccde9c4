"""What a video draws over the world: trails, link arrows, desired slots, ghosts, labels, the stamp.

Every overlay is a MuJoCo scene geom written into a fixed slot after the model's own geoms; the
`draw_*` functions write one kind each, starting at a slot, and return the next free slot. They
take `init(slot, type, rgba)`, which resets the slot's geom as a decoration (`FrameRenderer._init`).
Trails are LINE geoms simplified to within a fraction of a pixel (each costs about 9 µs of
mjr_render time on a CPU: thousands would dominate a frame) and written once; a frame rewrites
only its few moving overlays. An arrow whose receiver's data is stale fades (`link_alpha`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# matplotlib's default colour cycle (tab10), the plots' colour of robot i
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")
TRAIL_Z = 0.012  # m above the floor (friction patches stand 4 mm high)
GHOST_TRAIL_Z = 0.007  # below the robots' own trails (no z-fighting where the paths coincide)
GHOST_ALPHA = 0.3
EDGE_RGBA = (0.15, 0.15, 0.15, 1.0)
LINK_ALPHA_MIN = 0.15  # alpha of an arrow whose data is LINK_FADE or more older than fresh
LINK_FADE = 0.5  # s: how much staleness (beyond fresh) fades an arrow from 1 to LINK_ALPHA_MIN
# MuJoCo 4.0.1 draws an mjGEOM_ARROW of size[2] = L (as mjv_connector sets it) L/2 long (measured;
# tests/test_render.py checks the tip): the length is scaled by this to reach the receiver.
ARROW_LENGTH_SCALE = 2.0

# Beyond this many robots a frame of the whole fleet has no room for a name label per robot, its
# links cover the robots and its trails merge into a smear: by default they are not drawn, and each
# robot gets a heading marker coloured by its speed (`fleet_defaults`, `draw_markers`).
LARGE_FLEET = 50

_EDGE = np.array(EDGE_RGBA, dtype=np.float32)
_WHITE = np.array([1, 1, 1, 1], dtype=np.float32)


@dataclass(frozen=True)
class Layers:
    """Which overlays a video draws: trails, links (and desired slots), labels, heading markers."""

    trails: bool
    edges: bool
    labels: bool
    markers: bool


def fleet_defaults(n_robots: int, trails: bool | None = None, edges: bool | None = None,
                   labels: bool | None = None, large_fleet: int = LARGE_FLEET) -> Layers:
    """The overlays of a video of `n_robots`: each of trails, edges, labels as given, or (None) on
    up to `large_fleet` robots and off beyond; heading markers exactly beyond `large_fleet`."""
    small = n_robots <= large_fleet
    pick = lambda v: small if v is None else bool(v)  # noqa: E731
    return Layers(pick(trails), pick(edges), pick(labels), not small)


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


def rgba(hexcolour: str, alpha: float = 1.0, lighten: float = 0.0) -> np.ndarray:
    """A "#rrggbb" colour as float32 RGBA, mixed `lighten` of the way towards white."""
    c = np.array([int(hexcolour[i: i + 2], 16) / 255.0 for i in (1, 3, 5)])
    c = c + (1.0 - c) * lighten
    return np.array([*c, alpha], dtype=np.float32)


def yaw_mats(theta: np.ndarray) -> np.ndarray:
    """Row-major 3×3 rotations about z by each θ (..., 9)."""
    c, s = np.cos(theta), np.sin(theta)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([c, -s, z, s, c, z, z, z, o], axis=-1)  # row-major 3×3 per robot


def at(xy, z: float) -> np.ndarray:
    """The point (x, y, z)."""
    return np.array([xy[0], xy[1], z], dtype=float)


# --- trails ----------------------------------------------------------------------------------------


@dataclass
class Trails:
    """Simplified trails: per path its points (F, 2), vertex frames, colour and height, and every
    committed segment (start (S, 3), end (S, 3), appear (S,), rgba (S, 4)) by the frame it appears."""

    paths: list
    verts: list
    rgba: list
    z: list
    segments: tuple


def simplify_trails(paths, px: float, tol_px: float, max_segments: int) -> Trails:
    """Trails of `paths` [(xy (F, 2), rgba, z)]: tolerance tol_px pixels of `px` metres each,
    doubled until the total fits max_segments."""
    tol = max(tol_px * px, 1e-4)
    for _ in range(30):
        verts = [simplify_path(p, tol) for p, _, _ in paths]
        if sum(len(v) - 1 for v in verts) <= max_segments:
            break
        tol *= 2.0
    starts, ends, appear, colours = [], [], [], []
    for (p, col, z), v in zip(paths, verts):
        if len(v) < 2:
            continue
        zz = np.full((len(v) - 1, 1), z)
        starts.append(np.hstack([p[v[:-1]], zz]))
        ends.append(np.hstack([p[v[1:]], zz]))
        appear.append(v[1:])
        colours.append(np.repeat(col[None], len(v) - 1, axis=0))
    if not starts:
        segments = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.intp), np.zeros((0, 4), np.float32))
    else:
        s, e, a, c = (np.concatenate(x) for x in (starts, ends, appear, colours))
        order = np.argsort(a, kind="stable")
        segments = (s[order], e[order], a[order], c[order])
    return Trails([p for p, _, _ in paths], verts, [c for _, c, _ in paths], [z for _, _, z in paths], segments)


def write_trail_segments(init, first: int, segments, capacity: int, line_width: float) -> None:
    """Write the first `capacity` committed trail segments into the slots from `first` on."""
    import mujoco as mj

    LINE = mj.mjtGeom.mjGEOM_LINE
    start, end, _, colours = segments
    for j in range(capacity):
        g = init(first + j, LINE, colours[j])
        mj.mjv_connector(g, LINE, line_width, start[j], end[j])


def draw_trail_heads(init, slot: int, trails: Trails, i: int, line_width: float) -> int:
    """The live head of every trail at frame i: its last committed vertex → the current point."""
    import mujoco as mj

    LINE = mj.mjtGeom.mjGEOM_LINE
    for path, verts, col, tz in zip(trails.paths, trails.verts, trails.rgba, trails.z):
        v = verts[np.searchsorted(verts, i, side="right") - 1]
        g = init(slot, LINE, col)
        mj.mjv_connector(g, LINE, line_width, at(path[v], tz), at(path[i], tz))
        slot += 1
    return slot


# --- links, slots, ghosts, labels --------------------------------------------------------------------


def draw_links(init, slot: int, pose, src, dst, alpha, radius, top) -> int:
    """An arrow sender → receiver per link, between the robots' discs, above the tallest robot;
    alpha (E,) fades stale links (None: all opaque). Touching robots get no arrow (slot kept)."""
    import mujoco as mj

    G = mj.mjtGeom
    z = float(top.max()) + 0.05
    w = max(0.03, 0.12 * float(radius.mean()))
    for e, (s, r) in enumerate(zip(src, dst)):
        a, b = pose[s, :2], pose[r, :2]
        u = b - a
        L = float(np.hypot(*u))
        if alpha is None or alpha[e] >= 1.0:
            g = init(slot, G.mjGEOM_ARROW, _EDGE)
        else:
            g = init(slot, G.mjGEOM_ARROW, np.array([*EDGE_RGBA[:3], alpha[e]], dtype=np.float32))
            g.transparent = 1
        slot += 1
        if L <= radius[s] + radius[r] + 1e-3:
            g.type = G.mjGEOM_NONE
            continue
        u = u / L
        mj.mjv_connector(g, G.mjGEOM_ARROW, w, at(a + u * radius[s], z), at(b - u * radius[r] * 0.9, z))
        g.size[2] *= ARROW_LENGTH_SCALE
    return slot


def draw_slots(init, slot: int, pose, overlay, colours, radius, line_width: float) -> int:
    """The controller type's desired positions (`overlay`): a translucent disc per robot and a
    line from the robot to it."""
    import mujoco as mj

    G = mj.mjtGeom
    f = overlay.robots
    goal = overlay.slots(pose)
    for k in range(len(f)):
        col = rgba(colours[f[k]], 0.45)
        g = init(slot, G.mjGEOM_CYLINDER, col)
        g.size[:] = [0.6 * radius[f[k]], 0.6 * radius[f[k]], 0.004]
        g.pos[:] = at(goal[k], TRAIL_Z + 0.004)
        g.transparent = 1
        slot += 1
        g = init(slot, G.mjGEOM_LINE, rgba(colours[f[k]]))
        mj.mjv_connector(g, G.mjGEOM_LINE, line_width, at(pose[f[k], :2], TRAIL_Z + 0.01),
                         at(goal[k], TRAIL_Z + 0.01))
        slot += 1
    return slot


def draw_ghosts(init, slot: int, ghost_pose, colours, box_size, box_local, z0) -> int:
    """A translucent, lightened chassis box per robot at its ghost pose (N, 3)."""
    import mujoco as mj

    mats = yaw_mats(ghost_pose[:, 2])
    for k in range(len(ghost_pose)):
        col = rgba(colours[k], GHOST_ALPHA, lighten=0.3)
        g = init(slot, mj.mjtGeom.mjGEOM_BOX, col)
        R = mats[k].reshape(3, 3)
        g.size[:] = box_size[k] * 1.04
        g.pos[:] = np.array([ghost_pose[k, 0], ghost_pose[k, 1], z0[k]]) + R @ box_local[k]
        g.mat[:] = R
        g.transparent = 1
        g.camdist = 0.0
        slot += 1
    return slot


@dataclass(frozen=True)
class Markers:
    """Heading markers coloured by speed: a colour level (F, N) uint8 per frame and robot into the
    colour table `lut` (256, 4), level 255 at `vmax` m/s and beyond. `markers[i]` is frame i's
    colours (N, 4)."""

    level: np.ndarray
    lut: np.ndarray
    vmax: float

    def __getitem__(self, i: int) -> np.ndarray:
        return self.lut[self.level[i]]


MARKER_COLOURMAP = "viridis"  # dark (standing) → yellow (fastest)
MARKER_MIN_PX = 9.0  # a marker is at least this many pixels long, however far the camera


def speed_markers(speed: np.ndarray) -> Markers:
    """`Markers` for speeds (F, N) m/s, scaled to the 99th percentile of the run's speeds."""
    from matplotlib import colormaps

    speed = np.asarray(speed, dtype=float)
    vmax = float(np.percentile(speed, 99)) if speed.size else 0.0
    vmax = vmax if vmax > 1e-9 else 1.0
    level = np.clip(np.rint(speed / vmax * 255.0), 0, 255).astype(np.uint8)
    lut = colormaps[MARKER_COLOURMAP](np.linspace(0.0, 1.0, 256)).astype(np.float32)
    return Markers(level, lut, vmax)


def marker_length(pose, radius, px: float) -> np.ndarray:
    """Length (N,) of each robot's heading marker in a frame of poses (N, 3) at `px` metres per
    pixel: MARKER_MIN_PX pixels, but no longer than 0.8 of the robots' typical spacing (the side of
    the bounding box's area per robot), and never shorter than the robot's own footprint."""
    xy = np.asarray(pose, dtype=float)[:, :2]
    side = np.maximum(np.ptp(xy, axis=0), 1e-6) if len(xy) else np.ones(2)
    spacing = math.sqrt(float(side[0] * side[1]) / max(len(xy), 1))
    return np.maximum(2.0 * np.asarray(radius, dtype=float), min(MARKER_MIN_PX * px, 0.8 * spacing))


def draw_markers(init, slot: int, pose, colours, length, top) -> int:
    """A flat arrow per robot along its heading, above it, in its speed colour (N, 4), `length`
    (N,) metres long (`marker_length`), so heading and position read at the fleet's zoom."""
    import mujoco as mj

    ARROW = mj.mjtGeom.mjGEOM_ARROW
    z = np.asarray(top, dtype=float) + 0.02
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    tail = np.column_stack([pose[:, 0] - 0.5 * length * c, pose[:, 1] - 0.5 * length * s, z])
    head = np.column_stack([pose[:, 0] + 0.5 * length * c, pose[:, 1] + 0.5 * length * s, z])
    width = 0.25 * length
    for k in range(len(pose)):
        g = init(slot, ARROW, colours[k])
        mj.mjv_connector(g, ARROW, float(width[k]), tail[k], head[k])
        g.size[2] *= ARROW_LENGTH_SCALE
        slot += 1
    return slot


def draw_labels(init, slot: int, pose, top, names) -> int:
    """Each robot's name above it."""
    import mujoco as mj

    for k in range(len(names)):
        g = init(slot, mj.mjtGeom.mjGEOM_LABEL, _WHITE)
        g.pos[:] = at(pose[k, :2], top[k] + 0.05)
        g.label = names[k]
        slot += 1
    return slot


# --- the text line --------------------------------------------------------------------------------


class Stamp:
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
        """How many monospace characters fit on one line of a frame `width` pixels wide: each is
        drawn as a glyph of its advance rounded up to whole pixels (`_glyph`)."""
        return max(1, int((width - 2 * self.pad) // self._glyph("M").shape[1]))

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
