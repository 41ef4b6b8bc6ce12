"""The 2-D overlay drawn over the scene, in window pixels (y down): text lines on a panel at
the top left, the frame slider at the bottom, and the key list in the middle.

Text is rasterised through ``rasterise(text, size, rgb) -> (RGBA bytes, width, height)`` with
``size`` ``"normal"`` or ``"small"`` (:class:`PygameText`: the window's fonts); each line becomes
a texture, kept while the same text is shown.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..scene import ortho
from . import gl_errors
from .buffers import FlatGeometry, vertex_attrib
from .drawables import Drawable
from .shaders import Program

log = logging.getLogger(__name__)

__all__ = ["SLIDER_HEIGHT", "SLIDER_MARGIN", "Hud", "PygameText", "Rasterise"]

Rasterise = Callable[[str, str, tuple[int, int, int]], tuple[bytes, int, int]]

SLIDER_HEIGHT = 36  # pixels at the bottom of the window that belong to the slider
SLIDER_MARGIN = 16  # pixels from the window's sides to the slider's ends

_TEXT = (25, 25, 30)
_MAX_TEXTURES = 200  # bounded: past this every texture is dropped; texts are cheap to redo


class PygameText:
    """A :data:`Rasterise` of pygame fonts: ``fonts`` maps ``"normal"`` / ``"small"`` to a
    ``pygame.font.Font``. The window makes one; the HUD calls it (here, not back in the window)."""

    def __init__(self, pygame: Any, fonts: dict[str, Any]) -> None:
        self.pygame = pygame
        self.fonts = fonts

    def __call__(self, text: str, size: str, rgb: tuple[int, int, int]) -> tuple[bytes, int, int]:
        surf = self.fonts[size].render(text, True, rgb)
        surf = surf.convert_alpha() if self.pygame.display.get_surface() else surf
        tw, th = surf.get_size()
        return self.pygame.image.tobytes(surf, "RGBA", False), tw, th


class Hud(Drawable):
    """HUD textures and geometry. ``update(lines, position, help_lines)`` then ``render(view)``
    with a :class:`~smplmocap.view.gl.drawables.View` of the window's size.

    lines : text lines of the top-left panel; position : 0..1 along the slider;
    help_lines : (key, description) rows of the help panel, or None to hide it.
    """

    def __init__(self, rasterise: Rasterise, help_title: str) -> None:
        super().__init__()
        self.rasterise = rasterise
        self.help_title = help_title
        self.lines: Sequence[str] = ()
        self.position = 0.0
        self.help_lines: Sequence[tuple[str, str]] | None = None
        self._textures: dict[tuple[str, tuple[int, int, int], str], tuple[int, int, int]] = {}

    def make_renderable(self, GL: Any, programs: dict[str, Program]) -> None:
        super().make_renderable(GL, programs)
        self.geometry = FlatGeometry(GL)
        self._textures = {}

    def update(self, lines: Sequence[str], position: float,
               help_lines: Sequence[tuple[str, str]] | None = None) -> None:  # fmt: skip
        self.lines, self.position, self.help_lines = list(lines), float(position), help_lines
        self.dirty = True

    # -- pieces ----------------------------------------------------------------------------
    def text(self, text: str, size: str = "normal", rgb: tuple[int, int, int] = _TEXT) -> tuple[int, int, int]:
        """(texture id, width, height) of one rasterised line, made once per text."""
        key = (size, rgb, text)
        hit = self._textures.get(key)
        if hit is not None:
            return hit
        GL = self.GL
        data, tw, th = self.rasterise(text, size, rgb)
        tex = int(GL.glGenTextures(1))
        GL.glBindTexture(GL.GL_TEXTURE_2D, tex)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MAG_FILTER, GL.GL_LINEAR)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_WRAP_S, GL.GL_CLAMP_TO_EDGE)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_WRAP_T, GL.GL_CLAMP_TO_EDGE)
        GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 1)
        GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, GL.GL_RGBA, tw, th, 0, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, data)
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)
        if len(self._textures) > _MAX_TEXTURES:
            self._delete_textures()
        self._textures[key] = (tex, tw, th)
        return tex, tw, th

    def rect(self, x: float, y: float, w: float, h: float, rgba: Any, mvp: Any) -> None:
        pts = np.array([[x, y, 0], [x + w, y, 0], [x + w, y + h, 0], [x, y + h, 0]], np.float32)
        self.geometry.draw(self.programs["flat"], self.GL.GL_TRIANGLE_FAN, pts, rgba, mvp)

    def quad(self, tex: int, x: float, y: float, w: float, h: float, mvp: Any) -> None:
        """A textured quad; texture row 0 at the top."""
        GL = self.GL
        data = np.array(
            [[x, y, 0, 0, 0, 0, 0], [x + w, y, 0, 1, 0, 0, 0], [x + w, y + h, 0, 1, 1, 0, 0],
             [x, y + h, 0, 0, 1, 0, 0]], np.float32
        )  # fmt: skip
        prog = self.programs["tex"]
        prog.use()
        prog.set_mat4("u_mvp", mvp)
        GL.glActiveTexture(GL.GL_TEXTURE0)
        GL.glBindTexture(GL.GL_TEXTURE_2D, tex)
        prog.set_int("u_tex", 0)
        self.geometry.vbo.upload(data)
        vertex_attrib(GL, 0, 3, 28, 0)
        vertex_attrib(GL, 1, 4, 28, 12)
        GL.glDrawArrays(GL.GL_TRIANGLE_FAN, 0, 4)
        GL.glDisableVertexAttribArray(1)
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)

    # -- the whole overlay -----------------------------------------------------------------
    def render(self, view: Any) -> None:
        GL = self.GL
        w, h = view.width, view.height
        mvp = ortho(0, w, h, 0)  # pixels, y down
        GL.glDisable(GL.GL_DEPTH_TEST)
        GL.glEnable(GL.GL_BLEND)
        GL.glBlendFunc(GL.GL_SRC_ALPHA, GL.GL_ONE_MINUS_SRC_ALPHA)
        texs = [self.text(s) for s in self.lines]
        if texs:
            panel_w = max(t[1] for t in texs) + 16
            panel_h = sum(t[2] + 2 for t in texs) + 10
            self.rect(0, 0, panel_w, panel_h, (1.0, 1.0, 1.0, 0.55), mvp)
            y = 6.0
            for tex, tw, th in texs:
                self.quad(tex, 8, y, tw, th, mvp)
                y += th + 2
        # slider
        x0, x1 = SLIDER_MARGIN, w - SLIDER_MARGIN
        ys = h - SLIDER_HEIGHT / 2
        self.rect(0, h - SLIDER_HEIGHT, w, SLIDER_HEIGHT, (1.0, 1.0, 1.0, 0.45), mvp)
        self.rect(x0, ys - 3, x1 - x0, 6, (0.55, 0.57, 0.62, 1.0), mvp)
        xk = x0 + self.position * (x1 - x0)
        self.rect(x0, ys - 3, xk - x0, 6, (0.20, 0.35, 0.75, 1.0), mvp)
        self.rect(xk - 5, ys - 10, 10, 20, (0.12, 0.22, 0.55, 1.0), mvp)
        if self.help_lines:
            self._render_help(w, h, mvp)
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glUseProgram(0)
        self.dirty = False

    def _render_help(self, w: int, h: int, mvp: Any) -> None:
        assert self.help_lines is not None
        rows = [self.text(k, "small", (255, 255, 255)) for k, _ in self.help_lines]
        descs = [self.text(d, "small", (235, 235, 235)) for _, d in self.help_lines]
        title = self.text(self.help_title, "normal", (255, 255, 255))
        kw = max(r[1] for r in rows) + 24
        pw = kw + max(d[1] for d in descs) + 40
        ph = sum(r[2] + 4 for r in rows) + title[2] + 36
        px, py = (w - pw) / 2, max(10.0, (h - ph) / 2)
        self.rect(px, py, pw, ph, (0.08, 0.09, 0.12, 0.82), mvp)
        self.quad(title[0], px + 20, py + 12, title[1], title[2], mvp)
        y = float(py + 20 + title[2])
        for (tk, kw_, kh), (td, dw, dh) in zip(rows, descs):
            self.quad(tk, px + 20, y, kw_, kh, mvp)
            self.quad(td, px + 20 + kw, y, dw, dh, mvp)
            y += kh + 4

    def _delete_textures(self) -> None:
        if self._textures:
            self.GL.glDeleteTextures(len(self._textures), [v[0] for v in self._textures.values()])
        self._textures = {}

    def release(self) -> None:
        if self.is_renderable:
            try:
                self._delete_textures()
            except gl_errors() as exc:
                log.debug("glDeleteTextures failed: %s", exc)
            self.geometry.release()
        super().release()
