"""BVH (Biovision hierarchy) writer and reader for SMPL's 24-joint skeleton.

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

The reader (:func:`read_bvh`, :func:`bvh_joint_positions`) handles any channel order and
position channels on any joint, so it reads other programs' files too.
"""

from __future__ import annotations

import logging
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from ._export_util import (
    ExportError,
    RestBody,
    output_file,
    prepare_motion,
    rest_body,
    up_rotation,
)
from ._io import atomic_open
from ._numbers import MAX_ABS_VALUE, parse_number
from .errors import LocatedError
from .kinematics import chain_positions, compose_chain, depth_first
from .limits import MAX_FRAMES
from .mocap import offsets_from_positions
from .pipeline import resolve_model

log = logging.getLogger(__name__)

__all__ = ["BVH", "BVHParseError", "bvh_joint_positions", "bvh_text", "export_bvh", "read_bvh"]

ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")
_UNITS = {"m": 1.0, "cm": 100.0}


class BVHParseError(LocatedError):
    """A BVH file that does not follow the format; the message names the file and line."""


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
    sel, _ = prepare_motion(motion, model, frames)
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
    lines.append(f"Frame Time: {1.0 / float(sel.fps):.10f}")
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


# ---- reader ---------------------------------------------------------------------------------


@dataclass(frozen=True, repr=False)
class BVH:
    """A parsed BVH file. Joints in file (depth-first) order; values in the file's units.

    names : J joint names; parents : (J,) int, -1 for the root
    offsets : (J, 3) float64; end_sites : (J, 3) float64, NaN where a joint has no End Site
    channels : per joint, its channel names in file order
    values : (F, C) float64 motion matrix, columns in channel order
    frame_time : seconds per frame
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

    def __repr__(self) -> str:
        return f"BVH({len(self.names)} joints, {self.num_frames} frames @ {self.fps:g} Hz, path={self.path})"


_VALID_CHANNELS = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"}


def read_bvh(source: str | os.PathLike[str]) -> BVH:
    """Parse a BVH file (path, or the text itself if it starts with ``HIERARCHY``)."""
    path: str | None
    if isinstance(source, str) and source.lstrip().upper().startswith("HIERARCHY"):
        text, path = source, None
    else:
        path = str(source)
        text = Path(source).read_text(encoding="utf-8", errors="replace")
    lines = text.splitlines()
    names: list[str] = []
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
            return [parse_number(t) for t in tokens]
        except ValueError as exc:
            raise err(f"expected numbers, got {' '.join(tokens)!r} ({exc})", ln) from None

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
        key = tok[0].upper()
        if key in ("ROOT", "JOINT"):
            if key == "ROOT" and (stack or names):
                raise err("only one ROOT is supported", i)
            if key == "JOINT" and (not stack or stack[-1] == -2):
                raise err("JOINT outside a joint block", i)
            if len(tok) < 2:
                raise err(f"{tok[0]} needs a name", i)
            names.append(" ".join(tok[1:]))
            parents.append(stack[-1] if stack else -1)
            offsets.append([np.nan] * 3)
            channels.append(())
            pending = len(names) - 1
        elif key == "END":
            if not stack or stack[-1] == -2:
                raise err("End Site outside a joint block", i)
            pending = -2
        elif key == "{":
            if pending is None:
                raise err("unexpected '{'", i)
            stack.append(pending)
            pending = None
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
            channels[stack[-1]] = chs
        else:
            raise err(f"unexpected {tok[0]!r} in HIERARCHY", i)
        i += 1
    else:
        raise err("file ends inside HIERARCHY (missing '}')", len(lines) - 1)
    if not names:
        raise err("no ROOT joint", i)
    for j, o in enumerate(offsets):
        if np.isnan(o[0]):
            raise err(f"joint {names[j]!r} has no OFFSET", i)
    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines) or lines[i].strip().upper() != "MOTION":
        raise err("expected 'MOTION' after the hierarchy", min(i, len(lines) - 1))
    i += 1
    header: dict[str, str] = {}
    for key in ("frames", "frame time"):
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines) or ":" not in lines[i]:
            raise err(f"expected '{key.title()}:' line", min(i, len(lines) - 1))
        k, _, v = lines[i].partition(":")
        if k.strip().lower() != key:
            raise err(f"expected '{key.title()}:', got {k.strip()!r}", i)
        header[key] = v.strip()
        i += 1
    try:
        if not (header["frames"].isascii() and header["frames"].isdigit()):
            raise ValueError(header["frames"])
        nf = int(header["frames"]) if len(header["frames"]) <= 10 else MAX_FRAMES + 1
        frame_time = parse_number(header["frame time"])
    except ValueError:
        raise err("bad 'Frames:' or 'Frame Time:' value", i - 1) from None
    if nf > MAX_FRAMES:
        raise err(
            f"'Frames: {header['frames'][:20]}' is more than the {MAX_FRAMES:,} allowed", i - 2
        )
    if not frame_time > 0:
        raise err(f"'Frame Time: {header['frame time']}' must be positive", i - 1)
    nc = sum(len(c) for c in channels)
    rows = [ln for ln in lines[i:] if ln.strip()]
    if len(rows) < nf:
        raise err(f"'Frames: {nf}' but only {len(rows)} frame lines follow", len(lines) - 1)
    joined = " ".join(rows[:nf])
    try:
        if not joined.isascii() or "_" in joined:  # float() would take 1_000 and other digits
            raise ValueError(joined)
        values = np.array(joined.split(), dtype=np.float64)
        if not (np.abs(values) <= MAX_ABS_VALUE).all():
            raise ValueError("not finite")
    except ValueError:
        for k, r in enumerate(rows[:nf]):  # the first bad value, for its line
            for t in r.split():
                try:
                    parse_number(t)
                except ValueError as exc:
                    raise err(
                        f"non-numeric value in the MOTION section: {exc}", lines.index(r, i)
                    ) from None
        raise err("non-numeric value in the MOTION section", i) from None
    if values.size != nf * nc:
        counts = [len(r.split()) for r in rows[:nf]]
        bad_row = next((k for k, c in enumerate(counts) if c != nc), 0)
        raise err(
            f"frame line has {counts[bad_row]} values, the hierarchy has {nc} channels", i + bad_row
        )
    end_sites = np.full((len(names), 3), np.nan)
    for j, e in ends.items():
        end_sites[j] = e
    return BVH(
        names=tuple(names),
        parents=np.array(parents, dtype=np.int64),
        offsets=np.array(offsets, dtype=np.float64),
        end_sites=end_sites,
        channels=tuple(channels),
        values=values.reshape(nf, nc),
        frame_time=frame_time,
        path=path,
    )


def bvh_joint_positions(bvh: BVH) -> NDArray[np.float64]:
    """(F, J, 3) world joint positions, file units and axes, joints in ``bvh.names`` order.

    Each joint's local transform is T(offset) @ T(position channels) @ R(rotation channels in
    file order, composed left to right); world = parent world @ local.
    """
    nf = bvh.num_frames
    nj = len(bvh.names)
    local_R = np.broadcast_to(np.eye(3), (nf, nj, 3, 3)).copy()  # (F, J, 3, 3)
    local_t = np.broadcast_to(bvh.offsets, (nf, nj, 3)).copy()  # (F, J, 3)
    col = 0
    for j in range(nj):
        rot_axes, rot_cols = "", []
        for c in bvh.channels[j]:
            if c.endswith("position"):
                local_t[:, j, "XYZ".index(c[0])] += bvh.values[:, col]
            else:
                rot_axes += c[0]
                rot_cols.append(col)
            col += 1
        if rot_axes:
            local_R[:, j] = Rotation.from_euler(
                rot_axes, bvh.values[:, rot_cols], degrees=True
            ).as_matrix()
    world_R = compose_chain(local_R, bvh.parents)  # parents precede children in file order
    roots = np.flatnonzero(np.asarray(bvh.parents) < 0)
    return chain_positions(world_R, local_t, bvh.parents, local_t[:, roots])
