"""The motion-capture model every reader fills and every stage reads: a tree at rest and channels.

Every capture format (Acclaim ASF/AMC, BVH, FBX next) has one reader into these types, and
everything downstream (the joint mapper, the imitator, the glitch finder, contacts, feet,
fidelity) reads them, never a format's own:

- :class:`Rig`      the tree: joint names, ``parents``, rest offsets and segments in metres, the
  per-joint axis rotation its channels turn about, and each joint's channel layout.
- :class:`Capture`  a rig, the per-frame channel values as in the file, the capture rate, and
  what the reader found out about the capture (its rest is a T-pose or not, its joints have
  axes or none, its names are an SMPL-family body's, the length unit and up axis detected).
- :class:`FKResult` a capture posed: world rotations, segment starts and ends, for every frame
  (:func:`smplmocap.capture.fk.forward_kinematics`, the fast batched path every format uses).

:func:`forward_kinematics` here poses a capture frame by frame with :mod:`smplmocap.geometry.kinematics`'
tree walk; it is the definition the fast path is tested against.

A joint of a rig is a segment: it starts at its joint and reaches the segment's end. Readers whose
joints are points (BVH) give each joint the segment to the child that continues its chain, and
every other child a fixed branch joint from there to where that child starts (see
:meth:`smplmocap.formats.bvh.BVH.to_capture`), so that every rig joint starts where its parent's
segment ends (``offsets[j] == segments[parent]``: :attr:`Rig.chained`).

Conventions (column vectors, ``R @ v``; world axes at rest, so every world rotation is the
identity in the rest pose):

- channels of joint ``j`` are named ``rx ry rz`` (angles about the joint's axes), ``tx ty tz``
  (translation) and ``l`` (segment length change), in the column order of the file;
- rotation channels are applied in their listed order about fixed axes: ``rx rz`` gives
  ``M = Rz Rx``. The joint's rotation relative to its parent is ``L_j = A_j M_j A_j^T`` with
  ``A_j = axes[j]``; its world rotation is ``W_j = W_parent L_j``;
- the joint's start is at ``start_parent + W_parent (offsets[j] + A_j t)`` with ``t`` the
  translation channels in metres; a root's start is ``offsets[root] + t`` (world axes);
- its segment ends at ``start_j + W_j segments[j]``. An ``l`` channel lengthens the segment by
  ``l`` metres and scales the offsets of the joint's children with it (Acclaim bones start where
  their parent's segment ends). Acclaim positions are the segment ends; BVH's are the starts.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry.kinematics import chain_positions, check_parents, compose_chain
from ..geometry.rotations import euler_to_rotmats

__all__ = [
    "CHANNELS",
    "Capture",
    "FKResult",
    "Rig",
    "as_capture",
    "forward_kinematics",
    "offsets_from_positions",
]

#: channel names a rig may use
CHANNELS = ("rx", "ry", "rz", "tx", "ty", "tz", "l")


def offsets_from_positions(positions: ArrayLike, parents: ArrayLike) -> NDArray[np.float64]:
    """(..., J, 3) offset of each joint from its parent (roots keep their position).

    positions : (..., J, 3) joint positions (rest joints of a body, say); parents : (J,).
    """
    pos = np.asarray(positions, dtype=np.float64)
    par = check_parents(parents)
    off = pos.copy()
    kids = np.flatnonzero(par >= 0)
    off[..., kids, :] = pos[..., kids, :] - pos[..., par[kids], :]
    return off


@dataclass(frozen=True, repr=False, eq=False)
class Rig:
    """A skeleton tree at rest (see the module docstring for how it moves).

    names : J joint names; parents : (J,) int64, -1 for a root, parents first.
    offsets : (J, 3) float64 metres, each joint's start relative to its parent's start (a root:
        its world position), parent's axes.
    segments : (J, 3) float64 metres, from each joint's start to its segment's end.
    axes : (J, 3, 3) float64, the rotation whose columns the joint's channels turn about
        (Acclaim's ``C``; identity in BVH).
    channels : per joint, its channel names in column order (see :data:`CHANNELS`).
    angle_unit : ``"deg"`` or ``"rad"``, of the rotation channel values.
    length_scale : metres per unit of the translation and length channel values.
    directions : (J, 3) float64, the unit direction of each segment at rest (zero for a segment
        of no length); default ``segments`` normalised (a reader that stores directions, as
        Acclaim does, gives its own).
    name, path : the skeleton's name and file, for messages.
    """

    names: tuple[str, ...]
    parents: NDArray[np.int64]
    offsets: NDArray[np.float64]
    segments: NDArray[np.float64]
    axes: NDArray[np.float64]
    channels: tuple[tuple[str, ...], ...]
    angle_unit: str = "deg"
    length_scale: float = 1.0
    directions: NDArray[np.float64] | None = None
    name: str = ""
    path: str | None = None
    _cache: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        par = check_parents(self.parents)
        j = len(par)
        if len(self.names) != j or len(self.channels) != j:
            raise ValueError(
                f"rig: {j} parents but {len(self.names)} names, {len(self.channels)} channel lists"
            )
        for name, shape in (("offsets", (j, 3)), ("segments", (j, 3)), ("axes", (j, 3, 3))):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            if arr.shape != shape:
                raise ValueError(f"rig {name} has shape {arr.shape}, expected {shape}")
            object.__setattr__(self, name, arr)
        for joint, chans in zip(self.names, self.channels):
            bad = [c for c in chans if c not in CHANNELS] or len(set(chans)) != len(chans)
            if bad:
                raise ValueError(
                    f"rig joint {joint!r}: channels {chans} (expected distinct {' '.join(CHANNELS)})"
                )
        if self.angle_unit not in ("deg", "rad"):
            raise ValueError(f"rig angle_unit {self.angle_unit!r}, expected 'deg' or 'rad'")
        object.__setattr__(self, "parents", par)
        if self.directions is None:
            n = np.linalg.norm(self.segments, axis=1, keepdims=True)
            d = np.divide(self.segments, n, out=np.zeros_like(self.segments), where=n > 0)
        else:
            d = np.asarray(self.directions, dtype=np.float64)
            if d.shape != (j, 3):
                raise ValueError(f"rig directions has shape {d.shape}, expected {(j, 3)}")
        object.__setattr__(self, "directions", d)

    @property
    def num_channels(self) -> int:
        return sum(len(c) for c in self.channels)

    @property
    def scale(self) -> float:
        """Metres per file length unit (:attr:`length_scale`)."""
        return float(self.length_scale)

    @property
    def lengths(self) -> NDArray[np.float64]:
        """(J,) metres, each segment's rest length."""
        return np.linalg.norm(self.segments, axis=1)

    @property
    def chained(self) -> bool:
        """Whether every joint starts where its parent's segment ends (Acclaim bones; a BVH's
        segment rig)."""
        kids = np.flatnonzero(self.parents >= 0)
        return bool(np.array_equal(self.offsets[kids], self.segments[self.parents[kids]]))

    @property
    def channel_slices(self) -> tuple[slice, ...]:
        """Columns of :attr:`Capture.channels` for each joint."""
        offs = np.cumsum([0] + [len(c) for c in self.channels])
        return tuple(slice(int(a), int(b)) for a, b in itertools.pairwise(offs))

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"rig {self.name or self.path or ''!r} has no joint {name!r}") from None

    # the Acclaim names of the same things (a capture's ``.skeleton`` is its rig)
    bone_index = index

    @property
    def bone_names(self) -> tuple[str, ...]:
        return self.names

    def rest_starts(self) -> NDArray[np.float64]:
        """(J, 3) metres: where each joint starts at rest (every channel zero)."""
        rest = np.broadcast_to(np.eye(3), (1, len(self.names), 3, 3))
        roots = np.flatnonzero(self.parents < 0)
        return chain_positions(rest, self.offsets, self.parents, self.offsets[roots][None])[0]

    def rest_ends(self) -> NDArray[np.float64]:
        """(J, 3) metres: where each segment ends at rest (every channel zero)."""
        return self.rest_starts() + self.segments

    def rest_height(self) -> float:
        """Metres between the highest and the lowest segment end at rest (Y-up)."""
        p = self.rest_ends()
        return float(p[:, 1].max() - p[:, 1].min()) if len(p) else 0.0

    def __repr__(self) -> str:
        return f"Rig(joints={len(self.names)}, channels={self.num_channels}, angle_unit={self.angle_unit!r})"


