"""BVH (Biovision hierarchy) writer and reader for the model's skeleton (SMPL's 24 joints,
SMPL+H's 52, SMPL-X's 55; the joints are named as the model names them).

Written layout (stated here and in the file's joint blocks, where BVH readers look):

- ``HIERARCHY``: ``ROOT pelvis`` then SMPL's joints depth-first (children in SMPL index order),
  ``OFFSET`` = rest joint J_k - J_parent for the motion's betas (the pelvis' offset is 0 0 0 and
  its position channels carry its absolute position, which every reader agrees on), in metres
  (``units="m"``) or centimetres (``units="cm"``). Leaf joints (feet, head, hands) get an
  ``End Site`` reaching the end of their body part.
- Channels: root ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``, other joints
  ``Zrotation Xrotation Yrotation``; angles in degrees. As in every BVH reader, channels compose
  left to right: the joint's local rotation is R = Rz(z) @ Rx(x) @ Ry(y) (column vectors), i.e.
  SciPy's intrinsic ``"ZXY"``. A joint's world transform is parent @ T(offset) @ R.
- ``MOTION``: ``Frames: F``, ``Frame Time: 1/fps`` seconds, one line per frame.
- Y-up (the BVH convention); ``up="z"`` expresses everything in a Z-up frame instead (offsets,
  positions and rotations conjugated by the +90 degree X rotation).

The reader lives in :mod:`smplmocap.formats.bvh` (``read_bvh``, ``bvh_joint_positions`` are re-exported
here); it reads any channel order and position channels on any joint, other programs' files too.
"""

from __future__ import annotations

import logging
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from .._io import atomic_open
from ..capture.mocap import offsets_from_positions
from ..formats.bvh import (  # the reader, re-exported
    BVH,
    BVHParseError,
    bvh_joint_positions,
    read_bvh,
)
from ..geometry.kinematics import depth_first
from ..pipeline import resolve_model
from ._util import (
    ExportError,
    RestBody,
    output_file,
    prepare_motion,
    rest_body,
    up_rotation,
)

log = logging.getLogger(__name__)

__all__ = ["BVH", "BVHParseError", "bvh_joint_positions", "bvh_text", "export_bvh", "read_bvh"]

ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")
_UNITS = {"m": 1.0, "cm": 100.0}


def _depth_first(parents: NDArray[np.int64]) -> list[int]:
    """Joint order of the BVH nesting (one root: a BVH hierarchy has one ROOT per file here)."""
    roots = int(np.count_nonzero(np.asarray(parents) < 0))
    if roots != 1:
        raise ExportError(f"BVH needs a single root joint, the model has {roots}")
    return depth_first(parents)


def _end_sites(body: RestBody) -> NDArray[np.float64]:
    """(J, 3) End Site offsets for leaf joints (NaN for the others).

    A leaf's end site points from the joint to the far end of the vertices it dominates (the
    vertex farthest along the incoming bone direction), or half the incoming bone when none.
    """
    nj = body.joints.shape[0]
    has_child = np.zeros(nj, bool)
    has_child[body.parents[body.parents >= 0]] = True
    out = np.full((nj, 3), np.nan)
    owner = np.argmax(body.weights, axis=1)  # (N,) dominant joint of every vertex
    for j in np.flatnonzero(~has_child):
        p = body.parents[j]
        bone = body.joints[j] - body.joints[p] if p >= 0 else np.array([0.0, 0.1, 0.0])
        direction = bone / max(np.linalg.norm(bone), 1e-9)
        v = body.vertices[owner == j] - body.joints[j]  # (n, 3)
        reach = v @ direction if v.size else np.zeros(0)
        out[j] = direction * (
            reach.max() if reach.size and reach.max() > 1e-4 else 0.5 * np.linalg.norm(bone)
        )
    return out


