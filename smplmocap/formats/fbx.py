"""FBX reader into the project's motion model, through ufbx (the maintained ufbx C library).

- :func:`read_fbx`   a binary or ASCII FBX 7.x file -> :class:`FBX`: the armature's bone tree,
  its rest transforms and every frame's bone world transforms of one animated take
- :meth:`FBX.to_bvh`      the same motion as an in-memory :class:`smplmocap.formats.bvh.BVH` (metres,
  6 channels per joint), so that everything a BVH goes through takes FBX captures unchanged
- :meth:`FBX.to_capture`  the format-neutral :class:`smplmocap.capture.mocap.Capture`
- :func:`is_fbx`     the name or the first bytes say FBX

How it is read (the decisions):

- ufbx evaluates each node's full local transform chain per frame (translation, pre-rotation,
  rotation in its order, post-rotation, pivots and offsets, scale); the world transforms are
  composed here from those, so pre- and post-rotations (MotionBuilder, Maya) are included.
  Scale-inheritance modes are compensated by ufbx (``InheritModeHandling.COMPENSATE``) so that
  the plain product of local transforms is the world.
- ufbx converts the scene on load to a right-handed, Y-up world in metres (its root
  transform), whatever axis system and unit scale the file declares; the file's own up axis
  and unit are kept in :attr:`FBX.file_up` / :attr:`FBX.file_unit_m`.
- The capture rate is the file's time mode (``frames_per_second``); a take's frames are the
  whole frames of its time span.
- Takes (animation stacks) without animation curves are ignored (Mixamo writes an empty
  ``Take 001`` beside ``mixamo.com``); a file with no animated take or several needs
  ``take=`` (``--take NAME``) unless one is the only one.
- The skeleton is the bone (``LimbNode``) nodes of the largest bone tree; meshes, the
  armature's Null and other nodes are not joints, but their transforms are in the bones' world.
- The rest is the skin's bind pose where the file has one (Mixamo's T-pose; Blender writes the
  pose of the current frame as the bones' own transforms, and the rest only there), else the
  nodes' own (unanimated) transforms.

The ufbx side (loading the scene, copying the take) is :mod:`smplmocap.formats._fbx_scene`,
which runs in a child process of its own and imports only NumPy and ufbx; :func:`assemble` here
composes the world transforms from what it copied.
"""

from __future__ import annotations

import logging
import os
import pickle
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

# a module, not its names: the FBX reader's child process sets the caller's limits on it
import smplmocap.limits as limits  # noqa: PLR0402 (`from .. import` would import the package top)

from .._io import read_head
from .._optional import require
from ._fbx_scene import FBX_MAGIC, FBXReadError  # re-exported: the reader's
from .bvh import BVH

log = logging.getLogger(__name__)

__all__ = ["FBX", "FBX_MAGIC", "FBXReadError", "assemble", "is_fbx", "read_fbx"]

#: the channels of every joint in :meth:`FBX.to_bvh` (rotation ``Rz Rx Ry``)
BVH_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")


def is_fbx(path: str | os.PathLike[str]) -> bool:
    """True for a ``.fbx`` suffix, a binary FBX's magic bytes, or an ASCII FBX's header comment."""
    p = Path(path)
    if p.suffix.lower() == ".fbx":
        return True
    head = read_head(p)
    return head.startswith(FBX_MAGIC) or head.lstrip(b"\xef\xbb\xbf \t\r\n").startswith(b"; FBX ")


