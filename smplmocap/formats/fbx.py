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

ufbx's Python objects are only valid while their scene is open, and the 0.0.5 bindings crash
when one is dropped and the same element fetched again: each scene is read inside one function
that fetches every object once, keeps them all until it has copied what it needs into NumPy,
and frees the scene last (:func:`_read_scene`).
"""

from __future__ import annotations

import gc
import logging
import math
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
from ..errors import LocatedError
from .bvh import BVH

log = logging.getLogger(__name__)

__all__ = ["FBX", "FBX_MAGIC", "FBXReadError", "is_fbx", "read_fbx"]

#: the first bytes of a binary FBX file
FBX_MAGIC = b"Kaydara FBX Binary  \x00"

#: the channels of every joint in :meth:`FBX.to_bvh` (rotation ``Rz Rx Ry``)
BVH_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")


class FBXReadError(LocatedError):
    """An FBX file that cannot be read or holds no usable motion; the message names the file."""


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


_AXIS_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")  # ufbx CoordinateAxis order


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
    ufbx = require("ufbx", "fbx", why="reading FBX")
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
    return _read_isolated(ufbx, data, take, path)


def _read_isolated(ufbx: Any, data: bytes, take: str | None, path: str | None) -> FBX:
    """:func:`_read_scene` in a fresh Python process (``python -m smplmocap.formats.fbx``), so that a
    crash inside ufbx's C code, which its 0.0.5 bindings can have when a wrapper outlives its
    scene, ends that process with a one-line error and never the caller's (a notebook kernel, a
    test run, a pool worker). A new interpreter inherits nothing: no other scene's wrappers, no
    threads. The request and the result travel as pickles between this module and itself."""
    bounds = {k: v for k, v in vars(limits).items() if k.isupper() and isinstance(v, (int, float))}
    request = pickle.dumps((data, take, path, bounds), protocol=pickle.HIGHEST_PROTOCOL)
    env = dict(os.environ)
    here = str(Path(__file__).resolve().parents[2])  # this smplmocap, whatever the child's path
    rest = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join([here, *rest])
    proc = subprocess.run([sys.executable, "-m", "smplmocap.formats.fbx"], input=request,
                          capture_output=True, env=env, check=False)  # fmt: skip
    if proc.returncode != 0:
        log.debug("%s: the FBX reader exited with %s: %s", path, proc.returncode, proc.stderr[-2000:])
        raise _fail(path, f"the FBX reader (ufbx) crashed on this file (exit code {proc.returncode})")
    kind, value = pickle.loads(proc.stdout)  # our own child's answer
    if kind == "error":
        raise _fail(path, value)
    return value


def _child_main() -> None:
    """``python -m smplmocap.formats.fbx``: read the pickled (bytes, take, path, the caller's
    :mod:`smplmocap.limits`) on stdin, write ("ok", FBX) or ("error", the one-line reason)
    pickled on stdout."""
    ufbx = require("ufbx", "fbx", why="reading FBX")
    data, take, path, bounds = pickle.loads(sys.stdin.buffer.read())
    for name, value in bounds.items():
        setattr(limits, name, value)
    outcome = _scene_outcome(ufbx, data, take, path)
    if isinstance(outcome, Exception):
        result: tuple[str, Any] = ("error", getattr(outcome, "reason", str(outcome)))
    else:
        result = ("ok", outcome)
    sys.stdout.buffer.write(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
    sys.stdout.flush()
    os._exit(0)  # no interpreter teardown: nothing of ufbx is collected after its scene


def _read_scene(ufbx: Any, data: bytes, take: str | None, path: str | None) -> FBX:
    """Load ``data`` in ufbx, copy what :class:`FBX` needs, free the scene (see the module
    docstring on why every ufbx object is fetched once and kept until the scene is freed).

    A failure is raised from here, whose frame never held a ufbx object: a traceback that
    keeps such an object alive past the scene's end crashes the interpreter when the garbage
    collector reaches it."""
    outcome = _scene_outcome(ufbx, data, take, path)
    if isinstance(outcome, Exception):
        raise outcome
    return outcome


def _scene_outcome(ufbx: Any, data: bytes, take: str | None, path: str | None) -> FBX | Exception:
    try:
        scene = ufbx.load_memory(
            data,
            # ufbx 0.0.5 drops every node of an ASCII file when told to skip geometry
            ignore_geometry=data.startswith(FBX_MAGIC),
            ignore_embedded=True,
            load_external_files=False,
            file_format=ufbx.FileFormat.FBX,
            no_format_from_content=True,
            no_format_from_extension=True,
            target_axes=ufbx.axes_right_handed_y_up,
            target_unit_meters=1.0,
            space_conversion=ufbx.SpaceConversion.TRANSFORM_ROOT,
            inherit_mode_handling=ufbx.InheritModeHandling.COMPENSATE,
        )
    except ufbx.UfbxError as exc:
        reason = f"{type(exc).__name__}: {exc}"
        return _fail(path, f"not a readable FBX file ({reason})")
    outcome: FBX | Exception
    held: list[Any] = []  # every ufbx object fetched, alive until the scene is freed
    try:
        outcome = _extract(ufbx, scene, take, path, held)
    except FBXReadError as exc:
        outcome = _fail(path, exc.reason)
    except Exception as exc:
        log.debug("%s: reading the scene failed", path, exc_info=True)
        outcome = _fail(path, f"cannot read its animation ({type(exc).__name__}: {exc})")
    held.clear()
    gc.collect()  # the failed _extract's frame and its ufbx objects, while the scene lives
    scene.free()
    del scene
    return outcome


def _extract(ufbx: Any, scene: Any, take: str | None, path: str | None, held: list[Any]) -> FBX:
    def hold(obj: Any) -> Any:
        held.append(obj)
        return obj

    meta = hold(scene.metadata)
    settings = hold(scene.settings)
    version, is_ascii, creator = int(meta.version), bool(meta.ascii), str(meta.creator)
    if version < 7000:
        raise _fail(path, f"FBX version {version}; FBX 7.0 and later are read")
    file_up = _file_up(ufbx, settings, held)
    file_unit = float(settings.original_unit_meters)
    fps = float(settings.frames_per_second)
    if not (math.isfinite(fps) and 0 < fps <= limits.MAX_FPS):
        raise _fail(path, f"frame rate {fps:g} from its time mode is not a usable capture rate")

    nodes = [hold(n) for n in hold(scene.nodes)]
    index = {int(n.element_id): i for i, n in enumerate(nodes)}
    parent = []
    for n in nodes:
        p = hold(n.parent)
        parent.append(-1 if p is None else index.get(int(p.element_id), -1))
    bone = [n.attrib_type == ufbx.ElementType.BONE for n in nodes]
    # the bone trees: each bone's nearest bone ancestor
    bone_parent = []
    for i in range(len(nodes)):
        a = parent[i]
        while a >= 0 and not bone[a]:
            a = parent[a]
        bone_parent.append(a)
    bones = [i for i in range(len(nodes)) if bone[i]]
    if not bones:
        raise _fail(path, "no armature: the file has no bones (LimbNode nodes), only "
                    f"{len(nodes) - 1} other nodes")  # fmt: skip
    root_of: dict[int, int] = {}
    for i in bones:
        r = i
        while bone_parent[r] >= 0:
            r = bone_parent[r]
        root_of[i] = r
    sizes: dict[int, int] = {}
    for r in root_of.values():
        sizes[r] = sizes.get(r, 0) + 1
    root = max(sizes, key=lambda r: (sizes[r], -r))
    if len(sizes) > 1:
        log.info("%s: %d bone trees; reading the largest, under %r (%d bones)",
                 path, len(sizes), nodes[root].name, sizes[root])  # fmt: skip
    # joints parents first (depth first from the root, children in file order)
    kids: dict[int, list[int]] = {}
    for i in bones:
        if bone_parent[i] >= 0 and root_of[i] == root:
            kids.setdefault(bone_parent[i], []).append(i)
    order: list[int] = []
    stack = [root]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(kids.get(i, [])))
    if len(order) > limits.MAX_BONES:
        raise _fail(path, f"{len(order)} bones, over the {limits.MAX_BONES} accepted")
    pos_of = {i: k for k, i in enumerate(order)}
    names = tuple(str(nodes[i].name) for i in order)
    parents = np.array([pos_of.get(bone_parent[i], -1) for i in order], dtype=np.int64)
    parents[0] = -1

    # the nodes whose transforms make up the bones' worlds: the bones and their ancestors
    chain: list[int] = []
    seen: set[int] = set()
    for i in order:
        a, up = i, []
        while a >= 0 and a not in seen:
            up.append(a)
            seen.add(a)
            a = parent[a]
        chain.extend(reversed(up))
    chain.sort(key=lambda i: int(nodes[i].node_depth))

    stacks = [hold(s) for s in hold(scene.anim_stacks)]
    animated = []
    for s in stacks:
        layers = [hold(layer) for layer in hold(s.layers)]
        if any(len(hold(layer.anim_values)) for layer in layers):
            animated.append(s)
    names_animated = tuple(str(s.name) for s in animated)
    if take is not None:
        pick = [s for s in stacks if str(s.name) == take]
        if not pick:
            listed = ", ".join(repr(str(s.name)) for s in stacks) or "none"
            raise _fail(path, f"no take named {take!r} (takes: {listed})")
        stack_ = pick[0]
    elif len(animated) == 1:
        stack_ = animated[0]
    elif not animated:
        raise _fail(path, "no animated take: the file's animation stacks have no curves "
                    "(a model without motion)")  # fmt: skip
    else:
        listed = ", ".join(repr(n) for n in names_animated)
        raise _fail(path, f"{len(animated)} animated takes ({listed}): choose one with --take NAME")
    t0, t1 = float(stack_.time_begin), float(stack_.time_end)
    span = (t1 - t0) * fps
    if not math.isfinite(span) or span < 0:
        raise _fail(path, f"take {str(stack_.name)!r} has a time span {t0:g}..{t1:g} s")
    frames = math.floor(span + 1e-6) + 1
    if frames > limits.MAX_FRAMES or frames * len(chain) > limits.MAX_FBX_SAMPLES:
        raise _fail(path, f"take {str(stack_.name)!r}: {frames} frames of {len(order)} bones, "
                    f"over the {limits.MAX_FRAMES} frames / {limits.MAX_FBX_SAMPLES} bone "
                    "samples accepted")  # fmt: skip
    anim = hold(stack_.anim)

    def matrix(t: Any) -> list[float]:
        return [*t.translation, *t.rotation, *t.scale]

    rest = np.array([matrix(nodes[i].local_transform) for i in chain], dtype=np.float64)
    bind: dict[int, NDArray[np.float64]] = {}  # bone -> its bind pose world matrix
    for i in order:
        pose = hold(nodes[i].bind_pose)
        if pose is not None:
            bone_pose = hold(ufbx.get_bone_pose(pose, nodes[i]))
            if bone_pose is not None:
                bind[i] = _matrix(bone_pose.bone_to_world)
    raw = np.empty((frames, len(chain), 10))
    chain_nodes = [nodes[i] for i in chain]
    for f in range(frames):
        time = t0 + f / fps
        raw[f] = [matrix(n.evaluate_transform(anim, time)) for n in chain_nodes]
    # from here on, NumPy only
    cpar = np.array([chain.index(parent[i]) if parent[i] in seen else -1 for i in chain])
    rest_w = _compose(_local_matrices(rest[None]), cpar)[0]  # (N, 4, 4)
    world = _compose(_local_matrices(raw), cpar)  # (F, N, 4, 4)
    at = [chain.index(i) for i in order]
    rest_w, world = rest_w[at], world[:, at]
    if bind:
        rest_w = _bind_rest(rest_w, parents, [bind.get(i) for i in order])
    if not (np.isfinite(world).all() and np.isfinite(rest_w).all()):
        raise _fail(path, "non-finite bone transforms in the take")
    return FBX(
        names=names,
        parents=parents,
        rest_rotmats=_orthonormal(rest_w[:, :3, :3]),
        rest_positions=rest_w[:, :3, 3].copy(),
        rotmats=_orthonormal(world[..., :3, :3]),
        positions=world[..., :3, 3].copy(),
        fps=fps,
        take=str(stack_.name),
        takes=names_animated,
        file_up=file_up,
        file_unit_m=file_unit,
        version=version,
        ascii=is_ascii,
        creator=creator,
        path=path,
    )


def _file_up(ufbx: Any, settings: Any, held: list[Any]) -> str:
    """The up axis the file declares (``"+y"`` ...): ufbx's ``original_axis_up``, else the
    ``UpAxis`` / ``UpAxisSign`` global settings (Blender's exporter), else ``"?"``."""
    axis = int(settings.original_axis_up)
    if 0 <= axis < 6:
        return _AXIS_NAMES[axis]
    props = settings.props
    held.append(props)
    up = int(ufbx.find_int(props, "UpAxis", -1))
    sign = int(ufbx.find_int(props, "UpAxisSign", 1))
    if up not in (0, 1, 2):
        return "?"
    return ("-" if sign < 0 else "+") + "xyz"[up]


def _matrix(m: Any) -> NDArray[np.float64]:
    """A ufbx Matrix (four column Vec3s, affine) as (4, 4)."""
    out = np.eye(4)
    out[:3, :] = np.array([list(m.c0), list(m.c1), list(m.c2), list(m.c3)], dtype=np.float64).T
    return out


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


if __name__ == "__main__":
    # the child of _read_isolated: run as the real module, whose FBX class is what the parent
    # unpickles (this file run as __main__ is another module, with another FBX class)
    from smplmocap.formats.fbx import _child_main as _main  # noqa: PLW0406

    _main()
