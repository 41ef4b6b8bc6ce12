"""Animated binary glTF 2.0 (``.glb``): the shaped body skinned to the model's skeleton.

What the file holds (written with ``pygltflib``; nothing of the binary layout is hand-packed):

- one mesh: the rest body for the motion's betas (v_template + shapedirs . betas, so the shape
  blend shapes are baked in), POSITION / NORMAL (float32), triangle indices, a grey material;
- one skin: the model's J joint nodes (SMPL 24, SMPL+H 52, SMPL-X 55) named as its joints
  (``pelvis``, ``left_hip``, ..., ``left_index1``, ``jaw`` ...) placed at the
  rest joint positions (node translation = J_k - J_parent; pelvis: J_0), inverse bind matrices
  translate(-J_k), JOINTS_0 (unsigned byte) / WEIGHTS_0 (float32) with each vertex's 4 largest
  SMPL weights renormalised to sum 1;
- one animation: for every frame, at time (frame - first frame) / fps, each joint's
  parent-relative rotation as a unit quaternion (x, y, z, w), plus the pelvis translation
  J_0 + trans; ``LINEAR`` interpolation (slerp) by default, ``STEP`` on request.

Skinning the file reproduces SMPL's linear blend skinning exactly except for two things glTF
skinning cannot express: SMPL's pose blend shapes (pose-dependent correctives, ``posedirs``;
glTF has no pose-driven deformation), and weights beyond the 4 largest per vertex.
:func:`gltf_skinned_vertices` re-reads a file and skins it the glTF way, which is how the
difference from ``SMPLModel.forward`` is measured.

An SMPL-X motion's face expression is written as one morph target per expression component
(``expr_dirs``), its weights animated with the coefficients; the joints stay at the neutral
face's rest positions (the expression moves SMPL-X's rest joints a little, which a skin cannot
follow). Any family's skeleton is written: the model's J joints under their own names.

Optionally (``pose_correctives=True``) the pose blend shapes are written as 207 morph targets
whose weights are animated with flatten(R_k - I); glTF morphs before skinning, like SMPL, so the
file then gives the full SMPL body. Morph weights are then outside [0, 1] (R - I entries lie in
[-2, 2]), which the glTF spec allows; Blender 3.4's importer clamps them to the range of the
first keyframe, so after importing widen every shape key's ``slider_min``/``slider_max``.

Up axis: glTF is +Y up by definition, which is the library's convention, so ``up="y"`` writes the
data unchanged. ``up="z"`` adds a scene root node ``z_up`` rotated +90 degrees about X above the
pelvis (the animation data are not baked), for pipelines that read glTF as Z-up.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from .._io import atomic_path
from .._optional import require
from .._version import __version__
from ..body.lbs import batch_rodrigues, pose_feature
from ..capture.mocap import offsets_from_positions
from ..geometry.kinematics import compose_chain
from ..pipeline import resolve_model
from ..smpl_model import vertex_normals as smooth_normals
from ._util import (
    ExportError,
    RestBody,
    default_name,
    output_file,
    prepare_motion,
    rest_body,
    up_rotation,
)

log = logging.getLogger(__name__)

__all__ = ["build_gltf", "export_glb", "gltf_skinned_vertices", "top_weights", "vertex_normals"]

# glTF enums
_FLOAT, _UBYTE, _USHORT, _UINT = 5126, 5121, 5123, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_DTYPE = {_FLOAT: np.float32, _UBYTE: np.uint8, _USHORT: np.uint16, _UINT: np.uint32}


def _pygltflib() -> Any:
    return require("pygltflib", "export", why="glTF export")


def top_weights(
    weights: NDArray[np.floating], k: int = 4
) -> tuple[NDArray[Any], NDArray[np.float32]]:
    """The k largest skinning weights of every vertex, renormalised for glTF.

    weights : (N, J) non-negative. Returns joints (N, k) unsigned byte (short if J > 256) and
    weights (N, k) float32 summing to 1 in float32 (the largest absorbs the rounding). Slots with
    zero weight get joint index 0, as the glTF validator asks. A vertex with no weight at all is
    bound to the root with weight 1 (logged).
    """
    w = np.clip(np.asarray(weights, dtype=np.float64), 0.0, None)  # (N, J)
    nj = w.shape[1]
    k = min(k, nj)
    order = np.argsort(-w, axis=1, kind="stable")[:, :k]  # (N, k) largest first
    wk = np.take_along_axis(w, order, axis=1)  # (N, k)
    total = wk.sum(axis=1)  # (N,)
    empty = total <= 0
    if np.any(empty):
        log.warning(
            "%d vertices have no skinning weight; binding them to the root", int(empty.sum())
        )
        order[empty] = 0
        wk[empty] = 0.0
        wk[empty, 0] = 1.0
        total = wk.sum(axis=1)
    wk = (wk / total[:, None]).astype(np.float32)  # (N, k)
    wk[:, 0] = np.float32(1.0) - wk[:, 1:].sum(axis=1, dtype=np.float32)
    joints = np.where(wk > 0, order, 0)
    jdtype = np.uint8 if nj <= 256 else np.uint16
    return joints.astype(jdtype), wk


def vertex_normals(
    vertices: NDArray[np.floating], faces: NDArray[np.integer]
) -> NDArray[np.float32]:
    """(N, 3) unit vertex normals, area-weighted from the faces; unused vertices get +Y.

    :func:`smplmocap.smpl_model.vertex_normals` in float64, with the zero normals of vertices in
    no face replaced by +Y (glTF requires unit normals), renormalised after the float32 cast.
    """
    v = np.asarray(vertices, dtype=np.float64)  # (N, 3)
    n = smooth_normals(v, np.asarray(faces, dtype=np.int64))  # (N, 3), (0, 0, 0) where unused
    n[~np.any(n != 0.0, axis=1)] = (0.0, 1.0, 0.0)
    n32 = n.astype(np.float32)
    return n32 / np.linalg.norm(n32, axis=1, keepdims=True)


def _quaternions(pose: NDArray[np.floating]) -> NDArray[np.float32]:
    """(F, J, 3) axis-angle -> (F, J, 4) unit quaternions (x, y, z, w), sign-continuous over frames."""
    nf, nj, _ = pose.shape
    q = Rotation.from_rotvec(np.asarray(pose, dtype=np.float64).reshape(-1, 3)).as_quat()
    q = q.reshape(nf, nj, 4)  # (F, J, 4) xyzw
    if nf > 1:  # q and -q are the same rotation; keep neighbours in one hemisphere for slerp
        flip = np.sum(q[1:] * q[:-1], axis=-1) < 0  # (F-1, J)
        sign = np.cumprod(np.where(flip, -1.0, 1.0), axis=0)  # (F-1, J)
        q[1:] *= sign[..., None]
    q32 = q.astype(np.float32)
    return q32 / np.linalg.norm(q32, axis=-1, keepdims=True)


class _Blob:
    """Collects arrays into one binary buffer with 4-byte aligned buffer views and accessors."""

    def __init__(self, gl: Any):
        self.gl = gl
        self.g = gl.GLTF2()
        self.parts: list[bytes] = []
        self.size = 0

    def add(
        self,
        array: NDArray[Any],
        type_: str,
        component: int,
        *,
        target: int | None = None,
        minmax: bool = False,
    ) -> int:
        gl = self.gl
        data = np.ascontiguousarray(array, dtype=_DTYPE[component])
        raw = data.tobytes()
        view = gl.BufferView(buffer=0, byteOffset=self.size, byteLength=len(raw))
        if target is not None:
            view.target = target
        self.g.bufferViews.append(view)
        self.parts.append(raw)
        self.size += len(raw)
        pad = (-self.size) % 4
        if pad:
            self.parts.append(b"\x00" * pad)
            self.size += pad
        count = data.shape[0]
        acc = gl.Accessor(
            bufferView=len(self.g.bufferViews) - 1,
            byteOffset=0,
            componentType=component,
            count=int(count),
            type=type_,
        )
        if minmax:
            flat = data.reshape(count, _NCOMP[type_])
            cast = float if component == _FLOAT else int
            acc.min = [cast(x) for x in flat.min(axis=0)]
            acc.max = [cast(x) for x in flat.max(axis=0)]
        self.g.accessors.append(acc)
        return len(self.g.accessors) - 1

    def finish(self) -> Any:
        blob = b"".join(self.parts)
        self.g.buffers.append(self.gl.Buffer(byteLength=len(blob)))
        self.g.set_binary_blob(blob)
        return self.g


def build_gltf(
    motion: Any,
    model: Any = None,
    *,
    up: str = "y",
    frames: str | slice | None = None,
    interpolation: str = "LINEAR",
    name: str | None = None,
    pose_correctives: bool = False,
) -> Any:
    """The animated, skinned glTF document (``pygltflib.GLTF2`` with its binary blob set).

    motion : SMPLMotion (pose (F, 24, 3) radians, trans (F, 3) metres, betas, fps).
    model : SMPLModel (None = bundled stand-in body), the model the motion was retargeted to.
    frames : "START:STOP[:STEP]" selection; times stay the capture's, relative to the first one.
    pose_correctives : also write SMPL's pose blend shapes as 207 morph targets (one per entry
        of flatten(R_k - I), k = 1..23) whose weights are animated with those entries. glTF
        applies morph targets before skinning, as SMPL does, so the file then reproduces the
        full SMPL body; off by default (large files: 207 x N x 12 bytes, and not every viewer
        handles hundreds of morph targets). Ignored, with a log message, for a model whose
        posedirs are all zero (the bundled stand-in body).
    """
    gl = _pygltflib()
    model = resolve_model(model)
    interpolation = interpolation.upper()
    if interpolation not in ("LINEAR", "STEP"):
        raise ExportError(f"interpolation must be LINEAR or STEP, got {interpolation!r}")
    up_R = up_rotation(up)
    sel, idx = prepare_motion(motion, model, frames)
    body: RestBody = rest_body(model, sel.betas)
    nj = body.joints.shape[0]
    pose = np.asarray(sel.pose, dtype=np.float64)  # (F, J, 3)
    trans = np.asarray(sel.trans, dtype=np.float64)  # (F, 3)
    times = ((idx - idx[0]) / float(sel.fps)).astype(np.float32)  # (F,) seconds

    b = _Blob(gl)
    g = b.g
    g.asset = gl.Asset(version="2.0", generator=f"smplmocap {__version__}")
    # --- mesh: shaped rest body --------------------------------------------------------------
    verts = body.vertices.astype(np.float32)  # (N, 3)
    faces = body.faces
    idx_type = _USHORT if verts.shape[0] <= 65535 else _UINT
    i_faces = b.add(faces.reshape(-1), "SCALAR", idx_type, target=_ELEMENT_ARRAY_BUFFER)
    i_pos = b.add(verts, "VEC3", _FLOAT, target=_ARRAY_BUFFER, minmax=True)
    i_nrm = b.add(vertex_normals(verts, faces), "VEC3", _FLOAT, target=_ARRAY_BUFFER)
    joints4, weights4 = top_weights(body.weights, 4)  # (N, 4), (N, 4)
    jtype = _UBYTE if joints4.dtype == np.uint8 else _USHORT
    i_jnt = b.add(joints4, "VEC4", jtype, target=_ARRAY_BUFFER)
    i_wgt = b.add(weights4, "VEC4", _FLOAT, target=_ARRAY_BUFFER)
    g.materials.append(
        gl.Material(
            name="body",
            pbrMetallicRoughness=gl.PbrMetallicRoughness(
                baseColorFactor=[0.72, 0.74, 0.78, 1.0], metallicFactor=0.0, roughnessFactor=0.8
            ),
        )
    )
    prim = gl.Primitive(
        attributes=gl.Attributes(POSITION=i_pos, NORMAL=i_nrm, JOINTS_0=i_jnt, WEIGHTS_0=i_wgt),
        indices=i_faces,
        material=0,
        mode=4,
    )
    mesh = gl.Mesh(name="body", primitives=[prim])
    posedirs = np.asarray(getattr(model, "posedirs", np.zeros((0, 3, 0))))  # (N, 3, 207)
    morph = bool(pose_correctives) and posedirs.size > 0 and bool(np.any(posedirs))
    if pose_correctives and not morph:
        log.info("model has no pose blend shapes; no morph targets written")
    expression = _expression(sel, model)  # (F, E) or None
    deltas: list[NDArray[Any]] = []  # (N, 3) per morph target: pose correctives, then expression
    if morph:
        deltas += [posedirs[:, :, k] for k in range(posedirs.shape[2])]
    if expression is not None:
        deltas += [np.asarray(model.expr_dirs)[:, :, k] for k in range(expression.shape[1])]
    if deltas:
        targets = []
        for d in deltas:  # one POSITION delta target each
            i_k = b.add(d, "VEC3", _FLOAT, target=_ARRAY_BUFFER, minmax=True)
            targets.append({"POSITION": i_k})
        prim.targets = targets
        mesh.weights = [0.0] * len(deltas)
    g.meshes.append(mesh)

    # --- skeleton: joint nodes 0..J-1 in SMPL order at the rest joints ------------------------
    rest_local = offsets_from_positions(body.joints, body.parents)  # (J, 3) node translations
    children: list[list[int]] = [[] for _ in range(nj)]
    for j in range(nj):
        if body.parents[j] >= 0:
            children[body.parents[j]].append(j)
    for j in range(nj):
        node = gl.Node(name=body.names[j], translation=[float(x) for x in rest_local[j]])
        if children[j]:
            node.children = children[j]
        g.nodes.append(node)
    ibm = np.tile(np.eye(4), (nj, 1, 1))  # (J, 4, 4) inverse bind = translate(-J_k)
    ibm[:, :3, 3] = -body.joints
    # glTF matrices are column-major: store the transpose's rows, i.e. ibm.transpose(0, 2, 1)
    i_ibm = b.add(ibm.transpose(0, 2, 1).reshape(nj, 16), "MAT4", _FLOAT)
    roots = [j for j in range(nj) if body.parents[j] < 0]
    g.skins.append(
        gl.Skin(name="smpl", joints=list(range(nj)), inverseBindMatrices=i_ibm, skeleton=roots[0])
    )
    mesh_node = len(g.nodes)
    g.nodes.append(gl.Node(name=name or "body", mesh=0, skin=0))
    scene_nodes = [mesh_node]
    if up.lower() == "z":
        qz = Rotation.from_matrix(up_R).as_quat()  # xyzw
        g.nodes.append(gl.Node(name="z_up", rotation=[float(x) for x in qz], children=roots))
        scene_nodes.append(len(g.nodes) - 1)
    else:
        scene_nodes.extend(roots)
    g.scenes.append(gl.Scene(name=name or "smplmocap", nodes=scene_nodes))
    g.scene = 0

    # --- animation --------------------------------------------------------------------------
    i_time = b.add(times, "SCALAR", _FLOAT, minmax=True)
    quats = _quaternions(pose)  # (F, J, 4)
    samplers, channels = [], []
    for j in range(nj):
        i_q = b.add(quats[:, j], "VEC4", _FLOAT)
        samplers.append(gl.AnimationSampler(input=i_time, output=i_q, interpolation=interpolation))
        channels.append(
            gl.AnimationChannel(
                sampler=len(samplers) - 1, target=gl.AnimationChannelTarget(node=j, path="rotation")
            )
        )
    root_pos = (body.joints[roots[0]][None, :] + trans).astype(np.float32)  # (F, 3)
    i_t = b.add(root_pos, "VEC3", _FLOAT)
    samplers.append(gl.AnimationSampler(input=i_time, output=i_t, interpolation=interpolation))
    channels.append(
        gl.AnimationChannel(
            sampler=len(samplers) - 1,
            target=gl.AnimationChannelTarget(node=roots[0], path="translation"),
        )
    )
    if deltas:
        columns = []
        if morph:  # (F, 207) flatten(R_k - I), the model's input
            columns.append(pose_feature(batch_rodrigues(pose)))
        if expression is not None:  # (F, E) the expression coefficients themselves
            columns.append(expression)
        feat = np.concatenate(columns, axis=1).astype(np.float32)  # (F, T)
        i_w = b.add(feat.reshape(-1), "SCALAR", _FLOAT)  # F * T weights, frame-major
        samplers.append(gl.AnimationSampler(input=i_time, output=i_w, interpolation=interpolation))
        channels.append(
            gl.AnimationChannel(
                sampler=len(samplers) - 1,
                target=gl.AnimationChannelTarget(node=mesh_node, path="weights"),
            )
        )
    anim_name = name or default_name(motion)
    g.animations.append(gl.Animation(name=anim_name, samplers=samplers, channels=channels))
    g.asset.extras = {
        "source": getattr(motion, "source_amc", None) or "",
        "fps": float(sel.fps),
        "frames": [int(idx[0]), int(idx[-1]) + 1, int(idx[1] - idx[0]) if idx.size > 1 else 1],
        "model": str(getattr(model, "name", "") or ""),
        "pose_correctives": "morph targets" if morph else "omitted (skinning only)",
        "expression": "morph targets" if expression is not None else "none",
    }
    return b.finish()


def _expression(motion: Any, model: Any) -> NDArray[np.float32] | None:
    """(F, E) the SMPL-X expression to write as morph targets, or None (no expression, all
    zero, or a model without expression blend shapes)."""
    expr = getattr(motion, "expression", None)
    if expr is None or getattr(model, "expr_dirs", None) is None or not np.any(expr):
        return None
    e = np.zeros((np.shape(expr)[0], int(model.num_expression)), np.float32)
    k = min(e.shape[1], np.shape(expr)[1])
    e[:, :k] = np.asarray(expr, np.float32)[:, :k]
    return e


def export_glb(
    motion: Any,
    model: Any = None,
    path: str | os.PathLike[str] = "motion.glb",
    *,
    up: str = "y",
    frames: str | slice | None = None,
    interpolation: str = "LINEAR",
    overwrite: bool = False,
    name: str | None = None,
    pose_correctives: bool = False,
) -> Path:
    """Write ``motion`` as an animated, skinned binary glTF (``.glb``); returns the path.

    Atomic (temporary file + rename); refuses an existing ``path`` unless ``overwrite``.
    See the module docstring for the contents and :func:`build_gltf` for the arguments.
    """
    p = output_file(path, ".glb", "binary glTF", overwrite=overwrite)
    g = build_gltf(
        motion, model, up=up, frames=frames, interpolation=interpolation, name=name,
        pose_correctives=pose_correctives,
    )  # fmt: skip
    with atomic_path(p, overwrite=overwrite) as tmp:
        if not g.save_binary(str(tmp)):
            raise ExportError(f"{p}: pygltflib could not write the file")
    log.info("wrote %s", p)
    return p


# ---- reading back (tests, benchmark, users who want to check a file) --------------------------


def _accessor_array(g: Any, blob: bytes, index: int) -> NDArray[Any]:
    acc = g.accessors[index]
    view = g.bufferViews[acc.bufferView]
    ncomp = _NCOMP[acc.type]
    dtype = np.dtype(_DTYPE[acc.componentType])
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    stride = view.byteStride or ncomp * dtype.itemsize
    if stride == ncomp * dtype.itemsize:
        arr = np.frombuffer(blob, dtype=dtype, count=acc.count * ncomp, offset=start)
    else:  # interleaved
        rows = np.frombuffer(blob, dtype=np.uint8, count=stride * acc.count, offset=start)
        rows = rows.reshape(acc.count, stride)[:, : ncomp * dtype.itemsize]
        arr = np.ascontiguousarray(rows).view(dtype)
    return arr.reshape(acc.count, ncomp) if ncomp > 1 else arr.reshape(acc.count)


def _trs_matrices(t: NDArray[Any], q: NDArray[Any], s: NDArray[Any]) -> NDArray[np.float64]:
    """(K, 3), (K, 4) xyzw, (K, 3) -> (K, 4, 4) T @ R @ S."""
    m = np.zeros((t.shape[0], 4, 4))
    m[:, :3, :3] = Rotation.from_quat(q).as_matrix() * s[:, None, :]
    m[:, :3, 3] = t
    m[:, 3, 3] = 1.0
    return m


def _parents_first(parent: NDArray[np.int64]) -> NDArray[np.int64]:
    """Node indices ordered so that every parent precedes its children (breadth first)."""
    order = [int(i) for i in np.flatnonzero(parent < 0)]
    children: list[list[int]] = [[] for _ in parent]
    for i, p in enumerate(parent.tolist()):
        if p >= 0:
            children[p].append(i)
    k = 0
    while k < len(order):
        order.extend(children[order[k]])
        k += 1
    if len(order) != len(parent):
        raise ExportError("glTF node hierarchy has a cycle")
    return np.asarray(order, dtype=np.int64)


def gltf_skinned_vertices(
    path: str | os.PathLike[str], keys: Any = None, *, animation: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Re-read a ``.glb`` and skin its first skinned mesh the glTF way at animation keyframes.

    keys : keyframe indices (K,) of ``animation`` (default: all). Node TRS come from the rest
    values overridden by the animation channels sampled exactly at the keyframe times; joint
    matrices are world(joint) @ inverse_bind; vertices are sum_i w_i * joint_matrix_i @ position.
    Morph targets (if any) are applied first with the animated (or default) mesh weights.
    Returns (vertices (K, N, 3), joint world positions (K, J, 3)) in the file's scene frame.
    """
    gl = _pygltflib()
    g = gl.GLTF2.load(str(path))
    blob = g.binary_blob()
    anim = g.animations[animation]
    times = _accessor_array(g, blob, anim.samplers[0].input)
    keys = np.arange(times.shape[0]) if keys is None else np.asarray(keys, dtype=np.int64)
    nk = keys.shape[0]
    nn = len(g.nodes)
    # rest TRS per node, broadcast over keys
    trs_t = np.zeros((nn, nk, 3))
    trs_q = np.zeros((nn, nk, 4))
    trs_q[..., 3] = 1.0
    trs_s = np.ones((nn, nk, 3))
    for i, node in enumerate(g.nodes):
        if node.translation is not None:
            trs_t[i] = node.translation
        if node.rotation is not None:
            trs_q[i] = node.rotation
        if node.scale is not None:
            trs_s[i] = node.scale
    morph_w: dict[int, NDArray[np.float64]] = {}
    for ch in anim.channels:
        smp = anim.samplers[ch.sampler]
        t_in = _accessor_array(g, blob, smp.input)
        if t_in.shape != times.shape or not np.array_equal(t_in, times):
            raise ExportError(f"{path}: channels with different keyframe times are not supported")
        out = _accessor_array(g, blob, smp.output).astype(np.float64)
        if ch.target.path == "weights":  # morph weights: (keys * targets,) frame-major
            morph_w[ch.target.node] = out.reshape(times.shape[0], -1)[keys]
            continue
        target = {"translation": trs_t, "rotation": trs_q, "scale": trs_s}[ch.target.path]
        target[ch.target.node] = out[keys]
    local = np.stack(
        [_trs_matrices(trs_t[i], trs_q[i], trs_s[i]) for i in range(nn)]
    )  # (nodes, K, 4, 4)
    parent = np.full(nn, -1)
    for i, node in enumerate(g.nodes):
        for c in node.children or []:
            parent[c] = i
    # glTF lists nodes in any order: walk them parents first, then put them back
    order = _parents_first(parent)
    rank = np.empty(nn, dtype=np.int64)
    rank[order] = np.arange(nn)
    sorted_parents = np.where(parent[order] >= 0, rank[np.maximum(parent[order], 0)], -1)
    world = np.empty_like(local)  # (nodes, K, 4, 4)
    world[order] = compose_chain(local[order].swapaxes(0, 1), sorted_parents).swapaxes(0, 1)
    mesh_node = next(i for i, n in enumerate(g.nodes) if n.mesh is not None and n.skin is not None)
    skin = g.skins[g.nodes[mesh_node].skin]
    prim = g.meshes[g.nodes[mesh_node].mesh].primitives[0]
    ibm = _accessor_array(g, blob, skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    jworld = world[np.asarray(skin.joints)]  # (J, K, 4, 4)
    jm = jworld @ ibm[:, None].astype(np.float64)  # (J, K, 4, 4)
    pos = _accessor_array(g, blob, prim.attributes.POSITION).astype(np.float64)  # (N, 3)
    jnt = _accessor_array(g, blob, prim.attributes.JOINTS_0).astype(np.int64)  # (N, 4)
    wgt = _accessor_array(g, blob, prim.attributes.WEIGHTS_0).astype(np.float64)  # (N, 4)
    pos_k = np.broadcast_to(pos, (nk,) + pos.shape)  # (K, N, 3) morphed positions
    if prim.targets:
        mesh = g.meshes[g.nodes[mesh_node].mesh]
        w = morph_w.get(mesh_node)
        if w is None:
            w = np.broadcast_to(
                np.asarray(mesh.weights or [0.0] * len(prim.targets), float),
                (nk, len(prim.targets)),
            )
        deltas = np.stack(
            [_accessor_array(g, blob, t["POSITION"]) for t in prim.targets], -1
        )  # (N, 3, T)
        pos_k = pos[None] + np.einsum("nct,kt->knc", deltas.astype(np.float64), w)
    verts = np.zeros((nk, pos.shape[0], 3))
    for c in range(jnt.shape[1]):  # 4 influences, batched over keys and vertices
        m = jm[jnt[:, c]]  # (N, K, 4, 4)
        pv = np.einsum("nkab,knb->kna", m[..., :3, :3], pos_k) + m[..., :3, 3].transpose(1, 0, 2)
        verts += wgt[None, :, c, None] * pv
    return verts, jworld[:, :, :3, 3].transpose(1, 0, 2)
