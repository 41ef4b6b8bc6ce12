"""The motion-capture model every reader fills: a skeleton tree at rest and per-frame channels.

A capture format (Acclaim ASF/AMC today, BVH next) is one reader into these two types:

- :class:`Rig`      the tree: joint names, ``parents``, rest offsets and segments in metres, the
  per-joint axis rotation its channels turn about, and each joint's channel layout.
- :class:`Capture`  a rig, the per-frame channel values as in the file, and the capture rate.

:func:`forward_kinematics` poses a capture with :mod:`smplmocap.kinematics`' tree walk; it is the
definition any format's faster path (``asf_amc.forward_kinematics``) is tested against.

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

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .kinematics import chain_positions, check_parents, compose_chain
from .rotations import euler_to_rotmats

__all__ = ["CHANNELS", "Capture", "Rig", "forward_kinematics", "offsets_from_positions"]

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
    """

    names: tuple[str, ...]
    parents: NDArray[np.int64]
    offsets: NDArray[np.float64]
    segments: NDArray[np.float64]
    axes: NDArray[np.float64]
    channels: tuple[tuple[str, ...], ...]
    angle_unit: str = "deg"
    length_scale: float = 1.0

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

    @property
    def num_channels(self) -> int:
        return sum(len(c) for c in self.channels)

    def __repr__(self) -> str:
        return f"Rig(joints={len(self.names)}, channels={self.num_channels}, angle_unit={self.angle_unit!r})"


@dataclass(frozen=True, repr=False, eq=False)
class Capture:
    """A rig in motion.

    channels : (F, C) float64, channel values as in the file, joints' columns in rig order.
    fps : capture rate, frames per second.
    """

    rig: Rig
    channels: NDArray[np.float64]
    fps: float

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

    @property
    def num_frames(self) -> int:
        return int(self.channels.shape[0])

    def __repr__(self) -> str:
        return f"Capture({self.rig!r}, frames={self.num_frames}, fps={self.fps:g})"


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