@dataclass(frozen=True, repr=False, eq=False)
class Capture:
    """A rig in motion, and what its reader found out about it.

    channels : (F, C) float64, channel values as in the file, joints' columns in rig order.
    fps : capture rate, frames per second.
    path : the motion's file; frame_numbers : (F,) int64 as in the file (default 1..F).
    rest_is_t_pose : whether the rest pose (every channel zero) is SMPL's T-pose (legs down,
        arms level, facing +z); else the imitator aligns every segment through its T-pose
        frame in that rest.
    joint_axes : whether each joint's axes (``rig.axes``) name its flexion axis (Acclaim's
        ``rx`` is a knee's hinge); False when the channels turn about the parent's axes (BVH),
        so that the hinges are measured from the motion.
    smpl_names : whether the joints carry the names of an SMPL-family body's (22 body joints),
        in that body's rest frame (this package's own BVH export).
    up : the file's up axis as read (``"+y"``, ``"+z"`` ...: the rig is Y-up);
    unit : the length unit as read (``"asf"``: the ASF's ``length`` at the CMU convention; a BVH
        unit of :data:`smplmocap.formats.bvh.UNIT_SCALES`; ``"given"``: the caller's scale);
    orientation : what the reader turned to make the rest Y-up and face +z, or None;
    source : the reader's own view of the file (an ``asf_amc.Motion``; a ``bvh.BVH`` as
        turned), for what only that format has to say (``info``) and for writing it back.
    """

    rig: Rig
    channels: NDArray[np.float64]
    fps: float
    path: str | None = None
    frame_numbers: NDArray[np.int64] | None = None
    rest_is_t_pose: bool = True
    joint_axes: bool = True
    smpl_names: bool = False
    up: str = "+y"
    unit: str = ""
    orientation: Any = None
    source: Any = None

    def __post_init__(self) -> None:
        ch = np.asarray(self.channels, dtype=np.float64)
        if ch.ndim != 2 or ch.shape[1] != self.rig.num_channels:
            raise ValueError(
                f"capture channels have shape {ch.shape}, expected (F, {self.rig.num_channels})"
            )
        if not (self.fps > 0 and math.isfinite(self.fps)):
            raise ValueError(f"fps must be a positive number, got {self.fps}")
        object.__setattr__(self, "channels", ch)
        object.__setattr__(self, "fps", float(self.fps))
        nums = self.frame_numbers
        nums = (
            np.arange(1, ch.shape[0] + 1, dtype=np.int64)
            if nums is None
            else np.asarray(nums, np.int64)
        )
        if nums.shape != (ch.shape[0],):
            raise ValueError(
                f"capture frame_numbers have shape {nums.shape}, expected ({ch.shape[0]},)"
            )
        object.__setattr__(self, "frame_numbers", nums)

    @property
    def num_frames(self) -> int:
        return int(self.channels.shape[0])

    def __len__(self) -> int:
        return self.num_frames

    @property
    def skeleton(self) -> Rig:
        """The rig (the name the Acclaim ``Motion`` has for its tree)."""
        return self.rig

    @property
    def angle_unit(self) -> str:
        return self.rig.angle_unit

    def joint_values(self, name: str) -> NDArray[np.float64]:
        """(F, n) the channel values of one joint, as in the file."""
        return self.channels[:, self.rig.channel_slices[self.rig.index(name)]]

    def duration(self, fps: float | None = None) -> float:
        """Seconds covered at ``fps`` frames per second (default: the capture's own rate)."""
        return self.num_frames / float(self.fps if fps is None else fps)

    def with_fps(self, fps: float | None) -> Capture:
        """The same frames at capture rate ``fps`` (None: unchanged)."""
        return self if fps is None or float(fps) == self.fps else replace(self, fps=float(fps))

    def with_channels(self, channels: ArrayLike) -> Capture:
        """The same capture with other channel values (as many frames as given)."""
        ch = np.asarray(channels, np.float64)
        nums = self.frame_numbers if ch.shape[0] == self.num_frames else None
        return replace(self, channels=ch, frame_numbers=nums)

    def crop(self, start: int = 0, stop: int | None = None, step: int = 1) -> Capture:
        """A capture holding frames ``[start:stop:step]`` (frame numbers kept)."""
        sl = slice(start, stop, step)
        return replace(
            self, channels=self.channels[sl].copy(), frame_numbers=self.frame_numbers[sl].copy()
        )

    def to_capture(self) -> Capture:
        """Itself (every reader's motion offers ``to_capture``)."""
        return self

    def rescaled(self, scale: float | None) -> Capture:
        """The capture at ``scale`` metres per file unit (None, or its own: itself), made again
        by its reader's view when it has one (so that lengths are computed as that reader
        computes them), else by scaling the rig."""
        rig = self.rig
        if scale is None or float(scale) == rig.length_scale:
            return self
        s = float(scale)
        src = self.source
        if src is not None and hasattr(src, "to_capture"):
            new = src.to_capture(scale=s).rig
        else:
            f = s / rig.length_scale
            new = replace(rig, offsets=rig.offsets * f, segments=rig.segments * f,
                          length_scale=s, _cache={})  # fmt: skip
        return replace(self, rig=new)

    def __repr__(self) -> str:
        return (
            f"Capture({self.rig!r}, frames={self.num_frames}, fps={self.fps:g}, path={self.path!r})"
        )


