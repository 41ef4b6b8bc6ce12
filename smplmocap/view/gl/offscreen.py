"""A surfaceless EGL OpenGL context with a multisampled framebuffer: drawing with no display.

EGL is called through ctypes so that this works whichever platform PyOpenGL picked; Mesa's
software rasteriser works with no display and no GPU.
"""

from __future__ import annotations

import ctypes.util
import logging
import os
import sys
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._optional import require
from ...errors import DisplayUnavailableError, MissingDependencyError
from . import gl_errors, import_gl, read_pixels

log = logging.getLogger(__name__)

__all__ = ["OffscreenContext"]


def _prefer_egl_platform() -> None:
    """Ask PyOpenGL for its EGL platform, if OpenGL has not been imported yet in this process."""
    if "OpenGL" not in sys.modules and "PYOPENGL_PLATFORM" not in os.environ:
        os.environ["PYOPENGL_PLATFORM"] = "egl"
        try:  # PyOpenGL reads the variable once, at import; do not leak it to child processes
            require("OpenGL.platform", "render", why="offscreen rendering", package="PyOpenGL")
        except ImportError:
            pass
        finally:
            os.environ.pop("PYOPENGL_PLATFORM", None)


class OffscreenContext:
    """A surfaceless EGL OpenGL context with a multisampled framebuffer of ``width x height``.

    Works with Mesa (llvmpipe) and no display, and with GPU drivers that ship EGL. Raises
    :class:`DisplayUnavailableError` with a plain explanation when no context can be made.
    EGL is called through ctypes so that this works whichever platform PyOpenGL picked.
    Use as a context manager, or call :meth:`close`. ``SMPLMOCAP_EGL_LIBRARY`` names the EGL
    library to load instead of the system's ``libEGL``.
    """

    _EGL_PLATFORM_SURFACELESS_MESA = 0x31DD

    def __init__(self, width: int, height: int, *, samples: int = 4) -> None:
        _prefer_egl_platform()
        self.width, self.height = int(width), int(height)
        self._egl: Any = None
        self._display = None
        self._context = None
        try:
            self._make_context()
        except DisplayUnavailableError:
            raise
        except Exception as exc:  # any ctypes / driver failure
            raise DisplayUnavailableError(
                f"cannot create an offscreen OpenGL context through EGL ({exc}); headless rendering"
                " needs EGL with Mesa (Debian/Ubuntu: apt install libegl1 libegl-mesa0 "
                "libgl1-mesa-dri) or a GPU driver with EGL"
            ) from exc
        try:
            self.GL = import_gl()
            self._make_framebuffer(samples)
        except (DisplayUnavailableError, MissingDependencyError):
            self.close()
            raise
        except Exception as exc:
            self.close()
            raise DisplayUnavailableError(f"OpenGL offscreen framebuffer failed: {exc}") from exc

    def _make_context(self) -> None:
        override = os.environ.get("SMPLMOCAP_EGL_LIBRARY")
        names = [override] if override else [ctypes.util.find_library("EGL"), "libEGL.so.1"]
        egl = None
        for name in names:
            if not name:
                continue
            try:
                egl = ctypes.CDLL(name)
                break
            except OSError:
                continue
        if egl is None:
            raise DisplayUnavailableError(
                f"no EGL library found ({', '.join(n for n in names if n)}); headless rendering "
                "needs EGL (Debian/Ubuntu: apt install libegl1 libegl-mesa0 libgl1-mesa-dri) or a "
                "GPU driver with EGL"
            )
        vp, ci = ctypes.c_void_p, ctypes.c_int
        egl.eglGetProcAddress.restype = vp
        egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
        egl.eglGetDisplay.restype = vp
        egl.eglGetDisplay.argtypes = [vp]
        egl.eglInitialize.argtypes = [vp, ctypes.POINTER(ci), ctypes.POINTER(ci)]
        egl.eglChooseConfig.argtypes = [vp, vp, ctypes.POINTER(vp), ci, ctypes.POINTER(ci)]
        egl.eglBindAPI.argtypes = [ctypes.c_uint]
        egl.eglCreateContext.restype = vp
        egl.eglCreateContext.argtypes = [vp, vp, vp, vp]
        egl.eglMakeCurrent.argtypes = [vp, vp, vp, vp]
        egl.eglDestroyContext.argtypes = [vp, vp]
        egl.eglTerminate.argtypes = [vp]
        egl.eglGetError.restype = ci
        self._egl = egl

        displays = []
        addr = egl.eglGetProcAddress(b"eglGetPlatformDisplayEXT")
        if addr:
            gpd = ctypes.CFUNCTYPE(vp, ctypes.c_uint, vp, vp)(addr)
            d = gpd(self._EGL_PLATFORM_SURFACELESS_MESA, None, None)
            if d:
                displays.append(d)
        d = egl.eglGetDisplay(None)
        if d:
            displays.append(d)
        major, minor = ci(), ci()
        display = None
        for d in displays:
            if egl.eglInitialize(d, ctypes.byref(major), ctypes.byref(minor)):
                display = d
                break
        if display is None:
            raise DisplayUnavailableError(
                f"EGL could not initialise a display (EGL error 0x{egl.eglGetError():x}); headless "
                "rendering needs Mesa's surfaceless EGL or a GPU driver with EGL"
            )
        self._display = display
        EGL_NONE, EGL_SURFACE_TYPE, EGL_PBUFFER_BIT = 0x3038, 0x3033, 0x0001
        EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_OPENGL_API = 0x3040, 0x0008, 0x30A2
        cfg, n = vp(), ci()
        for attrs in (
            (EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE),
            (EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE),
        ):
            arr = (ci * len(attrs))(*attrs)
            if egl.eglChooseConfig(display, arr, ctypes.byref(cfg), 1, ctypes.byref(n)) and n.value:
                break
        else:
            cfg = vp(None)  # EGL_KHR_no_config_context / EGL_MESA_configless_context
        if not egl.eglBindAPI(EGL_OPENGL_API):
            raise DisplayUnavailableError("EGL has no desktop OpenGL API on this machine")
        ctx = egl.eglCreateContext(display, cfg, None, None)
        if not ctx:
            raise DisplayUnavailableError(
                f"EGL could not create an OpenGL context (EGL error 0x{egl.eglGetError():x})"
            )
        self._context = ctx
        if not egl.eglMakeCurrent(display, None, None, ctx):
            raise DisplayUnavailableError(
                f"EGL could not make a surfaceless context current (0x{egl.eglGetError():x})"
            )

    def _make_framebuffer(self, samples: int) -> None:
        GL = self.GL
        w, h = self.width, self.height
        max_samples = int(GL.glGetIntegerv(GL.GL_MAX_SAMPLES))
        self.samples = int(min(samples, max_samples)) if samples > 1 else 0
        self._rbs: list[int] = []

        def rb(fmt: int, n: int) -> int:
            r = int(GL.glGenRenderbuffers(1))
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, r)
            if n:
                GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, n, fmt, w, h)
            else:
                GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, fmt, w, h)
            self._rbs.append(r)
            return r

        self.fbo = int(GL.glGenFramebuffers(1))
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        GL.glFramebufferRenderbuffer(
            GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, rb(GL.GL_RGBA8, self.samples)
        )
        GL.glFramebufferRenderbuffer(
            GL.GL_FRAMEBUFFER,
            GL.GL_DEPTH_STENCIL_ATTACHMENT,
            GL.GL_RENDERBUFFER,
            rb(GL.GL_DEPTH24_STENCIL8, self.samples),
        )
        if GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER) != GL.GL_FRAMEBUFFER_COMPLETE:
            raise DisplayUnavailableError("OpenGL offscreen framebuffer is incomplete")
        self.resolve_fbo = self.fbo
        if self.samples:
            self.resolve_fbo = int(GL.glGenFramebuffers(1))
            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.resolve_fbo)
            GL.glFramebufferRenderbuffer(
                GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, rb(GL.GL_RGBA8, 0)
            )
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)

    def begin(self) -> None:
        """Bind the (multisampled) framebuffer for drawing."""
        self.GL.glBindFramebuffer(self.GL.GL_FRAMEBUFFER, self.fbo)

    def read(self) -> NDArray[np.uint8]:
        """Resolve the multisampled image and read it: (H, W, 3) uint8, top row first."""
        GL = self.GL
        if self.resolve_fbo != self.fbo:
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self.fbo)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self.resolve_fbo)
            w, h = self.width, self.height
            GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST)
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self.resolve_fbo)
        img = read_pixels(GL, self.width, self.height)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self.fbo)
        return img

    def close(self) -> None:
        egl = self._egl
        if egl is None:
            return
        try:
            if self._context is not None and hasattr(self, "GL"):
                GL = self.GL
                GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
                for f in {getattr(self, "fbo", 0), getattr(self, "resolve_fbo", 0)} - {0}:
                    GL.glDeleteFramebuffers(1, [f])
                if getattr(self, "_rbs", None):
                    GL.glDeleteRenderbuffers(len(self._rbs), self._rbs)
        except gl_errors() as exc:
            log.debug("offscreen framebuffer cleanup failed: %s", exc)
        if self._display:
            egl.eglMakeCurrent(self._display, None, None, None)
            if self._context:
                egl.eglDestroyContext(self._display, self._context)
        self._egl = None
        self._context = None

    def __enter__(self) -> OffscreenContext:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