@dataclass(frozen=True, repr=False, eq=False)
class FBX:
    """One take of an FBX armature. Joints parents first; metres, Y-up, right-handed.

    names : J bone names (as in the file, ``mixamorig:Hips`` ...); parents : (J,) int64, -1 root
    rest_rotmats : (J, 3, 3) float64, rest world rotations; rest_positions : (J, 3) metres
    rotmats : (F, J, 3, 3) float64 world rotations; positions : (F, J, 3) float64 metres
    fps : the file's frame rate; take : the take read; takes : every animated take's name
    file_up : the up axis the file declares (``"+y"``, ``"+z"`` ...); file_unit_m : metres per
    file unit it declares; version : FBX version (7400 ...); ascii : an ASCII FBX
    """

    names: tuple[str, ...]
    parents: NDArray[np.int64]
    rest_rotmats: NDArray[np.float64]
    rest_positions: NDArray[np.float64]
    rotmats: NDArray[np.float64]
    positions: NDArray[np.float64]
    fps: float
    take: str
    takes: tuple[str, ...]
    file_up: str
    file_unit_m: float
    version: int
    ascii: bool
    creator: str = ""
    path: str | None = None

    @property
    def num_frames(self) -> int:
        return int(self.positions.shape[0])

    def __repr__(self) -> str:
        return (
            f"FBX({Path(self.path).name if self.path else '<bytes>'!r}, take={self.take!r}, "
            f"joints={len(self.names)}, frames={self.num_frames}, fps={self.fps:g})"
        )

    def to_bvh(self) -> Any:
        """The take as a :class:`smplmocap.formats.bvh.BVH` in metres with the same world positions.

        BVH joint frames are the world axes at rest, so joint ``j``'s BVH world rotation is
        ``G_j = R_j rest_R_j^T`` (its FBX world rotation without its rest orientation); its
        local rotation ``G_parent^T G_j``, written as ``Zrotation Xrotation Yrotation``
        degrees; its position channels the translation from its parent in the parent's BVH
        frame ``G_parent^T (p_j - p_parent)`` (the root: its world position); OFFSETs the rest
        translations. The bone tips of leaves are the ``*_End`` joints the file has, so there
        are no End Sites.
        """
        par = self.parents
        glob = self.rotmats @ np.swapaxes(self.rest_rotmats, -1, -2)[None]  # (F, J, 3, 3)
        pos = self.positions
        f, j = pos.shape[:2]
        local = glob.copy()
        trans = pos.copy()
        kids = np.flatnonzero(par >= 0)
        if len(kids):
            gp = glob[:, par[kids]]  # (F, K, 3, 3)
            local[:, kids] = np.swapaxes(gp, -1, -2) @ glob[:, kids]
            d = pos[:, kids] - pos[:, par[kids]]
            trans[:, kids] = (np.swapaxes(gp, -1, -2) @ d[..., None])[..., 0]
        offsets = self.rest_positions.copy()
        offsets[kids] -= self.rest_positions[par[kids]]
        if f:
            eul = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_euler("ZXY", degrees=True)
            eul = eul.reshape(f, j, 3)
        else:
            eul = np.zeros((0, j, 3))
        values = np.concatenate([trans, eul], axis=-1).reshape(f, j * 6)
        return BVH(
            names=self.names,
            parents=par.copy(),
            offsets=offsets,
            end_sites=np.full((j, 3), np.nan),
            channels=(BVH_CHANNELS,) * j,
            values=values,
            frame_time=1.0 / self.fps,
            path=self.path,
        )

    def to_capture(self) -> Any:
        """The take as :class:`smplmocap.capture.mocap.Capture` (metres; :meth:`to_bvh`'s rig)."""
        return self.to_bvh().to_capture(1.0)


def _fail(path: str | None, msg: str) -> FBXReadError:
    return FBXReadError(msg, path=path)


def read_fbx(
    source: str | os.PathLike[str] | bytes,
    *,
    take: str | None = None,
    path: str | None = None,
) -> FBX:
    """Read one take of an FBX file's armature (see the module docstring).

    source : a path, or the file's bytes (``path`` then names it in messages).
    take : the FBX name of the animation stack to read; None: the only animated one.
    Raises :class:`FBXReadError` (one line naming the file) for a file ufbx cannot parse, one
    that is not FBX, one without bones, without an animated take or with several (and no
    ``take``), and one over :mod:`smplmocap.limits`; MissingDependencyError without ufbx.
    """
    require("ufbx", "fbx", why="reading FBX")  # the one-line message here, before a child runs
    if isinstance(source, bytes):
        data = source
    else:
        path = str(source)
        p = Path(source)
        if not p.is_file():
            if p.is_dir():
                raise IsADirectoryError(f"{p}: is a folder, expected an FBX file")
            if p.exists():
                raise FileNotFoundError(f"{p}: not a regular file, expected an FBX file")
            raise FileNotFoundError(f"{p}: FBX file not found")
        size = p.stat().st_size
        if size > limits.MAX_FBX_FILE_BYTES:
            raise _fail(path, f"{size} bytes, over the {limits.MAX_FBX_FILE_BYTES} accepted for an FBX")
        data = p.read_bytes()
    if len(data) > limits.MAX_FBX_FILE_BYTES:
        raise _fail(path, f"{len(data)} bytes, over the {limits.MAX_FBX_FILE_BYTES} accepted for an FBX")
    if not data:
        raise _fail(path, "empty file, expected an FBX")
    if not (data.startswith(FBX_MAGIC) or data.lstrip(b"\xef\xbb\xbf \t\r\n").startswith(b";")):
        head = data[:32].lstrip()
        what = "an OBJ mesh" if head[:2] in (b"# ", b"v ", b"o ", b"mt", b"g ") else "not FBX"
        raise _fail(path, f"{what}: an FBX file starts with 'Kaydara FBX Binary' or '; FBX'")
    return _read_isolated(data, take, path)