def as_capture(motion: Any) -> Capture:
    """``motion`` as a :class:`Capture`: a capture itself, or any reader's motion through its
    ``to_capture()`` (an ``asf_amc.Motion``). Raises TypeError for anything else."""
    if isinstance(motion, Capture):
        return motion
    to_capture = getattr(motion, "to_capture", None)
    if to_capture is None:
        raise TypeError(
            f"expected a mocap.Capture (or a reader's motion with to_capture()), got {type(motion).__name__}"
        )
    return to_capture()


@dataclass(frozen=True, repr=False, eq=False)
class FKResult:
    """A capture posed, every frame (:func:`smplmocap.capture.fk.forward_kinematics`).

    glob_rotmats : (F, J, 3, 3) float64, each joint's world rotation W_j.
    positions : (F, J, 3) float64 metres, where each segment ends (Acclaim: the bone's far
        end; a root of no length: its position).
    root_position : (F, 3) float64 metres, the first root's start.
    start_positions : (F, J, 3) float64 metres, where each segment starts (its joint), or None:
        then :attr:`starts` finds them on first use (each at its parent's segment end).
    bone_names, parents : the rig's names and parents; scale : the rig's metres per unit;
    fps : the capture rate.
    """

    glob_rotmats: NDArray[np.float64]
    positions: NDArray[np.float64]
    root_position: NDArray[np.float64]
    bone_names: tuple[str, ...] = ()
    parents: NDArray[np.int64] | None = None
    scale: float = 1.0
    fps: float = 120.0
    start_positions: NDArray[np.float64] | None = None

    @property
    def ends(self) -> NDArray[np.float64]:
        return self.positions

    @property
    def starts(self) -> NDArray[np.float64]:
        """(F, J, 3) metres, where each segment starts: given, or (a chained rig without inner
        translations, roots of no length) its parent's segment end, a root's own position."""
        if self.start_positions is None:
            if self.parents is None:
                raise ValueError("FKResult without parents cannot tell where segments start")
            par = np.asarray(self.parents)
            st = self.positions.copy()
            kids = np.flatnonzero(par >= 0)
            st[:, kids] = self.positions[:, par[kids]]
            object.__setattr__(self, "start_positions", st)
        assert self.start_positions is not None
        return self.start_positions

    def __repr__(self) -> str:
        f, b = self.positions.shape[:2]
        return f"FKResult(frames={f}, joints={b}, scale={self.scale:.5g})"


