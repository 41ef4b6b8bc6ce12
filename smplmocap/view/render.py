"""Headless rendering: a motion drawn offscreen (EGL) into images, for notebooks and videos.

The public face of drawing without a window::

    frames = smplmocap.render_frames(smpl, size=(640, 360), fps=30, frames="0:240")
    with smplmocap.render_frames(smpl, lazy=True) as stream:   # long trials, one frame at a time
        for img in stream: ...

It ties the layers together: the frames and cameras come from :mod:`smplmocap.view.scene` (no GL),
the drawing from :class:`smplmocap.view.gl.renderer.SceneRenderer`, the context from
:class:`smplmocap.view.gl.offscreen.OffscreenContext`. It loads no data: pass an ``SMPLMotion`` (and
its model), or a :class:`~smplmocap.view.scene.MotionSequence` (``MotionSequence.from_trial``).
"""

from __future__ import annotations

import logging
import math
import weakref
from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frames import parse_frames as parse
from .._optional import require
from ..errors import RenderError
from .gl.offscreen import OffscreenContext
from .gl.renderer import SceneRenderer
from .scene import STANDIN_CAPTION, DrawOptions, MotionSequence, check_rate, render_cameras

log = logging.getLogger(__name__)

__all__ = [
    "MAX_OUTPUT_FRAMES",
    "FrameStream",
    "RenderError",
    "iter_frames",
    "output_frame_indices",
    "parse_frames",
    "render_frames",
]

#: Most frames one render may make: 100,000 is 55 minutes at 30 fps, far beyond a capture trial
#: (CMU's last a few minutes), and exactly what the PNG frames' five-digit names can number. A
#: larger count comes from a mistaken rate (``--out-fps 1e9``, a capture rate of ``1e-9``) and is
#: refused before anything is drawn or allocated.
MAX_OUTPUT_FRAMES = 100_000


def parse_frames(spec: str | None) -> slice:
    """``"START:STOP[:STEP]"`` (capture frames, Python slice rules, parts may be empty) -> slice.

    The exporters' parser (:func:`smplmocap._frames.parse_frames`, apart from the exporters:
    the drawing modules never import them, tests/test_render.py); errors are
    :class:`~smplmocap.export.ExportError` (a ``ValueError``) naming ``--frames``.
    """
    return parse(spec, name="--frames")


def output_frame_indices(
    num_frames: int, capture_fps: float, out_fps: float | None, frames: slice | None = None
) -> NDArray[np.int64]:
    """Capture frame index of every output frame.

    Without a STEP in ``frames``, capture time is resampled to ``out_fps``: output frame k shows
    time t_k = t_start + k / out_fps, i.e. capture frame start + round(k * capture_fps / out_fps),
    for every t_k before the stop frame. With a STEP, every STEP-th capture frame is taken.

    Rates must be finite and above 0, and at most :data:`MAX_OUTPUT_FRAMES` may come out;
    otherwise :class:`~smplmocap.errors.RenderError`, before anything is allocated.
    """
    capture_fps = check_rate(capture_fps, "capture frame rate")
    if out_fps is not None:
        out_fps = check_rate(out_fps, "output frame rate")
    sl = frames if frames is not None else slice(None)
    start, stop, step = sl.indices(num_frames)
    if sl.step is not None or out_fps is None:
        _check_count(len(range(start, stop, step)), "the selected capture frames")
        return np.arange(start, stop, step, dtype=np.int64)
    if stop <= start:
        return np.zeros(0, np.int64)
    exact = (stop - start) * out_fps / capture_fps  # a float, maybe huge or inf; never allocated
    how = f"{stop - start} capture frames at {capture_fps:g} Hz resampled to {out_fps:g} fps"
    _check_count(exact, how)
    ratio = capture_fps / out_fps
    count = max(1, math.ceil((stop - start) / ratio - 1e-9))  # t_0 = t_start is always shown
    idx = start + np.round(np.arange(count) * ratio).astype(np.int64)
    return idx[idx < stop]


def _check_count(count: float, how: str) -> None:
    if count > MAX_OUTPUT_FRAMES:
        raise RenderError(
            f"{how} would make {count:.4g} output frames, more than the limit "
            f"of {MAX_OUTPUT_FRAMES:,}; lower the output rate, check the capture rate, or select fewer frames"
        )