def _read_isolated(data: bytes, take: str | None, path: str | None) -> FBX:
    """:func:`_fbx_scene.scene_outcome` in a fresh Python process (``python -m
    smplmocap.formats._fbx_scene``), so that a
    crash inside ufbx's C code, which its 0.0.5 bindings can have when a wrapper outlives its
    scene, ends that process with a one-line error and never the caller's (a notebook kernel, a
    test run, a pool worker). A new interpreter inherits nothing: no other scene's wrappers, no
    threads. The request and the result (plain values) travel as pickles."""
    bounds = {k: v for k, v in vars(limits).items() if k.isupper() and isinstance(v, (int, float))}
    request = pickle.dumps((data, take, path, bounds), protocol=pickle.HIGHEST_PROTOCOL)
    env = dict(os.environ)
    here = str(Path(__file__).resolve().parents[2])  # this smplmocap, whatever the child's path
    rest = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join([here, *rest])
    proc = subprocess.run([sys.executable, "-m", "smplmocap.formats._fbx_scene"], input=request,
                          capture_output=True, env=env, check=False)  # fmt: skip
    if proc.returncode != 0:
        log.debug("%s: the FBX reader exited with %s: %s", path, proc.returncode, proc.stderr[-2000:])
        raise _fail(path, f"the FBX reader (ufbx) crashed on this file (exit code {proc.returncode})")
    kind, value = pickle.loads(proc.stdout)  # our own child's answer: plain values only
    if kind == "error":
        raise _fail(path, value)
    return assemble(value)


def assemble(take: dict[str, Any]) -> FBX:
    """The :class:`FBX` of what :func:`_fbx_scene.scene_outcome` copied from a scene: the
    world transforms composed from each frame's locals, the rest from the bind pose where the
    file has one. NumPy only."""
    path = take["path"]
    cpar = np.asarray(take["chain_parents"], np.int64)
    rest_w = _compose(_local_matrices(take["rest_locals"][None]), cpar)[0]  # (N, 4, 4)
    world = _compose(_local_matrices(take["locals"]), cpar)  # (F, N, 4, 4)
    at = take["order"]
    rest_w, world = rest_w[at], world[:, at]
    if any(b is not None for b in take["bind"]):
        rest_w = _bind_rest(rest_w, take["parents"], take["bind"])
    if not (np.isfinite(world).all() and np.isfinite(rest_w).all()):
        raise _fail(path, "non-finite bone transforms in the take")
    return FBX(
        names=take["names"],
        parents=take["parents"],
        rest_rotmats=_orthonormal(rest_w[:, :3, :3]),
        rest_positions=rest_w[:, :3, 3].copy(),
        rotmats=_orthonormal(world[..., :3, :3]),
        positions=world[..., :3, 3].copy(),
        fps=take["fps"],
        take=take["take"],
        takes=take["takes"],
        file_up=take["file_up"],
        file_unit_m=take["file_unit_m"],
        version=take["version"],
        ascii=take["ascii"],
        creator=take["creator"],
        path=path,
    )


def _bind_rest(
    nodes_rest: NDArray[np.float64],
    parents: NDArray[np.int64],
    bind: list[NDArray[np.float64] | None],
) -> NDArray[np.float64]:
    """(J, 4, 4) rest world matrices: each bone's bind pose where the file has one (a skinned
    mesh's bind pose is the rig's rest; Blender writes the current pose as the bones' own
    transforms), else its parent's rest carried by the bone's own offset from that parent."""
    out = nodes_rest.copy()
    for j, p in enumerate(parents.tolist()):
        if bind[j] is not None:
            out[j] = bind[j]
        elif p >= 0:
            out[j] = out[p] @ np.linalg.inv(nodes_rest[p]) @ nodes_rest[j]
    return out


def _local_matrices(raw: NDArray[np.float64]) -> NDArray[np.float64]:
    """(..., 10) translation, quaternion (x y z w), scale -> (..., 4, 4) ``T R S``."""
    shape = raw.shape[:-1]
    q = raw[..., 3:7].reshape(-1, 4)
    norm = np.linalg.norm(q, axis=1)
    q = np.where(norm[:, None] > 1e-12, q, np.array([0.0, 0.0, 0.0, 1.0]))
    rot = Rotation.from_quat(q).as_matrix().reshape(*shape, 3, 3)
    m = np.zeros((*shape, 4, 4))
    m[..., :3, :3] = rot * raw[..., None, 7:10]
    m[..., :3, 3] = raw[..., :3]
    m[..., 3, 3] = 1.0
    return m


def _compose(local: NDArray[np.float64], parents: NDArray[np.int64]) -> NDArray[np.float64]:
    """(F, N, 4, 4) world matrices from locals, parents before children (-1: the world)."""
    world = np.empty_like(local)
    for i, p in enumerate(parents.tolist()):
        world[:, i] = local[:, i] if p < 0 else world[:, p] @ local[:, i]
    return world


def _orthonormal(m: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation nearest to each (..., 3, 3) matrix (scale and shear taken out)."""
    u, _, vt = np.linalg.svd(m)
    r = u @ vt
    flip = np.linalg.det(r) < 0  # a mirrored node: keep a rotation
    if flip.any():
        u[flip, :, -1] *= -1
        r = u @ vt
    return r
