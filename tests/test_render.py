"""Videos of runs: mjformation/render.

Rendering is Mesa software EGL on a CPU here: sizes are small (160×120) and runs short.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjformation import MjformationNote

os.environ.setdefault("MUJOCO_GL", "egl")

from mjformation import api, render  # noqa: E402
from mjformation.geometry import pair_slots  # noqa: E402
from mjformation.render import RenderError  # noqa: E402
from mjformation.results import RunDirError, load  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EX1 = ROOT / "scenarios" / "paper_example1_consensus.yaml"
EX2 = ROOT / "scenarios" / "paper_example2_lphi.yaml"
W, H = 160, 120


def _run(tmp_path_factory, scenario, overrides, backend):
    sc = api.load(scenario, overrides)
    out = tmp_path_factory.mktemp(f"{sc.name}-{backend}") / "run"
    return api.run(sc, backend=backend, out=out).path


@pytest.fixture(scope="module")
def ex1_kin(tmp_path_factory):
    return _run(tmp_path_factory, EX1, ["duration=2"], "kinematic")


@pytest.fixture(scope="module")
def ex1_kin_full(tmp_path_factory):
    return _run(tmp_path_factory, EX1, [], "kinematic")


@pytest.fixture(scope="module")
def ex1_phys(tmp_path_factory):
    return _run(tmp_path_factory, EX1, ["duration=2"], "physics")


def _read(path):
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    frames = [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen]
    return meta, frames


def _blue(frame):
    """Pixels of robot 0's colour (matplotlib C0 blue, lit): blue well above red."""
    f = frame.astype(int)
    return (f[..., 2] > 110) & (f[..., 2] - f[..., 0] > 70) & (f[..., 2] - f[..., 1] > 20)


# --- pure functions ---------------------------------------------------------------------------------


def test_frame_ticks_count_and_nearest():
    t = np.arange(2001) * 0.01  # 20 s
    ticks = render.frame_ticks(t, 30)
    assert len(ticks) == 601  # both ends: floor(20 * 30) + 1
    assert ticks[0] == 0 and ticks[-1] == 2000
    assert np.all(np.abs(t[ticks] - np.arange(601) / 30) <= 0.005 + 1e-12)
    assert len(render.frame_ticks(t[:201], 30)) == 61
    assert len(render.frame_ticks(t[:1], 30)) == 1  # a run stopped at t0 still has a frame
    t7 = np.arange(11) * 0.1
    assert list(render.frame_ticks(t7, 7)) == [0, 1, 3, 4, 6, 7, 9, 10]


def test_lphi_slot_is_where_the_errors_vanish():
    rng = np.random.default_rng(1)
    for _ in range(50):
        pose = rng.uniform(-3, 3, (3, 3))
        D = rng.uniform(0.5, 2.0, 2)
        alpha = rng.uniform(-math.pi, math.pi, 2)
        slots = pair_slots(pose, [1, 2], [0, 0], D, alpha)
        for k, f in enumerate((1, 2)):
            pf, pl, th = slots[k], pose[0, :2], pose[f, 2]
            phi = math.atan2(pl[1] - pf[1], pl[0] - pf[0])
            a = (th - phi + math.pi) % (2 * math.pi) - math.pi
            assert math.hypot(*(pl - pf)) == pytest.approx(D[k])
            assert (a - alpha[k] + math.pi) % (2 * math.pi) - math.pi == pytest.approx(0, abs=1e-9)


def test_simplified_trail_stays_within_tolerance():
    s = np.linspace(0, 6 * math.pi, 900)
    xy = np.column_stack([np.cos(s) * (1 + 0.1 * s), np.sin(s) * (1 + 0.1 * s)])
    tol = 0.01
    v = render.simplify_path(xy, tol)
    assert v[0] == 0 and v[-1] == len(xy) - 1 and len(v) < len(xy) / 4
    # every point lies within tol of its segment; and so does every live head segment
    for a, b in zip(v[:-1], v[1:]):
        for k in range(a + 1, b + 1):
            A, B = xy[a], xy[k]
            P = xy[a + 1:k]
            if len(P) == 0:
                continue
            AB = B - A
            sp = np.clip((P - A) @ AB / (AB @ AB), 0, 1)
            assert np.linalg.norm(P - A - sp[:, None] * AB, axis=1).max() <= tol + 1e-12