def bvh_text(
    motion: Any,
    model: Any = None,
    *,
    units: str = "m",
    up: str = "y",
    frames: str | slice | None = None,
) -> str:
    """The BVH file contents for ``motion`` (see the module docstring for the layout).

    motion : SMPLMotion (pose (F, 24, 3) radians, trans (F, 3) metres, betas, fps).
    model : SMPLModel (None = bundled stand-in body) whose rest joints for ``motion.betas`` give
        the offsets.
    """
    if units not in _UNITS:
        raise ExportError(f"BVH units must be 'm' or 'cm', got {units!r}")
    scale = _UNITS[units]
    model = resolve_model(model)
    sel, idx = prepare_motion(motion, model, frames)
    # --frames 0:240:2 keeps every 2nd frame: the file's frames are 2 capture frames apart
    step = abs(int(idx[1] - idx[0])) if idx.size > 1 else 1
    U = up_rotation(up)  # (3, 3)
    body = rest_body(model, sel.betas)
    parents = body.parents
    nj = parents.shape[0]
    order = _depth_first(parents)
    offsets = offsets_from_positions(body.joints, parents)  # (J, 3) metres, library frame
    offsets[parents < 0] = 0.0  # the root's place is in its position channels
    ends = _end_sites(body)
    offsets = offsets @ U.T * scale  # (J, 3) file units, file frame
    ends = ends @ U.T * scale

    pose = np.asarray(sel.pose, dtype=np.float64)  # (F, J, 3) rotvecs
    nf = pose.shape[0]
    rotmats = Rotation.from_rotvec(pose.reshape(-1, 3)).as_matrix().reshape(nf, nj, 3, 3)
    rotmats = U @ rotmats @ U.T  # (F, J, 3, 3) change of basis to the file frame
    with warnings.catch_warnings():  # gimbal lock is harmless here: the angles still compose to R
        warnings.simplefilter("ignore", UserWarning)
        eul = Rotation.from_matrix(rotmats[:, order].reshape(-1, 3, 3)).as_euler(
            "ZXY", degrees=True
        )
    eul = eul.reshape(nf, nj * 3)  # (F, 3J) degrees, joints in file order, (z, x, y) each
    root = order[0]
    root_pos = (
        (body.joints[root][None] + np.asarray(sel.trans, dtype=np.float64)) @ U.T * scale
    )  # (F, 3)
    values = np.concatenate([root_pos, eul], axis=1)  # (F, 3 + 3J)

    lines = ["HIERARCHY"]
    depth_of = np.zeros(nj, int)
    # emit the hierarchy depth-first, closing braces when the walk climbs back up
    open_stack: list[int] = []
    for j in order:
        while open_stack and open_stack[-1] != parents[j]:
            _close(lines, open_stack, ends, depth_of)
        depth_of[j] = len(open_stack)
        ind = "\t" * depth_of[j]
        kw = "ROOT" if parents[j] < 0 else "JOINT"
        lines.append(f"{ind}{kw} {body.names[j]}")
        lines.append(f"{ind}{{")
        o = offsets[j] if parents[j] >= 0 else np.zeros(3)
        lines.append(f"{ind}\tOFFSET {o[0]:.6f} {o[1]:.6f} {o[2]:.6f}")
        ch = ROOT_CHANNELS if parents[j] < 0 else JOINT_CHANNELS
        lines.append(f"{ind}\tCHANNELS {len(ch)} {' '.join(ch)}")
        open_stack.append(j)
    while open_stack:
        _close(lines, open_stack, ends, depth_of)
    lines.append("MOTION")
    lines.append(f"Frames: {nf}")
    lines.append(f"Frame Time: {step / float(sel.fps):.10f}")
    header = "\n".join(lines) + "\n"
    row = " ".join(["%.6f"] * values.shape[1]) + "\n"
    body_text = (row * nf) % tuple(values.ravel().tolist())
    return header + body_text


def _close(
    lines: list[str], open_stack: list[int], ends: NDArray[np.float64], depth_of: NDArray[Any]
) -> None:
    j = open_stack.pop()
    ind = "\t" * depth_of[j]
    if not np.isnan(ends[j, 0]):
        e = ends[j]
        lines += [
            f"{ind}\tEnd Site",
            f"{ind}\t{{",
            f"{ind}\t\tOFFSET {e[0]:.6f} {e[1]:.6f} {e[2]:.6f}",
            f"{ind}\t}}",
        ]
    lines.append(f"{ind}}}")


def export_bvh(
    motion: Any,
    model: Any = None,
    path: str | os.PathLike[str] = "motion.bvh",
    *,
    units: str = "m",
    up: str = "y",
    frames: str | slice | None = None,
    overwrite: bool = False,
) -> Path:
    """Write ``motion`` as BVH (see the module docstring); atomic, refuses to overwrite by default."""
    p = output_file(path, ".bvh", "BVH", overwrite=overwrite)
    text = bvh_text(motion, model, units=units, up=up, frames=frames)
    with atomic_open(p, "w", overwrite=overwrite, encoding="ascii", newline="\n") as fh:
        fh.write(text)
    log.info("wrote %s", p)
    return p
