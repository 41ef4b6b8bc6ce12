"""The pygame window that plays a trial: :class:`Viewer`.

It opens the window, feeds its events to :class:`~smplmocap.view.controls.Controls`, draws each frame
with :class:`~smplmocap.view.gl.renderer.SceneRenderer` and the :class:`~smplmocap.view.gl.hud.Hud`, and
keeps the timing (play at the capture rate in real time, skipping frames when drawing is slower;
speed x0.125 to x8; loop). Keys and mouse, and ``python -m smplmocap.viewer``: see
:mod:`smplmocap.viewer`, which re-exports this module's names; the command line is
:mod:`smplmocap.commands.view`, which imports the window from here (and nothing here imports
the command line).

Tests drive it through :class:`Viewer`: ``handle_event``, ``step(dt)``, ``tick()``, ``state``,
``screenshot(path)``, ``reset()`` and ``run(max_frames)``.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_path
from .._optional import require
from ..errors import DisplayUnavailableError
from ..retargeting.feet import trial_feet
from .controls import (
    HELP_LINES,
    SCREENSHOT,
    SPEEDS,
    Controls,
    Playback,
    ViewerState,
    WindowSize,
    hud_lines,
)
from .gl import gl_errors, read_pixels
from .gl.drawables import ContactMarks, View
from .gl.hud import Hud, PygameText
from .gl.renderer import SceneRenderer
from .scene import Camera, DrawOptions, MotionSequence

log = logging.getLogger(__name__)

__all__ = ["SPEEDS", "Playback", "Viewer", "ViewerState", "require_pygame"]


def require_pygame() -> Any:
    """The pygame module (PyOpenGL checked too), or MissingDependencyError naming the extra."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    pygame = require("pygame", "viewer", why="the viewer")
    require("OpenGL.GL", "viewer", why="the viewer", package="PyOpenGL")
    return pygame