def _footprint_corners(xy, theta, L, Wd, top):
    c, s = np.cos(theta), np.sin(theta)
    pts = []
    for dx in (-L / 2, L / 2):
        for dy in (-Wd / 2, Wd / 2):
            for z in (0.0, top):
                pts.append(np.stack([xy[..., 0] + c * dx - s * dy, xy[..., 1] + s * dx + c * dy,
                                     np.full_like(theta, z)], axis=-1))
    return np.stack(pts, axis=-2)  # (..., 8, 3)


@pytest.mark.parametrize("size", [(640, 480), (160, 120), (480, 640), (1280, 720)])
@pytest.mark.parametrize("camera", ["follow", "chase"])
def test_camera_keeps_every_footprint_in_frame(ex1_kin_full, size, camera):
    run = load(ex1_kin_full)
    width, height = size
    fovy = 45.0
    pose = run.arrays["pose"][render.frame_ticks(run.arrays["t"], 30)]
    L, Wd, top = 0.455, 0.381, 0.25  # p3dx footprint, a little above its top
    radius = np.full(pose.shape[1], math.hypot(L, Wd) / 2)
    tops = np.full(pose.shape[1], top)
    if camera == "follow":
        path = render.follow_camera(pose[..., :2], radius, tops, fovy=fovy, aspect=width / height)
    else:
        path = render.chase_camera(pose[..., :2], pose[..., 2], radius, tops, fovy=fovy,
                                   aspect=width / height)
    corners = _footprint_corners(pose[..., :2], pose[..., 2], L, Wd, top)  # (F, N, 8, 3)
    for i in range(len(path)):
        uv = render.project(corners[i], path.lookat[i], path.distance[i], path.azimuth[i],
                            path.elevation[i], fovy=fovy, width=width, height=height)
        assert np.isfinite(uv).all()
        assert (uv[..., 0] >= 0).all() and (uv[..., 0] <= width).all(), f"frame {i}"
        assert (uv[..., 1] >= 0).all() and (uv[..., 1] <= height).all(), f"frame {i}"
    # smooth: the distance changes by well under 5 % from one frame to the next
    rel = np.abs(np.diff(path.distance)) / path.distance[:-1]
    assert rel.max() < 0.05


# --- rendering ------------------------------------------------------------------------------------


