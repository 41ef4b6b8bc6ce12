"""GLSL programs: the sources live in ``smplmocap/shaders/<name>.vert.glsl`` / ``.frag.glsl``.

All are GLSL 1.20 (OpenGL 2.1), which every desktop driver and Mesa's software rasteriser run,
with attributes bound to fixed locations (0: ``a_pos``, 1: ``a_nrm`` or ``a_col``) so that one
vertex layout serves every program.
"""

from __future__ import annotations

import logging
from functools import cache
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import DisplayUnavailableError
from . import gl_errors

log = logging.getLogger(__name__)

__all__ = ["PROGRAMS", "Program", "make_programs", "shader_source"]

#: program name -> attribute names in location order
PROGRAMS: dict[str, tuple[str, ...]] = {
    "lit": ("a_pos", "a_nrm"),  # the body: two lights, hemisphere ambient, specular, rim
    "flat": ("a_pos", "a_col"),  # unlit, per-vertex or constant RGBA (overlays, shadow, HUD)
    "floor": ("a_pos",),  # grid floor fading into the background
    "tex": ("a_pos", "a_col"),  # textured quad (HUD text); a_col.xy is the texture coordinate
}


@cache
def shader_source(name: str, stage: str) -> str:
    """The GLSL text of ``<name>.<stage>.glsl`` (stage ``"vert"`` or ``"frag"``)."""
    return (resources.files("smplmocap.view") / "shaders" / f"{name}.{stage}.glsl").read_text("utf-8")


def _compile_shader(GL: Any, src: str, kind: int) -> int:
    s = GL.glCreateShader(kind)
    GL.glShaderSource(s, src)
    GL.glCompileShader(s)
    if not GL.glGetShaderiv(s, GL.GL_COMPILE_STATUS):
        msg = GL.glGetShaderInfoLog(s)
        raise DisplayUnavailableError(f"OpenGL shader did not compile: {msg!r}")
    return s


class Program:
    """A linked program and its uniform locations (looked up once). Needs a current context."""

    def __init__(self, GL: Any, name: str) -> None:
        self.GL = GL
        self.name = name
        prog = GL.glCreateProgram()
        shaders = [
            _compile_shader(GL, shader_source(name, "vert"), GL.GL_VERTEX_SHADER),
            _compile_shader(GL, shader_source(name, "frag"), GL.GL_FRAGMENT_SHADER),
        ]
        for s in shaders:
            GL.glAttachShader(prog, s)
        for loc, attrib in enumerate(PROGRAMS[name]):
            GL.glBindAttribLocation(prog, loc, attrib)
        GL.glLinkProgram(prog)
        if not GL.glGetProgramiv(prog, GL.GL_LINK_STATUS):
            raise DisplayUnavailableError(f"OpenGL program did not link: {GL.glGetProgramInfoLog(prog)!r}")
        for s in shaders:
            GL.glDeleteShader(s)
        self.id = prog
        self._uniforms: dict[str, int] = {}

    def __repr__(self) -> str:
        return f"Program({self.name!r}, id={self.id})"

    def use(self) -> None:
        self.GL.glUseProgram(self.id)

    def uniform(self, name: str) -> int:
        loc = self._uniforms.get(name)
        if loc is None:
            loc = self._uniforms[name] = int(self.GL.glGetUniformLocation(self.id, name))
        return loc

    def set_mat4(self, name: str, m: NDArray) -> None:
        self.GL.glUniformMatrix4fv(self.uniform(name), 1, True, np.ascontiguousarray(m, np.float32))

    def set_vec3(self, name: str, v: Any) -> None:
        self.GL.glUniform3f(self.uniform(name), *(float(c) for c in v))

    def set_float(self, name: str, x: float) -> None:
        self.GL.glUniform1f(self.uniform(name), float(x))

    def set_int(self, name: str, i: int) -> None:
        self.GL.glUniform1i(self.uniform(name), int(i))

    def release(self) -> None:
        try:
            self.GL.glDeleteProgram(self.id)
        except gl_errors() as exc:
            log.debug("glDeleteProgram failed: %s", exc)


def make_programs(GL: Any) -> dict[str, Program]:
    """Every program of :data:`PROGRAMS`, compiled; DisplayUnavailableError if GL 2.1 shaders fail."""
    try:
        return {name: Program(GL, name) for name in PROGRAMS}
    except DisplayUnavailableError:
        raise
    except Exception as exc:
        raise DisplayUnavailableError(f"OpenGL 2.1 shaders are not available: {exc}") from exc
