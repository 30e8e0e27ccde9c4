"""The headless OpenGL context and the `mujoco.Renderer` of a video.

`MUJOCO_GL` defaults to "egl". MuJoCo reads it when `mujoco` is first imported, so when mujoco was
imported before the variable was set, the EGL (or OSMesa) context class is substituted for the
renderer's construction only. A context that cannot be created raises `RenderError` saying how to
render later (`mjformation render RUN_DIR`).
"""

from __future__ import annotations

import os
import platform
import threading


class RenderError(RuntimeError):
    """Rendering is not possible here (no OpenGL context); the run's results are unaffected."""


_GL_LOCK = threading.Lock()


def gl_context_class():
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
        raise RenderError(gl_message(want, exc)) from None
    if cls is None:
        raise RenderError(gl_message(want, "no OpenGL context class available"))
    module = getattr(cls, "__module__", "")
    if (module.startswith("mujoco.glfw") and platform.system() == "Linux"
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))):
        raise RenderError(gl_message(want or "glfw", "GLFW needs a display and none is set"))
    return cls


def gl_message(backend, exc) -> str:
    """The one-line explanation of a failed OpenGL context, with how to render later."""
    return (f"cannot create an OpenGL context for off-screen rendering (MUJOCO_GL={backend}): {exc}. "
            "The run's results are complete; render the video later on a machine with OpenGL, e.g. "
            "`MUJOCO_GL=egl mjformation render RUN_DIR` (Mesa's EGL or OSMesa work without a GPU).")


def make_renderer(model, height: int, width: int, max_geom: int, font_scale):
    """A `mujoco.Renderer` on the context class of `gl_context_class()`; RenderError if none."""
    import mujoco
    from mujoco.rendering.classic import gl_context

    cls = gl_context_class()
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
