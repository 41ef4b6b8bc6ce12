"""Capture glitches: bones that turn faster than a body can, found and repaired in the source.

Optical capture sometimes swaps or loses markers for a few frames, and the solver then turns a
bone (mostly hands and thumbs) by 100-180 degrees within one frame and back a few frames later.
Nothing physical turns that fast: the default limit is 90 degrees in one 120 Hz frame
(:data:`SPEED_LIMIT`, 10,800 degrees per second), scaled to the capture's rate.

- :func:`bone_turns`     (F-1, B) degrees each bone turns between neighbouring frames, relative
  to its parent (the root: in the world), from forward kinematics.
- :func:`find_glitches`  :class:`Glitch` spans per bone: the frames between a too-fast turn away
  and the too-fast turn back (a lone too-fast turn marks its one frame).
- :func:`by_bone` / :func:`glitch_table`  them grouped per bone, as lines of text.
- :func:`despike`        the motion with every glitch span replaced by the slerp between the
  clean frames around it, in the file's own channels, and what was changed.

Both work on a :class:`~smplmocap.capture.mocap.Capture`, any reader's (an ``asf_amc.Motion`` is taken
too). Frames are 0-based indices into the capture (``capture.frame_numbers`` holds the file's
numbers).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from .fk import forward_kinematics
from .mocap import Capture, FKResult, as_capture

__all__ = [
    "SPEED_LIMIT",
    "Glitch",
    "bone_turns",
    "by_bone",
    "despike",
    "find_glitches",
    "glitch_table",
    "limit_per_frame",
]

log = logging.getLogger(__name__)

#: degrees per second no bone turns faster than relative to its parent (90 per 120 Hz frame)
SPEED_LIMIT: float = 90.0 * 120.0
#: seconds: too-fast turns this close together belong to one glitch (the frames between are bad)
MAX_SPAN: float = 0.25


@dataclass(frozen=True)
class Glitch:
    """One glitch of one bone: frames ``first``..``last`` (0-based, inclusive) are bad.

    peak : degrees turned in the fastest frame-to-frame step that marks it.
    """

    bone: str
    first: int
    last: int
    peak: float

    @property
    def frames(self) -> int:
        return self.last - self.first + 1

    def __str__(self) -> str:
        span = f"frame {self.first}" if self.first == self.last else f"frames {self.first}-{self.last}"
        return f"{self.bone}: {span} ({self.peak:.0f} deg in one frame)"


def limit_per_frame(fps: float, speed: float = SPEED_LIMIT) -> float:
    """Degrees a bone may turn between two frames at ``fps``. Above 180 (below 60 Hz at the
    default speed) nothing can be told from a real turn, and nothing is flagged."""
    return speed / float(fps)


def bone_turns(fk, parents) -> NDArray[np.float64]:
    """(F-1, B) degrees each bone turns between neighbouring frames relative to its parent (a
    root: in the world). fk : an ``FKResult`` (glob_rotmats (F, B, 3, 3)); parents : (B,)."""
    W = np.asarray(fk.glob_rotmats, np.float64)
    par = np.asarray(parents)
    F, B = W.shape[:2]
    if F < 2:
        return np.zeros((0, B))
    rel = W.copy()
    kids = np.flatnonzero(par >= 0)
    rel[:, kids] = np.einsum("fbji,fbjk->fbik", W[:, par[kids]], W[:, kids])  # W_p^T W_b
    q = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_quat().reshape(F, B, 4)
    dots = np.abs(np.sum(q[1:] * q[:-1], axis=-1))
    return np.degrees(2.0 * np.arccos(np.clip(dots, 0.0, 1.0)))


def _spans(fast: NDArray[np.bool_], gap: int) -> list[tuple[int, int, int, int]]:
    """(first bad frame, last bad frame, first step, last step) per cluster of too-fast steps
    (step s goes from frame s to s + 1)."""
    steps = np.flatnonzero(fast)
    if steps.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(steps) > gap)
    out = []
    for a, b in zip(np.r_[0, breaks + 1], np.r_[breaks, steps.size - 1]):
        s0, s1 = int(steps[a]), int(steps[b])
        out.append((s0 + 1, max(s1, s0 + 1), s0, s1))  # a lone step: its far frame
    return out


def find_glitches(
    capture: Any, *args: Any, fk: FKResult | None = None, speed: float = SPEED_LIMIT
) -> tuple[Glitch, ...]:
    """Glitches of every joint of ``capture`` (a :class:`~smplmocap.capture.mocap.Capture`, any
    reader's), sorted by joint then frame. speed : degrees per second a joint may turn relative
    to its parent (:data:`SPEED_LIMIT`); fk : the capture's ``FKResult`` if already computed.
    The older form ``find_glitches(skeleton, motion)`` is accepted too."""
    capture = as_capture(args[0] if args else capture)
    if fk is None:
        fk = forward_kinematics(capture)
    rig = capture.rig
    turns = bone_turns(fk, rig.parents)  # (F-1, B)
    F = turns.shape[0] + 1
    limit = limit_per_frame(capture.fps, speed)
    gap = max(1, math.ceil(MAX_SPAN * capture.fps))
    found = []
    for b in np.flatnonzero((turns > limit).any(axis=0)):
        for first, last, s0, s1 in _spans(turns[:, b] > limit, gap):
            peak = float(turns[s0 : s1 + 1, b].max())
            found.append(Glitch(rig.names[b], first, min(last, F - 1), peak))
    return tuple(found)


def by_bone(glitches) -> dict[str, tuple[Glitch, ...]]:
    """The glitches grouped per bone, in the order the bones first appear."""
    out: dict[str, list[Glitch]] = {}
    for g in glitches:
        out.setdefault(g.bone, []).append(g)
    return {bone: tuple(gs) for bone, gs in out.items()}


def glitch_table(glitches, frame_numbers=None) -> list[str]:
    """One line per bone: ``lhand: frames 127-131 (174 deg), 660 (168 deg)``; frame numbers as
    in the file when ``frame_numbers`` ((F,) ints) is given, else 0-based indices."""
    def span(g: Glitch) -> str:
        a, b = (g.first, g.last) if frame_numbers is None else (
            int(frame_numbers[g.first]), int(frame_numbers[g.last]))  # fmt: skip
        return f"{a}" if a == b else f"{a}-{b}"

    return [f"{bone}: {', '.join(f'{span(g)} ({g.peak:.0f} deg)' for g in gs)}"
            for bone, gs in by_bone(glitches).items()]  # fmt: skip


# -------------------------------------------------------------------------------- repair


def despike(
    motion: Any, glitches: tuple[Glitch, ...] | None = None, *, speed: float = SPEED_LIMIT
) -> tuple[Capture, tuple[Glitch, ...]]:
    """``(repaired capture, glitches repaired)``: every glitch span of a joint replaced by the
    interpolation between the clean frames just before and after it (a span at either end of
    the trial holds the one clean neighbour). motion : a :class:`~smplmocap.capture.mocap.Capture` (an
    ``asf_amc.Motion`` is taken too, and comes back as its capture).

    The bone's own channels are rewritten: a bone with three rotation channels gets the slerp
    of its rotation turned back into its Euler angles (each the equivalent nearest the linear
    blend, so that unwrapped angles stay unwrapped); one or two rotation channels, translation
    and length channels are blended linearly (for rotation angles, the shorter way round).
    glitches : default :func:`find_glitches` of the motion.
    """
    capture = as_capture(motion)
    rig = capture.rig
    if glitches is None:
        glitches = find_glitches(capture, speed=speed)
    if not glitches:
        return capture, ()
    motion = capture
    ch = np.array(motion.channels, dtype=np.float64, copy=True)  # (F, C)
    F = ch.shape[0]
    full = 360.0 if motion.angle_unit == "deg" else 2.0 * math.pi
    for g in glitches:
        b = rig.index(g.bone)
        sl = rig.channel_slices[b]
        lo, hi = g.first - 1, g.last + 1
        if lo < 0 and hi >= F:
            continue  # no clean frame at all
        lo, hi = (hi if lo < 0 else lo), (lo if hi >= F else hi)
        frames = np.arange(g.first, g.last + 1)
        w = (frames - lo) / (hi - lo) if hi != lo else np.zeros(len(frames))  # (n,)
        a, z = ch[lo, sl], ch[hi, sl]
        dof = rig.channels[b]
        is_rot = np.array([d.startswith("r") for d in dof])
        cols = np.flatnonzero(is_rot)
        order = "".join(dof[i][1] for i in cols)  # "rx rz" -> "xz": fixed axes, listed first
        delta = z - a
        delta[is_rot] = (delta[is_rot] + full / 2) % full - full / 2  # the shorter way round
        blend = a[None] + w[:, None] * delta[None]  # (n, dof)
        if len(cols) == 3 and hi != lo:
            deg = motion.angle_unit == "deg"
            ends = Rotation.from_euler(order.lower(), np.stack([a[cols], z[cols]]), degrees=deg)
            eul = Slerp([0.0, 1.0], ends)(w).as_euler(order.lower(), degrees=deg)  # (n, 3)
            near = blend[:, cols]
            blend[:, cols] = eul + full * np.round((near - eul) / full)
        ch[frames, sl] = blend
    n = sum(g.frames for g in glitches)
    log.info("despike: replaced %d frame(s) in %d glitch(es) of %d bone(s)", n, len(glitches),
             len({g.bone for g in glitches}))  # fmt: skip
    return capture.with_channels(ch), tuple(glitches)