def forward_kinematics(
    capture: Capture,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Pose every frame: ``(glob_rotmats (F, J, 3, 3), starts (F, J, 3) m, ends (F, J, 3) m)``.

    glob_rotmats are the world rotations ``W_j``; starts the joints, ends the segment ends.
    """
    rig, values = capture.rig, capture.channels
    f, j = values.shape[0], len(rig.names)
    to_rad = math.pi / 180.0 if rig.angle_unit == "deg" else 1.0
    local = np.empty((f, j, 3, 3))
    offsets = np.broadcast_to(rig.offsets, (f, j, 3)).copy()  # (F, J, 3) metres
    segments = np.broadcast_to(rig.segments, (f, j, 3)).copy()
    col = 0
    for k, chans in enumerate(rig.channels):
        cols = {c: col + i for i, c in enumerate(chans)}
        col += len(chans)
        order = "".join(c[1] for c in chans if c[0] == "r")
        angles = values[:, [cols["r" + a] for a in order]] * to_rad  # (F, n)
        A = rig.axes[k]
        local[:, k] = A @ euler_to_rotmats(angles, order.upper()) @ A.T
        t = np.zeros((f, 3))
        for i, a in enumerate("xyz"):
            if "t" + a in cols:
                t[:, i] = values[:, cols["t" + a]] * rig.length_scale
        offsets[:, k] += t if rig.parents[k] < 0 else t @ A.T
        if "l" in cols:
            norm = float(np.linalg.norm(rig.segments[k]))
            if norm > 0:
                grow = 1.0 + values[:, cols["l"]] * rig.length_scale / norm  # (F,)
                segments[:, k] *= grow[:, None]
                kids = np.flatnonzero(rig.parents == k)  # later joints: no channel applied yet
                offsets[:, kids] *= grow[:, None, None]
    glob = compose_chain(local, rig.parents)  # (F, J, 3, 3)
    roots = np.flatnonzero(rig.parents < 0)
    starts = chain_positions(glob, offsets, rig.parents, offsets[:, roots])
    ends = starts + (glob @ segments[..., None])[..., 0]
    return glob, starts, ends