def test_short_run_renders_to_mp4(ex1_kin, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = render.render_run(ex1_kin, width=W, height=H, fps=15, copy_to_renders=True)
    assert out == Path(ex1_kin) / "video.mp4" and out.is_file()
    meta, frames = _read(out)
    assert meta["size"] == (W, H) and meta["fps"] == pytest.approx(15)
    assert len(frames) == 31  # 2 s at 15 frames/s, both ends
    assert "yuv420p" in meta.get("pix_fmt", "")
    for f in frames:
        assert _blue(f).sum() >= 8  # the leader (C0 blue) is in every frame
    for a, b in zip(frames[:-1], frames[1:]):
        changed = np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 40
        assert changed.sum() > 5  # the robots move (1 m/s): consecutive frames differ
    copies = list((tmp_path / "renders").glob("paper-example-1-kinematic-*.mp4"))
    assert len(copies) == 1 and copies[0].read_bytes() == out.read_bytes()


def test_rendered_robots_stay_inside_and_match_projection(ex1_kin_full):
    """Real check of the follow camera: each robot's pixels (segmentation) over the whole of
    Example 1 are inside the frame, off its border, and where `project` puts the robot."""
    with render.FrameRenderer(load(ex1_kin_full), width=W, height=H, fps=4, trails=False,
                              edges=False, labels=False, text=False) as fr:
        cp = fr.camera_path
        for i in range(fr.n_frames):
            seg = fr.segmentation(i)
            for k in range(len(fr.names)):
                ys, xs = np.nonzero(seg == k)
                assert len(xs) > 0, f"robot {fr.names[k]} not visible in frame {i}"
                assert xs.min() > 0 and ys.min() > 0 and xs.max() < W - 1 and ys.max() < H - 1
                centre = np.array([*fr.pose[i, k, :2], fr.top[k] / 2])
                uv = render.project(centre, cp.lookat[i], cp.distance[i], cp.azimuth[i],
                                    cp.elevation[i], fovy=fr.fovy, width=W, height=H)
                assert abs(xs.mean() + 0.5 - uv[0]) < 2.0 and abs(ys.mean() + 0.5 - uv[1]) < 2.0


def test_trails_and_ghosts_only_when_asked(ex1_phys, ex1_kin):
    run = load(ex1_phys)
    gp, gt = render.ghost_source(run, "auto")
    kw = dict(width=W, height=H, text=False, labels=False, edges=False)
    i = -1  # the last frame: 2 s of trail
    with render.FrameRenderer(run, trails=False, **kw) as fr:
        i = fr.n_frames - 1
        plain = fr.render(i).copy()
        n_plain = fr.last_ngeom
    with render.FrameRenderer(run, trails=True, **kw) as fr:
        trails = fr.render(i).copy()
        n_trails = fr.last_ngeom
    with render.FrameRenderer(run, trails=False, ghost_pose=gp, ghost_t=gt, **kw) as fr:
        ghosts = fr.render(i).copy()
        n_ghosts = fr.last_ngeom
    assert n_trails > n_plain and n_ghosts == n_plain + len(run.names)
    assert (np.abs(trails.astype(int) - plain).max(axis=2) > 30).sum() > 20
    assert (np.abs(ghosts.astype(int) - plain).max(axis=2) > 10).sum() > 20
    # "auto" on a kinematic run: it is its own ideal, no ghosts; a run dir as the ghost source works
    assert render.ghost_source(load(ex1_kin), "auto") is None
    pose, _ = render.ghost_source(run, ex1_kin)
    assert np.array_equal(pose, load(ex1_kin).arrays["pose"])


def test_edge_arrows_reach_the_receiver(tmp_path):
    """Two robots 4 m apart: the arrow L0 → F1 spans the gap between their footprints."""
    sc = api.load({"schema": 1, "name": "arrow", "duration": 0.1, "control_dt": 0.05,
                   "robots": [{"name": "L0", "pose": [0, 0, 0]}, {"name": "F1", "pose": [4, 0, 0]}],
                   "leader": {"robot": "L0", "inputs": [[0, 0.0, 0.0]]},
                   "graph": {"edges": [["L0", "F1"]]}, "controller": {"type": "consensus"}})
    run = load(api.run(sc, out=tmp_path / "run").path)
    kw = dict(width=320, height=240, text=False, labels=False, trails=False)
    with render.FrameRenderer(run, edges=False, **kw) as fr:
        off = fr.render(0).copy()
    with render.FrameRenderer(run, edges=True, **kw) as fr:
        on = fr.render(0).copy()
        cp = fr.camera_path
        gap = np.array([[fr.radius[0], 0, fr.top.max()], [4 - fr.radius[1], 0, fr.top.max()]])
        uv = render.project(gap, cp.lookat[0], cp.distance[0], cp.azimuth[0], cp.elevation[0],
                            fovy=fr.fovy, width=320, height=240)
    ys, xs = np.nonzero(np.abs(on.astype(int) - off).max(axis=2) > 40)
    assert len(xs) > 0
    assert xs.min() <= uv[0, 0] + 4 and xs.max() >= uv[1, 0] - 0.1 * (uv[1, 0] - uv[0, 0])


def test_lphi_overlays_and_physics_ghost_video(tmp_path_factory):
    run_dir = _run(tmp_path_factory, EX2, ["duration=1"], "physics")
    out = render.render_run(run_dir, Path(run_dir).parent / "lphi.mp4", width=W, height=H,
                            fps=10, ghosts="auto", camera="chase", progress=True)
    meta, frames = _read(out)
    assert len(frames) == 11 and meta["size"] == (W, H)
    with render.FrameRenderer(load(run_dir), width=W, height=H, trails=False, labels=False,
                              text=False) as fr:
        fr.render(5)
        n_pairs = len(fr.slots.robots)
        assert n_pairs == 2 and fr._n_dyn == 2 + 2 * n_pairs  # arrows, slot discs, lines to slots


# --- errors ---------------------------------------------------------------------------------------


def test_missing_or_corrupt_run_dir_is_a_clear_error(ex1_kin, tmp_path):
    import shutil

    with pytest.raises(RunDirError, match="no such run directory"):
        render.render_run(tmp_path / "nope")
    for victim, damage in (("results.npz", None), ("metrics.json", "{not json"),
                           ("results.npz", "garbage"), ("scenario.yaml", "a: [b")):
        bad = tmp_path / f"bad-{victim}-{damage is None}"
        shutil.copytree(ex1_kin, bad)
        (bad / "video.mp4").unlink(missing_ok=True)
        if damage is None:
            (bad / victim).unlink()
        else:
            (bad / victim).write_text(damage)
        with pytest.raises(RunDirError, match=victim.replace(".", r"\.")):
            render.render_run(bad, width=W, height=H)
        assert not (bad / "video.mp4").exists()


def test_no_gl_context_is_a_render_error(ex1_kin, monkeypatch, tmp_path):
    class NoGL:
        def __init__(self, *a, **k):
            raise RuntimeError("Cannot initialize a headless EGL display")

    monkeypatch.setattr(render.gl, "gl_context_class", lambda: NoGL)
    with pytest.raises(RenderError, match="render the video later") as info:
        render.render_run(ex1_kin, tmp_path / "v.mp4", width=W, height=H)
    assert "EGL display" in str(info.value) and isinstance(info.value, RuntimeError)
    assert not (tmp_path / "v.mp4").exists()


def test_bad_options_are_value_errors(ex1_kin, tmp_path):
    for kw in (dict(width=161), dict(camera="nope"), dict(fps=0)):
        with pytest.raises(ValueError):
            render.render_run(ex1_kin, tmp_path / "v.mp4", **{"width": W, "height": H, **kw})
    with pytest.raises(ValueError, match=r"\.mp4"):
        render.render_run(ex1_kin, tmp_path / "v.avi", width=W, height=H)


def test_egl_default_after_mujoco_was_imported(ex1_kin):
    """MuJoCo reads MUJOCO_GL at import: render must still get EGL when mujoco came first."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")}
    env["PYTHONPATH"] = str(ROOT)
    code = ("import mujoco, json, sys\n"
            "from mjformation import render\nfrom mjformation.results import load\n"
            f"fr = render.FrameRenderer(load({str(ex1_kin)!r}), width=64, height=48)\n"
            "img = fr.render(0); fr.close()\n"
            "import os; print(json.dumps([os.environ['MUJOCO_GL'], int(img.mean() > 10)]))\n")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == ["egl", 1]


def test_copies_to_renders_never_overwrite(tmp_path):
    video = tmp_path / "v.mp4"
    video.write_bytes(b"x")
    paths = [render.copy_to_renders_dir(video, "demo", "physics", tmp_path / "renders") for _ in range(3)]
    assert len(set(paths)) == 3 and all(p.read_bytes() == b"x" for p in paths)
    assert all(p.name.startswith("demo-physics-") and p.suffix == ".mp4" for p in paths)


# --- link state: arrows fade while a link's data is stale -------------------------------

EX2C = ROOT / "scenarios" / "paper_example2_consensus.yaml"


def _arrow_rgba(fr, i):
    """rgba and transparency of the edge arrows in frame i's scene, in link order."""
    import mujoco

    fr.render(i)
    scn = fr.scene
    geoms = [scn.geoms[k] for k in range(scn.ngeom) if scn.geoms[k].type == mujoco.mjtGeom.mjGEOM_ARROW]
    assert len(geoms) == len(fr.edge_src)
    return np.array([g.rgba.copy() for g in geoms]), [int(g.transparent) for g in geoms]


def test_link_alpha_function():
    a = render.link_alpha([0.0, 0.1, 0.11, 0.36, 0.61, 5.0], fresh=0.11)
    np.testing.assert_allclose(a, [1.0, 1.0, 1.0, 1.0 - 0.85 * 0.5, 0.15, 0.15])
    assert np.all(np.diff(render.link_alpha(np.linspace(0, 2, 50), 0.2)) <= 0)


def test_failed_link_arrow_fades_and_recovers(tmp_path_factory):
    """L → F1 down on [0.5, 1.5) s: its arrow is faint inside the window, opaque before and after;
    F1 → F2 stays opaque. Without communication every arrow is opaque, as before."""
    failed = _run(tmp_path_factory, EX2C, ["duration=2.5", "communication={failures: [[L, F1, 0.5, 1.5]]}"],
                  "kinematic")
    plain = _run(tmp_path_factory, EX2C, ["duration=2.5"], "kinematic")
    kw = dict(width=W, height=H, text=False, labels=False, trails=False, fps=10)
    with render.FrameRenderer(load(failed), **kw) as fr:
        e = [k for k, (s, r) in enumerate(zip(fr.edge_src, fr.edge_dst)) if (s, r) == (0, 1)][0]
        other = 1 - e
        times = fr.frame_time
        before = int(np.argmin(np.abs(times - 0.3)))
        inside = int(np.argmin(np.abs(times - 1.4)))
        after = int(np.argmin(np.abs(times - 2.0)))
        rgba = {k: _arrow_rgba(fr, k) for k in (before, inside, after)}
        faded = fr.render(inside).copy()
        fr.edge_alpha = None  # the same frame drawn opaque: the faded arrow shows fewer dark pixels
        opaque = fr.render(inside).copy()
    a_in = rgba[inside][0][e, 3]
    assert a_in == pytest.approx(render.LINK_ALPHA_MIN)  # down for 0.9 s: nearly transparent
    assert rgba[inside][1][e] == 1
    for k in (before, after):
        assert rgba[k][0][e, 3] == 1.0 > a_in and rgba[k][1][e] == 0
    for k in (before, inside, after):
        assert rgba[k][0][other, 3] == 1.0
    assert np.allclose(rgba[inside][0][e, :3], render.EDGE_RGBA[:3])
    dark = lambda img: (img.astype(int).max(axis=2) < 80).sum()  # noqa: E731
    assert dark(faded) < dark(opaque)
    with render.FrameRenderer(load(plain), **kw) as fr:
        assert fr.edge_alpha is None
        for k in range(0, fr.n_frames, 5):
            rgba, transparent = _arrow_rgba(fr, k)
            np.testing.assert_array_equal(rgba, np.tile(np.array(render.EDGE_RGBA, np.float32), (len(rgba), 1)))
            assert transparent == [0] * len(rgba)


def test_the_stamp_shortens_a_long_scenario_name_to_fit_the_frame(tmp_path):
    from mjformation import results
    from mjformation.render import FrameRenderer

    long_name = "x" * 128  # the longest name a scenario may have, far wider than a 160-pixel frame
    sc = api.load(EX1, ["duration=0.2", f"name={long_name}"])
    out = api.run(sc, out=tmp_path / "run")
    with FrameRenderer(results.load(out.path), width=160, height=120, fps=5) as fr:
        caption = fr.caption(0)
        assert caption.startswith("t=0.00 s") and caption.endswith("kinematic") and "…" in caption
        assert len(caption) <= fr._stamp.chars_fitting(160)


# --- refusals and warnings ------------------------------------------------------------------------


def test_render_refuses_an_existing_video_unless_overwrite(ex1_kin, tmp_path):
    out = tmp_path / "v.mp4"
    out.write_bytes(b"an older video")
    with pytest.raises(RunDirError, match="exists .use --overwrite"):
        render.render_run(ex1_kin, out, width=W, height=H, fps=2)
    assert out.read_bytes() == b"an older video"
    render.render_run(ex1_kin, out, width=W, height=H, fps=2, overwrite=True)
    assert out.read_bytes()[4:8] == b"ftyp"


def test_ghosts_of_another_controller_or_duration_are_named(ex1_phys, tmp_path):
    run = load(ex1_phys)
    assert render.ghost_mismatch(run, run) == []
    other = _run_dir(tmp_path, EX2, ["duration=1"])
    with pytest.raises(RunDirError, match="robots"):  # other robots: refused
        render.ghost_source(run, other)
    shorter = _run_dir(tmp_path, EX1, ["duration=1", "control_dt=0.02"])
    with pytest.warns(MjformationNote) as notes:
        render.ghost_source(run, shorter)
    said = " ".join(str(w.message) for w in notes)
    assert said.startswith("ghosts") and "covers 1 s, this run 2 s" in said and "control_dt is 0.02 s" in said


def _run_dir(tmp_path, scenario, overrides):
    sc = api.load(scenario, overrides)
    return api.run(sc, backend="kinematic", out=tmp_path / f"{sc.name}-{len(overrides)}-{overrides[-1]}").path


def test_the_stamp_fits_a_640_pixel_frame_with_ghosts():
    stamp = render.overlays.Stamp(480)
    n = stamp.chars_fitting(640)
    frame = np.zeros((480, 640, 3), dtype=np.uint8)
    stamp.apply(frame, "M" * n)
    lit = np.nonzero(frame[: stamp.h + 2 * stamp.pad].max(axis=(0, 2)) > 0)[0]
    assert lit.max() < 640 - stamp.pad  # the last glyph is drawn whole, inside the padding
    assert stamp.chars_fitting(640) * stamp._glyph("M").shape[1] <= 640 - 2 * stamp.pad


# --- large fleets ---------------------------------------------------------------------------------


def test_fleet_defaults_switch_overlays_at_the_documented_size():
    small, big = render.overlays.fleet_defaults(50), render.overlays.fleet_defaults(51)
    assert (small.trails, small.edges, small.labels, small.markers) == (True, True, True, False)
    assert (big.trails, big.edges, big.labels, big.markers) == (False, False, False, True)
    forced = render.overlays.fleet_defaults(5000, labels=True, edges=True)
    assert forced.labels and forced.edges and not forced.trails and forced.markers
    assert render.LARGE_FLEET == 50


def test_marker_length_reads_at_any_zoom_without_covering_neighbours():
    pose = np.zeros((100, 3))
    pose[:, 0], pose[:, 1] = np.repeat(np.arange(10.0), 10), np.tile(np.arange(10.0), 10)  # 1 m grid
    radius = np.full(100, 0.05)
    L = render.overlays.marker_length(pose, radius, px=0.001)  # close up: 9 px of 1 mm, over the body
    assert np.allclose(L, 0.1)
    L = render.overlays.marker_length(pose, radius, px=0.5)  # far: capped below the spacing
    assert np.all(L <= 0.8 * 0.9 + 1e-12) and np.all(L > 0.1)


def test_counting_dynamic_slots_is_linear_in_robots():
    lay = render.overlays.fleet_defaults(10_000)
    assert render.renderer.count_dynamic(lay, 10_000, 9_999, 0, ghosts=False) == 10_000  # markers only
    lay = render.overlays.fleet_defaults(10_000, trails=True, edges=True, labels=True)
    assert render.renderer.count_dynamic(lay, 10_000, 9_999, 0, ghosts=True) == 2 * 10_000 + 9_999 + 10_000 + 10_000 + 10_000


def _swarm(tmp_path, n: int, duration: float = 1.0):
    rng = np.random.default_rng(1)
    side = int(np.ceil(np.sqrt(n)))
    robots = [{"name": f"r{i}", "pose": [1.2 * (i % side), 1.2 * (i // side), float(rng.uniform(-np.pi, np.pi))]}
              for i in range(n)]
    sc = api.load({"schema": 1, "name": f"swarm-{n}", "duration": duration, "control_dt": 0.05, "robots": robots,
                   "leader": {"robot": "r0", "inputs": [[0, 0.4, 0.0]]},
                   "graph": {"edges": [[f"r{(i - 1) // 2}", f"r{i}"] for i in range(1, n)]},
                   "controller": {"type": "consensus"}})
    return api.run(sc, backend="kinematic", out=tmp_path / f"swarm-{n}").path


def test_a_swarm_of_a_few_hundred_robots_is_seen_with_its_headings(tmp_path):
    """200 robots at 320×240: no labels, edges or trails; every robot's heading marker is drawn in
    its speed colour, and the robots themselves are in the frame."""
    run = load(_swarm(tmp_path, 200))
    with render.FrameRenderer(run, width=320, height=240, fps=2, text=False) as fr:
        assert (fr.trails, fr.edges, fr.labels) == (False, False, False) and fr.markers is not None
        last = fr.n_frames - 1
        frame = fr.render(last).copy()
        assert fr.last_ngeom - fr._base == 200  # one marker per robot, nothing else
        seg = fr.segmentation(last)
        seen = len(np.unique(seg[seg >= 0]))
        assert seen >= 0.9 * 200  # the robots read between their markers
        colours = fr.markers[last][:, :3]
    # the frame shows the markers in their speed colours (viridis, shaded by the light)
    palette = (np.unique(colours, axis=0) * 255).astype(int)  # (C, 3)
    near = np.abs(frame.astype(int)[:, :, None, :] - palette[None, None]).max(axis=3).min(axis=2) < 50
    assert near.sum() > 5 * 200


def test_the_follow_camera_keeps_ten_thousand_robots_in_the_frame():
    g = np.arange(100) * 1.2
    xy = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)  # 10,000 robots on a 1.2 m grid
    frames = np.stack([xy, xy + [5.0, 2.0], xy * 1.1])  # (3, N, 2): moving and spreading
    radius, top = np.full(len(xy), 0.3), np.full(len(xy), 0.25)
    cp = render.follow_camera(frames, radius, top, fovy=45.0, aspect=4 / 3, margin=0.5)
    for i in range(3):
        pts = np.column_stack([frames[i], top])
        uv = render.project(pts, cp.lookat[i], cp.distance[i], cp.azimuth[i], cp.elevation[i], fovy=45.0,
                            width=640, height=480)
        assert np.all((uv[:, 0] > 0) & (uv[:, 0] < 640) & (uv[:, 1] > 0) & (uv[:, 1] < 480))
