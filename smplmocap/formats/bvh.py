"""BVH (Biovision hierarchy) reader into the project's motion model.

- :func:`read_bvh`   a file (or its text) -> :class:`BVH`: the hierarchy, End Sites and the
  motion matrix exactly as in the file, capture rate from ``Frame Time:``
- :func:`read_capture`  a file -> the format-neutral :class:`smplmocap.capture.mocap.Capture` every
  stage reads: Y up, the rest facing +z (:func:`standardise`), metres (:func:`detect_scale`),
  and what the file says about itself (its rest is a T-pose or not, no joint axes, SMPL names)
- :meth:`BVH.to_capture`  the capture as it is (any scale), a segment rig (see there)
- :func:`bvh_joint_positions`  (F, J, 3) world joint positions in file units

Format as read: a joint's local transform is ``T(t) R``. ``t`` is the joint's translation: its
OFFSET, except that each position channel the joint has *replaces* that component of it (a root
with ``Xposition Yposition Zposition`` sits at exactly the channel values, whatever its OFFSET).
This is how the programs that write such files read them back: Blender's BVH importer, bvhio and
MotionBuilder all take position channels as the joint's translation and the OFFSET as its rest
position only, so a Mixamo or LAFAN1 root (OFFSET ``0 96 0``, Yposition ``96``) stands on the
floor rather than 96 units above it. ``R`` is the product of the rotation channels in file order
left to right (``Zrotation Xrotation Yrotation`` gives ``Rz Rx Ry``, column vectors); world =
parent world @ local. Any order and subset of the six channels is allowed on any joint. Angles
are degrees. Names run to the end of the line (spaces and ``:`` kept); a ``{`` may end the name
line. CRLF, tabs and scientific notation are read as is; NaN, infinity, magnitudes above 1e9,
``1_000`` and other scripts' digits are refused.

In the motion model (:meth:`BVH.to_capture`), whose rigs compose ``T(offset) T(channels) R``,
a position channel is therefore stored as its value minus the OFFSET's component: the rest
geometry stays the OFFSETs, and the world positions are the file's.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from .._io import read_head
from .._numbers import MAX_ABS_VALUE, parse_number
from ..body.families import BODY_JOINT_NAMES
from ..capture.fk import forward_kinematics
from ..capture.joint_map import _HELPER, LIMB_BASES, normalise_name, split_side
from ..capture.mocap import Capture, Rig
from ..errors import LocatedError
from ..geometry.kinematics import relative_from_global
from ..geometry.rotations import rotation_between
from ..limits import MAX_FPS, MAX_FRAMES

__all__ = [
    "BVH",
    "UNIT_SCALES",
    "BVHParseError",
    "Orientation",
    "bvh_joint_positions",
    "capture_of",
    "detect_scale",
    "is_bvh",
    "read_bvh",
    "read_capture",
    "standardise",
]

log = logging.getLogger(__name__)

#: metres per file unit of the length units BVH files come in (``cmu``: the ASF unit of the
#: CMU conversions, 1/0.45 inch)
UNIT_SCALES: dict[str, float] = {
    "m": 1.0,
    "cm": 0.01,
    "mm": 0.001,
    "in": 0.0254,
    "cmu": 0.0254 / 0.45,
}

#: statures (metres) a human capture is expected to have
HUMAN_HEIGHT_RANGE = (1.0, 2.3)

_VALID_CHANNELS = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"}
_RIG_CHANNEL = {c: ("t" if c.endswith("position") else "r") + c[0].lower() for c in _VALID_CHANNELS}


class BVHParseError(LocatedError):
    """A BVH file that does not follow the format; the message names the file and line."""


def is_bvh(path: str | os.PathLike[str]) -> bool:
    """True for a ``.bvh`` suffix, or a file whose first word is ``HIERARCHY``."""
    p = Path(path)
    if p.suffix.lower() == ".bvh":
        return True
    head = read_head(p)
    return head.lstrip(b"\xef\xbb\xbf \t\r\n").upper().startswith(b"HIERARCHY")


@dataclass(frozen=True, repr=False, eq=False)
class BVH:
    """A parsed BVH file. Joints in file (depth-first) order; values in the file's units.

    names : J joint names; parents : (J,) int64, -1 for the root
    offsets : (J, 3) float64; end_sites : (J, 3) float64, NaN where a joint has no End Site
    channels : per joint, its channel names in file order (``Xposition`` ... ``Zrotation``)
    values : (F, C) float64 motion matrix, columns in channel order, angles in degrees
    frame_time : seconds per frame

    The class is the file's data and its simple views; the conversions its methods offer are
    module functions of their own: the segment rig (:func:`_segment_layout`) and the capture
    on it (:func:`_to_capture`), the posed joints (:func:`_posed`), the file turned
    (:func:`_rebased`) and written back (:func:`_bvh_text`).
    """

    names: tuple[str, ...]
    parents: NDArray[np.int64]
    offsets: NDArray[np.float64]
    end_sites: NDArray[np.float64]
    channels: tuple[tuple[str, ...], ...]
    values: NDArray[np.float64]
    frame_time: float
    path: str | None = None

    @property
    def num_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time if self.frame_time > 0 else float("nan")

    def index(self, name: str) -> int:
        return self.names.index(name)

    def children(self) -> list[list[int]]:
        out: list[list[int]] = [[] for _ in self.names]
        for j, p in enumerate(self.parents.tolist()):
            if p >= 0:
                out[p].append(j)
        return out

    def rest_positions(self, scale: float = 1.0) -> NDArray[np.float64]:
        """(J, 3) joint positions in the rest pose (every channel zero), ``scale`` x file units."""
        pos = np.zeros((len(self.names), 3))
        for j, p in enumerate(self.parents.tolist()):
            pos[j] = self.offsets[j] * scale + (pos[p] if p >= 0 else 0.0)
        return pos

    def motion_values(self) -> NDArray[np.float64]:
        """(F, C) the motion matrix, position channels relative to the OFFSET
        (:func:`_motion_values`)."""
        return _motion_values(self)

    def translations(self) -> NDArray[np.float64]:
        """(F, J, 3) each joint's translation from its parent, file units (:func:`_translations`)."""
        return _translations(self)

    def primary_children(self) -> list[int]:
        """Per joint the child that continues its chain, -1 for none (:func:`_primary_children`)."""
        return _primary_children(self)

    def segment_layout(self) -> tuple[list[str], list[int], list[NDArray[np.float64]], list[int]]:
        """The segment rig's tree: names, parents, segments, BVH joints (:func:`_segment_layout`)."""
        return _segment_layout(self)

    def to_capture(self, scale: float = 1.0, **facts: Any) -> Capture:
        """The capture as :class:`smplmocap.capture.mocap.Capture` on a segment rig (:func:`_to_capture`
        says how); ``scale`` metres per file unit; ``facts``: what the caller knows about it."""
        return _to_capture(self, scale, **facts)

    def joint_rows(self) -> NDArray[np.intp]:
        """(J,) the rig joint of each BVH joint in :meth:`to_capture`'s rig."""
        return _joint_rows(self)

    def local_motion(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(F, J, 3, 3) local rotations and (F, J, 3) translations (:meth:`translations`, file units)."""
        return _local_motion(self)

    def rebased(self, world: ArrayLike, rest: ArrayLike | None = None) -> BVH:
        """The same motion in the world turned by ``world`` (3, 3), each joint's frame turned by
        ``rest[j]`` (J, 3, 3; default ``world^T``) (:func:`_rebased`)."""
        return _rebased(self, world, rest)

    def text(self, precision: int = 6) -> str:
        """The capture as BVH text (tabs, ``precision`` decimals); :func:`read_bvh` reads it back."""
        return _bvh_text(self, precision)

    def __repr__(self) -> str:
        return f"BVH({len(self.names)} joints, {self.num_frames} frames @ {self.fps:g} Hz, path={self.path})"


# ---------------------------------------------------------------------- into the motion model
def _rig_layout(bvh: BVH) -> tuple[tuple[tuple[str, ...], ...], NDArray[np.intp]]:
    """Per joint the rig channel names, and the file columns in rig order.

    A rig applies rotation channels in column order (``rx rz``: ``Rz Rx``) while BVH
    composes them left to right (``Xrotation Zrotation``: ``Rx Rz``), so each joint's
    rotation columns are reversed; position channels keep their order, first.
    """
    chans, cols = [], []
    col = 0
    for ch in bvh.channels:
        idx = list(range(col, col + len(ch)))
        col += len(ch)
        pos = [(c, i) for c, i in zip(ch, idx) if c.endswith("position")]
        rot = [(c, i) for c, i in zip(ch, idx) if c.endswith("rotation")][::-1]
        chans.append(tuple(_RIG_CHANNEL[c] for c, _ in pos + rot))
        cols += [i for _, i in pos + rot]
    return tuple(chans), np.asarray(cols, dtype=np.intp)


def _motion_values(bvh: BVH) -> NDArray[np.float64]:
    """(F, C) the motion matrix with each position channel made relative to its joint's
    OFFSET (value - OFFSET component), for rigs that compose ``T(offset) T(channels) R``:
    the channel *replaces* the OFFSET's component (see the module docstring)."""
    values = bvh.values.copy()
    col = 0
    for j, ch in enumerate(bvh.channels):
        for c in ch:
            if c.endswith("position"):
                values[:, col] -= bvh.offsets[j, "XYZ".index(c[0])]
            col += 1
    return values


def _translations(bvh: BVH) -> NDArray[np.float64]:
    """(F, J, 3) each joint's translation from its parent, file units and parent axes: the
    OFFSET with every position channel's component replaced by the channel's value."""
    t = np.broadcast_to(bvh.offsets, (bvh.num_frames, len(bvh.names), 3)).copy()
    col = 0
    for j, ch in enumerate(bvh.channels):
        for c in ch:
            if c.endswith("position"):
                t[:, j, "XYZ".index(c[0])] = bvh.values[:, col]
            col += 1
    return t


def _primary_children(bvh: BVH) -> list[int]:
    """Per joint the child that continues its chain (-1 for leaves and for the root).

    Of several children, the one whose offset points most along the joint's incoming
    direction (the spine continues into the neck rather than the shoulders; the hand into
    the middle of the fingers). An incoming direction of zero length (a joint placed on its
    parent) looks further up the chain. Helper joints (``*_RIGMESH``, ``*_dum`` ...) continue
    no chain while another child is there (a foot's talus mesh joint is not its toes).
    """
    kids = [[c for c in ks if not _HELPER.search(bvh.names[c])] or ks for ks in bvh.children()]
    rest = bvh.rest_positions()
    out = [-1] * len(bvh.names)
    for j, ks in enumerate(kids):
        if bvh.parents[j] < 0 or not ks:
            continue
        if len(ks) == 1:
            out[j] = ks[0]
            continue
        incoming = np.zeros(3)
        a = j
        while a >= 0 and np.linalg.norm(incoming) < 1e-9:
            p = int(bvh.parents[a])
            incoming = rest[j] - rest[p] if p >= 0 else np.zeros(3)
            a = p
        offs = bvh.offsets[ks]
        n = np.linalg.norm(offs, axis=1)
        if np.linalg.norm(incoming) < 1e-9:
            out[j] = ks[int(np.argmax(n))]
            continue
        cos = offs @ incoming / np.where(n > 1e-12, n, 1.0) / np.linalg.norm(incoming)
        cos[n < 1e-12] = -2.0
        out[j] = ks[int(np.argmax(cos))]
    return out


def _segment_layout(bvh: BVH) -> tuple[list[str], list[int], list[NDArray[np.float64]], list[int]]:
    """The segment rig's tree (see :func:`_to_capture`), file units: per rig joint its name,
    parent, segment and the BVH joint it is (-1 for a branch); depth-first, parents first."""
    prim = _primary_children(bvh)
    kids = bvh.children()
    names: list[str] = []
    parents: list[int] = []
    segs: list[NDArray[np.float64]] = []
    joint: list[int] = []
    row_of: dict[int, int] = {}
    stack = [0]
    while stack:  # depth-first from the root, parents before children (the file's order)
        j = stack.pop()
        p = int(bvh.parents[j])
        if p < 0:
            vec = np.zeros(3)
        elif prim[j] >= 0:
            vec = bvh.offsets[prim[j]]
        else:
            vec = np.nan_to_num(bvh.end_sites[j])
        parent = -1
        if p >= 0:
            gap = bvh.offsets[j] - segs[row_of[p]]
            parent = row_of[p]
            if np.linalg.norm(gap) > 1e-9 * max(1.0, float(np.linalg.norm(bvh.offsets[j]))):
                names.append(f"{bvh.names[p]}->{bvh.names[j]}")
                parents.append(parent)
                segs.append(gap)
                joint.append(-1)
                parent = len(names) - 1
        row_of[j] = len(names)
        names.append(bvh.names[j])
        parents.append(parent)
        segs.append(np.asarray(vec, np.float64))
        joint.append(j)
        stack.extend(reversed(kids[j]))
    return names, parents, segs, joint


def _to_capture(bvh: BVH, scale: float = 1.0, **facts: Any) -> Capture:
    """The capture as :class:`smplmocap.capture.mocap.Capture` (:meth:`BVH.to_capture`); ``scale``
    metres per file unit.

    The rig is a segment rig: every BVH joint is a rig joint of its own name whose segment
    reaches its primary child (:func:`_primary_children`; a leaf: its End Site; the root:
    length 0), so that the joint's world rotation turns the segment that continues its
    chain. Its other children hang from fixed branch joints ``"<joint>-><child>"`` (no
    channels) from that segment's end to where they start, which turn with the joint. Every
    rig joint thus starts where its parent's segment ends; a BVH joint's position is its
    rig joint's start. Axes are the identity (BVH channels turn about the parent's axes);
    the channel columns are the file's, each joint's rotation columns reversed (see
    :func:`_rig_layout`), position channels relative to the OFFSET (:func:`_motion_values`).
    facts : what the caller knows about the capture (:class:`~smplmocap.capture.mocap.Capture`'s
    ``rest_is_t_pose``, ``smpl_names``, ``up``, ``unit``, ``orientation``); ``source`` is
    this BVH.
    """
    chans, cols = _rig_layout(bvh)
    names, parents, segs, joint = _segment_layout(bvh)
    col_of = np.cumsum([0] + [len(c) for c in chans])
    vec = np.array(segs, np.float64).reshape(-1, 3)
    length = np.linalg.norm(vec, axis=1, keepdims=True)
    directions = np.divide(vec, length, out=np.zeros_like(vec), where=length > 1e-12)
    segments = vec * scale
    offsets = np.empty_like(segments)
    offsets[0] = bvh.offsets[0] * scale
    par = np.asarray(parents, np.int64)
    offsets[1:] = segments[par[1:]]
    rig = Rig(
        names=tuple(names),
        parents=par,
        offsets=offsets,
        segments=segments,
        axes=np.broadcast_to(np.eye(3), (len(names), 3, 3)),
        channels=tuple(chans[j] if j >= 0 else () for j in joint),
        angle_unit="deg",
        length_scale=float(scale),
        directions=directions,
        name=Path(bvh.path).stem if bvh.path else "bvh",
        path=bvh.path,
    )
    order = [cols[col_of[j] : col_of[j + 1]] for j in joint if j >= 0]
    values = _motion_values(bvh)
    values = values[:, np.concatenate(order)] if order else values
    facts = {"joint_axes": False, "source": bvh, "path": bvh.path, **facts}
    return Capture(rig, values, bvh.fps, **facts)


def _joint_rows(bvh: BVH) -> NDArray[np.intp]:
    """(J,) the rig joint of each BVH joint in :func:`_to_capture`'s rig."""
    joint = _segment_layout(bvh)[3]
    rows = np.empty(len(bvh.names), dtype=np.intp)
    for r, j in enumerate(joint):
        if j >= 0:
            rows[j] = r
    return rows


def _posed(bvh: BVH) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(F, J, 3, 3) world rotations and (F, J, 3) positions of the BVH joints, file units."""
    fk = forward_kinematics(_to_capture(bvh, 1.0))
    rows = _joint_rows(bvh)
    assert fk.starts is not None
    return fk.glob_rotmats[:, rows], fk.starts[:, rows]


# ---------------------------------------------------------------------- frames and rests
def _local_motion(bvh: BVH) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(F, J, 3, 3) local rotations and (F, J, 3) translations (:func:`_translations`, file units)."""
    glob, _ = _posed(bvh)
    local = relative_from_global(glob, bvh.parents)
    return local, _translations(bvh)


def _rebased(bvh: BVH, world: ArrayLike, rest: ArrayLike | None = None) -> BVH:
    """The same motion in the world frame turned by ``world`` (3, 3), with each joint's frame
    turned by the constant ``rest[j]`` (J, 3, 3; default ``world^T``: rest pose unchanged).

    New world rotations ``G'_j = world G_j rest_j``, so locals ``R'_j = rest_p^T R_j rest_j``
    (root: ``world R rest``), offsets and translations ``rest_p^T o_j`` (root: ``world o``;
    translations as :func:`_translations`, written as position channels),
    End Sites ``rest_j^T e_j``. Channels become ``Zrotation Xrotation Yrotation`` (and
    ``X/Y/Zposition`` on joints that had any).
    ``rest = (world G(f))^T`` makes frame ``f``'s pose the rest pose.
    """
    U = np.asarray(world, np.float64)
    J = len(bvh.names)
    K = np.broadcast_to(U.T, (J, 3, 3)) if rest is None else np.asarray(rest, np.float64)
    local, t = _local_motion(bvh)
    par = bvh.parents
    Kp = np.array([U.T if p < 0 else K[p] for p in par.tolist()])  # (J, 3, 3) parent's K
    # root: K_parent^T = U; others: K_p^T
    new_local = np.swapaxes(Kp, -1, -2)[None] @ local @ K[None]  # (F, J, 3, 3)
    offsets = np.einsum("jki,jk->ji", Kp, bvh.offsets)  # K_p^T o
    trans = np.einsum("jki,fjk->fji", Kp, t)
    ends = np.einsum("jki,jk->ji", K, np.nan_to_num(bvh.end_sites))
    ends[np.isnan(bvh.end_sites[:, 0])] = np.nan
    channels, cols = [], []
    # gimbal lock: the angles still compose to R
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        eul = Rotation.from_matrix(new_local.reshape(-1, 3, 3)).as_euler("ZXY", degrees=True)
    eul = eul.reshape(bvh.num_frames, J, 3)
    for j, ch in enumerate(bvh.channels):
        has_pos = par[j] < 0 or any(c.endswith("position") for c in ch)
        names = ("Xposition", "Yposition", "Zposition") if has_pos else ()
        channels.append(names + ("Zrotation", "Xrotation", "Yrotation"))
        if has_pos:
            cols.append(trans[:, j])
        cols.append(eul[:, j])
    values = np.concatenate(cols, axis=1) if cols else bvh.values
    return BVH(
        names=bvh.names,
        parents=bvh.parents,
        offsets=offsets,
        end_sites=ends,
        channels=tuple(channels),
        values=values,
        frame_time=bvh.frame_time,
        path=bvh.path,
    )


def _bvh_text(bvh: BVH, precision: int = 6) -> str:
    """The capture as BVH text (tabs, ``precision`` decimals); :func:`read_bvh` reads it back."""
    kids = bvh.children()
    lines = ["HIERARCHY"]

    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        o = bvh.offsets[j]
        lines.extend([
            f"{ind}{'ROOT' if depth == 0 else 'JOINT'} {bvh.names[j]}", f"{ind}{{",
            f"{ind}\tOFFSET {o[0]:.{precision}f} {o[1]:.{precision}f} {o[2]:.{precision}f}",
            f"{ind}\tCHANNELS {len(bvh.channels[j])} {' '.join(bvh.channels[j])}".rstrip(),
        ])  # fmt: skip
        for c in kids[j]:
            emit(c, depth + 1)
        e = bvh.end_sites[j]
        if np.isfinite(e[0]):
            lines.extend([f"{ind}\tEnd Site", f"{ind}\t{{",
                          f"{ind}\t\tOFFSET {e[0]:.{precision}f} {e[1]:.{precision}f} {e[2]:.{precision}f}",
                          f"{ind}\t}}"])  # fmt: skip
        lines.append(f"{ind}}}")

    emit(0, 0)
    lines += ["MOTION", f"Frames: {bvh.num_frames}", f"Frame Time: {bvh.frame_time:.10g}"]
    row = " ".join([f"%.{precision}f"] * bvh.values.shape[1])
    lines += [row % tuple(r) for r in bvh.values.tolist()]
    return "\n".join(lines) + "\n"


def detect_scale(bvh: BVH) -> tuple[float, str]:
    """(metres per file unit, unit name) that makes the rest pose a plausible human.

    The rest figure's extent (joints and End Sites, along its longest axis) is read in each of
    :data:`UNIT_SCALES`; the unit putting it inside :data:`HUMAN_HEIGHT_RANGE` nearest 1.7 m
    (on a log scale) wins, else the one nearest that range.
    """
    rest = bvh.rest_positions()
    tips = [rest[j] + e for j, e in enumerate(bvh.end_sites) if np.isfinite(e[0])]
    pts = np.concatenate([rest, np.asarray(tips).reshape(-1, 3)])
    extent = float(np.ptp(pts, axis=0).max())
    if extent <= 0:
        return 1.0, "m"
    lo, hi = HUMAN_HEIGHT_RANGE

    def cost(unit: str) -> tuple[int, float]:
        h = extent * UNIT_SCALES[unit]
        inside = lo <= h <= hi
        return (0 if inside else 1), abs(math.log(h / 1.7))

    unit = min(UNIT_SCALES, key=cost)
    return UNIT_SCALES[unit], unit


@dataclass(frozen=True)
class Orientation:
    """How :func:`standardise` read a capture: its up axis (``"+y"``, ``"+z"`` ...), the heading
    of its rest about the up axis (degrees from +z, a multiple of 90 for a T-pose rest: taken
    out of the joints' rest frames, never out of the world), and the rest pose
    used (``"file"``, or ``"frame 0"`` when the file's rest is not a T-pose and frame 0 is one,
    or is at least a standing body while the rest is not); ``t_pose``: whether that rest is a
    T-pose (else the imitator aligns each bone through its T-pose frame in that rest)."""

    up: str = "+y"
    yaw_deg: float = 0.0
    rest: str = "file"
    detected: bool = True
    t_pose: bool = True

    def __str__(self) -> str:
        how = "detected" if self.detected else "given"
        kind = "T-pose" if self.t_pose else "not a T-pose"
        return (
            f"up {self.up} ({how}), rest faces {self.yaw_deg:g} deg from +z (aligned per "
            f"joint; the world is kept), rest pose: {self.rest} ({kind})"
        )


def _find(names: tuple[str, ...], base: str, side: str | None) -> int | None:
    if base == "head":
        hits = [j for j, n in enumerate(names) if normalise_name(n) == "head"]
        return hits[0] if hits else None
    bases = LIMB_BASES[base]
    best = None
    for j, n in enumerate(names):
        sd, b = split_side(n)
        if sd == side and b in bases and (best is None or bases.index(b) < best[1]):
            best = (j, bases.index(b))
    return None if best is None else best[0]


_AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0), "+z": (0, 0, 1), "-z": (0, 0, -1)}  # fmt: skip