class Viewer:
    """A pygame + OpenGL window playing a :class:`smplmocap.pipeline.Trial`.

    sequence : the trial's :class:`~smplmocap.view.scene.MotionSequence` when one is already made
    (default: made from the trial). size : initial (width, height); the window is resizable.
    hidden : create the window hidden. notify : called with a line for the user (the path of
    a screenshot taken with P); default: logged at INFO. The window opens in the constructor;
    call :meth:`run` or drive it with :meth:`handle_event` / :meth:`tick`, and :meth:`close`
    at the end.
    """

    def __init__(
        self,
        trial: Any,
        *,
        sequence: MotionSequence | None = None,
        size: tuple[int, int] = (1280, 720),
        speed: float = 1.0,
        loop: bool = True,
        start_frame: int = 0,
        hidden: bool = False,
        notify: Callable[[str], None] | None = None,
    ) -> None:
        pygame = self.pygame = require_pygame()
        self.trial = trial
        self.seq = sequence if sequence is not None else MotionSequence.from_trial(trial)
        self.notify = notify or log.info
        self.render_fps = 0.0
        self._frame_times: list[float] = []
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
        GL = require("OpenGL.GL", "viewer", why="the viewer", package="PyOpenGL")

        self.GL = GL
        renderer = (GL.glGetString(GL.GL_RENDERER) or b"").decode("ascii", "replace")
        #: software rasterisers (Mesa llvmpipe under Xvfb) draw several times faster without
        #: multisampling; screenshots still use it (see read_image)
        self.software_gl = any(k in renderer.lower() for k in ("llvmpipe", "softpipe", "swiftshader"))
        self.multisample = not self.software_gl
        self._set_multisample(self.multisample)
        self.scene = SceneRenderer(self.seq).make_renderable()
        self._fonts = {"normal": pygame.font.Font(None, 22), "small": pygame.font.Font(None, 20)}
        self.hud = Hud(PygameText(pygame, self._fonts), "smplmocap viewer keys")
        self.hud.make_renderable(GL, self.scene.programs)
        # the drawing modules load no capture code at import (tests/test_render.py): the
        # contacts come with the trial, computed only when a window opens on it
        self.feet = trial_feet(trial)  # the trial's contacts and figures, for C and the HUD
        self.contact_marks = ContactMarks()
        self.contact_marks.make_renderable(GL, self.scene.programs)
        self._window_size = WindowSize(pygame)
        self.controls = Controls(pygame, self.seq, self._window_size, speed=speed, loop=loop,
                                 start_frame=start_frame)  # fmt: skip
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
        return self._window_size()

    # -- state and input (the Controls') ---------------------------------------------------
    @property
    def state(self) -> ViewerState:
        return self.controls.state

    @property
    def camera(self) -> Camera:
        return self.controls.camera

    @property
    def playback(self) -> Playback:
        return self.controls.playback

    def reset(self, *, start_frame: int = 0) -> None:
        """Back to the starting state: fresh controls and camera, no queued events."""
        self.controls = Controls(self.pygame, self.seq, self._window_size, start_frame=start_frame)
        self.render_fps = 0.0
        self._frame_times = []
        self.pygame.event.clear()
        self._last_tick = time.perf_counter()

    def seek(self, frame: int) -> None:
        self.controls.seek(frame)

    def reset_camera(self) -> None:
        self.controls.reset_camera()

    def set_follow(self, on: bool) -> None:
        self.controls.set_follow(on)

    def handle_event(self, event: Any) -> None:
        """Apply one pygame event to the state and the camera (P saves a screenshot)."""
        if self.controls.handle_event(event) == SCREENSHOT:
            self.notify(f"screenshot saved: {self.screenshot()}")

    def step(self, dt: float) -> None:
        """Advance playback by ``dt`` wall-clock seconds (no drawing)."""
        self.controls.step(dt)

    # -- time ------------------------------------------------------------------------------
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
        opts = DrawOptions(
            show_mesh=st.show_mesh, show_skeleton=st.show_skeleton, show_joints=st.show_joints
        )
        GL = self.GL
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, 0)
        view = self.scene.draw(self.camera, w, h, fd, opts)
        if st.show_contacts and self.feet is not None:
            f = min(st.frame, self.feet.contacts.frames - 1)
            self.contact_marks.update(self.feet.centres[f], self.feet.contacts.contact[f], self.scene.floor.y)
            self.contact_marks.render(view)
        if hud:
            self.draw_hud(view)

    def draw_hud(self, view: View) -> None:
        """The HUD over what is drawn: text, slider, and the key list when asked for."""
        st = self.state
        self.hud.update(self.hud_lines(), st.frame / max(self.seq.num_frames - 1, 1),
                        HELP_LINES if st.show_help else None)  # fmt: skip
        self.hud.render(view)

    def hud_lines(self) -> list[str]:
        """The HUD text (top left)."""
        t = self.trial
        notes = [n for n in (t.message, *getattr(t, "notes", ()), *self.seq.notes) if n]
        return hud_lines(self.state, self.seq, asf_name=t.asf_name, amc_name=t.amc_name,
                         model_name=t.model_name, message="; ".join(dict.fromkeys(notes)) or None,
                         render_fps=self.render_fps,
                         feet=None if self.feet is None else self.feet.hud_line(),
                         hands=_hands_label(t))  # fmt: skip

    # -- output ----------------------------------------------------------------------------
    def _set_multisample(self, on: bool) -> None:
        GL = self.GL
        try:
            (GL.glEnable if on else GL.glDisable)(GL.GL_MULTISAMPLE)
        except gl_errors() as exc:  # no multisample buffers: nothing to switch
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
        return read_pixels(GL, w, h)

    def screenshot(self, path: str | os.PathLike[str] | None = None, *, hud: bool = True,
                   overwrite: bool = False) -> Path:  # fmt: skip
        """Save the current view as PNG (written atomically) and return its path.

        path : default ``smplmocap-<amc>-YYYYmmdd-HHMMSS-f<frame>.png`` in the current folder.
        """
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
            self.hud.release()
            self.contact_marks.release()
            self.scene.release()
        except gl_errors() as exc:
            log.debug("GL clean-up failed: %s", exc)
        self.pygame.display.quit()


def _hands_label(trial) -> str | None:
    """What the fingers of the trial's SMPL+H / SMPL-X body got (``SMPLMotion.extra["hands"]``),
    None for SMPL or without a retargeted body."""
    smpl = getattr(trial, "smpl", None)
    if smpl is None or getattr(getattr(smpl, "family", None), "name", "smpl") == "smpl":
        return None
    return getattr(smpl, "extra", {}).get("hands")
