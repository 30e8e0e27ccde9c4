"""Rendering speed: the render path against bare mujoco.Renderer.render(), encoding, end to end.

    MUJOCO_GL=egl .venv/bin/python bench/bench_render.py [--size 640x480] [--frames 150] [--full]

Measures, in one process and on one scene (Example 1, physics run of 20 s, trails and edges on):
- bare: `mujoco.Renderer.render()` of the identical final scene (GL draw + read-back only);
- bare+update: `update_scene` + `render()` without overlays (MuJoCo's own work per frame);
- path: the full per-frame path of FrameRenderer.render (qpos, kinematics, update_scene, overlays,
  render into a reused buffer, text stamp) — the goal is path ≥ 0.8 × bare;
- encode: H.264 encoding alone (mediapy → imageio-ffmpeg) of pre-rendered frames;
- with --full: the wall time of render_run on the whole 20 s Example 1 (601 frames).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from mjformation import api, render  # noqa: E402
from mjformation.resources import find_scenario  # noqa: E402
from mjformation.results import load  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--backend", default="physics")
    ap.add_argument("--full", action="store_true", help="also time render_run on the whole run")
    args = ap.parse_args(argv)
    W, H = (int(v) for v in args.size.lower().split("x"))
    tmp = Path(tempfile.mkdtemp(prefix="bench-render-"))
    sc = api.load(find_scenario("paper_example1_consensus"))
    run_dir = api.run(sc, backend=args.backend, out=tmp / "run").path
    run = load(run_dir)
    import mujoco

    fr = render.FrameRenderer(run, width=W, height=H, trails=True, edges=True, labels=True)
    n = min(args.frames, fr.n_frames)
    step = max(1, fr.n_frames // n)
    frames = [(i * step) % fr.n_frames for i in range(n)]
    buf = np.empty((H, W, 3), np.uint8)

    def bare_update(k):
        fr.set_state(k)
        fr.camera_path.apply(fr.cam, k)
        fr.renderer.update_scene(fr.data, fr.cam)
        fr.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        fr.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        fr.renderer.render(out=buf)

    t_path, t_bare, t_upd = [], [], []
    clock = time.perf_counter
    fr.render(frames[0], out=buf)
    for _ in range(args.rounds):
        for k in frames:
            t0 = clock()
            fr.render(k, out=buf)  # the full path
            t1 = clock()
            fr.renderer.render(out=buf)  # bare render() of the scene the path just built
            t2 = clock()
            t_path.append(t1 - t0)
            t_bare.append(t2 - t1)
        for k in frames:
            t0 = clock()
            bare_update(k)
            t_upd.append(clock() - t0)
        fr.render(frames[0], out=buf)  # restore the overlays
    fr.render(fr.n_frames - 1, out=buf)
    ngeom = fr.last_ngeom  # at the end of the run: every trail segment
    overhead_ms = 1e3 * float(np.median(np.subtract(t_path, t_bare)))
    path_fps, bare_fps, bare_update_fps = (1.0 / float(np.median(x)) for x in (t_path, t_bare, t_upd))
    imgs = [fr.render(frames[k]).copy() for k in range(n)]
    fr.close()

    mediapy = render.ffmpeg()
    t = time.perf_counter()
    mediapy.write_video(tmp / "enc.mp4", imgs, fps=30, codec="h264", crf=23, encoded_format="yuv420p",
                        ffmpeg_args=["-preset", "veryfast", "-movflags", "+faststart"])
    enc_fps = n / (time.perf_counter() - t)

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"size {W}x{H}, {n} frames of Example 1 ({args.backend}), scene up to {ngeom} geoms, "
          f"MUJOCO_GL={os.environ.get('MUJOCO_GL')}")
    print(f"bare Renderer.render()         {bare_fps:7.1f} frames/s")
    print(f"bare update_scene + render()   {bare_update_fps:7.1f} frames/s (no overlays)")
    print(f"render path (FrameRenderer)    {path_fps:7.1f} frames/s  = {path_fps / bare_fps:.2f} x bare "
          f"(path - bare: {overhead_ms:.2f} ms/frame, median)")
    print(f"H.264 encoding alone           {enc_fps:7.1f} frames/s (preset veryfast, crf 23)")
    if args.full:
        t = time.perf_counter()
        out = render.render_run(run_dir, tmp / "video.mp4", width=W, height=H)
        wall = time.perf_counter() - t
        import imageio_ffmpeg

        gen = imageio_ffmpeg.read_frames(str(out))
        next(gen)
        count = sum(1 for _ in gen)
        print(f"render_run, full 20 s run      {wall:7.1f} s wall for {count} frames "
              f"({count / wall:.1f} frames/s end to end, {out.stat().st_size / 1e6:.1f} MB)")


if __name__ == "__main__":
    main()
