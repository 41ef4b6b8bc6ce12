"""The window's input and playback, with no GL and no window: keys and mouse change a
:class:`ViewerState` and a :class:`~smplmocap.view.scene.Camera`; :class:`Playback` is the clock.

:class:`Controls` takes pygame events (the pygame module is passed in, for its constants), so
it runs on posted events in tests. :func:`hud_lines` is the HUD's text.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .gl.hud import SLIDER_HEIGHT, SLIDER_MARGIN
from .scene import (
    STANDIN_CAPTION,
    Camera,
    MotionSequence,
    follow_camera_distance,
    whole_motion_camera,
)

__all__ = ["HELP_LINES", "SPEEDS", "Controls", "Playback", "ViewerState", "WindowSize", "hud_lines"]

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
    ("C", "foot contacts: a mark on the floor under each foot in contact"),
    ("F", "follow camera on / off"),
    ("R", "reset camera"),
    ("P", "screenshot (PNG in the current folder)"),
    ("H or ?", "help overlay (this list)"),
    ("Esc or Q", "quit"),
    ("mouse", "left drag: orbit; right or Shift+left drag: pan; wheel: zoom"),
    ("slider", "click or drag the bar at the bottom to scrub"),
)

#: what :meth:`Controls.handle_event` asks the window to do
SCREENSHOT = "screenshot"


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
    show_contacts: bool = False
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

    def __repr__(self) -> str:
        return f"Playback(frame {self.frame}/{self.num_frames} @ {self.fps:g} Hz)"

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


class WindowSize:
    """``WindowSize(pygame)()``: the open window's (width, height) in pixels, at least 1 each.
    The window hands one to :class:`Controls` (a callable here, so that the controls ask this
    module, not the window, for the size)."""

    def __init__(self, pygame: Any) -> None:
        self.pygame = pygame

    def __call__(self) -> tuple[int, int]:
        w, h = self.pygame.display.get_window_size()
        return max(1, int(w)), max(1, int(h))


class Controls:
    """Keys, mouse and time applied to a state, a playback clock and a camera.

    pygame : the pygame module (event types, key codes); seq : the sequence shown;
    size : returns the window's (width, height) in pixels (:class:`WindowSize`; tests pass
    their own).
    """

    def __init__(
        self,
        pygame: Any,
        seq: MotionSequence,
        size: Callable[[], tuple[int, int]],
        *,
        speed: float = 1.0,
        loop: bool = True,
        start_frame: int = 0,
    ) -> None:
        self.pygame = pygame
        self.seq = seq
        self.size = size
        # with no body (a skeleton the joint map cannot retarget) the skeleton is what there is
        self.state = ViewerState(speed=float(speed), loop=bool(loop), show_skeleton=not seq.has_body)
        self.playback = Playback(seq.num_frames, seq.fps)
        self.state.frame = self.playback.seek(start_frame)
        self.targets = seq.follow_targets()
        self._drag: str | None = None
        self._last_mouse = (0, 0)
        self._follow_zoomed = False
        self.reset_camera()

    # -- camera ----------------------------------------------------------------------------
    def reset_camera(self) -> None:
        """The whole-motion camera for the window's current aspect (and the follow zoom again)."""
        w, h = self.size()
        self._follow_zoomed = False
        self.camera: Camera = whole_motion_camera(self.seq, w / h)
        self._home = self.camera.copy()
        if self.state.follow:
            self._apply_follow()

    def _apply_follow(self) -> None:
        w, h = self.size()
        self.camera.target = self.targets[self.state.frame].copy()
        if not self._follow_zoomed:
            self.camera.distance = follow_camera_distance(self.seq, w / h, self.camera.yaw)
            self._follow_zoomed = True

    def set_follow(self, on: bool) -> None:
        """Follow the body (zoomed in on it) or go back to the whole-motion framing."""
        self.state.follow = bool(on)
        if on:
            self._follow_zoomed = False
            self._apply_follow()
        else:
            self.camera.target = self._home.target.copy()
            self.camera.distance = self._home.distance

    # -- input -----------------------------------------------------------------------------
    def seek(self, frame: int) -> None:
        self.state.frame = self.playback.seek(frame)

    def handle_event(self, event: Any) -> str | None:
        """Apply one pygame event; returns :data:`SCREENSHOT` when the window should save one."""
        pg = self.pygame
        st = self.state
        if event.type == pg.QUIT:
            st.running = False
        elif event.type == pg.KEYDOWN:
            return self._key(event)
        elif event.type == pg.MOUSEBUTTONDOWN:
            _, h = self.size()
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
            _, h = self.size()
            if self._drag == "scrub":
                self._scrub(x)
            elif self._drag == "orbit":
                self.camera.orbit(-dx * 0.008, dy * 0.008)
            elif self._drag == "pan":
                self.camera.pan(dx / h, dy / h)
        elif event.type == pg.MOUSEWHEEL:
            self.camera.zoom(0.9 ** float(event.y))
        return None

    def _scrub(self, x: float) -> None:
        w, _ = self.size()
        x0, x1 = SLIDER_MARGIN, w - SLIDER_MARGIN
        u = min(max((x - x0) / max(x1 - x0, 1), 0.0), 1.0)
        self.seek(round(u * (self.seq.num_frames - 1)))

    def _key(self, event: Any) -> str | None:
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
        elif key == pg.K_c:
            st.show_contacts = not st.show_contacts
        elif key == pg.K_f:
            self.set_follow(not st.follow)
        elif key == pg.K_r:
            self.reset_camera()
        elif key == pg.K_p:
            return SCREENSHOT
        return None

    # -- time ------------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance playback by ``dt`` wall-clock seconds."""
        st = self.state
        if st.playing:
            if not self.playback.advance(dt, st.speed, st.loop):
                st.playing = False
            st.frame = self.playback.frame
        if st.follow:
            self.camera.target = self.targets[st.frame].copy()


def hud_lines(
    state: ViewerState,
    seq: MotionSequence,
    *,
    asf_name: str | None,
    amc_name: str | None,
    model_name: str,
    message: str | None = None,
    render_fps: float = 0.0,
    feet: str | None = None,
    hands: str | None = None,
) -> list[str]:
    """The HUD text (top left): files and body, then frame, time, speed, drawing rate and
    flags, then the trial's feet figures (``feet``, a line), then (wrapped) why there is no
    body. hands : what an SMPL+H / SMPL-X body's fingers got (``"capture"``, ``"mean"`` ...)."""
    st = state
    files = " | ".join(x for x in (amc_name, asf_name) if x)
    body = model_name if seq.has_body else "skeleton only"
    if seq.has_body and seq.is_standin:
        body = STANDIN_CAPTION
    lines = [f"{files} | {body}" + (f" | hands: {hands}" if hands and seq.has_body else "")]
    flags = [] if st.playing else ["paused"]
    if st.loop:
        flags.append("loop")
    if st.follow:
        flags.append("follow")
    if st.show_contacts:
        flags.append("contacts")
    speed = f"x{st.speed:g}"
    fps = f"{render_fps:5.1f}" if render_fps > 0 else "--"
    lines.append(
        f"frame {st.frame + 1}/{seq.num_frames}   {st.frame / seq.fps:6.2f} s / "
        f"{seq.duration:.2f} s   speed {speed}   {fps} fps   "
        f"{' '.join(flags)}   (H: help)"
    )
    if feet:
        lines.append(feet)
    if message:  # wrapped: RetargetError messages list every missing bone
        wrapped = textwrap.wrap(message, 110)
        lines += wrapped[:4] + (["..."] if len(wrapped) > 4 else [])
    return lines
