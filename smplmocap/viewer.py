"""The interactive window: ``python -m smplmocap.viewer [ASF [AMC [MODEL]]]`` (or ``smplmocap view``).

With no arguments it plays the bundled CMU trial 07_05 on the bundled stand-in body. The drawing
is :mod:`smplmocap.render`'s :class:`~smplmocap.render.Scene`; this module adds the pygame
window, input, the HUD and the timing (play at the capture rate in real time, skipping frames
when drawing is slower; speed x0.125 to x8; loop).

Keys: Space play/pause; ``.``/Right next frame, ``,``/Left previous (Shift: 10 frames);
Home/End; ``[``/``]`` slower/faster; L loop; K ASF skeleton; J SMPL joints; M body mesh;
F follow camera; R reset camera; P screenshot; H or ? help; Esc/Q quit.
Mouse: left drag orbits, right drag or Shift+left drag pans, wheel zooms, the bottom slider scrubs.

Tests drive it through :class:`Viewer`: ``handle_event``, ``step(dt)``, ``tick()``, ``state``,
``screenshot(path)`` and ``run(max_frames)``.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import DisplayUnavailableError, MissingDependencyError, SmplmocapError
from .render import (
    STANDIN_CAPTION,
    DrawOptions,
    LoadedTrial,
    Scene,
    _cleanup_errors,
    follow_camera_distance,
    load_trial,
    ortho,
    prepare_scene,
    whole_motion_camera,
)

log = logging.getLogger(__name__)

SPEEDS = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)

HELP_LINES = (
    ("Space", "play / pause"),
    (". or Right", "next frame (Shift: +10)"),
    (", or Left", "previous frame (Shift: -10)"),
    ("Home / End", "first / last frame"),
    ("[ and ]", "slower / faster (x0.125 .. x8)"),
    ("L", "loop on / off"),
    ("K", "ASF skeleton overlay"),
    ("J", "SMPL joints overlay"),
    ("M", "body mesh on / off"),
    ("F", "follow camera on / off"),
    ("R", "reset camera"),
    ("P", "screenshot (PNG in the current folder)"),
    ("H or ?", "help overlay (this list)"),
    ("Esc or Q", "quit"),
    ("mouse", "left drag: orbit; right or Shift+left drag: pan; wheel: zoom"),
    ("slider", "click or drag the bar at the bottom to scrub"),
)

SLIDER_HEIGHT = 36  # pixels at the bottom of the window that belong to the slider


def _require_pygame():
    try:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame
    except ImportError as exc:
        raise MissingDependencyError(
            f"the viewer needs pygame and PyOpenGL ({exc}); install them with "
            "pip install 'smplmocap[viewer]'"
        ) from exc
    try:
        import OpenGL.GL  # noqa: F401
    except ImportError as exc:
        raise MissingDependencyError(
            f"the viewer needs PyOpenGL ({exc}); install it with pip install 'smplmocap[viewer]'"
        ) from exc
    return pygame


# --------------------------------------------------------------------------------------------
# playback timing and state (no pygame)
# --------------------------------------------------------------------------------------------


@dataclass
class ViewerState:
    """Everything the keys change. ``frame`` is the shown capture frame (0-based)."""

    frame: int = 0
    playing: bool = True
    speed: float = 1.0
    loop: bool = True
    show_mesh: bool = True
    show_skeleton: bool = False
    show_joints: bool = False
    follow: bool = False
    show_help: bool = False
    running: bool = True


class Playback:
    """Real-time playback clock in capture time.

    ``time`` (s) advances by ``dt * speed``; the shown frame is ``floor(time * fps)``, so when
    drawing is slower than the capture rate frames are skipped rather than the motion slowed.
    """

    def __init__(self, num_frames: int, fps: float) -> None:
        self.num_frames = max(1, int(num_frames))
        self.fps = float(fps)
        self.time = 0.0

    @property
    def duration(self) -> float:
        return self.num_frames / self.fps

    @property
    def frame(self) -> int:
        return int(min(max(math.floor(self.time * self.fps + 1e-6), 0), self.num_frames - 1))

    def seek(self, frame: int) -> int:
        f = int(min(max(int(frame), 0), self.num_frames - 1))
        self.time = f / self.fps
        return f

    def advance(self, dt: float, speed: float, loop: bool) -> bool:
        """Move on by ``dt`` wall seconds; returns False when playback stops at the end."""
        self.time += max(0.0, float(dt)) * float(speed)
        last = (self.num_frames - 1) / self.fps
        if self.time > last + 0.5 / self.fps:
            if loop and self.num_frames > 1:
                self.time = math.fmod(self.time, self.duration)
            else:
                self.time = last
                return False
        return True


# --------------------------------------------------------------------------------------------
# the window
# --------------------------------------------------------------------------------------------


class Viewer:
    """A pygame + OpenGL window playing a :class:`LoadedTrial`.

    size : initial (width, height); the window is resizable. hidden : create the window hidden
    (tests). The window opens in the constructor; call :meth:`run` or drive it with
    :meth:`handle_event` / :meth:`tick`, and :meth:`close` at the end.
    """

    def __init__(
        self,
        trial: LoadedTrial,
        *,
        size: tuple[int, int] = (1280, 720),
        speed: float = 1.0,
        loop: bool = True,
        start_frame: int = 0,
        hidden: bool = False,
    ) -> None:
        pygame = self.pygame = _require_pygame()
        self.trial = trial
        self.seq = trial.sequence
        # with no body (a skeleton the joint map cannot retarget) the skeleton is what there is
        self.state = ViewerState(speed=float(speed), loop=bool(loop),
                                 show_skeleton=not self.seq.has_body)  # fmt: skip
        self.playback = Playback(self.seq.num_frames, self.seq.fps)
        self.state.frame = self.playback.seek(start_frame)
        self.render_fps = 0.0
        self._frame_times: list[float] = []
        self._drag: str | None = None
        self._last_mouse = (0, 0)
        self._uploaded = -1
        self._hud_cache: dict[str, tuple[int, int, int]] = {}
        self._closed = False
        try:
            pygame.display.init()
            pygame.font.init()
        except pygame.error as exc:
            raise DisplayUnavailableError(
                f"cannot open a window ({exc}); is there a display? For video without a display "
                "use: smplmocap render ASF AMC -o out.mp4"
            ) from exc
        driver = pygame.display.get_driver()
        if driver in ("offscreen", "dummy") and not os.environ.get("SDL_VIDEODRIVER"):
            # SDL falls back to an invisible window when there is no display: say so instead
            pygame.display.quit()
            raise DisplayUnavailableError(
                "no display to open a window on (DISPLAY / WAYLAND_DISPLAY not set); for video "
                "without a display use: smplmocap render ASF AMC -o out.mp4"
            )
        self._open_window(size, hidden)
        from OpenGL import GL

        self.GL = GL
        renderer = (GL.glGetString(GL.GL_RENDERER) or b"").decode("ascii", "replace")
        #: software rasterisers (Mesa llvmpipe under Xvfb) draw ~3x faster without multisampling;
        #: screenshots still use it (see read_image)
        self.software_gl = any(k in renderer.lower() for k in ("llvmpipe", "softpipe", "swiftshader"))
        self.multisample = not self.software_gl
        self._set_multisample(self.multisample)
        self.scene = Scene(self.seq.faces, self.seq.poser.num_vertices if self.seq.poser else 0)
        prepare_scene(self.scene, self.seq)
        self.font = pygame.font.Font(None, 22)
        self.font_small = pygame.font.Font(None, 20)
        self.targets = self.seq.follow_targets()
        self.reset_camera()
        self._last_tick = time.perf_counter()

    # -- window ----------------------------------------------------------------------------
    def _open_window(self, size: tuple[int, int], hidden: bool) -> None:
        pygame = self.pygame
        flags = pygame.OPENGL | pygame.DOUBLEBUF | pygame.RESIZABLE
        if hidden:
            flags |= pygame.HIDDEN
        last_exc: Exception | None = None
        for samples in (4, 0):
            try:
                pygame.display.gl_set_attribute(pygame.GL_DEPTH_SIZE, 24)
                pygame.display.gl_set_attribute(pygame.GL_STENCIL_SIZE, 8)
                pygame.display.gl_set_attribute(pygame.GL_MULTISAMPLEBUFFERS, 1 if samples else 0)
                pygame.display.gl_set_attribute(pygame.GL_MULTISAMPLESAMPLES, samples)
                pygame.display.set_mode((int(size[0]), int(size[1])), flags)
                break
            except pygame.error as exc:
                last_exc = exc
        else:
            raise DisplayUnavailableError(
                f"cannot open an OpenGL window ({last_exc}); is there a display with OpenGL? "
                "For video without a display use: smplmocap render ASF AMC -o out.mp4"
            )
        pygame.display.set_caption(self.title)
        pygame.key.set_repeat(300, 40)

    @property
    def title(self) -> str:
        t = self.trial
        name = t.amc_name or f"{t.asf_name} (rest pose)"
        body = t.model_name if self.seq.has_body else "skeleton only"
        return f"smplmocap - {name} - {body}"

    @property
    def size(self) -> tuple[int, int]:
        w, h = self.pygame.display.get_window_size()
        return max(1, int(w)), max(1, int(h))

    def reset_camera(self) -> None:
        w, h = self.size
        self.camera = whole_motion_camera(self.seq, w / h)
        self._home = self.camera.copy()
        if self.state.follow:
            self._apply_follow()

    def _apply_follow(self) -> None:
        w, h = self.size
        self.camera.target = self.targets[self.state.frame].copy()
        if not getattr(self, "_follow_zoomed", False):
            self.camera.distance = follow_camera_distance(self.seq, w / h, self.camera.yaw)
            self._follow_zoomed = True

    # -- input -----------------------------------------------------------------------------
    def seek(self, frame: int) -> None:
        self.state.frame = self.playback.seek(frame)

    def handle_event(self, event: Any) -> None:
        """Apply one pygame event to the state and the camera."""
        pg = self.pygame
        st = self.state
        if event.type == pg.QUIT:
            st.running = False
        elif event.type == pg.KEYDOWN:
            self._key(event)
        elif event.type == pg.MOUSEBUTTONDOWN:
            _, h = self.size
            x, y = event.pos
            mods = getattr(event, "mod", None)  # posted events may carry it; else the keyboard's
            shift = bool((pg.key.get_mods() if mods is None else mods) & pg.KMOD_SHIFT)
            if event.button == 1 and y >= h - SLIDER_HEIGHT:
                self._drag = "scrub"
                self._scrub(x)
            elif event.button == 1:
                self._drag = "pan" if shift else "orbit"
            elif event.button == 3:
                self._drag = "pan"
            self._last_mouse = (x, y)
        elif event.type == pg.MOUSEBUTTONUP:
            self._drag = None
        elif event.type == pg.MOUSEMOTION:
            x, y = event.pos
            dx, dy = x - self._last_mouse[0], y - self._last_mouse[1]
            self._last_mouse = (x, y)
            _, h = self.size
            if self._drag == "scrub":
                self._scrub(x)
            elif self._drag == "orbit":
                self.camera.orbit(-dx * 0.008, dy * 0.008)
            elif self._drag == "pan":
                self.camera.pan(dx / h, dy / h)
        elif event.type == pg.MOUSEWHEEL:
            self.camera.zoom(0.9 ** float(event.y))

    def _scrub(self, x: float) -> None:
        w, _ = self.size
        x0, x1 = 16, w - 16
        u = min(max((x - x0) / max(x1 - x0, 1), 0.0), 1.0)
        self.seek(round(u * (self.seq.num_frames - 1)))

    def _key(self, event: Any) -> None:
        pg = self.pygame
        st = self.state
        key = event.key
        uni = getattr(event, "unicode", "") or ""
        mod = getattr(event, "mod", 0)
        shift = bool(mod & pg.KMOD_SHIFT)
        step = 10 if shift else 1
        if key in (pg.K_ESCAPE, pg.K_q):
            st.running = False
        elif key == pg.K_SPACE:
            st.playing = not st.playing
            if st.playing and not st.loop and st.frame >= self.seq.num_frames - 1:
                self.seek(0)
        elif key in (pg.K_PERIOD, pg.K_RIGHT) or uni == ">":
            st.playing = False
            self.seek(st.frame + step)
        elif key in (pg.K_COMMA, pg.K_LEFT) or uni == "<":
            st.playing = False
            self.seek(st.frame - step)
        elif key == pg.K_HOME:
            self.seek(0)
        elif key == pg.K_END:
            self.seek(self.seq.num_frames - 1)
        elif key == pg.K_LEFTBRACKET or uni == "[":
            st.speed = max(s for s in SPEEDS if s < st.speed) if st.speed > SPEEDS[0] else SPEEDS[0]
        elif key == pg.K_RIGHTBRACKET or uni == "]":
            st.speed = min(s for s in SPEEDS if s > st.speed) if st.speed < SPEEDS[-1] else SPEEDS[-1]
        elif uni == "?" or (key == pg.K_SLASH and shift) or key == pg.K_h:
            st.show_help = not st.show_help
        elif key == pg.K_l:
            st.loop = not st.loop
        elif key == pg.K_k:
            st.show_skeleton = not st.show_skeleton
        elif key == pg.K_j:
            st.show_joints = not st.show_joints
        elif key == pg.K_m:
            st.show_mesh = not st.show_mesh
        elif key == pg.K_f:
            st.follow = not st.follow
            if st.follow:
                self._follow_zoomed = False
                self._apply_follow()
            else:
                self.camera.target = self._home.target.copy()
                self.camera.distance = self._home.distance
        elif key == pg.K_r:
            self._follow_zoomed = False
            self.reset_camera()
        elif key == pg.K_p:
            path = self.screenshot()
            print(f"screenshot saved: {path}", flush=True)

    # -- time ------------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance playback by ``dt`` wall-clock seconds (no drawing)."""
        st = self.state
        if st.playing:
            if not self.playback.advance(dt, st.speed, st.loop):
                st.playing = False
            st.frame = self.playback.frame
        if st.follow:
            self.camera.target = self.targets[st.frame].copy()

    def tick(self, dt: float | None = None) -> None:
        """Process queued events, advance by ``dt`` (default: the wall time since the last
        tick), draw and show one frame."""
        now = time.perf_counter()
        if dt is None:
            dt = now - self._last_tick
        self._last_tick = now
        for event in self.pygame.event.get():
            self.handle_event(event)
        if not self.state.running:
            return
        self.step(dt)
        self.draw()
        self.pygame.display.flip()
        done = time.perf_counter()
        self._frame_times.append(done)
        self._frame_times = [t for t in self._frame_times if done - t < 1.0]
        if len(self._frame_times) > 1:
            self.render_fps = (len(self._frame_times) - 1) / (
                self._frame_times[-1] - self._frame_times[0]
            )

    def run(self, max_frames: int | None = None) -> int:
        """The main loop; returns 0 when the window is closed (or after ``max_frames`` draws)."""
        clock = self.pygame.time.Clock()
        n = 0
        self._last_tick = time.perf_counter()
        try:
            while self.state.running and (max_frames is None or n < max_frames):
                self.tick()
                n += 1
                clock.tick(240)
        finally:
            self.close()
        return 0

    # -- drawing ---------------------------------------------------------------------------
    def draw(self, *, hud: bool = True) -> None:
        """Draw the current frame into the back buffer."""
        st = self.state
        w, h = self.size
        fd = self.seq.frame(st.frame)
        if fd.vertices is not None and fd.normals is not None and self._uploaded != st.frame:
            self.scene.update_body(fd.vertices, fd.normals)
            self._uploaded = st.frame
        opts = DrawOptions(
            show_mesh=st.show_mesh, show_skeleton=st.show_skeleton, show_joints=st.show_joints
        )
        GL = self.GL
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        self.scene.draw(
            self.camera, w, h, fd, opts,
            skeleton_parents=self.seq.skeleton_parents,
            joint_parents=self.seq.poser.parents if self.seq.poser else None,
        )  # fmt: skip
        if hud:
            self._draw_hud(w, h)

    def hud_lines(self) -> list[str]:
        """The HUD text (top left), also used by tests."""
        st, seq, t = self.state, self.seq, self.trial
        files = " | ".join(x for x in (t.amc_name, t.asf_name) if x)
        body = t.model_name if seq.has_body else "skeleton only"
        if seq.has_body and seq.is_standin:
            body = STANDIN_CAPTION
        lines = [f"{files} | {body}"]
        flags = [] if st.playing else ["paused"]
        if st.loop:
            flags.append("loop")
        if st.follow:
            flags.append("follow")
        speed = f"x{st.speed:g}"
        fps = f"{self.render_fps:5.1f}" if self.render_fps > 0 else "--"
        lines.append(
            f"frame {st.frame + 1}/{seq.num_frames}   {st.frame / seq.fps:6.2f} s / "
            f"{seq.duration:.2f} s   speed {speed}   {fps} fps   "
            f"{' '.join(flags)}   (H: help)"
        )
        if t.message:  # wrapped: RetargetError messages list every missing bone
            import textwrap

            wrapped = textwrap.wrap(t.message, 110)
            lines += wrapped[:4] + (["..."] if len(wrapped) > 4 else [])
        return lines

    def _text_texture(self, text: str, font: Any, color=(25, 25, 30)) -> tuple[int, int, int]:
        """(texture id, width, height) of a rendered line, cached by text."""
        key = f"{id(font)}|{color}|{text}"
        hit = self._hud_cache.get(key)
        if hit is not None:
            return hit
        GL = self.GL
        surf = font.render(text, True, color)
        surf = surf.convert_alpha() if self.pygame.display.get_surface() else surf
        data = self.pygame.image.tobytes(surf, "RGBA", False)
        tw, th = surf.get_size()
        tex = int(GL.glGenTextures(1))
        GL.glBindTexture(GL.GL_TEXTURE_2D, tex)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_MAG_FILTER, GL.GL_LINEAR)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_WRAP_S, GL.GL_CLAMP_TO_EDGE)
        GL.glTexParameteri(GL.GL_TEXTURE_2D, GL.GL_TEXTURE_WRAP_T, GL.GL_CLAMP_TO_EDGE)
        GL.glPixelStorei(GL.GL_UNPACK_ALIGNMENT, 1)
        GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, GL.GL_RGBA, tw, th, 0, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE, data)
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)
        if len(self._hud_cache) > 200:  # bounded: drop everything, texts are cheap to redo
            GL.glDeleteTextures(len(self._hud_cache), [v[0] for v in self._hud_cache.values()])
            self._hud_cache.clear()
        self._hud_cache[key] = (tex, tw, th)
        return tex, tw, th

    def _draw_hud(self, w: int, h: int) -> None:
        GL = self.GL
        sc = self.scene
        mvp = ortho(0, w, h, 0)  # pixels, y down
        GL.glDisable(GL.GL_DEPTH_TEST)
        GL.glEnable(GL.GL_BLEND)
        GL.glBlendFunc(GL.GL_SRC_ALPHA, GL.GL_ONE_MINUS_SRC_ALPHA)
        lines = self.hud_lines()
        texs = [self._text_texture(s, self.font) for s in lines]
        panel_w = max(t[1] for t in texs) + 16
        panel_h = sum(t[2] + 2 for t in texs) + 10
        self._rect(0, 0, panel_w, panel_h, (1.0, 1.0, 1.0, 0.55), mvp)
        y = 6.0
        for tex, tw, th in texs:
            sc.draw_texture(tex, 8, y, tw, th, mvp)
            y += th + 2
        # slider
        x0, x1 = 16, w - 16
        ys = h - SLIDER_HEIGHT / 2
        self._rect(0, h - SLIDER_HEIGHT, w, SLIDER_HEIGHT, (1.0, 1.0, 1.0, 0.45), mvp)
        self._rect(x0, ys - 3, x1 - x0, 6, (0.55, 0.57, 0.62, 1.0), mvp)
        u = self.state.frame / max(self.seq.num_frames - 1, 1)
        xk = x0 + u * (x1 - x0)
        self._rect(x0, ys - 3, xk - x0, 6, (0.20, 0.35, 0.75, 1.0), mvp)
        self._rect(xk - 5, ys - 10, 10, 20, (0.12, 0.22, 0.55, 1.0), mvp)
        if self.state.show_help:
            rows = [self._text_texture(k, self.font_small, (255, 255, 255)) for k, _ in HELP_LINES]
            descs = [self._text_texture(d, self.font_small, (235, 235, 235)) for _, d in HELP_LINES]
            title = self._text_texture("smplmocap viewer keys", self.font, (255, 255, 255))
            kw = max(r[1] for r in rows) + 24
            pw = kw + max(d[1] for d in descs) + 40
            ph = sum(r[2] + 4 for r in rows) + title[2] + 36
            px, py = (w - pw) / 2, max(10.0, (h - ph) / 2)
            self._rect(px, py, pw, ph, (0.08, 0.09, 0.12, 0.82), mvp)
            sc.draw_texture(title[0], px + 20, py + 12, title[1], title[2], mvp)
            y = float(py + 20 + title[2])
            for (tk, kw_, kh), (td, dw, dh) in zip(rows, descs):
                sc.draw_texture(tk, px + 20, y, kw_, kh, mvp)
                sc.draw_texture(td, px + 20 + kw, y, dw, dh, mvp)
                y += kh + 4
        GL.glEnable(GL.GL_DEPTH_TEST)
        GL.glUseProgram(0)

    def _rect(self, x: float, y: float, w: float, h: float, rgba: Any, mvp: Any) -> None:
        pts = np.array([[x, y, 0], [x + w, y, 0], [x + w, y + h, 0], [x, y + h, 0]], np.float32)
        self.scene.draw_flat(self.GL.GL_TRIANGLE_FAN, pts, rgba, mvp)

    # -- output ----------------------------------------------------------------------------
    def _set_multisample(self, on: bool) -> None:
        GL = self.GL
        try:
            (GL.glEnable if on else GL.glDisable)(GL.GL_MULTISAMPLE)
        except _cleanup_errors() as exc:  # no multisample buffers: nothing to switch
            log.debug("GL_MULTISAMPLE: %s", exc)

    def read_image(self, *, hud: bool = True) -> np.ndarray:
        """Draw the current frame (antialiased) and read it back: (H, W, 3) uint8, top row first."""
        self._set_multisample(True)
        try:
            self.draw(hud=hud)
        finally:
            self._set_multisample(self.multisample)
        GL = self.GL
        GL.glReadBuffer(GL.GL_BACK)
        w, h = self.size
        return self.scene.read_pixels(w, h)

    def screenshot(self, path: str | os.PathLike[str] | None = None, *, hud: bool = True,
                   overwrite: bool = False) -> Path:  # fmt: skip
        """Save the current view as PNG (written atomically) and return its path.

        path : default ``smplmocap-<amc>-YYYYmmdd-HHMMSS-f<frame>.png`` in the current folder.
        """
        from ._io import atomic_path

        if path is None:
            stem = Path(self.trial.amc_name or self.trial.asf_name or "view").stem
            stamp = time.strftime("%Y%m%d-%H%M%S")
            path = Path.cwd() / f"smplmocap-{stem}-{stamp}-f{self.state.frame + 1:05d}.png"
            n = 1
            while path.exists():
                path = path.with_name(f"{path.stem}-{n}.png")
                n += 1
        path = Path(path)
        img = self.read_image(hud=hud)
        surf = self.pygame.image.frombuffer(img.tobytes(), (img.shape[1], img.shape[0]), "RGB")
        with atomic_path(path, overwrite=overwrite) as tmp:
            self.pygame.image.save(surf, str(tmp))
        return path

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            if self._hud_cache:
                self.GL.glDeleteTextures(len(self._hud_cache), [v[0] for v in self._hud_cache.values()])
            self.scene.release()
        except _cleanup_errors() as exc:
            log.debug("GL clean-up failed: %s", exc)
        self.pygame.display.quit()


