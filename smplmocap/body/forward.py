"""The forward pass of an SMPL-family model and the arrays derived for it.

- :class:`ForwardCache`  what a model derives from its arrays for posing: the vertex-last copies
  (pose, shape and expression blend shapes, template, weights), the sparse skinning weights of
  the Numba kernels, the constants of the single-frame path, and the memo of the last shape
  (shaped template, rest joints, posedirs with that template folded in); a base of
  :class:`~smplmocap.smpl_model.SMPLModel`, the layouts built on first use.
- :func:`forward`     a batch of frames (chunked, one pipeline per core for large batches);
- :func:`pose_frame`  one frame in as few calls as possible (the viewer's path);
- :class:`SMPLOutput` what :func:`forward` returns.

The inputs arrive checked (:mod:`smplmocap.body.body_params`): rotation matrices, the shape (and
expression) coefficients, the translation. The math is :mod:`smplmocap.body.lbs`'s, in the vertex-last
layout so that every big step is one GEMM or one contiguous elementwise pass, and in chunks of
frames so that long sequences never need F x N x 3 x 4 temporaries at once; the optional Numba
kernels (:mod:`smplmocap.body._kernels`) replace the chain and skinning steps. Backend, threads and
BLAS threads are :mod:`smplmocap.body._parallel`'s.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._parallel import default_workers, kernels_for, run_in_parts, single_threaded_blas
from .lbs import (
    batch_rodrigues,
    pose_feature,
    regress_joints,
    rigid_chain,
    shape_blend,
    skin_vertex_last,
)

__all__ = ["DEFAULT_CHUNK", "ForwardCache", "SMPLOutput", "forward", "pose_frame"]

#: frames per chunk in :func:`forward` (about 40 MB of float32 temporaries per chunk for a
#: 6890-vertex body; larger chunks keep the single-threaded pose-blend GEMMs efficient)
DEFAULT_CHUNK = 256
#: batches of at least this many frames per core run as one single-threaded pipeline per core;
#: smaller ones as one pipeline with BLAS's own threads (NumPy: below this the threaded GEMMs
#: win; Numba: the compiled skinning is then split over the cores)
_PIPELINE_MIN_FRAMES = {"numpy": 512, "numba": 16}
#: Numba backend: batches of this many frames (inclusive range) run as one single-threaded
#: pipeline per core over contiguous vertex ranges, each core streaming its own columns of the pose
#: blend shapes, so that the big matrix is read once per call (split by frames, every core reads
#: all of it). Smaller batches: OpenBLAS's own threads split their GEMM faster; larger ones: the
#: frame pipelines have enough rows per GEMM to hide the second read.
_VERTEX_SPLIT_FRAMES = (32, 128)
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)
#: regress over the vertices the regressor touches when they are fewer than this share of all:
#: gathering their rows costs a copy, which pays only when it skips most of the product
_SPARSE_SHARE = 0.5


@dataclass(frozen=True, repr=False)
class SMPLOutput:
    """Posed body.

    vertices : (F, N, 3) metres (translation applied); joints : (F, J, 3) metres, world
    positions of the model's J joints (translation applied); glob_transforms : (F, J, 4, 4) world
    transform G_k of each joint's frame (rotation = joint's world rotation, translation = joint).
    """

    vertices: NDArray
    joints: NDArray
    glob_transforms: NDArray

    def __repr__(self) -> str:
        f, n = self.vertices.shape[:2]
        return f"SMPLOutput(frames={f}, vertices={n}, dtype={self.vertices.dtype})"


class ForwardCache:
    """What a model derives from its arrays for the forward pass: a base of
    :class:`~smplmocap.smpl_model.SMPLModel`, whose arrays (read-only) it reads.

    The host has: ``dtype``; ``v_template`` (N, 3), ``shapedirs`` (N, 3, B), ``expr_dirs``
    (N, 3, E) or None, ``posedirs`` (N, 3, P), ``J_regressor`` (J, N), ``weights`` (N, J),
    ``parents`` (J,), all of that dtype; ``_layout`` (its family's layout), ``num_betas``,
    ``num_expression``; and calls :meth:`_init_forward_cache` once they are set. That builds at
    once the rest joints of the template ``_j_template`` (J, 3) and their shape (then expression)
    directions ``_joint_coeffdirs`` (J, 3, B + E), which the retarget needs too, and the
    constants of the single-frame path.

    The vertex-last copies make every big step of the forward pass one GEMM or a contiguous
    elementwise pass. Reading a model and retargeting onto it needs none of them, and each is a
    copy of a large array (SMPL-X's posedirs alone: 61 MB), so each is built on first use (and
    then found in the model's ``vars``). Two threads meeting an unbuilt one would both build the
    same read-only array; :func:`forward` builds them before its threads start. The memo of the
    last shape is replaced whole, never edited in place.

    A base class rather than an object the model holds, so that the layouts keep the names and
    the place (the model's own attributes) that the model's users and tests know. The counts
    the forward pass and the parameter checks (:mod:`smplmocap.body.body_params`) read are defined
    here, below both, so that neither calls back up into the model's module.
    """

    @property
    def num_joints(self) -> int:
        return self._layout.num_joints

    @property
    def num_vertices(self) -> int:
        return int(self.v_template.shape[0])

    def _init_forward_cache(self) -> None:
        dtype, nj = self.dtype, self.num_joints
        self._num_pose_features = 9 * (nj - 1)
        self._j_template, self._joint_coeffdirs = _regressed(
            self.J_regressor, self.v_template, self.shapedirs, self.expr_dirs)  # (J, 3), (J, 3, B + E)  # fmt: skip
        # constants of the single-frame path (pose_frame)
        self._chain_steps = _doubling_steps(self.parents)
        self._eye4 = np.eye(4, dtype=dtype)
        self._unit_row = np.array([0.0, 0.0, 0.0, 1.0], dtype=dtype)
        self._eye34 = np.zeros((nj, 3, 4), dtype=dtype)  # [I | 0] per joint
        self._eye34[:, [0, 1, 2], [0, 1, 2]] = 1.0
        self._zero = dtype.type(0)
        self._shape_cache: tuple[bytes, NDArray, NDArray] | None = None
        self._aug_cache: tuple[NDArray, NDArray] | None = None
        self._blend_cache: NDArray | None = None

    @functools.cached_property
    def _posedirs_t(self) -> NDArray:
        """(P, 3N) pose blend shapes in (P, 3, N) order."""
        p = self._num_pose_features
        return _frozen(self.posedirs.transpose(2, 1, 0).reshape(p, 3 * self.num_vertices))

    @functools.cached_property
    def _posedirs_zero(self) -> bool:
        return not np.any(self.posedirs)

    @functools.cached_property
    def _shapedirs_t(self) -> NDArray:
        """(3, N, B + E) shape, then expression, blend shapes: one set of coefficients (the
        expression moves the joints too, as in smplx)."""
        out = np.empty((3, self.num_vertices, self.num_betas + self.num_expression), self.dtype)
        out[:, :, : self.num_betas] = self.shapedirs.transpose(1, 0, 2)
        if self.expr_dirs is not None:
            out[:, :, self.num_betas :] = self.expr_dirs.transpose(1, 0, 2)
        return _frozen(out)

    @functools.cached_property
    def _v_template_t(self) -> NDArray:
        return _frozen(self.v_template.T)  # (3, N)

    @functools.cached_property
    def _weights_t(self) -> NDArray:
        return _frozen(self.weights.T)  # (J, N)

    @functools.cached_property
    def _ell(self) -> tuple[NDArray, NDArray]:
        """The Numba backend's sparse skinning weights, (N, S) joint indices and (N, S) weights
        (ELL: S slots per vertex, S = the most non-zero weights any vertex has; unused slots
        hold weight 0 and add exactly 0)."""
        nonzero = self.weights != 0  # (N, J)
        slots = max(1, int(nonzero.sum(axis=1).max()))
        ell = np.argsort(~nonzero, axis=1, kind="stable")[:, :slots]  # non-zero joints first
        # J <= 55 < 256
        return _frozen(ell.astype(np.uint8)), _frozen(np.take_along_axis(self.weights, ell, axis=1))

    @property
    def _ell_idx(self) -> NDArray:
        return self._ell[0]

    @property
    def _ell_val(self) -> NDArray:
        return self._ell[1]

    def _forward_layouts(self, compiled: bool) -> None:
        """Build the layouts a forward pass reads (before any worker thread starts)."""
        if not self._posedirs_zero:
            self._posedirs_t  # noqa: B018 - built for its side effect
        self._shapedirs_t, self._v_template_t  # noqa: B018
        if compiled:
            self._ell  # noqa: B018
        else:
            self._weights_t  # noqa: B018

    def _shaped(self, b: NDArray) -> tuple[NDArray, NDArray]:
        """Shared coefficients (B + E,) -> shaped template (3, N) vertex-last and rest joints
        (J, 3); cached."""
        key = b.tobytes()
        if self._shape_cache is not None and self._shape_cache[0] == key:
            return self._shape_cache[1], self._shape_cache[2]
        v_shaped_t = shape_blend(self._v_template_t, self._shapedirs_t, b)  # (3, N)
        joints = regress_joints(self.J_regressor, v_shaped_t.T).copy()  # (J, 3)
        v_shaped_t.setflags(write=False)
        joints.setflags(write=False)
        self._shape_cache = (key, v_shaped_t, joints)
        return v_shaped_t, joints

    def _augmented_posedirs(self, v_shaped_t: NDArray) -> NDArray:
        """(P + 1, 3N): posedirs (vertex-last) with the shaped template appended as the last row."""
        cached = self._aug_cache
        if cached is not None and cached[0] is v_shaped_t:
            return cached[1]
        p = self._num_pose_features
        aug = np.empty((p + 1, self._posedirs_t.shape[1]), dtype=self.dtype)
        aug[:p] = self._posedirs_t
        aug[p] = v_shaped_t.reshape(-1)
        aug.setflags(write=False)
        self._aug_cache = (v_shaped_t, aug)
        return aug

    def _blend_rows(self) -> NDArray:
        """(P + C + 1, 3N): posedirs, shape (and expression) blend shapes and the template,
        vertex-last, as rows; built on the first forward pass with per-frame coefficients."""
        if self._blend_cache is None:
            n3 = self._posedirs_t.shape[1]
            rows = np.concatenate([self._posedirs_t, self._shapedirs_t.transpose(2, 0, 1).reshape(-1, n3),
                                   self._v_template_t.reshape(1, n3)])  # fmt: skip
            rows.setflags(write=False)
            self._blend_cache = rows
        return self._blend_cache

    def _frame_pose_blend(self, feat1: NDArray, v_shaped_t: NDArray, coeffs: NDArray | None) -> NDArray:
        """One frame's v_shaped + P . feat, (3N,) vertex-last, from feat1 (P + 1,) = [feat, 1]: with
        the template folded into posedirs (coeffs None), or from [feat, coeffs, 1] and the
        constant blend rows (coeffs (B + E,), a shape that is not worth caching)."""
        if coeffs is None:
            return feat1 @ self._augmented_posedirs(v_shaped_t)
        rows = self._blend_rows()  # (P + C + 1, 3N)
        pf = self._num_pose_features
        full = np.empty(rows.shape[0], dtype=self.dtype)  # (P + C + 1,)
        full[:pf] = feat1[:pf]
        full[pf:-1] = coeffs
        full[-1] = 1.0
        return full @ rows


# --------------------------------------------------------------------------------------------
# A batch of frames
# --------------------------------------------------------------------------------------------


def forward(c: ForwardCache, rotmats: NDArray, b: NDArray, t: NDArray, chunk: int = DEFAULT_CHUNK) -> SMPLOutput:
    """Pose a batch of model ``c``: rotmats (F, J, 3, 3), coefficients b (B + E,) shared or (F, B + E), trans
    t (F, 3), all of the model's dtype. Returns :class:`SMPLOutput`.

    Batches of ``_PIPELINE_MIN_FRAMES`` frames per core or more run as one pipeline per core
    with NumPy's OpenBLAS switched to one thread; smaller ones in this thread with BLAS's own
    threads (with Numba, the skinning split over the cores); with Numba, batches of
    ``_VERTEX_SPLIT_FRAMES`` frames as one single-threaded pipeline per core over vertex ranges.
    """
    f = rotmats.shape[0]
    n = c.num_vertices
    verts = np.empty((f, n, 3), dtype=c.dtype)
    glob = np.empty((f, c.num_joints, 4, 4), dtype=c.dtype)
    shared = b.ndim == 1
    if shared:
        v_shaped_t, rest_j = c._shaped(b)
    else:
        v_shaped_t = rest_j = None
    chunk = max(1, int(chunk))

    def run(lo: int, hi: int, skin_workers: int = 1, vertex_parts: int = 1) -> None:
        for s in _chunks(lo, hi, chunk):
            if shared:
                vs, rj = v_shaped_t, rest_j
            else:  # the shape is folded into the pose-blend GEMM (_lbs_chunk's coeffs)
                vs = shape_blend(c._v_template_t, c._shapedirs_t, b[s]) if c._posedirs_zero else None
                # J_regressor (T + S c) = J(T) + (J_regressor S) c: one small GEMM, not one
                # (J, N) @ (N, 3) product per frame
                rj = shape_blend(c._j_template, c._joint_coeffdirs, b[s])  # (Fc, J, 3)
            glob[s] = _lbs_chunk(c, rotmats[s], vs, rj, t[s], verts[s], kernels=kernels,
                                 skin_workers=skin_workers, vertex_parts=vertex_parts,
                                 coeffs=None if shared else b[s])  # fmt: skip

    kernels = kernels_for(f)  # the faster backend at this batch size, under "auto"
    c._forward_layouts(kernels is not None)
    workers = default_workers()
    min_frames = _PIPELINE_MIN_FRAMES["numpy" if kernels is None else "numba"]
    if workers > 1 and kernels is not None and _VERTEX_SPLIT_FRAMES[0] <= f <= _VERTEX_SPLIT_FRAMES[1]:
        with single_threaded_blas() as ok:  # one single-threaded pipeline per core by vertices
            run(0, f, vertex_parts=workers if ok else 1, skin_workers=1 if ok else workers)
    elif workers > 1 and f >= min_frames * workers:  # smaller: threaded GEMMs
        if not c._posedirs_zero and shared:  # build the shared caches before the threads
            c._augmented_posedirs(v_shaped_t)
        elif not c._posedirs_zero:
            c._blend_rows()
        with single_threaded_blas() as ok:
            if ok:  # one single-threaded pipeline per core over contiguous frame ranges
                run_in_parts(run, f, workers)
            else:
                run(0, f)
    else:  # BLAS threads the GEMMs; the compiled skinning is split over the cores by frames
        run(0, f, skin_workers=workers)
    joints = np.ascontiguousarray(glob[..., :3, 3])  # (F, J, 3)
    return SMPLOutput(vertices=verts, joints=joints, glob_transforms=glob)


def _lbs_chunk(
    c: ForwardCache, rotmats: NDArray, v_shaped_t: NDArray | None, rest_j: NDArray, trans: NDArray,
    out: NDArray, *, kernels: Any, skin_workers: int = 1, vertex_parts: int = 1,
    coeffs: NDArray | None = None,
) -> NDArray:  # fmt: skip
    """One chunk: rotmats (F, J, 3, 3), v_shaped_t (3, N) shared or (F, 3, N), rest_j (J, 3)
    or (F, J, 3), trans (F, 3); writes vertices into out (F, N, 3); returns G (F, J, 4, 4).

    The steps of :func:`smplmocap.body.lbs.lbs` in the vertex-last layout; with a shared shape the
    pose blend GEMM also adds the template (as a last pose feature equal to 1). With per-frame
    shape coefficients ``coeffs`` (F, B + E) (and pose blend shapes) v_shaped_t is None: one
    GEMM gives ``T + S c + P feat`` from the features ``[feat, c, 1]``. ``kernels`` (the
    Numba module, or None) replaces the skinning step; skin_workers > 1 splits the compiled
    skinning (it releases the GIL) over that many threads by frames; with kernels,
    vertex_parts > 1 instead runs the pose-blend GEMM and the skinning of each of that many
    contiguous vertex ranges on a thread of its own (the caller makes BLAS single-threaded)."""
    f = rotmats.shape[0]
    n = c.num_vertices
    # pose blend shapes from (R - I) of joints 1..J-1, vertex-last: (F, P) @ (P, 3N), P = 9 (J - 1)
    feat1 = aug = None
    if c._posedirs_zero:
        v_posed_t = v_shaped_t
    else:
        pf = c._num_pose_features
        if coeffs is None:  # shared shape: one GEMM with the template as a last row
            aug = c._augmented_posedirs(v_shaped_t)  # (P + 1, 3N)
            feat1 = np.empty((f, pf + 1), dtype=c.dtype)  # (F, P + 1)
            feat1[:, pf] = 1.0
        else:  # per-frame shape: [feat, c, 1] @ [P; S; T]
            aug = c._blend_rows()  # (P + C + 1, 3N)
            feat1 = np.empty((f, aug.shape[0]), dtype=c.dtype)  # (F, P + C + 1)
            feat1[:, pf:-1] = coeffs
            feat1[:, -1] = 1.0
        feat1[:, :pf] = pose_feature(rotmats)  # (F, P)
        # (F, 3, N) = v_shaped + P . feat, here or per vertex range below
        v_posed_t = None if kernels is not None and vertex_parts > 1 else (feat1 @ aug).reshape(f, 3, n)
    glob, rel = rigid_chain(rotmats, rest_j, c.parents)  # (F, J, 4, 4), (F, J, 3, 4)
    # translation folded into every skinning transform (the weights sum to 1)
    glob[..., :3, 3] += trans[:, None, :]
    rel[..., 3] += trans[:, None, :]
    if kernels is None:
        skin_vertex_last(c._weights_t, rel, v_posed_t, out)
    else:  # one pass over the vertices with the sparse weights
        d = rel.reshape(f, c.num_joints, 12)  # (F, J, 12) row-major 3 x 4, a view of rel
        d[..., [0, 5, 10]] -= 1.0  # G'_k - [I | 0]
        if vertex_parts > 1:
            run_in_parts(functools.partial(_blend_skin_vertices, c, kernels, d, feat1, aug, v_shaped_t, out),
                         n, vertex_parts)  # fmt: skip
            return glob
        vp = v_posed_t if v_posed_t.ndim == 3 else v_posed_t[None]  # (F or 1, 3, N)

        def skin(lo: int, hi: int) -> None:
            kernels.skin_ell(d[lo:hi], c._ell_idx, c._ell_val, vp if len(vp) == 1 else vp[lo:hi],
                             out[lo:hi], c._zero)  # fmt: skip

        run_in_parts(skin, f, skin_workers)
    return glob


def _blend_skin_vertices(c: ForwardCache, kernels: Any, d: NDArray, feat1: NDArray | None, aug: NDArray | None,
                         v_shaped_t: NDArray | None, out: NDArray, lo: int, hi: int) -> None:  # fmt: skip
    """Pose blend shapes and compiled skinning of vertices lo..hi of every frame: d (F, J, 12)
    as for skin_ell; feat1 (F, R) @ aug (R, 3N) the pose-blend GEMM (None without pose blend
    shapes: v_shaped_t (3, N) or (F, 3, N) is then the posed template); out (F, N, 3)."""
    if feat1 is None:
        vp = v_shaped_t[..., lo:hi]
        vp = vp if vp.ndim == 3 else vp[None]  # (F or 1, 3, n)
    else:
        cols = aug.reshape(aug.shape[0], 3, c.num_vertices)[:, :, lo:hi]  # (R, 3, n)
        vp = np.empty((feat1.shape[0], 3, hi - lo), dtype=c.dtype)
        for i in range(3):
            np.matmul(feat1, cols[:, i], out=vp[:, i])
    kernels.skin_ell(d, c._ell_idx[lo:hi], c._ell_val[lo:hi], vp, out[:, lo:hi], c._zero)


# --------------------------------------------------------------------------------------------
# One frame
# --------------------------------------------------------------------------------------------


def pose_frame(c: ForwardCache, p: NDArray, is_rotvecs: bool, b: NDArray,
               trans: ArrayLike | None) -> tuple[NDArray, NDArray]:  # fmt: skip
    """One frame: p (J, 3) / (3J,) axis-angle (``is_rotvecs``) or (J, 3, 3) rotation matrices,
    checked; b (B + E,) coefficients; trans (3,) or None. Returns vertices (N, 3), joints (J, 3).

    With the Numba backend two compiled calls around the pose-blend GEMV; with NumPy alone about
    40 NumPy calls, the chain composed by pointer doubling (4 batched products for SMPL's 9
    levels)."""
    dt = c.dtype
    nj = c.num_joints
    # the same shape as the last call (a viewer playing one body): posedirs with that template
    # folded in are worth building; a shape that changes every frame (SMPL-X expression)
    # takes the constant [feat, c, 1] @ [P; S; T] rows instead of a new copy per frame
    steady = c._shape_cache is not None and c._shape_cache[0] == b.tobytes()
    v_shaped_t, rest_j = c._shaped(b)  # (3, N), (J, 3): cached per betas
    steady = steady or c._aug_cache is None or c._aug_cache[0] is v_shaped_t
    kernels = kernels_for(1)
    if kernels is not None:
        return _pose_frame_compiled(c, kernels, p, is_rotvecs, v_shaped_t, rest_j, trans,
                                    b if not steady else None)  # fmt: skip
    if is_rotvecs:
        rot = batch_rodrigues(p.reshape(nj, 3), dtype=dt)  # (J, 3, 3)
    else:
        rot = p.astype(dt)
    n = c.num_vertices
    # kinematic chain, G'_k = G'_parent S_k with S_k = [R_k | J_k - R_k J_k], by pointer
    # doubling: 4 batched (J + 1, 4, 4) products for SMPL's 9 levels (row J is the identity)
    a = np.empty((nj + 1, 4, 4), dtype=dt)  # (J + 1, 4, 4)
    a[:nj, :3, :3] = rot
    a[:nj, :3, 3] = rest_j - (rot @ rest_j[:, :, None])[..., 0]
    a[:nj, 3] = c._unit_row
    a[nj] = c._eye4
    for anc in c._chain_steps:  # a_k <- a_anc(k) a_k, anc(k) <- anc(anc(k))
        a = a[anc] @ a
    gp = a[:nj]  # (J, 4, 4) G'_k
    joints = (gp[:, :3, :3] @ rest_j[:, :, None])[..., 0] + gp[:, :3, 3]  # (J, 3) G'_k [J_k; 1]
    d = gp[:, :3, :] - c._eye34  # (J, 3, 4) G'_k - [I | 0]
    if trans is not None:
        t = np.asarray(trans, dt).reshape(3)
        d[:, :, 3] += t
        joints += t
    # blended transforms minus [I | 0] per vertex: (12, J) @ (J, N) -> (4, 3, N) [column, row]
    tb = (d.transpose(0, 2, 1).reshape(nj, 12).T @ c._weights_t).reshape(4, 3, n)
    # pose blend shapes (template folded in as the last row): one GEMV -> (3, N)
    if c._posedirs_zero:
        v_posed_t = v_shaped_t
    else:
        pf = c._num_pose_features
        feat1 = np.empty(pf + 1, dtype=dt)  # (P + 1,)
        feat1[:pf] = pose_feature(rot)  # flatten(R_k - I), k = 1..J-1
        feat1[pf] = 1.0
        v_posed_t = c._frame_pose_blend(feat1, v_shaped_t, None if steady else b).reshape(3, n)  # (3, N)
    # v' = v + (T - [I|0]) [v; 1]: rotation part in one einsum, then translation and v
    acc = np.einsum("jrn,jn->rn", tb[:3], v_posed_t)  # (3, N)
    acc += tb[3]
    acc += v_posed_t
    verts = np.empty((n, 3), dtype=dt)  # (N, 3): three strided row writes beat acc.T.copy()
    for r in range(3):
        verts[:, r] = acc[r]
    return verts, joints


def _pose_frame_compiled(c: ForwardCache, kernels: Any, p: NDArray, is_rotvecs: bool, v_shaped_t: NDArray,
                         rest_j: NDArray, trans: ArrayLike | None,
                         coeffs: NDArray | None = None) -> tuple[NDArray, NDArray]:  # fmt: skip
    """pose_frame with the Numba kernels: prep (Rodrigues, chain, feature), one GEMV, skinning."""
    dt = c.dtype
    n = c.num_vertices
    nj = c.num_joints
    feat1 = np.empty(c._num_pose_features + 1, dtype=dt)  # (P + 1,) flatten(R_k - I), then 1
    d = np.empty((1, nj, 12), dtype=dt)  # (1, J, 12) G'_k - [I | 0], trans added
    joints = np.empty((nj, 3), dtype=dt)  # (J, 3)
    t = _ZERO3 if trans is None else np.asarray(trans, dtype=np.float64).reshape(3)
    if is_rotvecs:
        kernels.frame_prep_rotvecs(p.reshape(nj, 3).astype(np.float64), rest_j, c.parents,
                                   t, feat1, d[0], joints)  # fmt: skip
    else:
        kernels.frame_prep_rotmats(p.astype(np.float64), rest_j, c.parents, t, feat1, d[0],
                                   joints)  # fmt: skip
    if c._posedirs_zero:
        v_posed_t = v_shaped_t  # (3, N)
    else:  # pose blend shapes with the template folded in as the last row: (P + 1,) @ (P + 1, 3N)
        v_posed_t = c._frame_pose_blend(feat1, v_shaped_t, coeffs)  # (3N,) = (3, N) vertex-last
    verts = np.empty((1, n, 3), dtype=dt)
    kernels.skin_ell(d, c._ell_idx, c._ell_val, v_posed_t.reshape(1, 3, n), verts, c._zero)
    return verts[0], joints


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def _doubling_steps(parents: NDArray) -> tuple[NDArray[np.intp], ...]:
    """Ancestor tables for composing transforms down a tree by pointer doubling.

    parents : (K,) with -1 for the root. Index K stands for the identity. Step s holds, for every
    joint, its 2**s-th ancestor (K once past the root); applying ``a = a[anc] @ a`` for each
    step in turn turns local transforms into root-to-joint products. ceil(log2(depth + 1)) steps.
    """
    k = len(parents)
    anc = np.append(np.where(np.asarray(parents) < 0, k, parents), k).astype(np.intp)  # (K+1,)
    steps = []
    while np.any(anc[:k] != k):
        steps.append(anc.copy())
        anc = anc[anc]
    for s in steps:
        s.setflags(write=False)
    return tuple(steps)


def _chunks(lo: int, hi: int, size: int) -> Iterator[slice]:
    for start in range(lo, hi, size):
        yield slice(start, min(start + size, hi))


def _frozen(a: NDArray) -> NDArray:
    """A read-only C-contiguous copy (or ``a`` itself when it already is one)."""
    out = np.ascontiguousarray(a)
    out.setflags(write=False)
    return out


def _regressed(J_regressor: NDArray, v_template: NDArray, shapedirs: NDArray,
               expr_dirs: NDArray | None) -> tuple[NDArray, NDArray]:  # fmt: skip
    """Rest joints of the template (J, 3) and their shape (then expression) directions
    (J, 3, B + E): the regressor applied to each, as GEMMs over the vertices it touches.

    The official regressors weigh a few hundred vertices per joint, so most of the N columns
    are zero and the (N, 3, B + E) blend shapes need not be read whole.
    """
    nj, n = J_regressor.shape
    used = np.flatnonzero(np.any(J_regressor != 0, axis=0))  # (K,) vertices with weight
    if used.size < _SPARSE_SHARE * n:
        jr = J_regressor[:, used]  # (J, K)

        def rows(a: NDArray) -> NDArray:  # (K, ...) -> (K, 3 or 3C)
            return a[used].reshape(used.size, math.prod(a.shape[1:]))
    else:
        jr = J_regressor

        def rows(a: NDArray) -> NDArray:  # (N, ...) -> (N, 3 or 3C)
            return a.reshape(n, math.prod(a.shape[1:]))

    parts = [shapedirs] if expr_dirs is None else [shapedirs, expr_dirs]
    dirs = [(jr @ rows(a)).reshape(nj, 3, a.shape[2]) for a in parts]
    coeffdirs = dirs[0] if len(dirs) == 1 else np.concatenate(dirs, axis=2)
    return jr @ rows(v_template), np.ascontiguousarray(coeffdirs)
