"""MP4 videos of runs: off-screen MuJoCo rendering of a run directory.

    from mjformation.render import render_run
    render_run("runs/paper-example-1/physics/latest", ghosts="auto", progress=True)

A video shows the scenario's world with one robot per scenario robot (chassis coloured as in the
plots), posed from the run's log, with overlays (SPEC §6): trails, the links sender → receiver as
arrows (fading while the receiver's data is stale), the controller type's desired slots, labels,
translucent ghosts of a kinematic run, and a text line with time, scenario and backend. The README's
"Videos and plots" section explains each; the modules:

    gl        the headless OpenGL context and the mujoco.Renderer (RenderError)
    camera    camera paths per frame (follow, chase) and the projection to pixels
    overlays  the scene geoms drawn over the world, and the text stamp
    renderer  FrameRenderer: a run's logged states → RGB frames; `frames`
    encode    frames → an MP4 through the package's ffmpeg; the renders/ copy
"""

from __future__ import annotations

from pathlib import Path

from .. import results
from .camera import CAMERAS, CameraPath, chase_camera, follow_camera, project
from .encode import copy_to_renders_dir, ffmpeg, write_mp4
from .gl import RenderError
from .overlays import (LARGE_FLEET, ARROW_LENGTH_SCALE, EDGE_RGBA, GHOST_ALPHA, GHOST_TRAIL_Z, LINK_ALPHA_MIN, LINK_FADE,
                       PALETTE, TRAIL_Z, link_alpha, simplify_path)
from .renderer import (MAX_FPS, MAX_SIZE, FrameRenderer, check_fps, frame_ticks, frames, ghost_mismatch, ghost_source,
                       place_robots)

__all__ = [
    "RenderError", "render_run", "frames", "FrameRenderer", "CameraPath", "frame_ticks", "follow_camera",
    "chase_camera", "project", "simplify_path", "copy_to_renders_dir", "PALETTE", "link_alpha",
    "place_robots", "ghost_source", "ghost_mismatch", "ffmpeg", "CAMERAS", "ARROW_LENGTH_SCALE", "EDGE_RGBA", "GHOST_ALPHA", "GHOST_TRAIL_Z",
    "LINK_ALPHA_MIN", "LINK_FADE", "TRAIL_Z", "MAX_FPS", "MAX_SIZE", "LARGE_FLEET",
]

def render_run(run_dir, out=None, *, progress: bool = False, copy_to_renders: bool = False,
               width: int = 640, height: int = 480, fps: float = 30, camera: str = "follow",
               trails: bool | None = None, edges: bool | None = None, labels: bool | None = None, ghosts=None,
               text: bool = True, antialias: bool = False, shadows: bool = False,
               margin: float = 0.5, crf: float = 23, preset: str = "veryfast",
               renders_dir=None, renderer: type | None = None, overwrite: bool = False,
               large_fleet: int = LARGE_FLEET) -> Path:
    """Render a run directory to an MP4 (H.264, yuv420p, plays in a browser); returns its path.

    out: the video file (default <run_dir>/video.mp4; written under a temporary name and renamed
    into place). ghosts: None, "auto" or True (simulate the kinematic run of the same scenario, in
    memory; nothing for a kinematic run) or a kinematic run directory of the same robots. camera: "follow", "chase" or a model camera name.
    antialias / shadows: MuJoCo's 4× multisampling and shadows + reflections (slow on a CPU).
    crf / preset: x264 quality and speed. copy_to_renders: also copy the video to
    `renders/<name>-<backend>-<YYYYmmdd-HHMMSS>.mp4` under the current working directory (or
    `renders_dir`), never overwriting. renderer: a FrameRenderer subclass drawing more (default
    FrameRenderer). overwrite: replace an existing `out` (refused otherwise, before any work).
    trails / edges / labels: None (default) draws them for fleets up to `large_fleet` robots and
    not beyond (`overlays.fleet_defaults`); True or False forces them.
    Raises results.RunDirError for a missing or corrupt run directory, RenderError when no OpenGL
    context can be made, ValueError for invalid options.
    """
    run = results.load(run_dir)
    out = Path(out) if out is not None else Path(run.path) / "video.mp4"
    if out.suffix.lower() != ".mp4":
        raise ValueError(f"{out}: the video file must end in .mp4")
    check_fps(fps)
    if not 0 <= crf <= 51:
        raise ValueError(f"crf {crf:g}: x264's quality scale runs from 0 (lossless) to 51")
    results.check_output(out)  # before the ghosts are simulated and the frames drawn
    if out.exists() and not overwrite:
        raise results.RunDirError(f"{out}: exists (use --overwrite to replace it)")
    ghost = ghost_source(run, ghosts)
    mediapy = ffmpeg()
    with (renderer or FrameRenderer)(run, width=width, height=height, fps=fps, camera=camera, trails=trails,
                       edges=edges, labels=labels, ghost_pose=None if ghost is None else ghost[0],
                       ghost_t=None if ghost is None else ghost[1], text=text, antialias=antialias,
                       shadows=shadows, margin=margin, large_fleet=large_fleet) as fr:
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
            write_mp4(mediapy, out, frames, fps=fr.fps, crf=crf, preset=preset)
        finally:
            if bar is not None:
                bar.close()
        if copy_to_renders:
            copy_to_renders_dir(out, fr.scenario.name, fr.backend, renders_dir)
    return out
