"""The OpenGL set-up of the whole package: whether there is a display, which MuJoCo GL backend
(`MUJOCO_GL`) a process that renders uses, and the `mujoco.Renderer` of a video.

`configure()` is the one place that sets `MUJOCO_GL`; the entry points that render call it before
MuJoCo is imported (the command line for `render`, `run --render`, `compare`; `render_run` and
`frames` when they start), never an import. Off-screen video: "egl" unless MUJOCO_GL is set.
A window (`python -m mjformation.env`'s viewer): left to MuJoCo / dm_control unless there is no
display and libEGL is there.

MuJoCo reads MUJOCO_GL when `mujoco` is first imported. Where it was imported earlier under
another backend (a notebook), the EGL (or OSMesa) context class MUJOCO_GL names is substituted for
the renderer's construction only (mujoco.Renderer takes no context class); on every command-line
path the backend mujoco picked is the one wanted, and nothing is substituted. A context that
cannot be created raises `RenderError` saying how to render later (`mjformation render RUN_DIR`).
"""

from __future__ import annotations

import ctypes.util
import os
import platform
import sys
import threading


class RenderError(RuntimeError):
    """Rendering is not possible here (no OpenGL context); the run's results are unaffected."""


_GL_LOCK = threading.Lock()


def has_display() -> bool:
    """Whether windows can be opened: on Linux, DISPLAY or WAYLAND_DISPLAY is set; elsewhere always."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def configure(window: bool = False) -> str | None:
    """Choose the MuJoCo GL backend of this process where MUJOCO_GL is unset; returns MUJOCO_GL.

    Off-screen rendering (the default): "egl". `window=True` (an interactive viewer): "egl" only
    without a display and with libEGL present, else MuJoCo's own choice (GLFW). Called by the code
    that renders, before `mujoco` is imported where it can be."""
    if not os.environ.get("MUJOCO_GL"):
        if not window:
            os.environ["MUJOCO_GL"] = "egl"
        elif not has_display() and ctypes.util.find_library("EGL"):
            os.environ["MUJOCO_GL"] = "egl"
    return os.environ.get("MUJOCO_GL")


def gl_context_class():
    """The GLContext class to use, honouring MUJOCO_GL (`configure()`: default "egl").

    MuJoCo picks its GL backend from MUJOCO_GL when `mujoco` is first imported; setting the variable
    later changes nothing by itself. If what mujoco picked differs from what MUJOCO_GL now says
    (egl or osmesa), the matching context class is imported here and used instead.
    """
    want = configure().lower().strip()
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
        raise RenderError(gl_message(want, exc)) from None
    if cls is None:
        raise RenderError(gl_message(want, "no OpenGL context class available"))
    module = getattr(cls, "__module__", "")
    if (module.startswith("mujoco.glfw") and platform.system() == "Linux"
            and not has_display()):
        raise RenderError(gl_message(want or "glfw", "GLFW needs a display and none is set"))
    return cls


def gl_message(backend, exc) -> str:
    """The one-line explanation of a failed OpenGL context, with how to render later."""
    return (f"cannot create an OpenGL context for off-screen rendering (MUJOCO_GL={backend}): {exc}. "
            "The run's results are complete; render the video later on a machine with OpenGL, e.g. "
            "`MUJOCO_GL=egl mjformation render RUN_DIR` (Mesa's EGL or OSMesa work without a GPU).")


def make_renderer(model, height: int, width: int, max_geom: int, font_scale):
    """A `mujoco.Renderer` on the context class of `gl_context_class()`; RenderError if none.
    mujoco.Renderer builds `gl_context.GLContext`: only when that is not the class wanted (mujoco
    was imported under another backend) is it replaced for the construction, under a lock."""
    import mujoco
    from mujoco.rendering.classic import gl_context

    cls = gl_context_class()
    if getattr(gl_context, "GLContext", None) is cls:
        try:
            return mujoco.Renderer(model, height=height, width=width, max_geom=max_geom, font_scale=font_scale)
        except Exception as exc:
            raise RenderError(gl_message(os.environ.get("MUJOCO_GL"), exc)) from None
    with _GL_LOCK:
        old = getattr(gl_context, "GLContext", None)
        gl_context.GLContext = cls
        try:
            return mujoco.Renderer(model, height=height, width=width, max_geom=max_geom,
                                   font_scale=font_scale)
        except Exception as exc:
            raise RenderError(gl_message(os.environ.get("MUJOCO_GL"), exc)) from None
        finally:
            gl_context.GLContext = old
