"""The GL layer: drawables that own their GPU buffers, the shaders, and the offscreen context.

Nothing here opens a window or reads a trial. A context (the window's, or
:class:`~smplmocap.view.gl.offscreen.OffscreenContext`) must be current before a drawable's
``make_renderable`` and stay current until its ``release``.

- :mod:`.shaders`    GLSL programs loaded from ``smplmocap/shaders/*.glsl``
- :mod:`.buffers`    a growable vertex / index buffer, and unlit geometry drawn through one
- :mod:`.drawables`  body mesh, floor, shadow, stick figures (lines and joint spheres)
- :mod:`.renderer`   :class:`~smplmocap.view.gl.renderer.SceneRenderer`: one frame of a sequence
- :mod:`.hud`        2-D overlays in pixels: text lines, panels, the frame slider, the help list
- :mod:`.offscreen`  a surfaceless EGL context with a multisampled framebuffer

PyOpenGL is imported on first use, so importing this package needs only NumPy.
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._optional import require

__all__ = ["gl_errors", "import_gl", "read_pixels"]

_GL_ERRORS: tuple[type[BaseException], ...] = (ctypes.ArgumentError, RuntimeError, ValueError, TypeError)


def import_gl() -> Any:
    """PyOpenGL's GL module, or MissingDependencyError saying what to install."""
    global _GL_ERRORS
    GL = require("OpenGL.GL", "viewer", why="drawing", package="PyOpenGL")  # [render] has it too
    gl_error = require("OpenGL.error", "viewer", why="drawing", package="PyOpenGL")
    # resolved here, while imports work, so that clean-up late in interpreter shutdown never imports
    _GL_ERRORS = (gl_error.Error, ctypes.ArgumentError, RuntimeError, ValueError, TypeError)
    return GL


def gl_errors() -> tuple[type[BaseException], ...]:
    """Exceptions a GL call may raise once its context is gone or lacks a feature (caught,
    logged, not raised, by clean-up code)."""
    return _GL_ERRORS


def read_pixels(GL: Any, width: int, height: int) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 of the current read framebuffer, top row first."""
    GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
    raw = GL.glReadPixels(0, 0, int(width), int(height), GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
    img = np.frombuffer(raw, np.uint8).reshape(int(height), int(width), 3)
    return np.ascontiguousarray(img[::-1])
