"""Linear blend skinning, the body-model core: pure functions on arrays, any joint count and tree.

The SMPL family (SMPL 24 joints, SMPL-H 52, SMPL-X 55) shares one forward pass (Loper et al. 2015,
"SMPL: A Skinned Multi-Person Linear Model"); each step is one function here, and :func:`lbs`
composes them. Nothing here knows SMPL's sizes: ``J`` joints, ``N`` vertices, ``B`` shape
components and ``P = 9 (J - 1)`` pose features come from the arrays, the tree from ``parents``.

- :func:`batch_rodrigues`  axis-angle ``(..., 3)`` -> rotation matrices ``(..., 3, 3)``
- :func:`shape_blend`      ``v_shaped = T + S . beta``
- :func:`regress_joints`   ``J = J_regressor @ v_shaped``
- :func:`pose_feature`     ``flatten(R_k - I)`` for the non-root joints
- :func:`pose_blend`       ``v_posed = v_shaped + P . feature``
- :func:`rigid_chain`      world transforms ``G_k`` and skinning transforms ``G'_k`` down the tree
- :func:`skin`             ``v'_i = sum_k w_ik G'_k [v_i; 1]``
- :func:`lbs`              all of the above for a batch of frames

:class:`smplmocap.smpl_model.SMPLModel` runs these steps on cached, vertex-last copies of its
arrays (:func:`skin_vertex_last` is :func:`skin` in that layout); its compiled and single-frame
fast paths are tested against :func:`lbs` on the same inputs.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry.kinematics import compose_chain

__all__ = [
    "batch_rodrigues",
    "lbs",
    "pose_blend",
    "pose_feature",
    "regress_joints",
    "rigid_chain",
    "shape_blend",
    "skin",
    "skin_vertex_last",
]

# entry r*3+c of the cross matrix [w]_x is sign * w[index] (0 on the diagonal)
_K_INDEX = np.array([0, 2, 1, 2, 0, 0, 1, 0, 0])
_K_SIGN = np.array([0.0, -1.0, 1.0, 1.0, 0.0, -1.0, -1.0, 1.0, 0.0])
_EYE9 = np.eye(3).reshape(9)


def batch_rodrigues(rotvecs: ArrayLike, *, dtype: Any = None) -> NDArray[np.floating]:
    """Rodrigues' formula, batched: ``exp([w]_x)`` for axis-angle vectors ``w``.

    rotvecs : (..., 3) axis-angle, radians (angle t = |w|, axis w / t).
    dtype : of the result; default the input's float dtype (float64 for integers).
    Returns (..., 3, 3) ``R = (1 - b t^2) I + a [w]_x + b w w^T`` with ``a = sin t / t`` and
    ``b = (1 - cos t) / t^2`` (Taylor terms below t^2 = 1e-12, so exact zero gives exactly I),
    computed in float64. The package's one NumPy Rodrigues; the compiled kernel's is tested
    against it.
    """
    r = np.asarray(rotvecs)
    if dtype is None:
        dtype = r.dtype if r.dtype in (np.float32, np.float64) else np.float64
    lead = r.shape[:-1]
    w = r.astype(np.float64, copy=False).reshape(-1, 3)  # (K, 3)
    t2 = np.einsum("ij,ij->i", w, w)  # (K,) squared angles
    small = t2 < 1e-12
    t = np.sqrt(np.where(small, 1.0, t2))
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(t) / t)  # (K,)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(t)) / (t * t))  # (K,)
    out = (w[:, :, None] * w[:, None, :]).reshape(-1, 9) * b[:, None]  # (K, 9) b w w^T
    out += (w[:, _K_INDEX] * _K_SIGN) * a[:, None]  # a [w]_x
    out += (1.0 - b * t2)[:, None] * _EYE9  # (1 - b t^2) I
    return out.reshape(lead + (3, 3)).astype(dtype, copy=False)


def shape_blend(v_template: NDArray, shapedirs: NDArray, betas: NDArray) -> NDArray[np.floating]:
    """Shape blend shapes: ``v_shaped = T + S . beta`` (paper eq. 8), in any vertex layout.

    v_template : (*S) e.g. (N, 3), or (3, N) vertex-last; shapedirs : (*S, B) the same layout
    plus the shape axis; betas : (B,) or (F, B).
    Returns (*S) for (B,) betas, (F, *S) for (F, B).
    """
    lead = v_template.shape
    flat = shapedirs.reshape(-1, shapedirs.shape[-1])  # (D, B)
    if betas.ndim == 1:
        return v_template + (flat @ betas).reshape(lead)  # (*S)
    return v_template + (betas @ flat.T).reshape((-1,) + lead)  # (F, *S)


def regress_joints(j_regressor: NDArray, v_shaped: NDArray) -> NDArray[np.floating]:
    """Rest joints from the shaped template: ``J = J_regressor @ v_shaped`` (paper eq. 10).

    j_regressor : (J, N) dense; v_shaped : (N, 3) or (F, N, 3). Returns (J, 3) or (F, J, 3).
    """
    return np.matmul(j_regressor, v_shaped)


def pose_feature(rotmats: NDArray) -> NDArray[np.floating]:
    """Pose blend shape input: ``flatten(R_k - I)`` for joints 1..J-1, the root left out (eq. 9).

    rotmats : (..., J, 3, 3) rotations relative to the parent. Returns (..., 9 (J - 1)), row-major
    per joint (207 for SMPL's 24 joints).
    """
    eye = np.eye(3, dtype=rotmats.dtype)
    return (rotmats[..., 1:, :, :] - eye).reshape(rotmats.shape[:-3] + (-1,))


def pose_blend(v_shaped: NDArray, posedirs: NDArray, feature: NDArray) -> NDArray[np.floating]:
    """Pose blend shapes: ``v_posed = v_shaped + P . feature`` (paper eq. 9), any vertex layout.

    v_shaped : (*S) or (F, *S); posedirs : (*S, 9 (J - 1)), e.g. the file layout (N, 3, 207);
    feature : (F, 9 (J - 1)) from :func:`pose_feature`. Returns (F, *S).
    """
    lead = posedirs.shape[:-1]
    flat = posedirs.reshape(-1, posedirs.shape[-1])  # (D, P)
    return v_shaped + (feature @ flat.T).reshape((-1,) + lead)  # (F, *S)


def rigid_chain(
    rotmats: NDArray, joints: NDArray, parents: ArrayLike
) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
    """World transforms of the joints along the kinematic tree, and the skinning transforms.

    rotmats : (F, J, 3, 3) rotations relative to the parent; joints : (J, 3) or (F, J, 3) rest
    joint positions; parents : (J,) with -1 for the root, parents before children.

    ``G_0 = [R_0 | J_0]``, ``G_k = G_parent(k) [R_k | J_k - J_parent(k)]`` and the skinning
    transform ``G'_k = G_k [I | -J_k]`` (the rest joint removed, paper eq. 4). Computed as
    ``G'_k = G'_parent(k) S_k`` with ``S_k = [R_k | J_k - R_k J_k]``, the same product regrouped,
    which gives exactly ``[I | 0]`` for the zero pose; then ``G_k = G'_k [I | J_k]``. The walk is
    :func:`smplmocap.geometry.kinematics.compose_chain`, one batched product per tree level.

    Returns ``glob`` (F, J, 4, 4) = G_k, and ``rel`` (F, J, 3, 4) = top three rows of G'_k.
    """
    f, k = rotmats.shape[:2]
    dtype = rotmats.dtype
    jb = np.broadcast_to(joints, (f, k, 3)).astype(dtype, copy=False)  # (F, J, 3)
    S = np.zeros((f, k, 4, 4), dtype=dtype)  # (F, J, 4, 4) local skinning transforms S_k
    S[..., :3, :3] = rotmats
    S[..., :3, 3] = jb - (rotmats @ jb[..., None])[..., 0]  # J_k - R_k J_k
    S[..., 3, 3] = 1.0
    gp = compose_chain(S, parents)  # (F, J, 4, 4) G'_k
    glob = gp.copy()  # G_k = G'_k [I | J_k]: same rotation, translation G'_k [J_k; 1]
    glob[..., :3, 3] += (gp[..., :3, :3] @ jb[..., None])[..., 0]
    return glob, np.ascontiguousarray(gp[..., :3, :])



def skin_vertex_last(
    weights_t: NDArray, rel: NDArray, v_posed_t: NDArray, out: NDArray, *, sub: int = 8
) -> NDArray:
    """:func:`skin` in the vertex-last layout, writing into ``out``.

    weights_t : (J, N); rel : (F, J, 3, 4); v_posed_t : (F, 3, N) or (3, N) shared by all
    frames; out : (F, N, 3), returned.

    Written as ``v' = v + sum_k w_ik (G'_k - [I|0]) [v; 1]``: equal to eq. 2 since the weights
    sum to 1, and exactly v for the zero pose. For every ``sub`` frames one GEMM gives the
    per-vertex blended transforms (12 x sub x N floats, small enough to stay in cache), one
    einsum applies their rotation parts, two adds the translations and the rest positions, and
    three strided writes put the result in (F, N, 3) without a transpose copy.
    """
    f, k = rel.shape[:2]
    n = weights_t.shape[1]
    d = rel.transpose(0, 3, 2, 1).copy()  # (F, 4, 3, J): column c, row r, joint k
    for r in range(3):
        d[:, r, r, :] -= 1.0  # subtract [I | 0]
    d = d.reshape(f * 12, k)  # (F*12, J)
    shared = v_posed_t.ndim == 2
    sub = max(1, min(sub, f))
    t = np.empty((sub * 12, n), dtype=out.dtype)  # (S*12, N)
    acc = np.empty((sub, 3, n), dtype=out.dtype)  # (S, 3, N)
    for s in range(0, f, sub):
        e = min(s + sub, f)
        m = e - s
        # (S*12, J) @ (J, N) -> per-vertex blended transforms minus [I|0], (S, 4, 3, N)
        tb = np.matmul(d[s * 12 : e * 12], weights_t, out=t[: m * 12]).reshape(m, 4, 3, n)
        a = acc[:m]
        if shared:  # (S, 3, N) = sum_c T[:, c, r] v[c]
            np.einsum("bcrn,cn->brn", tb[:, :3], v_posed_t, out=a)
            a += v_posed_t
        else:
            vb = v_posed_t[s:e]  # (S, 3, N)
            np.einsum("bcrn,bcn->brn", tb[:, :3], vb, out=a)
            a += vb
        a += tb[:, 3]  # translation column
        for r in range(3):  # (S, 3, N) -> (S, N, 3), one strided write per coordinate
            out[s:e, :, r] = a[:, r]
    return out


def skin(weights: NDArray, rel: NDArray, v_posed: NDArray) -> NDArray[np.floating]:
    """Linear blend skinning: ``v'_i = sum_k w_ik G'_k [v_i; 1]`` (paper eq. 2).

    weights : (N, J); rel : (F, J, 3, 4) skinning transforms from :func:`rigid_chain`;
    v_posed : (F, N, 3) or (N, 3). Returns (F, N, 3).
    """
    f = rel.shape[0]
    n = weights.shape[0]
    vp = np.asarray(v_posed)
    vp_t = np.ascontiguousarray(np.swapaxes(vp, -1, -2))  # (F, 3, N) or (3, N)
    out = np.empty((f, n, 3), dtype=np.result_type(rel.dtype, weights.dtype, vp.dtype))
    return skin_vertex_last(np.ascontiguousarray(weights.T), rel, vp_t, out)


def lbs(
    rotmats: NDArray,
    betas: NDArray,
    v_template: NDArray,
    shapedirs: NDArray,
    posedirs: NDArray,
    j_regressor: NDArray,
    weights: NDArray,
    parents: ArrayLike,
) -> tuple[NDArray, NDArray, NDArray]:
    """The forward pass for one batch of frames (no chunking, no translation), any J and tree.

    rotmats : (F, J, 3, 3) rotations relative to the parent (:func:`batch_rodrigues` of the
    axis-angle pose); betas : (B,) shared or (F, B) per frame; v_template : (N, 3);
    shapedirs : (N, 3, B); posedirs : (N, 3, 9 (J - 1)); j_regressor : (J, N) dense;
    weights : (N, J); parents : (J,), -1 for the root, parents before children.

    Returns vertices (F, N, 3), joints (F, J, 3) (world positions), glob_transforms (F, J, 4, 4).
    """
    v_shaped = shape_blend(v_template, shapedirs, betas)  # (N, 3) or (F, N, 3)
    rest_joints = regress_joints(j_regressor, v_shaped)  # (J, 3) or (F, J, 3)
    feature = pose_feature(rotmats)  # (F, 9 (J - 1))
    v_posed = pose_blend(v_shaped, posedirs, feature)  # (F, N, 3)
    glob, rel = rigid_chain(rotmats, rest_joints, parents)  # (F, J, 4, 4), (F, J, 3, 4)
    verts = skin(weights, rel, v_posed)  # (F, N, 3)
    joints = np.ascontiguousarray(glob[..., :3, 3])  # (F, J, 3)
    return verts, joints, glob