def _turn_onto(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation taking unit axis ``a`` onto unit axis ``b`` (a quarter or half turn)."""
    if float(a @ b) < -0.5:  # half turn about an axis perpendicular to both
        perp = np.eye(3)[int(np.argmin(np.abs(a)))]
        perp = perp - (perp @ a) * a
        perp /= np.linalg.norm(perp)
        return 2.0 * np.outer(perp, perp) - np.eye(3)
    return rotation_between(a, b)


def _t_pose_score(
    pos: NDArray[np.float64],
    names: tuple[str, ...],
    up: NDArray[np.float64],
    *,
    legs_only: bool = False,
) -> float | None:
    """Smallest of: legs pointing down, upper arms level (1 = perfect); None without the joints."""
    scores = []
    for side in ("L", "R"):
        hip, knee = _find(names, "hip", side), _find(names, "knee", side)
        sh, el = _find(names, "shoulder", side), _find(names, "elbow", side)
        pairs = [(hip, knee, "down")] + ([] if legs_only else [(sh, el, "level")])
        for a, b, want in pairs:
            if a is None or b is None:
                return None
            d = pos[b] - pos[a]
            n = np.linalg.norm(d)
            if n < 1e-9:
                return None
            c = float(d @ up) / n
            scores.append(-c if want == "down" else 1.0 - abs(c))
    return min(scores)


def standardise(bvh: BVH, *, up: str | None = None) -> tuple[BVH, Orientation]:
    """The capture in the frame the imitator expects: Y up, each joint's rest frame facing +z.

    Only the up axis turns the world; the capture's heading, path and floor are kept. The
    rest's facing about the up axis is taken out of every joint's rest frame instead
    (:meth:`BVH.rebased` with ``rest``), so the rest the imitator aligns faces +z.

    up : the file's up axis (``"y"``, ``"z"``, ``"+z"``, ``"-y"`` ...); None: detected from the
        rest pose, as the axis the spine (root to head) points along.
    The facing comes from the hips (left minus right, crossed with up), snapped to a quarter
    turn. A rest pose that is not a T-pose (legs down, upper arms level) while frame 0 is one
    is replaced by frame 0's pose (files whose rest has each bone along its local axis and
    reach the T-pose only through the first frame's rotations). Returns the (possibly turned)
    capture and what was done.
    """
    names = bvh.names
    detected = up is None
    if up is not None:
        key = up if up[:1] in "+-" else "+" + up
        if key not in _AXES:
            raise ValueError(f"up axis must be x, y or z (optionally signed), got {up!r}")

    def frame_up(pos: NDArray[np.float64]) -> str:
        if up is not None:
            return key
        head = _find(names, "head", None)
        spine = pos[head] - pos[0] if head is not None else np.zeros(3)
        if np.linalg.norm(spine) < 1e-9:
            return "+y"
        i = int(np.argmax(np.abs(spine)))
        return ("+" if spine[i] > 0 else "-") + "xyz"[i]

    yup = np.array([0.0, 1.0, 0.0])

    def upright(pos: NDArray[np.float64]) -> tuple[str, NDArray[np.float64], float | None]:
        k = frame_up(pos)
        U = _turn_onto(np.asarray(_AXES[k], float), yup)
        return k, U, _t_pose_score(pos @ U.T, names, yup)

    rest = bvh.rest_positions()
    key, U, score = upright(rest)
    pos = rest @ U.T
    use_frame = None
    t_pose = score is None or score >= 0.7
    if not t_pose and bvh.num_frames:
        _, starts = _posed(bvh)
        k0, U0, s0 = upright(starts[0])
        if s0 is not None and s0 >= 0.7:
            use_frame, key, U, pos, t_pose = 0, k0, U0, starts[0] @ U0.T, True
        else:  # a rest that is no body at all (bones along their local axes): frame 0 if it is
            legs0 = _t_pose_score(starts[0] @ U0.T, names, yup, legs_only=True)
            legs = _t_pose_score(pos, names, yup, legs_only=True)
            if legs0 is not None and legs0 >= 0.7 and (legs is None or legs < 0.7):
                use_frame, key, U, pos = 0, k0, U0, starts[0] @ U0.T
    yaw = 0.0
    lh, rh = _find(names, "hip", "L"), _find(names, "hip", "R")
    if lh is not None and rh is not None:
        facing = np.cross(pos[lh] - pos[rh], yup)
        if np.linalg.norm(facing) > 1e-9:
            yaw = math.degrees(math.atan2(facing[0], facing[2]))
            if use_frame is None or t_pose:  # a rest pose faces along an axis
                yaw = round(yaw / 90.0) * 90.0
            yaw = round(yaw % 360.0, 6) % 360.0
    Y = np.eye(3)
    if yaw:
        c, s_ = math.cos(math.radians(-yaw)), math.sin(math.radians(-yaw))
        if yaw % 90.0 == 0:
            c, s_ = round(c), round(s_)
        Y = np.array([[c, 0, s_], [0, 1, 0], [-s_, 0, c]], float)
    rest_name = "file" if use_frame is None else f"frame {use_frame}"
    info = Orientation(key, yaw, rest_name, detected, t_pose)
    # The world is only turned upright (U); the rest's facing is taken out of each joint's rest
    # frame (K), so the rest the imitator aligns faces +z while every world position and the
    # heading stay the capture's (the root's rotation carries Y^T).
    if use_frame is not None:
        glob, _ = _posed(bvh)
        K = np.swapaxes((Y @ U)[None] @ glob[use_frame], -1, -2)  # (J, 3, 3)
        return bvh.rebased(U, K), info
    if np.allclose(Y @ U, np.eye(3)):
        return bvh, info
    K = np.broadcast_to((Y @ U).T, (len(names), 3, 3))
    return bvh.rebased(U, K), info


def _text(source: str | os.PathLike[str] | bytes) -> tuple[str, str | None]:
    if isinstance(source, bytes):
        data, path = source, None
    elif isinstance(source, str) and source.lstrip().upper().startswith("HIERARCHY"):
        return source, None
    else:
        path = str(source)
        data = Path(source).read_bytes()
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8"), path
    except UnicodeDecodeError:  # names in a legacy code page: keep every byte
        return data.decode("latin-1"), path


def read_bvh(source: str | os.PathLike[str] | bytes) -> BVH:
    """Parse a BVH file (a path, bytes, or the text itself if it starts with ``HIERARCHY``).

    Raises :class:`BVHParseError` (``path:line: reason``) for a malformed hierarchy, two joints
    of one name, a missing or extra value in a frame line, a short last frame, a row count other
    than ``Frames:`` (at most :data:`~smplmocap.limits.MAX_FRAMES`), a ``Frame Time:`` that is
    not a finite number of seconds of at least 1 / :data:`~smplmocap.limits.MAX_FPS` (a rate
    above it), or a value that is not an ASCII number, finite and at most
    :data:`~smplmocap._numbers.MAX_ABS_VALUE` in magnitude. ``Frames: 0`` (a rest pose only) is
    read, with ``values`` (0, C).
    """
    text, path = _text(source)
    lines = text.splitlines()
    names: list[str] = []
    name_line: dict[str, int] = {}  # joint name -> its (1-based) line
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    ends: dict[int, list[float]] = {}
    stack: list[int] = []  # open joints; -2 marks an End Site block
    pending: int | None = None  # joint (or -2) whose "{" is expected next
    i = 0

    def err(msg: str, ln: int) -> BVHParseError:
        return BVHParseError(msg, path=path, line=ln + 1)

    def floats(tokens: list[str], n: int, ln: int) -> list[float]:
        if len(tokens) != n:
            raise err(f"expected {n} numbers, got {len(tokens)}", ln)
        try:
            vals = [float(t) for t in tokens]
        except ValueError:
            raise err(f"expected numbers, got {' '.join(tokens)!r}", ln) from None
        if not all(math.isfinite(v) for v in vals):
            raise err(f"non-finite value in {' '.join(tokens)!r}", ln)
        for t in tokens:  # float() also takes 1_000, other scripts' digits and 1e300
            try:
                parse_number(t)
            except ValueError as exc:
                raise err(str(exc), ln) from None
        return vals

    def open_block(ln: int) -> None:
        nonlocal pending
        if pending is None:
            raise err("unexpected '{'", ln)
        stack.append(pending)
        pending = None

    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines) or lines[i].strip().upper() != "HIERARCHY":
        raise err("expected 'HIERARCHY' as the first line", min(i, max(len(lines) - 1, 0)))
    i += 1
    while i < len(lines):
        tok = lines[i].split()
        if not tok:
            i += 1
            continue
        brace = len(tok) > 1 and tok[-1] == "{"  # "JOINT name {" on one line
        if brace:
            tok = tok[:-1]
        key = tok[0].upper()
        if key in ("ROOT", "JOINT"):
            if pending is not None:
                raise err("expected '{'", i)
            if key == "ROOT" and (stack or names):
                raise err("only one ROOT is supported", i)
            if key == "JOINT" and (not stack or stack[-1] == -2):
                raise err("JOINT outside a joint block", i)
            if len(tok) < 2:
                raise err(f"{tok[0]} needs a name", i)
            # the name runs to the end of the line (spaces kept, runs of blanks made one)
            name = " ".join(tok[1:])
            if name in name_line:  # joints are mapped and exported by name: one name, one joint
                raise err(f"joint name {name!r} is used twice (first on line {name_line[name]})", i)
            name_line[name] = i + 1
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            offsets.append([math.nan] * 3)
            channels.append(())
            pending = len(names) - 1
        elif key == "END":
            if not stack or stack[-1] == -2:
                raise err("End Site outside a joint block", i)
            pending = -2
        elif key == "{":
            open_block(i)
        elif key == "}":
            if not stack:
                raise err("unbalanced '}'", i)
            stack.pop()
            if not stack:
                i += 1
                break
        elif key == "OFFSET":
            if not stack:
                raise err("OFFSET outside a joint block", i)
            vals = floats(tok[1:], 3, i)
            if stack[-1] == -2:
                ends[stack[-2]] = vals
            else:
                offsets[stack[-1]] = vals
        elif key == "CHANNELS":
            if not stack or stack[-1] == -2:
                raise err("CHANNELS outside a joint block", i)
            try:
                n = int(tok[1])
            except (IndexError, ValueError):
                raise err("CHANNELS needs a count", i) from None
            chs = tuple(tok[2:])
            if len(chs) != n:
                raise err(f"CHANNELS says {n} channels but lists {len(chs)}", i)
            bad = [c for c in chs if c not in _VALID_CHANNELS]
            if bad:
                raise err(f"unknown channel {bad[0]!r} (expected X/Y/Z position/rotation)", i)
            if len(set(chs)) != len(chs):
                raise err(f"channel listed twice in {' '.join(chs)}", i)
            channels[stack[-1]] = chs
        else:
            raise err(f"unexpected {tok[0]!r} in HIERARCHY", i)
        if brace:
            open_block(i)
        i += 1
    else:
        raise err("file ends inside HIERARCHY (missing '}')", len(lines) - 1)
    if not names:
        raise err("no ROOT joint", i)
    for j, o in enumerate(offsets):
        if math.isnan(o[0]):
            raise err(f"joint {names[j]!r} has no OFFSET", i)
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines) or lines[i].strip().upper() != "MOTION":
        raise err("expected 'MOTION' after the hierarchy", min(i, len(lines) - 1))
    i += 1
    header: dict[str, str] = {}
    header_line: dict[str, int] = {}
    for key in ("frames", "frame time"):
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines) or ":" not in lines[i]:
            raise err(f"expected '{key.title()}:' line", min(i, len(lines) - 1))
        k, _, v = lines[i].partition(":")
        if " ".join(k.split()).lower() != key:
            raise err(f"expected '{key.title()}:', got {k.strip()!r}", i)
        header[key], header_line[key] = v.strip(), i
        i += 1
    try:
        if not header["frames"].isascii() or "_" in header["frames"]:
            raise ValueError(header["frames"])
        nf = int(header["frames"])
    except ValueError:
        raise err(f"bad 'Frames:' value {header['frames']!r}", header_line["frames"]) from None
    if nf > MAX_FRAMES:
        raise err(f"'Frames: {nf}' is more than the {MAX_FRAMES:,} frames accepted",
                  header_line["frames"])  # fmt: skip
    try:
        frame_time = parse_number(header["frame time"])
    except ValueError:
        frame_time = math.nan
    if not (frame_time > 0 and math.isfinite(frame_time)):
        raise err(
            f"'Frame Time:' must be a positive number of seconds, got {header['frame time']!r}",
            header_line["frame time"],
        )
    if 1.0 / frame_time > MAX_FPS:  # 1e-300 s would be read as 1e+300 frames/s
        raise err(
            f"'Frame Time: {header['frame time']}' is {1.0 / frame_time:.6g} frames/s, above the "
            f"{MAX_FPS:,.0f} accepted (at least {1.0 / MAX_FPS:g} s per frame)",
            header_line["frame time"],
        )
    if nf < 0:
        raise err(f"'Frames: {nf}' is negative", header_line["frames"])
    nc = sum(len(c) for c in channels)
    row_at = [k for k in range(i, len(lines)) if lines[k].strip()]  # frame lines, file order
    if len(row_at) < nf:
        last = row_at[-1] if row_at else header_line["frame time"]
        raise err(f"'Frames: {nf}' but only {len(row_at)} frame lines follow", last)
    if len(row_at) > nf:
        raise err(f"'Frames: {nf}' but {len(row_at)} frame lines follow (extra line)", row_at[nf])
    rows = [lines[k] for k in row_at]
    counts = [len(r.split()) for r in rows]
    for k, c in enumerate(counts):
        if c != nc:
            kind = "short frame" if k == nf - 1 and c < nc else "frame line"
            raise err(f"{kind} has {c} values, the hierarchy has {nc} channels", row_at[k])
    block = " ".join(rows)
    if not block.isascii() or "_" in block:  # NumPy, as float(), takes 1_000 and ١٢
        k = next(k for k, r in enumerate(rows) if not r.isascii() or "_" in r)
        raise err("non-numeric value in the MOTION section (ASCII numbers only)", row_at[k])
    try:
        values = np.array(block.split(), dtype=np.float64)
    except ValueError:
        for k, r in enumerate(rows):  # find the line for the message
            try:
                np.array(r.split(), dtype=np.float64)
            except ValueError:
                raise err("non-numeric value in the MOTION section", row_at[k]) from None
        raise  # pragma: no cover - the line loop always finds it
    values = values.reshape(nf, nc)
    if not np.isfinite(values).all():
        k = int(np.flatnonzero(~np.isfinite(values).all(axis=1))[0])
        raise err("non-finite value (NaN or infinity) in a frame line", row_at[k])
    if not (np.abs(values) <= MAX_ABS_VALUE).all():
        k = int(np.flatnonzero(~(np.abs(values) <= MAX_ABS_VALUE).all(axis=1))[0])
        raise err(f"a value of magnitude above {MAX_ABS_VALUE:g} in a frame line", row_at[k])
    end_sites = np.full((len(names), 3), np.nan)
    for j, e in ends.items():
        end_sites[j] = e
    return BVH(
        names=tuple(names),
        parents=np.array(parents, dtype=np.int64),
        offsets=np.array(offsets, dtype=np.float64),
        end_sites=end_sites,
        channels=tuple(channels),
        values=values,
        frame_time=frame_time,
        path=path,
    )


def bvh_joint_positions(bvh: BVH) -> NDArray[np.float64]:
    """(F, J, 3) world joint positions, file units and axes, joints in ``bvh.names`` order."""
    return _posed(bvh)[1]


def read_capture(
    source: str | os.PathLike[str] | bytes,
    *,
    scale: float | None = None,
    fps: float | None = None,
    up: str | None = None,
) -> Capture:
    """A BVH file as the :class:`~smplmocap.capture.mocap.Capture` every stage reads (:func:`capture_of`).

    The capture rate comes from its ``Frame Time:`` unless ``fps`` is given, the length unit is
    detected from the body's height unless ``scale`` (metres per file unit) is given
    (:func:`detect_scale`), and its up axis, facing and rest pose are made Y up, facing +z
    (:func:`standardise`) unless ``up`` names the up axis. The capture says what was found:
    ``rest_is_t_pose`` (the rest used is a T-pose), ``joint_axes=False`` (BVH joints turn about
    their parent's axes), ``smpl_names`` (every SMPL body joint's name is a joint's: this
    package's own export, in SMPL's rest frame), ``up``, ``unit`` (a key of
    :data:`UNIT_SCALES`, or ``"given"``), ``orientation`` (:class:`Orientation`) and ``source``
    (the BVH as turned). Logs a warning naming ``--scale`` when the body's height is not a
    human's. Raises :class:`BVHParseError` for a malformed file.
    """
    return capture_of(read_bvh(source), scale=scale, fps=fps, up=up)


def capture_of(
    data: BVH,
    *,
    scale: float | None = None,
    fps: float | None = None,
    up: str | None = None,
    rest_if_empty: bool = False,
) -> Capture:
    """:func:`read_capture` of a parsed :class:`BVH` (or another reader's joint hierarchy in
    that form: :meth:`smplmocap.formats.fbx.FBX.to_bvh`). rest_if_empty : a motion of no frames
    (``Frames: 0``) becomes one frame of its rest pose, every channel zero."""
    if rest_if_empty and data.num_frames == 0:
        log.info("%s: no frames (Frames: 0): its rest pose, as one frame", data.path or "BVH")
        data = dataclasses.replace(data, values=np.zeros((1, data.values.shape[1])))
    data, orientation = standardise(data, up=up)
    unit = "given"
    where = data.path or "BVH"
    if scale is None:
        scale, unit = detect_scale(data)
        log.info("%s: length unit %s (%.5g m per unit), from the body's height", where, unit, scale)
    rest = data.rest_positions(float(scale))
    height = float(np.ptp(rest[:, 1])) if len(rest) else 0.0
    lo, hi = HUMAN_HEIGHT_RANGE
    if not lo <= height <= hi:
        log.warning(
            "%s: rest height is %.3f m at %.5g m per unit, outside the human range %.1f-%.1f m; %s",
            where, height, scale, lo, hi,
            "check the --scale given (metres per file unit)" if unit == "given"
            else f"pass --scale (metres per file unit) if the length unit is not {unit}",
        )  # fmt: skip
    capture = data.to_capture(
        float(scale),
        rest_is_t_pose=orientation.t_pose,
        smpl_names=set(BODY_JOINT_NAMES) <= set(data.names),
        up=orientation.up,
        unit=unit,
        orientation=orientation,
    )
    return capture.with_fps(fps)
