"""The FBX reader's ufbx side: a scene's bone tree and one take's transforms as plain values.

It runs in the child process of :func:`smplmocap.formats.fbx.read_fbx` (``python -m
smplmocap.formats._fbx_scene``), so it imports only NumPy, ufbx and the package's foundation:
a child starts in a fraction of the time the whole reader would take to import. Its answer
holds no class of the package (names, NumPy arrays, numbers), and
:func:`smplmocap.formats.fbx.assemble` composes the world transforms from it.

ufbx's Python objects are only valid while their scene is open, and the 0.0.5 bindings crash
when one is dropped and the same element fetched again: each scene is read inside one function
that fetches every object once, keeps them all until it has copied what it needs into NumPy,
and frees the scene last (:func:`scene_outcome`).
"""

from __future__ import annotations

import gc
import logging
import math
import os
import pickle
import sys
from typing import Any

import numpy as np
from numpy.typing import NDArray

# a module, not its names: main() sets the caller's limits on it
import smplmocap.limits as limits  # noqa: PLR0402 (`from .. import` would import the package top)

from .._optional import require
from ..errors import LocatedError

log = logging.getLogger(__name__)

__all__ = ["FBX_MAGIC", "FBXReadError", "main", "scene_outcome"]

#: the first bytes of a binary FBX file
FBX_MAGIC = b"Kaydara FBX Binary  \x00"

_AXIS_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")  # ufbx CoordinateAxis order


class FBXReadError(LocatedError):
    """An FBX file that cannot be read or holds no usable motion; the message names the file."""


def _fail(path: str | None, msg: str) -> FBXReadError:
    return FBXReadError(msg, path=path)


def main() -> None:
    """``python -m smplmocap.formats._fbx_scene``: read the pickled (bytes, take, path, the caller's
    :mod:`smplmocap.limits`) on stdin, write ("ok", the take as plain values) or ("error", the one-line reason)
    pickled on stdout."""
    ufbx = require("ufbx", "fbx", why="reading FBX")
    data, take, path, bounds = pickle.loads(sys.stdin.buffer.read())
    for name, value in bounds.items():
        setattr(limits, name, value)
    outcome = scene_outcome(ufbx, data, take, path)
    if isinstance(outcome, Exception):
        result: tuple[str, Any] = ("error", getattr(outcome, "reason", str(outcome)))
    else:
        result = ("ok", outcome)
    sys.stdout.buffer.write(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
    sys.stdout.flush()
    os._exit(0)  # no interpreter teardown: nothing of ufbx is collected after its scene


def scene_outcome(ufbx: Any, data: bytes, take: str | None, path: str | None) -> dict[str, Any] | Exception:
    """Load ``data`` in ufbx, copy what an FBX take needs (:func:`_extract`), free the scene;
    the failure, if any, is returned, not raised (see the module docstring)."""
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
    outcome: dict[str, Any] | Exception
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


def _extract(ufbx: Any, scene: Any, take: str | None, path: str | None, held: list[Any]) -> dict[str, Any]:
    """The take's raw transforms and the file's facts, as plain values (what
    :func:`smplmocap.formats.fbx.assemble` turns into an ``FBX``)."""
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
    cpar = np.array([chain.index(parent[i]) if parent[i] in seen else -1 for i in chain])
    return {
        "names": names,
        "parents": parents,
        "rest_locals": rest,  # (N, 10) of the chain: translation, quaternion (x y z w), scale
        "locals": raw,  # (F, N, 10) per frame
        "chain_parents": cpar,  # (N,) the chain's parents, -1 the world
        "order": [chain.index(i) for i in order],  # the bones' places in the chain
        "bind": [bind.get(i) for i in order],  # each bone's bind pose world matrix, or None
        "fps": fps,
        "take": str(stack_.name),
        "takes": names_animated,
        "file_up": file_up,
        "file_unit_m": file_unit,
        "version": version,
        "ascii": is_ascii,
        "creator": creator,
        "path": path,
    }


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


if __name__ == "__main__":
    main()