def _caption(images: NDArray[np.uint8], text: str) -> NDArray[np.uint8]:
    """Burn ``text`` into the bottom-left corner of an (H, W, 3) image (PIL, comes with imageio)."""
    # Pillow comes with imageio
    Image = require("PIL.Image", "render", why="captions", package="Pillow")
    ImageDraw = require("PIL.ImageDraw", "render", why="captions", package="Pillow")
    ImageFont = require("PIL.ImageFont", "render", why="captions", package="Pillow")
    h = images.shape[0]
    size = max(12, h // 30)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # old Pillow
        font = ImageFont.load_default()
    im = Image.fromarray(images)
    d = ImageDraw.Draw(im)
    x, y = size // 2, h - size - size // 2
    d.text((x, y), text, fill=(40, 40, 40), font=font)
    return np.asarray(im)


class FrameStream(Iterator[NDArray[np.uint8]]):
    """Offscreen frames, one (H, W, 3) uint8 image per ``next()``; the EGL context is made at the
    first frame and released by :meth:`close` (or the ``with`` block, or the last frame).

    A stream dropped unclosed is closed when it is garbage collected or, at the latest, when the
    interpreter exits, while GL clean-up can still run.
    """

    def __init__(
        self,
        seq: MotionSequence,
        frames: NDArray[np.int64],
        size: tuple[int, int],
        cameras: list[Any],
        options: DrawOptions,
        caption: str | None,
        samples: int,
    ) -> None:
        self.seq, self.frames, self.size = seq, frames, size
        self._cameras, self._options, self._caption, self._samples = cameras, options, caption, samples
        self._k = 0
        self._gl: dict[str, Any] = {}  # "ctx", "scene" once made; shared with the finalizer
        self._finalizer = weakref.finalize(self, _release_gl, self._gl)

    def __repr__(self) -> str:
        w, h = self.size
        return f"FrameStream({len(self)} frames, {w}x{h}, next={self._k})"

    def __len__(self) -> int:
        return int(self.frames.size)

    def __iter__(self) -> FrameStream:
        return self

    def __next__(self) -> NDArray[np.uint8]:
        if self._k >= self.frames.size or not self._finalizer.alive:
            self.close()
            raise StopIteration
        if not self._gl:
            self._open()
        ctx, scene = self._gl["ctx"], self._gl["scene"]
        w, h = self.size
        fd = self.seq.frame(int(self.frames[self._k]))
        ctx.begin()
        scene.draw(self._cameras[self._k], w, h, fd, self._options)
        img = ctx.read()
        self._k += 1
        if self._caption:
            img = _caption(img, self._caption)
        return img

    def _open(self) -> None:
        ctx = OffscreenContext(*self.size, samples=self._samples)
        self._gl["ctx"] = ctx
        try:
            self._gl["scene"] = SceneRenderer(self.seq).make_renderable()
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        """Release the GL resources and the context; later ``next()`` calls stop at once."""
        self._finalizer()

    def __enter__(self) -> FrameStream:  # noqa: PYI034
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _release_gl(gl: dict[str, Any]) -> None:
    scene, ctx = gl.pop("scene", None), gl.pop("ctx", None)
    if scene is not None:
        scene.release()
    if ctx is not None:
        ctx.close()


def iter_frames(
    smpl_motion: Any = None,
    model: Any = None,
    *,
    size: tuple[int, int] = (640, 480),
    fps: float | None = 30.0,
    frames: slice | str | None = None,
    camera: str = "orbit",
    skeleton: bool = False,
    skeleton_positions: Any = None,
    skeleton_parents: Any = None,
    joints: bool = False,
    caption: str | None = None,
    sequence: MotionSequence | None = None,
    samples: int = 4,
) -> FrameStream:
    """Render offscreen, one (H, W, 3) uint8 image at a time (for long trials).

    smpl_motion : :class:`~smplmocap.body.smpl_motion.SMPLMotion` (or None with skeleton positions).
    model : body model it was retargeted to; None = the bundled stand-in body.
    size : (width, height) pixels. fps : output frame rate; capture time is resampled to it
    (None: every capture frame). frames : capture-frame slice or ``"START:STOP[:STEP]"``.
    camera : ``"orbit"`` (turns around the whole motion), ``"follow"`` (tracks the body) or
    ``"fixed"`` (whole motion, still). skeleton / joints : draw the ASF skeleton / SMPL joints
    (skeleton needs ``skeleton_positions`` (F, B, 3) m and ``skeleton_parents`` (B,)).
    caption : text burned into every frame; default "stand-in body (not SMPL)" for the bundled
    body and nothing otherwise. sequence : a ready :class:`MotionSequence` instead of
    ``smpl_motion`` / ``model`` / skeleton positions.

    Returns a :class:`FrameStream`; close it (or use it in a ``with`` block) when stopping early.
    """
    if camera not in ("orbit", "follow", "fixed"):
        raise ValueError(f"camera must be 'orbit', 'follow' or 'fixed', not {camera!r}")
    seq = sequence or MotionSequence(
        smpl_motion, model, skeleton_positions=skeleton_positions, skeleton_parents=skeleton_parents
    )
    if skeleton and seq.skeleton_positions is None:
        raise ValueError(
            "skeleton=True needs skeleton_positions (F, B, 3) and skeleton_parents (B,), e.g. from "
            "smplmocap.forward_kinematics, or sequence=MotionSequence.from_trial(trial)"
        )
    if isinstance(frames, str):
        frames = parse_frames(frames)
    idx = output_frame_indices(seq.num_frames, seq.fps, fps, frames)
    if caption is None and seq.has_body and seq.is_standin:
        caption = STANDIN_CAPTION
    w, h = int(size[0]), int(size[1])
    if w < 16 or h < 16:
        raise ValueError(f"size {w}x{h} is too small")
    cameras = render_cameras(seq, idx, w / h, camera, fps or seq.fps)
    opts = DrawOptions(show_skeleton=skeleton, show_joints=joints)
    return FrameStream(seq, idx, (w, h), cameras, opts, caption, samples)


def render_frames(
    smpl_motion: Any = None, model: Any = None, *, lazy: bool = False, **kwargs: Any
) -> NDArray[np.uint8] | FrameStream:
    """Render a motion offscreen: (F, H, W, 3) uint8 images (or a :class:`FrameStream` with
    ``lazy=True``).

    For notebooks::

        frames = smplmocap.render_frames(smpl, size=(480, 360), fps=30, frames="0:240")

    Keyword arguments are those of :func:`iter_frames` (size, fps, frames, camera, skeleton,
    skeleton_positions, skeleton_parents, joints, caption, sequence). Long trials: pass
    ``lazy=True`` to get one frame at a time instead of holding F x H x W x 3 bytes.
    """
    stream = iter_frames(smpl_motion, model, **kwargs)
    if lazy:
        return stream
    with stream:
        imgs = list(stream)
    if not imgs:
        w, h = stream.size
        return np.zeros((0, int(h), int(w), 3), np.uint8)
    return np.stack(imgs)