# --------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if w < 64 or h < 64:
        raise argparse.ArgumentTypeError(f"window size {w}x{h} is too small")
    return w, h


def _speed(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if v not in SPEEDS:
        raise argparse.ArgumentTypeError(f"speed must be one of {', '.join(f'{s:g}' for s in SPEEDS)}")
    return v


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The viewer's arguments (shared by ``python -m smplmocap.viewer`` and ``smplmocap view``)."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = "keys and mouse:\n" + "\n".join(f"  {k:<12} {d}" for k, d in HELP_LINES)
    parser.add_argument("asf", nargs="?", help="ASF skeleton (default: bundled CMU 07)")
    parser.add_argument("amc", nargs="?", help="AMC motion (default: bundled 07_05; omit: rest pose)")
    parser.add_argument("model", nargs="?", help="SMPL model .pkl/.npz (default: bundled stand-in body)")
    parser.add_argument("--fps", type=float, default=None, help="capture frame rate (default 120)")
    parser.add_argument("--speed", type=_speed, default=1.0,
                        help="playback speed: 0.125, 0.25, 0.5, 1, 2, 4 or 8")  # fmt: skip
    parser.add_argument("--no-loop", action="store_true", help="stop at the last frame")
    parser.add_argument("--size", type=_size, default=(1280, 720), help="window size WxH")
    parser.add_argument("--frame", type=int, default=0, help="start at this frame (0-based)")
    parser.add_argument("--paused", action="store_true", help="start paused")
    parser.add_argument("--skeleton", action="store_true", help="start with the ASF skeleton shown")
    parser.add_argument("--follow", action="store_true", help="start with the follow camera")
    parser.add_argument("--screenshot", metavar="PNG", help="save one screenshot and exit")
    parser.add_argument("--max-frames", type=int, default=None, help=argparse.SUPPRESS)


def run(args: argparse.Namespace) -> int:
    """Open the window for parsed arguments; returns the exit code."""
    _require_pygame()  # say what to install before spending time loading the trial
    if args.amc is None and args.asf is not None and Path(args.asf).suffix.lower() == ".amc":
        raise SmplmocapError(f"{args.asf}: an AMC motion needs its ASF skeleton first: ASF AMC [MODEL]")
    trial = load_trial(args.asf, args.amc, args.model, fps=args.fps)
    if trial.message:
        print(f"smplmocap view: {trial.message}", file=sys.stderr)
    viewer = Viewer(trial, size=args.size, speed=args.speed, loop=not args.no_loop,
                    start_frame=args.frame)  # fmt: skip
    viewer.state.playing = not args.paused and not args.screenshot
    viewer.state.show_skeleton = bool(args.skeleton) or not trial.sequence.has_body
    if args.follow:
        viewer.state.follow = True
        viewer._follow_zoomed = False
        viewer._apply_follow()
    if args.screenshot:
        try:
            viewer.tick(0.0)
            path = viewer.screenshot(args.screenshot, overwrite=True)
            print(f"screenshot saved: {path}")
        finally:
            viewer.close()
        return 0
    return viewer.run(max_frames=args.max_frames)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m smplmocap.viewer [ASF [AMC [MODEL]]]``; returns the exit code."""
    parser = argparse.ArgumentParser(
        prog="python -m smplmocap.viewer",
        description="Play an ASF/AMC trial as an SMPL body (no arguments: the bundled CMU 07_05 walk).",
    )
    add_arguments(parser)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    logging.basicConfig(level=logging.WARNING, format="smplmocap: %(levelname)s: %(message)s")
    try:
        return run(args)
    except KeyboardInterrupt:
        return 130
    except (SmplmocapError, FileNotFoundError, IsADirectoryError, PermissionError, ValueError) as exc:
        print(f"smplmocap view: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
