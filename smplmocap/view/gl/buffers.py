"""GPU buffers: a growable vertex / index buffer, the attribute-pointer call, and unlit geometry.

Vertex layout (every program): location 0 = position (3 floats), location 1 = normal (3 floats)
or RGBA / texture coordinate (4 floats).
"""

from __future__ import annotations

import ctypes
import logging
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._optional import require
from . import gl_errors
from .shaders import Program

log = logging.getLogger(__name__)

__all__ = ["Buffer", "FlatGeometry", "vertex_attrib"]


_raw_attrib_pointer: Any = None


def vertex_attrib(GL: Any, loc: int, size: int, stride: int = 0, offset: int = 0) -> None:
    """Enable attribute ``loc`` as ``size`` floats from the bound array buffer."""
    global _raw_attrib_pointer
    if _raw_attrib_pointer is None:
        # the raw entry point: PyOpenGL's wrapper keeps the pointer in per-context data, which
        # fails when the context was made by another window system than PyOpenGL's platform
        # (a GLX pygame window under PYOPENGL_PLATFORM=egl, or our EGL context under GLX)
        raw = require("OpenGL.raw.GL.VERSION.GL_2_0", "render", why="drawing", package="PyOpenGL")
        _raw_attrib_pointer = raw.glVertexAttribPointer
    GL.glEnableVertexAttribArray(loc)
    _raw_attrib_pointer(loc, size, GL.GL_FLOAT, False, stride, ctypes.c_void_p(offset))


class Buffer:
    """A GL buffer object that grows as needed and is refilled with glBufferSubData, so that
    per-frame data never reallocates GPU memory."""

    def __init__(self, GL: Any, target: int) -> None:
        self.GL = GL
        self.target = target
        self.id = int(GL.glGenBuffers(1))
        self.capacity = 0

    def __repr__(self) -> str:
        return f"Buffer(id={self.id}, capacity={self.capacity})"

    def bind(self) -> None:
        self.GL.glBindBuffer(self.target, self.id)

    def upload(self, data: NDArray) -> None:
        GL = self.GL
        data = np.ascontiguousarray(data)
        GL.glBindBuffer(self.target, self.id)
        if data.nbytes > self.capacity:
            self.capacity = max(data.nbytes, 2 * self.capacity)
            GL.glBufferData(self.target, self.capacity, None, GL.GL_DYNAMIC_DRAW)
        GL.glBufferSubData(self.target, 0, data.nbytes, data)

    def release(self) -> None:
        try:
            self.GL.glDeleteBuffers(1, [self.id])
        except gl_errors() as exc:  # context already gone
            log.debug("glDeleteBuffers failed: %s", exc)


class FlatGeometry:
    """Unlit primitives whose vertices change every draw, through one owned vertex and index
    buffer pair (the ``flat`` and ``tex`` programs)."""

    def __init__(self, GL: Any) -> None:
        self.GL = GL
        self.vbo = Buffer(GL, GL.GL_ARRAY_BUFFER)
        self.ebo = Buffer(GL, GL.GL_ELEMENT_ARRAY_BUFFER)

    def draw(
        self,
        program: Program,
        mode: int,
        positions: NDArray,
        colors: Any,
        mvp: NDArray,
        indices: NDArray | None = None,
    ) -> None:
        """positions (K, 3); colors (K, 4) per vertex or one (4,) RGBA; indices (I,) or None."""
        GL = self.GL
        pos = np.ascontiguousarray(positions, np.float32).reshape(-1, 3)
        if pos.shape[0] == 0:
            return
        col = np.asarray(colors, np.float32)
        program.use()
        program.set_mat4("u_mvp", mvp)
        if col.ndim == 2:
            self.vbo.upload(np.concatenate([pos, col], axis=1))  # (K, 7)
            vertex_attrib(GL, 0, 3, 28, 0)
            vertex_attrib(GL, 1, 4, 28, 12)
        else:
            self.vbo.upload(pos)
            vertex_attrib(GL, 0, 3)
            GL.glDisableVertexAttribArray(1)
            GL.glVertexAttrib4f(1, *(float(c) for c in col))
        if indices is not None:
            idx = np.ascontiguousarray(indices, np.uint32)
            self.ebo.upload(idx)
            GL.glDrawElements(mode, idx.size, GL.GL_UNSIGNED_INT, ctypes.c_void_p(0))
        else:
            GL.glDrawArrays(mode, 0, pos.shape[0])
        GL.glDisableVertexAttribArray(1)

    def release(self) -> None:
        self.vbo.release()
        self.ebo.release()
