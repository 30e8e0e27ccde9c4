"""The public Python API; the command line is a thin layer over these functions.

    import mjformation.api as mjf
    sc = mjf.load("scenarios/paper_example1_consensus.yaml", ["physics.friction=0.5"])
    out = mjf.run(sc, backend="physics", out="runs/demo")
    out.result.arrays["pose"], out.metrics["heading_disagreement"]
    mjf.plot([out.path], "runs/demo/plots"); mjf.render_run(out.path)
    mediapy.show_video(mjf.frames(out.path, width=320, height=240), fps=30)   # in a notebook
    frames, fps = mjf.read_video(mjf.render_run(out.path))
"""

from dataclasses import dataclass as _dataclass
from pathlib import Path as _Path

from . import results as _results, scenario as _scenario, signals as _signals
from .notes import MjformationNote
from .signals import Interrupted  # what a signal before the simulation raises
from .simulate import Result, simulate as _simulate

__all__ = ["Interrupted", "MjformationNote", "Outcome", "Result", "export", "export_mjcf", "frames", "load",
           "load_run", "plot", "read_video", "render_run", "run", "view"]


def load(source, overrides: list[str] = ()) -> _scenario.Scenario:
    """A validated Scenario from a YAML path, a bundled scenario's name (`mjformation scenarios`)
    or a plain dict, after `--set`-style overrides."""
    if isinstance(source, dict):
        return _scenario.from_dict(source, list(overrides))
    from .resources import resolve_scenario

    return _scenario.load(resolve_scenario(str(source)), list(overrides))


@_dataclass
class Outcome:
    """A finished run: the in-memory Result, and where it was written (None if not written)."""

    result: Result
    path: _Path | None
    metrics: dict
    late_signal: int | None = None  # SIGINT/SIGTERM that arrived after the tick loop had ended

    @property
    def stop_note(self) -> str:
        """Where the run stood for a signal: `at t=… s; partial results in DIR` (it stopped the
        tick loop) or `after the run completed; results in DIR` (it came later)."""
        r = self.result
        if r.status == "interrupted":
            text, kept = f"at t={r.ticks_completed * r.scenario.control_dt:.2f} s", "partial results"
        else:
            text, kept = f"after the run {'diverged' if r.status == 'diverged' else 'completed'}", "results"
        return text if self.path is None else f"{text}; {kept} in {self.path}"


def run(sc, backend: str = "kinematic", out=None, overwrite: bool = False, progress: bool = False,
        write: bool = True) -> Outcome:
    """Run a scenario; write its run directory unless write=False; `out` is a directory or a
    `results.Target` that `results.plan` chose and checked before. Never loses results:
    diverged and interrupted runs are written with their status, and a signal while they are
    written waits until the directory is in place (`late_signal`). A signal before the simulation
    starts raises Interrupted: nothing simulated, nothing written. Called from interruptible code
    (_signals.py), a signal is raised as Interrupted once the run is written; code that reads the
    signal from the Outcome instead calls this in a `_signals.protected()` block and `take()`s it."""
    with _signals.protected() as guard:
        planned = isinstance(out, _results.Target)  # planned by the caller (`results.plan`): used as is
        target = (out if planned else _results.plan(sc.name, backend, out, overwrite)) if write else None
        result = _simulate(sc, backend, progress=progress)
        metrics = _results.metrics_of(result)
        if target is None:
            outcome = Outcome(result, None, metrics)
        else:
            path = _results.write(result, target, metrics)
            outcome = Outcome(result, path, metrics)
        late = _signals.pending()
        if late is not None and result.status != "interrupted":
            outcome.late_signal = late
        guard.stage = outcome.stop_note
        return outcome


def load_run(path) -> _results.Run:
    return _results.load(path)


def plot(run_dirs, out_dir, fmt: str = "png") -> list[_Path]:
    from .plots import write_plots

    runs = [_results.load(p) for p in run_dirs]
    return write_plots(runs, _Path(out_dir), fmt=fmt)


def export(run_dir, fmt: str, out=None) -> list[_Path]:
    from .export import export_run

    run = _results.load(run_dir)
    out = _Path(out) if out is not None else _Path(run_dir) / ("export" if fmt == "csv" else "_results.mat")
    produced = export_run(run, fmt, out)
    return produced if isinstance(produced, list) else [_Path(produced)]


def export_mjcf(sc, path) -> _Path:
    from .world import export_mjcf as _export, build_world

    sc.check_for_physics()  # the world a physics run would build, refused where such a run is
    _results.check_output(path)  # before the world is composed
    return _Path(_export(build_world(sc), path))


def render_run(run_dir, out=None, progress: bool = False, copy_to_renders: bool = False, **options) -> _Path:
    from .render import render_run as _render
    from .render.gl import configure

    configure()  # MUJOCO_GL, where unset: what the video is drawn with (MuJoCo may already be imported)

    return _render(run_dir, out=out, progress=progress, copy_to_renders=copy_to_renders, **options)


def frames(run_dir, *, width: int = 640, height: int = 480, fps: float = 30, **options):
    """The video frames of a run as one uint8 array (F, H, W, 3), for `mediapy.show_video`."""
    from .render import frames as _frames
    from .render.gl import configure

    configure()

    return _frames(run_dir, width=width, height=height, fps=fps, **options)


def read_video(path):
    """A video file back as frames: `media.Video` (frames (F, H, W, 3) uint8, fps), through the
    package's own ffmpeg (`mediapy.read_video` passes -vsync, which that ffmpeg refuses)."""
    from .media import read_video as _read_video

    return _read_video(path)


def view(run_dir, speed: float = 1.0) -> None:
    """Replay a run in MuJoCo's interactive viewer (a window: needs a display)."""
    from .render.gl import has_display

    run = _results.load(run_dir)
    if not has_display():
        raise _results.RunDirError(
            f"{run_dir}: no display for the interactive viewer (DISPLAY is not set); "
            f"render a video instead: mjformation render {run_dir}"
        )
    from .viewer import replay

    replay(run, speed=speed)


def __dir__():
    return sorted(__all__)
