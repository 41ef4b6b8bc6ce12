"""A NumPy SMPL body model: safe loading of the official files, a batched forward pass, normals.

The math (Loper et al. 2015, "SMPL: A Skinned Multi-Person Linear Model"; seed section 3) lives in
pure module-level functions that take and return arrays:

- :func:`batch_rodrigues`      axis-angle (..., 3) -> rotation matrices (..., 3, 3)
- :func:`shape_blend`          v_shaped = T + S . beta
- :func:`pose_feature`         flatten(R_1..R_23 - I) -> (F, 207)
- :func:`kinematic_chain`      world transforms G_k and skinning transforms G'_k
- :func:`skin_vertices`        linear blend skinning  v' = sum_k w_ik G'_k [v_i; 1]
- :func:`lbs`                  all of the above for a batch of frames
- :func:`vertex_normals`       area-weighted vertex normals, batched, no np.add.at

:class:`SMPLModel` holds the arrays, loads them (``.pkl`` official layout, ``.npz`` smplx layout,
plain pickles of arrays, or the bundled stand-in body) and calls those functions in chunks of
frames, so that long sequences never need F x N x 3 x 4 temporaries all at once.

Loading is safe: pickles are read with an unpickler that resolves only the handful of classes
that body-model files contain (NumPy arrays and dtypes, a stand-in for ``chumpy.ch.Ch``, a
stand-in for ``scipy.sparse`` matrices) and refuses everything else, naming the refused class,
before anything runs. ``chumpy`` is never imported.
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import logging
import os
import pickle
import threading
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from ._io import atomic_open
from .errors import MissingDependencyError, ModelFormatError
from .model_files import ROOT_PARENT_U32, model_arrays, read_model_dict, safe_load_pickle

log = logging.getLogger(__name__)

__all__ = [
    "NUM_JOINTS",
    "SMPL_JOINT_NAMES",
    "SMPL_PARENTS",
    "SMPLModel",
    "SMPLOutput",
    "backend",
    "batch_rodrigues",
    "face_vertex_matrix",
    "kinematic_chain",
    "lbs",
    "pose_feature",
    "safe_load_pickle",
    "set_backend",
    "shape_blend",
    "single_threaded_blas",
    "skin_vertices",
    "vertex_normals",
]

#: SMPL's 24 joints in file order.
SMPL_JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hand", "right_hand",
)  # fmt: skip

#: Parent of each SMPL joint (-1 for the root, the pelvis). Parents come before children.
SMPL_PARENTS: NDArray[np.int64] = np.array(
    [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21],
    dtype=np.int64,
)
SMPL_PARENTS.setflags(write=False)

NUM_JOINTS = 24
NUM_POSE_FEATURES = 9 * (NUM_JOINTS - 1)  # 207
#: frames per chunk in :meth:`SMPLModel.forward` (about 40 MB of float32 temporaries per chunk for
#: a 6890-vertex body; larger chunks keep the single-threaded pose-blend GEMMs efficient)
DEFAULT_CHUNK = 256
#: batches of at least this many frames per core run as one single-threaded pipeline per core;
#: smaller ones as one pipeline with BLAS's own threads (NumPy backend: measured faster below
#: ~1024 frames on 2 cores; Numba backend: the compiled skinning is then split over the cores)
_PIPELINE_MIN_FRAMES = {"numpy": 512, "numba": 16}


# --------------------------------------------------------------------------------------------
# Math: pure functions on arrays
# --------------------------------------------------------------------------------------------


def batch_rodrigues(rotvecs: ArrayLike, *, dtype: Any = None) -> NDArray[np.floating]:
    """Rodrigues' formula, batched: exp(omega) for axis-angle vectors.

    rotvecs : (..., 3) axis-angle, radians (angle = |omega|, axis = omega / |omega|).
    Returns (..., 3, 3) rotation matrices ``R = I + a K + b K^2`` with ``K = [omega]_x``,
    ``a = sin(t) / t`` and ``b = (1 - cos t) / t^2`` (Taylor series near t = 0, so exact 0 gives I).
    """
    r = np.asarray(rotvecs)
    if dtype is None:
        dtype = r.dtype if r.dtype in (np.float32, np.float64) else np.float64
    r64 = r.astype(np.float64, copy=False)  # (..., 3) work in float64, cast at the end
    t2 = np.einsum("...i,...i->...", r64, r64)  # (...,) squared angle
    t = np.sqrt(t2)
    small = t2 < 1e-8
    ts = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(ts) / ts)  # (...,)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(ts)) / (ts * ts))  # (...,)
    x, y, z = r64[..., 0], r64[..., 1], r64[..., 2]
    xx, yy, zz, xy, xz, yz = x * x, y * y, z * z, x * y, x * z, y * z
    out = np.empty(r.shape[:-1] + (3, 3), dtype=np.float64)  # (..., 3, 3)
    # K^2 = omega omega^T - t^2 I
    out[..., 0, 0] = 1.0 - b * (yy + zz)
    out[..., 1, 1] = 1.0 - b * (xx + zz)
    out[..., 2, 2] = 1.0 - b * (xx + yy)
    out[..., 0, 1] = b * xy - a * z
    out[..., 1, 0] = b * xy + a * z
    out[..., 0, 2] = b * xz + a * y
    out[..., 2, 0] = b * xz - a * y
    out[..., 1, 2] = b * yz - a * x
    out[..., 2, 1] = b * yz + a * x
    return out.astype(dtype, copy=False)


_K_INDEX = np.array([0, 2, 1, 2, 0, 0, 1, 0, 0])  # omega component in each entry of [omega]_x
_K_SIGN = np.array([0.0, -1.0, 1.0, 1.0, 0.0, -1.0, -1.0, 1.0, 0.0])
_EYE9 = np.eye(3).reshape(9)
_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


def _rodrigues_small(rotvecs: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rodrigues' formula for a few rotation vectors (K, 3) float64 in ~15 NumPy calls.

    ``R = (1 - b t^2) I + a [omega]_x + b omega omega^T`` (the same a, b and Taylor limits as
    :func:`batch_rodrigues`); the single-frame path uses it because it touches less code than
    SciPy's ``Rotation`` (whose array-API layer dominates for 24 vectors). Returns (K, 3, 3).
    """
    t2 = np.einsum("ij,ij->i", rotvecs, rotvecs)  # (K,) squared angles
    small = t2 < 1e-12
    t = np.sqrt(np.where(small, 1.0, t2))
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(t) / t)  # (K,)
    b = np.where(small, 0.5 - t2 / 24.0, (1.0 - np.cos(t)) / (t * t))  # (K,)
    out = (rotvecs[:, :, None] * rotvecs[:, None, :]).reshape(-1, 9) * b[:, None]  # b omega omega^T
    out += (rotvecs[:, _K_INDEX] * _K_SIGN) * a[:, None]  # a [omega]_x
    out += (1.0 - b * t2)[:, None] * _EYE9
    return out.reshape(-1, 3, 3)


def shape_blend(
    v_template: NDArray, shapedirs: NDArray, betas: NDArray
) -> NDArray[np.floating]:
    """Shape blend shapes: ``v_shaped = T + S . beta`` (paper eq. 8).

    v_template : (N, 3); shapedirs : (N, 3, B); betas : (B,) or (F, B).
    Returns (N, 3) for (B,) betas, (F, N, 3) for (F, B).
    """
    n, _, nb = shapedirs.shape
    flat = shapedirs.reshape(n * 3, nb)  # (3N, B)
    if betas.ndim == 1:
        return v_template + (flat @ betas).reshape(n, 3)  # (N, 3)
    return v_template[None] + (betas @ flat.T).reshape(-1, n, 3)  # (F, N, 3)


def pose_feature(rotmats: NDArray) -> NDArray[np.floating]:
    """Pose blend shape input: flatten(R_k - I) for joints 1..23, root excluded (paper eq. 9).

    rotmats : (F, 24, 3, 3) joint rotations relative to the parent. Returns (F, 207).
    """
    f = rotmats.shape[0]
    eye = np.eye(3, dtype=rotmats.dtype)
    return (rotmats[:, 1:] - eye).reshape(f, -1)  # (F, 23*9)


@functools.lru_cache(maxsize=16)
def _tree_levels(parents: tuple[int, ...]) -> list[tuple[NDArray, NDArray]]:
    """Joints grouped by depth below the root: [(joints, their parents), ...], root excluded."""
    par = np.asarray(parents, dtype=np.int64)
    depth = np.zeros(len(par), dtype=np.int64)
    for j in range(1, len(par)):
        depth[j] = depth[par[j]] + 1
    return [(np.flatnonzero(depth == d), par[depth == d]) for d in range(1, int(depth.max()) + 1)]


def kinematic_chain(
    rotmats: NDArray, joints: NDArray, parents: NDArray
) -> tuple[NDArray[np.floating], NDArray[np.floating]]:
    """World transforms of the joints along the kinematic tree, and the skinning transforms.

    rotmats : (F, 24, 3, 3) rotations relative to the parent; joints : (24, 3) or (F, 24, 3)
    rest joint positions; parents : (24,) with -1 for the root, parents before children.

    ``G_0 = [R_0 | J_0]``, ``G_k = G_parent(k) [R_k | J_k - J_parent(k)]`` and the skinning
    transform ``G'_k = G_k [I | -J_k]`` (the rest joint removed, seed eqs. 9-10). Computed as
    ``G'_k = G'_parent(k) S_k`` with ``S_k = [R_k | J_k - R_k J_k]``, which is the same product
    regrouped and gives exactly ``[I | 0]`` for the zero pose; then ``G_k = G'_k [I | J_k]``.
    Worked level by level down the tree (8 levels for SMPL), batched over frames and joints.

    Returns ``glob`` (F, 24, 4, 4) = G_k, and ``rel`` (F, 24, 3, 4) = top three rows of G'_k.
    """
    f, k = rotmats.shape[:2]
    dtype = rotmats.dtype
    jb = np.broadcast_to(joints, (f, k, 3)).astype(dtype, copy=False)  # (F, 24, 3)
    S = np.zeros((f, k, 4, 4), dtype=dtype)  # (F, 24, 4, 4) local skinning transforms S_k
    S[..., :3, :3] = rotmats
    S[..., :3, 3] = jb - (rotmats @ jb[..., None])[..., 0]  # J_k - R_k J_k
    S[..., 3, 3] = 1.0
    gp = S.copy()  # (F, 24, 4, 4) becomes G'_k; the root's is S_0
    for kids, par in _tree_levels(tuple(int(p) for p in parents)):
        gp[:, kids] = gp[:, par] @ S[:, kids]  # (F, L, 4, 4)
    glob = gp.copy()  # G_k = G'_k [I | J_k]: same rotation, translation G'_k [J_k; 1]
    glob[..., :3, 3] += (gp[..., :3, :3] @ jb[..., None])[..., 0]
    return glob, np.ascontiguousarray(gp[..., :3, :])


# --------------------------------------------------------------------------------------------
# Backend: the optional Numba kernels (smplmocap._kernels) or NumPy alone
# --------------------------------------------------------------------------------------------

_BACKEND: dict[str, Any] = {"choice": None, "kernels": None, "resolved": False}


def _resolve_kernels() -> Any:
    """The :mod:`smplmocap._kernels` module, or None when the NumPy backend is in use."""
    if _BACKEND["resolved"]:
        return _BACKEND["kernels"]
    choice = _BACKEND["choice"] or os.environ.get("SMPLMOCAP_BACKEND", "auto").strip().lower() or "auto"
    kernels: Any = None
    if choice not in ("auto", "numba", "numpy"):
        log.warning("SMPLMOCAP_BACKEND=%r is not one of auto, numba, numpy; using auto", choice)
        choice = "auto"
    if choice != "numpy":
        try:
            from . import _kernels

            kernels = _kernels
        except ImportError as exc:
            if choice == "numba":
                raise MissingDependencyError(
                    "the numba backend needs Numba: pip install 'smplmocap[fast]'"
                ) from exc
            log.debug("Numba is not installed; the SMPL forward pass uses NumPy only (%s)", exc)
            kernels = None
    _BACKEND.update(kernels=kernels, resolved=True)
    return kernels


def backend() -> str:
    """The forward-pass backend in use: ``"numba"`` (the optional compiled kernels) or ``"numpy"``.

    ``"numba"`` when Numba is installed (``pip install 'smplmocap[fast]'``), unless
    ``SMPLMOCAP_BACKEND=numpy`` is set or :func:`set_backend` chose otherwise. Both give the same
    results to float rounding; the Numba kernels are faster (see ``bench/smpl_forward.py``).
    """
    return "numpy" if _resolve_kernels() is None else "numba"


def set_backend(name: str) -> str:
    """Choose the forward-pass backend: ``"auto"``, ``"numba"`` or ``"numpy"``; returns the one in use.

    Raises :class:`~smplmocap.errors.MissingDependencyError` for ``"numba"`` without Numba.
    """
    name = str(name).strip().lower()
    if name not in ("auto", "numba", "numpy"):
        raise ValueError(f"backend {name!r} is not one of 'auto', 'numba', 'numpy'")
    previous = dict(_BACKEND)
    _BACKEND.update(choice=name, resolved=False)
    try:
        return backend()
    except MissingDependencyError:
        _BACKEND.clear()
        _BACKEND.update(previous)
        raise


_POOL: ThreadPoolExecutor | None = None
_BLAS_LOCK = threading.Lock()
_BLAS_STATE = {"depth": 0, "saved": 0}


def _default_workers() -> int:
    """Threads for batched forward passes: $SMPLMOCAP_THREADS, else min(2, CPUs)."""
    env = os.environ.get("SMPLMOCAP_THREADS", "")
    if env.isdigit() and int(env) > 0:
        return int(env)
    return max(1, min(2, os.cpu_count() or 1))


def _after_fork_in_child() -> None:
    """A forked child has none of the parent's worker threads: start afresh."""
    global _POOL, _BLAS_LOCK
    _POOL = None
    _BLAS_LOCK = threading.Lock()
    _BLAS_STATE["depth"] = 0


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _pool(workers: int) -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None or _POOL._max_workers < workers:
        _POOL = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="smplmocap")
    return _POOL


def _run_in_parts(fn: Any, total: int, parts: int) -> None:
    """Call ``fn(lo, hi)`` over ``parts`` contiguous ranges of ``range(total)``: the first range in
    this thread, the others on the worker pool at the same time; returns when all are done."""
    parts = max(1, min(parts, total))
    bounds = [round(i * total / parts) for i in range(parts + 1)]
    jobs = [_pool(parts - 1).submit(fn, lo, hi) for lo, hi in itertools.pairwise(bounds[1:])] if parts > 1 else []
    fn(bounds[0], bounds[1])
    for job in jobs:
        job.result()


@functools.lru_cache(maxsize=1)
def _numpy_openblas() -> tuple[Any, Any] | None:
    """(get_num_threads, set_num_threads) of the OpenBLAS that NumPy's matmul uses, or None.

    Found by name in the libraries this process has loaded (as threadpoolctl does), Linux only.
    Used to run the batched forward pass as one single-threaded BLAS pipeline per core: on two
    cores that beat one pipeline with two-threaded GEMMs by about 30 %, because NumPy's
    elementwise steps then run on both cores too.
    """
    import ctypes

    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as fh:
            paths = {ln.split()[-1] for ln in fh if "openblas" in ln.lower() and "/" in ln}
    except OSError:
        return None
    np_dir = os.path.dirname(os.path.dirname(np.__file__))
    for path in sorted(paths, key=lambda p: not p.startswith(np_dir)):  # NumPy's own first
        if "numpy" not in path:
            continue
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas", "openblas"):
            for suffix in ("64_", ""):
                get = getattr(lib, f"{prefix}_get_num_threads{suffix}", None)
                set_ = getattr(lib, f"{prefix}_set_num_threads{suffix}", None)
                if get is not None and set_ is not None:
                    get.restype = ctypes.c_int
                    set_.argtypes = [ctypes.c_int]
                    return get, set_
    return None


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[bool]:
    """Make NumPy's OpenBLAS single-threaded for the block; yields False if that is not possible."""
    fns = _numpy_openblas()
    if fns is None:
        yield False
        return
    get, set_ = fns
    with _BLAS_LOCK:
        if _BLAS_STATE["depth"] == 0:
            _BLAS_STATE["saved"] = int(get())
            set_(1)
        _BLAS_STATE["depth"] += 1
    try:
        yield True
    finally:
        with _BLAS_LOCK:
            _BLAS_STATE["depth"] -= 1
            if _BLAS_STATE["depth"] == 0 and _BLAS_STATE["saved"] > 1:
                set_(_BLAS_STATE["saved"])


def _skin_t(
    weights_t: NDArray,
    rel: NDArray,
    v_posed_t: NDArray,
    out: NDArray,
    *,
    sub: int = 8,
) -> NDArray:
    """Linear blend skinning in the vertex-last layout (the fast path behind :func:`skin_vertices`).

    weights_t : (24, N); rel : (F, 24, 3, 4); v_posed_t : (F, 3, N) or (3, N); out : (F, N, 3).
    Written as v' = v + sum_k w_ik (G'_k - [I|0]) [v; 1]: equal to the paper's form since the
    weights sum to 1, and exactly v for the zero pose. For every ``sub`` frames (8 measured best
    on 2 cores for SMPL: 12 x 8 x N floats, 2.6 MB) one GEMM gives the per-vertex blended
    transforms, one einsum applies their rotation parts, two adds the translations and the rest
    positions, and three strided writes put the result in (F, N, 3) without a transpose copy.
    """
    f, k = rel.shape[:2]
    n = weights_t.shape[1]
    d = rel.transpose(0, 3, 2, 1).copy()  # (F, 4, 3, 24): column j, row r, joint k
    for r in range(3):
        d[:, r, r, :] -= 1.0  # subtract [I | 0]
    d = d.reshape(f * 12, k)  # (F*12, 24)
    shared = v_posed_t.ndim == 2
    sub = max(1, min(sub, f))
    t = np.empty((sub * 12, n), dtype=out.dtype)  # (S*12, N)
    acc = np.empty((sub, 3, n), dtype=out.dtype)  # (S, 3, N)
    for s in range(0, f, sub):
        e = min(s + sub, f)
        m = e - s
        # (S*12, 24) @ (24, N) -> per-vertex blended transforms minus [I|0], (S, 4, 3, N)
        tb = np.matmul(d[s * 12 : e * 12], weights_t, out=t[: m * 12]).reshape(m, 4, 3, n)
        a = acc[:m]
        if shared:  # (S, 3, N) = sum_j T[:, j, r] v[j]
            np.einsum("bjrn,jn->brn", tb[:, :3], v_posed_t, out=a)
            a += v_posed_t
        else:
            vb = v_posed_t[s:e]  # (S, 3, N)
            np.einsum("bjrn,bjn->brn", tb[:, :3], vb, out=a)
            a += vb
        a += tb[:, 3]  # translation column
        for r in range(3):  # (S, 3, N) -> (S, N, 3), one strided write per coordinate
            out[s:e, :, r] = a[:, r]
    return out


def skin_vertices(weights: NDArray, rel: NDArray, v_posed: NDArray) -> NDArray[np.floating]:
    """Linear blend skinning: ``v'_i = sum_k w_ik G'_k [v_i; 1]`` (paper eq. 2).

    weights : (N, 24); rel : (F, 24, 3, 4) skinning transforms from :func:`kinematic_chain`;
    v_posed : (F, N, 3) or (N, 3). Returns (F, N, 3).
    """
    f = rel.shape[0]
    n = weights.shape[0]
    vp = np.asarray(v_posed)
    vp_t = np.ascontiguousarray(np.swapaxes(vp, -1, -2))  # (F, 3, N) or (3, N)
    out = np.empty((f, n, 3), dtype=np.result_type(rel.dtype, weights.dtype, vp.dtype))
    return _skin_t(np.ascontiguousarray(weights.T), rel, vp_t, out)


def lbs(
    rotmats: NDArray,
    betas: NDArray,
    v_template: NDArray,
    shapedirs: NDArray,
    posedirs: NDArray,
    j_regressor: NDArray,
    weights: NDArray,
    parents: NDArray,
) -> tuple[NDArray, NDArray, NDArray]:
    """The SMPL forward pass for one batch of frames (no chunking, no translation).

    rotmats : (F, 24, 3, 3); betas : (B,) shared or (F, B) per frame; v_template (N, 3);
    shapedirs (N, 3, B); posedirs (N, 3, 207); j_regressor (24, N) dense; weights (N, 24);
    parents (24,). :class:`SMPLModel` runs the same steps on pre-arranged arrays, in chunks.

    Returns vertices (F, N, 3), joints (F, 24, 3), glob_transforms (F, 24, 4, 4).
    """
    f = rotmats.shape[0]
    n = v_template.shape[0]
    # 1. shape blend shapes and joints regressed from the shaped template
    v_shaped = shape_blend(v_template, shapedirs, betas)  # (N, 3) or (F, N, 3)
    rest_joints = np.matmul(j_regressor, v_shaped)  # (24, 3) or (F, 24, 3)
    # 2.-3. pose blend shapes from (R - I) of joints 1..23
    feat = pose_feature(rotmats)  # (F, 207)
    v_posed = (feat @ posedirs.reshape(n * 3, -1).T).reshape(f, n, 3)  # (F, N, 3)
    v_posed += v_shaped
    # 4. kinematic chain
    glob, rel = kinematic_chain(rotmats, rest_joints, parents)  # (F,24,4,4), (F,24,3,4)
    # 5. linear blend skinning
    verts = skin_vertices(weights, rel, v_posed)  # (F, N, 3)
    joints = np.ascontiguousarray(glob[..., :3, 3])  # (F, 24, 3)
    return verts, joints, glob


def face_vertex_matrix(faces: NDArray, n_vertices: int, dtype: Any = np.float32) -> sp.csr_matrix:
    """Sparse (N, M) incidence matrix: entry (i, m) = 1 when vertex i is a corner of face m."""
    faces = np.asarray(faces)
    m = faces.shape[0]
    rows = faces.reshape(-1)
    cols = np.repeat(np.arange(m), 3)
    data = np.ones(rows.shape[0], dtype=dtype)
    return sp.csr_matrix((data, (rows, cols)), shape=(n_vertices, m))


def vertex_normals(
    vertices: NDArray, faces: NDArray, *, incidence: sp.spmatrix | None = None
) -> NDArray[np.floating]:
    """Unit vertex normals, the area-weighted average of the adjacent face normals.

    vertices : (N, 3) or (F, N, 3); faces : (M, 3) int, counter-clockwise seen from outside.
    incidence : optional :func:`face_vertex_matrix` result, to skip building it every call.
    Returns the shape of ``vertices``. Vertices without faces get (0, 0, 0).
    The face sums go through one sparse (N, M) @ (M, F*3) product, no ``np.add.at``.
    """
    v = np.asarray(vertices)
    single = v.ndim == 2
    if single:
        v = v[None]
    f, n, _ = v.shape
    if incidence is None:
        incidence = face_vertex_matrix(faces, n, dtype=v.dtype)
    m = faces.shape[0]
    vf = v.transpose(1, 0, 2)  # (N, F, 3) view: gathers of whole rows below
    p0 = vf[faces[:, 0]]  # (M, F, 3)
    e1 = vf[faces[:, 1]] - p0
    e2 = vf[faces[:, 2]] - p0
    fn = np.empty_like(e1)  # (M, F, 3) cross products, |.| = 2 area
    fn[..., 0] = e1[..., 1] * e2[..., 2] - e1[..., 2] * e2[..., 1]
    fn[..., 1] = e1[..., 2] * e2[..., 0] - e1[..., 0] * e2[..., 2]
    fn[..., 2] = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    vn = incidence @ fn.reshape(m, f * 3)  # (N, F*3)
    vn = vn.reshape(n, f, 3)
    norm = np.sqrt(np.einsum("nfi,nfi->nf", vn, vn))[..., None]  # (N, F, 1)
    np.divide(vn, norm, out=vn, where=norm > 0)
    out = vn.transpose(1, 0, 2)  # (F, N, 3)
    return np.ascontiguousarray(out[0] if single else out)


# --------------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, repr=False)
class SMPLOutput:
    """Posed body.

    vertices : (F, N, 3) metres (translation applied); joints : (F, 24, 3) metres, world
    positions of the joints (translation applied); glob_transforms : (F, 24, 4, 4) world
    transform G_k of each joint's frame (rotation = joint's world rotation, translation = joint).
    """

    vertices: NDArray
    joints: NDArray
    glob_transforms: NDArray

    def __repr__(self) -> str:
        f, n = self.vertices.shape[:2]
        return f"SMPLOutput(frames={f}, vertices={n}, dtype={self.vertices.dtype})"


class SMPLModel:
    """SMPL body model arrays plus the forward pass.

    Attributes (names as in the official files):

    v_template : (N, 3) rest template, metres, Y-up
    shapedirs : (N, 3, B) shape blend shapes, B = num_betas
    posedirs : (N, 3, 207) pose blend shapes
    J_regressor : (24, N) dense joint regressor
    weights : (N, 24) skinning weights
    parents : (24,) int, -1 for the root
    faces : (M, 3) int32
    gender, path, is_standin, num_betas, dtype

    Use :meth:`load` to build one. The stateful ``set_params`` / ``update`` / ``verts`` / ``J`` /
    ``R`` / ``rodrigues`` layer of the seed design is kept for notebooks.
    """

    def __init__(
        self,
        *,
        v_template: ArrayLike,
        shapedirs: ArrayLike,
        posedirs: ArrayLike,
        J_regressor: ArrayLike,
        weights: ArrayLike,
        parents: ArrayLike,
        faces: ArrayLike,
        gender: str = "neutral",
        path: str | None = None,
        is_standin: bool = False,
        model_name: str | None = None,
        dtype: Any = np.float32,
    ) -> None:
        self.dtype = np.dtype(dtype)
        self.v_template = np.ascontiguousarray(v_template, dtype=self.dtype)
        n = self.v_template.shape[0]
        self.shapedirs = np.ascontiguousarray(shapedirs, dtype=self.dtype)
        self.posedirs = np.ascontiguousarray(posedirs, dtype=self.dtype)
        self.J_regressor = np.ascontiguousarray(J_regressor, dtype=self.dtype)
        self.weights = np.ascontiguousarray(weights, dtype=self.dtype)
        self.parents = np.asarray(parents, dtype=np.int64).copy()
        k = np.arange(len(self.parents))
        if self.parents.shape != (NUM_JOINTS,) or self.parents[0] != -1 or np.any(self.parents[1:] < 0) \
                or np.any(self.parents[1:] >= k[1:]):  # fmt: skip
            raise ValueError(f"parents {self.parents.tolist()} are not a {NUM_JOINTS}-joint tree rooted at "
                             "joint 0 with every parent before its children")  # fmt: skip
        self.faces = np.ascontiguousarray(faces, dtype=np.int32)
        self.gender = gender
        self.path = path
        self.is_standin = bool(is_standin)
        self._model_name = model_name
        self.num_betas = self.shapedirs.shape[2]
        # derived, for speed: vertex-last layouts so that every big step is one GEMM or a
        # contiguous elementwise pass
        nb = self.num_betas
        self._posedirs_t = np.ascontiguousarray(
            self.posedirs.transpose(2, 1, 0).reshape(NUM_POSE_FEATURES, 3 * n)
        )  # (207, 3N) in (207, 3, N) order
        self._posedirs_zero = not np.any(self._posedirs_t)
        self._shapedirs_t = np.ascontiguousarray(self.shapedirs.transpose(2, 1, 0).reshape(nb, 3 * n))  # (B, 3N)
        self._v_template_t = np.ascontiguousarray(self.v_template.T)  # (3, N)
        self._weights_t = np.ascontiguousarray(self.weights.T)  # (24, N)
        self._j_regressor_t = np.ascontiguousarray(self.J_regressor.T)  # (N, 24)
        self._j_template = self.J_regressor @ self.v_template  # (24, 3)
        self._joint_shapedirs = np.einsum("kn,nib->kib", self.J_regressor, self.shapedirs)
        # constants of the single-frame path (pose_frame)
        self._chain_steps = _doubling_steps(self.parents)
        self._eye4 = np.eye(4, dtype=self.dtype)
        self._eye9 = np.eye(3, dtype=self.dtype).reshape(9)
        self._unit_row = np.array([0.0, 0.0, 0.0, 1.0], dtype=self.dtype)
        self._eye34 = np.zeros((NUM_JOINTS, 3, 4), dtype=self.dtype)  # [I | 0] per joint
        self._eye34[:, [0, 1, 2], [0, 1, 2]] = 1.0
        # the Numba backend's sparse skinning weights (ELL: S slots per vertex, S = the most
        # non-zero weights any vertex has; unused slots hold weight 0 and add exactly 0)
        nonzero = self.weights != 0  # (N, 24)
        slots = max(1, int(nonzero.sum(axis=1).max()))
        ell = np.argsort(~nonzero, axis=1, kind="stable")[:, :slots]  # non-zero joints first
        self._ell_idx = np.ascontiguousarray(ell, dtype=np.uint8)  # (N, S)
        self._ell_val = np.ascontiguousarray(np.take_along_axis(self.weights, ell, axis=1))  # (N, S)
        self._zero = self.dtype.type(0)
        self._incidence: sp.csr_matrix | None = None
        self._shape_cache: tuple[bytes, NDArray, NDArray] | None = None
        self._aug_cache: tuple[NDArray, NDArray] | None = None
        for arr in (self.v_template, self.shapedirs, self.posedirs, self.J_regressor,
                    self.weights, self.parents, self.faces, self._posedirs_t, self._shapedirs_t,
                    self._v_template_t, self._weights_t, self._j_regressor_t, self._j_template,
                    self._joint_shapedirs, self._ell_idx, self._ell_val):  # fmt: skip
            arr.setflags(write=False)
        # seed-compatible state
        self.pose = np.zeros((NUM_JOINTS, 3), dtype=self.dtype)
        self.beta = np.zeros(self.num_betas, dtype=self.dtype)
        self.trans = np.zeros(3, dtype=self.dtype)
        self.verts: NDArray | None = None
        self.J: NDArray | None = None
        self.R: NDArray | None = None
        self.G: NDArray | None = None

    # ---- description -----------------------------------------------------------------------

    @property
    def name(self) -> str:
        """Human-readable name; says "stand-in body (not SMPL)" for the bundled body."""
        if self._model_name:
            return self._model_name
        if self.is_standin:
            return "stand-in body (not SMPL)"
        return f"SMPL {self.gender}"

    @property
    def num_vertices(self) -> int:
        return int(self.v_template.shape[0])

    @property
    def parent(self) -> dict[int, int]:
        """Seed-style {child: parent} dict (the root left out)."""
        return {j: int(p) for j, p in enumerate(self.parents) if p >= 0}

    def __repr__(self) -> str:
        src = self.path or "<memory>"
        return (f"SMPLModel(name={self.name!r}, gender={self.gender!r}, vertices={self.num_vertices}, "
                f"num_betas={self.num_betas}, dtype={self.dtype}, path={src!r})")  # fmt: skip

    # ---- loading -------------------------------------------------------------------------------

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str] | None = None,
        *,
        num_betas: int = 10,
        dtype: Any = np.float32,
    ) -> SMPLModel:
        """Load a body model: official SMPL ``.pkl``, smplx-style ``.npz``, a plain pickle of arrays.

        path : None for the bundled stand-in body (not SMPL).
        num_betas : how many shape components to keep (the first ones; files hold 10, 300 or 16).
        dtype : float32 (default) or float64 arrays.

        Raises FileNotFoundError for a missing file and :class:`ModelFormatError` for anything
        that is not a valid 24-joint SMPL-layout model (including refused pickle content).
        """
        standin_default = path is None
        if path is None:
            from .samples import standin_body_path

            p = standin_body_path()
        else:
            p = Path(os.fspath(path)).expanduser()
        if not p.is_file():
            if p.is_dir():
                raise ModelFormatError(f"{p}: is a folder; give the model file itself (.pkl or .npz)")
            raise FileNotFoundError(f"body model not found: looked for {p.resolve()}")
        d = read_model_dict(p)
        return cls.from_dict(d, path=str(p), num_betas=num_betas, dtype=dtype,
                             standin_default=standin_default)  # fmt: skip

    @classmethod
    def from_dict(
        cls,
        d: dict[str, Any],
        *,
        path: str | None = None,
        num_betas: int = 10,
        dtype: Any = np.float32,
        standin_default: bool = False,
    ) -> SMPLModel:
        """Build a model from a dict with the official keys (validated; see :meth:`load`)."""
        arrays = model_arrays(d, path=path, num_betas=num_betas)
        return cls(**arrays, dtype=dtype)

    def to_dict(self) -> dict[str, Any]:
        """The model as the official keys (kintree_table with -1 root parent in row 0)."""
        kt = np.stack([self.parents, np.arange(NUM_JOINTS)]).astype(np.int64)
        d: dict[str, Any] = {
            "v_template": np.asarray(self.v_template), "shapedirs": np.asarray(self.shapedirs),
            "posedirs": np.asarray(self.posedirs), "J_regressor": np.asarray(self.J_regressor),
            "weights": np.asarray(self.weights), "kintree_table": kt, "f": np.asarray(self.faces),
            "J": self._j_template.copy(), "gender": self.gender,
        }  # fmt: skip
        if self.is_standin:
            d["is_standin"] = True
            d["model_name"] = self.name
        return d

    def save_npz(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the smplx-style ``.npz`` (same keys as the official files, no pickled objects)."""
        d = self.to_dict()
        d["gender"] = np.array(self.gender)
        if "model_name" in d:
            d["model_name"] = np.array(d["model_name"])
            d["is_standin"] = np.array(True)
        with atomic_open(path, "wb", overwrite=overwrite) as fh:
            np.savez(fh, **d)
        return Path(path)

    def save_pkl(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write a pickle in the official layout without chumpy: plain arrays, J_regressor as a
        scipy csc matrix, kintree_table root parent 4294967295, ``bs_style`` / ``bs_type`` strings."""
        d = self.to_dict()
        d["kintree_table"] = d["kintree_table"].astype(np.uint32)
        d["kintree_table"][0, 0] = ROOT_PARENT_U32
        d["J_regressor"] = sp.csc_matrix(d["J_regressor"].astype(np.float64))
        d["f"] = d["f"].astype(np.uint32)
        d["bs_style"] = "lbs"
        d["bs_type"] = "lrotmin"
        for k in ("v_template", "shapedirs", "posedirs", "weights", "J"):
            d[k] = d[k].astype(np.float64)
        with atomic_open(path, "wb", overwrite=overwrite) as fh:
            pickle.dump(d, fh, protocol=2)
        return Path(path)

    # ---- math entry points -----------------------------------------------------------------------

    @property
    def joint_shapedirs(self) -> NDArray:
        """(24, 3, B): J_regressor applied to shapedirs; rest joints = J(0) + joint_shapedirs . beta."""
        return self._joint_shapedirs

    def _betas(self, betas: ArrayLike | None, frames: int | None = None) -> NDArray:
        if betas is None:
            return np.zeros(self.num_betas, dtype=self.dtype)
        b = np.asarray(betas, dtype=self.dtype)
        if b.ndim not in (1, 2) or b.shape[-1] > self.num_betas:
            raise ValueError(f"betas have shape {b.shape}, expected ({self.num_betas},) or (F, {self.num_betas})")
        if b.shape[-1] < self.num_betas:  # fewer given: the rest are zero
            b = np.concatenate([b, np.zeros(b.shape[:-1] + (self.num_betas - b.shape[-1],), self.dtype)], -1)
        if b.ndim == 2 and frames is not None and b.shape[0] not in (1, frames):
            raise ValueError(f"betas have {b.shape[0]} frames, pose has {frames}")
        if b.ndim == 2 and b.shape[0] == 1:
            b = b[0]
        return b

    def rest_joints(self, betas: ArrayLike | None = None) -> NDArray:
        """(24, 3) rest-pose joints J_regressor @ (v_template + shapedirs . betas); (F, 24, 3) for (F, B)."""
        b = self._betas(betas)
        return self._j_template + np.einsum("kib,...b->...ki", self._joint_shapedirs, b)

    def shaped_vertices(self, betas: ArrayLike | None = None) -> NDArray:
        """(N, 3) rest-pose vertices v_template + shapedirs . betas ((F, N, 3) for (F, B) betas)."""
        return shape_blend(self.v_template, self.shapedirs, self._betas(betas))

    def _shaped(self, b: NDArray) -> tuple[NDArray, NDArray]:
        """Shared betas (B,) -> shaped template (3, N) vertex-last and rest joints (24, 3); cached."""
        key = b.tobytes()
        if self._shape_cache is not None and self._shape_cache[0] == key:
            return self._shape_cache[1], self._shape_cache[2]
        v_shaped_t = self._v_template_t + (b @ self._shapedirs_t).reshape(3, -1)  # (3, N)
        joints = (v_shaped_t @ self._j_regressor_t).T.copy()  # (24, 3)
        v_shaped_t.setflags(write=False)
        joints.setflags(write=False)
        self._shape_cache = (key, v_shaped_t, joints)
        return v_shaped_t, joints

    def _augmented_posedirs(self, v_shaped_t: NDArray) -> NDArray:
        """(208, 3N): posedirs (vertex-last) with the shaped template appended as the last row."""
        cached = self._aug_cache
        if cached is not None and cached[0] is v_shaped_t:
            return cached[1]
        aug = np.empty((NUM_POSE_FEATURES + 1, self._posedirs_t.shape[1]), dtype=self.dtype)
        aug[:NUM_POSE_FEATURES] = self._posedirs_t
        aug[NUM_POSE_FEATURES] = v_shaped_t.reshape(-1)
        aug.setflags(write=False)
        self._aug_cache = (v_shaped_t, aug)
        return aug

    def _rotmats(self, pose: ArrayLike) -> tuple[NDArray, bool]:
        p = np.asarray(pose)
        if p.dtype.kind not in "iuf":
            raise ValueError(f"pose has dtype {p.dtype}, expected numbers")
        single = False
        if p.shape == (NUM_JOINTS * 3,) or p.shape == (NUM_JOINTS, 3) or p.shape == (NUM_JOINTS, 3, 3):
            p = p[None]
            single = True
        if p.ndim == 2 and p.shape[1] == NUM_JOINTS * 3:
            rotmats = batch_rodrigues(p.reshape(-1, NUM_JOINTS, 3), dtype=self.dtype)
        elif p.ndim == 3 and p.shape[1:] == (NUM_JOINTS, 3):
            rotmats = batch_rodrigues(p, dtype=self.dtype)
        elif p.ndim == 4 and p.shape[1:] == (NUM_JOINTS, 3, 3):
            rotmats = p.astype(self.dtype, copy=False)
        else:
            raise ValueError(
                f"pose has shape {np.shape(pose)}, expected (F, 72), (F, 24, 3) axis-angle or "
                "(F, 24, 3, 3) rotation matrices (or one frame without F)"
            )
        if not np.all(np.isfinite(rotmats)):
            raise ValueError("pose holds NaN or infinite values")
        return rotmats, single

    def forward(
        self,
        pose: ArrayLike,
        betas: ArrayLike | None = None,
        trans: ArrayLike | None = None,
        *,
        chunk: int = DEFAULT_CHUNK,
    ) -> SMPLOutput:
        """Pose the body (paper eqs. 1-9).

        pose : (F, 72) | (F, 24, 3) axis-angle radians | (F, 24, 3, 3) rotation matrices; or one
            frame without F (then the output keeps F = 1).
        betas : (B,) shared by every frame, or (F, B); fewer than num_betas are zero-padded.
        trans : (3,) or (F, 3) metres, added to vertices, joints and transforms.
        chunk : frames per chunk (bounds the temporaries; the result arrays hold all frames).
        Returns :class:`SMPLOutput` (vertices (F, N, 3), joints (F, 24, 3), glob_transforms (F, 24, 4, 4)).

        Batches of ``_PIPELINE_MIN_FRAMES`` frames per core or more (NumPy backend 512, Numba 16)
        run as one pipeline per core (2 by default; ``SMPLMOCAP_THREADS=1`` turns it off), with
        NumPy's OpenBLAS switched to one thread for the call and restored afterwards. Smaller
        batches run in this thread with BLAS's own threads (and, with Numba, the skinning split
        over the cores).
        """
        rotmats, _ = self._rotmats(pose)
        f = rotmats.shape[0]
        b = self._betas(betas, f)
        t = np.zeros((f, 3), self.dtype) if trans is None else np.asarray(trans, dtype=self.dtype)
        if t.shape == (3,):
            t = np.broadcast_to(t, (f, 3))
        if t.shape != (f, 3):
            raise ValueError(f"trans has shape {np.shape(trans)}, expected (3,) or ({f}, 3)")
        n = self.num_vertices
        verts = np.empty((f, n, 3), dtype=self.dtype)
        glob = np.empty((f, NUM_JOINTS, 4, 4), dtype=self.dtype)
        shared = b.ndim == 1
        if shared:
            v_shaped_t, rest_j = self._shaped(b)
        else:
            v_shaped_t = rest_j = None
        chunk = max(1, int(chunk))

        def run(lo: int, hi: int, skin_workers: int = 1) -> None:
            for s in _chunks(lo, hi, chunk):
                if shared:
                    vs, rj = v_shaped_t, rest_j
                else:
                    fc = s.stop - s.start
                    vs = (b[s] @ self._shapedirs_t).reshape(fc, 3, n) + self._v_template_t  # (Fc, 3, N)
                    rj = (vs @ self._j_regressor_t).transpose(0, 2, 1)  # (Fc, 24, 3)
                glob[s] = self._lbs_chunk(rotmats[s], vs, rj, t[s], verts[s], skin_workers=skin_workers)

        workers = _default_workers()
        if workers > 1 and f >= _PIPELINE_MIN_FRAMES[backend()] * workers:  # smaller: threaded GEMMs
            if shared and not self._posedirs_zero:
                self._augmented_posedirs(v_shaped_t)  # build the shared cache before the threads
            with single_threaded_blas() as ok:
                if ok:  # one single-threaded pipeline per core over contiguous frame ranges
                    _run_in_parts(run, f, workers)
                else:
                    run(0, f)
        else:  # BLAS threads the GEMMs; the compiled skinning is split over the cores by frames
            run(0, f, skin_workers=workers)
        joints = np.ascontiguousarray(glob[..., :3, 3])  # (F, 24, 3)
        return SMPLOutput(vertices=verts, joints=joints, glob_transforms=glob)

    __call__ = forward

    def _lbs_chunk(
        self, rotmats: NDArray, v_shaped_t: NDArray, rest_j: NDArray, trans: NDArray, out: NDArray,
        *, skin_workers: int = 1,
    ) -> NDArray:
        """One chunk: rotmats (F, 24, 3, 3), v_shaped_t (3, N) or (F, 3, N), rest_j (24, 3) or
        (F, 24, 3), trans (F, 3); writes vertices into out (F, N, 3); returns G (F, 24, 4, 4).
        skin_workers > 1 splits the compiled skinning (it releases the GIL) over that many threads."""
        f = rotmats.shape[0]
        n = self.num_vertices
        # pose blend shapes from (R - I) of joints 1..23, vertex-last: (F, 207) @ (207, 3N)
        if self._posedirs_zero:
            v_posed_t = v_shaped_t
        else:
            feat = pose_feature(rotmats)  # (F, 207)
            if v_shaped_t.ndim == 2:  # shared shape: one GEMM with the template as a 208th row
                aug = self._augmented_posedirs(v_shaped_t)  # (208, 3N)
                feat1 = np.empty((f, NUM_POSE_FEATURES + 1), dtype=self.dtype)  # (F, 208)
                feat1[:, :NUM_POSE_FEATURES] = feat
                feat1[:, NUM_POSE_FEATURES] = 1.0
                v_posed_t = (feat1 @ aug).reshape(f, 3, n)  # (F, 3, N) = v_shaped + P . feat
            else:
                v_posed_t = (feat @ self._posedirs_t).reshape(f, 3, n)  # (F, 3, N)
                v_posed_t += v_shaped_t
        glob, rel = kinematic_chain(rotmats, rest_j, self.parents)  # (F,24,4,4), (F,24,3,4)
        # translation folded into every skinning transform (the weights sum to 1)
        glob[..., :3, 3] += trans[:, None, :]
        rel[..., 3] += trans[:, None, :]
        kernels = _resolve_kernels()
        if kernels is None:
            _skin_t(self._weights_t, rel, v_posed_t, out)
        else:  # one pass over the vertices with the sparse weights
            d = rel.reshape(f, NUM_JOINTS, 12)  # (F, 24, 12) row-major 3 x 4, a view of rel
            d[..., [0, 5, 10]] -= 1.0  # G'_k - [I | 0]
            vp = v_posed_t if v_posed_t.ndim == 3 else v_posed_t[None]  # (F or 1, 3, N)

            def skin(lo: int, hi: int) -> None:
                kernels.skin_ell(d[lo:hi], self._ell_idx, self._ell_val, vp if len(vp) == 1 else vp[lo:hi],
                                 out[lo:hi], self._zero)  # fmt: skip

            _run_in_parts(skin, f, skin_workers)
        return glob

    def vertex_normals(self, vertices: ArrayLike) -> NDArray:
        """Unit vertex normals of posed vertices (N, 3) or (F, N, 3), incidence matrix cached."""
        v = np.asarray(vertices)
        if self._incidence is None or self._incidence.dtype != v.dtype:
            self._incidence = face_vertex_matrix(self.faces, self.num_vertices, dtype=v.dtype)
        return vertex_normals(v, self.faces, incidence=self._incidence)

    # ---- seed-compatible stateful layer ---------------------------------------------------------

    @staticmethod
    def rodrigues(r: ArrayLike) -> NDArray:
        """Axis-angle (..., 3) -> rotation matrices (..., 3, 3) (seed name; see batch_rodrigues)."""
        return batch_rodrigues(r)

    def set_params(self, pose: ArrayLike | None = None, beta: ArrayLike | None = None,
                   trans: ArrayLike | None = None) -> NDArray:  # fmt: skip
        """Set pose (24, 3) / (72,), beta (num_betas,), trans (3,) and recompute; returns verts."""
        if pose is not None:
            p = np.asarray(pose, dtype=self.dtype)
            if p.size != NUM_JOINTS * 3:
                raise ValueError(f"pose has shape {p.shape}, expected (24, 3) or (72,)")
            self.pose = p.reshape(NUM_JOINTS, 3).copy()
        if beta is not None:
            self.beta = self._betas(beta).reshape(-1).copy()
        if trans is not None:
            t = np.asarray(trans, dtype=self.dtype)
            if t.shape != (3,):
                raise ValueError(f"trans has shape {t.shape}, expected (3,)")
            self.trans = t.copy()
        return self.update()

    def compute_R_G(self) -> NDArray:
        """Seed name: rotations R (24, 3, 3) from the pose and world transforms G (24, 4, 4)."""
        self.R = batch_rodrigues(self.pose, dtype=self.dtype)
        _, rest_j = self._shaped(self.beta)
        glob, _ = kinematic_chain(self.R[None], rest_j, self.parents)  # (1, 24, 4, 4)
        self.G = glob[0]
        return self.G

    def do_skinning(self, G: ArrayLike) -> NDArray:
        """Seed name: apply world transforms G (24, 4, 4) (from :meth:`compute_R_G`) to the shaped,
        pose-blended template; sets and returns ``verts`` (N, 3) (translation ``trans`` added)."""
        g = np.asarray(G, dtype=self.dtype).reshape(1, NUM_JOINTS, 4, 4)
        v_shaped_t, rest_j = self._shaped(self.beta)
        rotmats = batch_rodrigues(self.pose, dtype=self.dtype)[None]  # pose blend shapes need R
        feat = pose_feature(rotmats)  # (1, 207)
        v_posed_t = v_shaped_t + (feat @ self._posedirs_t).reshape(3, -1)  # (3, N)
        rel = np.empty((1, NUM_JOINTS, 3, 4), dtype=self.dtype)
        rel[..., :3] = g[..., :3, :3]
        rel[..., 3] = g[..., :3, 3] - (g[..., :3, :3] @ rest_j[None, :, :, None])[..., 0]
        rel[..., 3] += self.trans
        out = np.empty((1, self.num_vertices, 3), dtype=self.dtype)
        _skin_t(self._weights_t, rel, v_posed_t, out)
        self.verts = out[0]
        return self.verts

    def update(self) -> NDArray:
        """Recompute ``verts`` (N, 3), ``J`` (24, 3) world joints and ``R`` from the state."""
        self.R = batch_rodrigues(self.pose, dtype=self.dtype)
        out = self.forward(self.R, self.beta, self.trans)
        self.verts = out.vertices[0]
        self.J = out.joints[0]
        self.G = out.glob_transforms[0]
        return self.verts

    def pose_frame(self, pose: ArrayLike, betas: ArrayLike | None = None,
                   trans: ArrayLike | None = None) -> tuple[NDArray, NDArray]:  # fmt: skip
        """Fast single-frame path for viewers: the same math as :meth:`forward` with F = 1 and
        as few calls as possible.

        pose : (72,) | (24, 3) axis-angle or (24, 3, 3) rotation matrices; betas (B,); trans (3,).
        Returns vertices (N, 3) and joints (24, 3), metres.

        For a 6890-vertex SMPL with dense pose blend shapes most of the time is the (208,) @
        (208, 3N) GEMV over 17 MB of float32 posedirs, which is memory-bound (about 0.3 ms on 2
        cores with OpenBLAS's two threads). With the Numba backend the rest is two compiled
        calls (about 0.1 ms); with NumPy alone it is about 40 NumPy calls (about 0.25 ms).
        """
        p = np.asarray(pose)
        dt = self.dtype
        if p.shape in ((NUM_JOINTS * 3,), (NUM_JOINTS, 3)):
            is_rotvecs = True
        elif p.shape == (NUM_JOINTS, 3, 3):
            is_rotvecs = False
        else:
            raise ValueError(f"pose has shape {p.shape}, expected (72,), (24, 3) or (24, 3, 3)")
        if p.dtype.kind not in "iuf":
            raise ValueError(f"pose has dtype {p.dtype}, expected numbers")
        if not np.isfinite(p).all():
            raise ValueError("pose holds NaN or infinite values")
        b = self._betas(betas)
        if b.ndim != 1:
            raise ValueError(f"betas have shape {b.shape}, expected ({self.num_betas},)")
        v_shaped_t, rest_j = self._shaped(b)  # (3, N), (24, 3): cached per betas
        kernels = _resolve_kernels()
        if kernels is not None:
            return self._pose_frame_compiled(kernels, p, is_rotvecs, v_shaped_t, rest_j, trans)
        if is_rotvecs:
            rot = _rodrigues_small(p.reshape(NUM_JOINTS, 3).astype(np.float64)).astype(dt)  # (24, 3, 3)
        else:
            rot = p.astype(dt)
        n = self.num_vertices
        # kinematic chain, G'_k = G'_parent S_k with S_k = [R_k | J_k - R_k J_k], by pointer
        # doubling: 4 batched (25, 4, 4) products for SMPL's 9 levels (row 24 is the identity)
        a = np.empty((NUM_JOINTS + 1, 4, 4), dtype=dt)  # (25, 4, 4)
        a[:NUM_JOINTS, :3, :3] = rot
        a[:NUM_JOINTS, :3, 3] = rest_j - (rot @ rest_j[:, :, None])[..., 0]
        a[:NUM_JOINTS, 3] = self._unit_row
        a[NUM_JOINTS] = self._eye4
        for anc in self._chain_steps:  # a_k <- a_anc(k) a_k, anc(k) <- anc(anc(k))
            a = a[anc] @ a
        gp = a[:NUM_JOINTS]  # (24, 4, 4) G'_k
        joints = (gp[:, :3, :3] @ rest_j[:, :, None])[..., 0] + gp[:, :3, 3]  # (24, 3) G'_k [J_k; 1]
        d = gp[:, :3, :] - self._eye34  # (24, 3, 4) G'_k - [I | 0]
        if trans is not None:
            t = np.asarray(trans, dt).reshape(3)
            d[:, :, 3] += t
            joints += t
        # blended transforms minus [I | 0] per vertex: (12, 24) @ (24, N) -> (4, 3, N) [column, row]
        tb = (d.transpose(0, 2, 1).reshape(NUM_JOINTS, 12).T @ self._weights_t).reshape(4, 3, n)
        # pose blend shapes (template folded in as the 208th row): one GEMV -> (3, N)
        if self._posedirs_zero:
            v_posed_t = v_shaped_t
        else:
            feat1 = np.empty(NUM_POSE_FEATURES + 1, dtype=dt)  # (208,)
            np.subtract(rot[1:].reshape(NUM_JOINTS - 1, 9), self._eye9,
                        out=feat1[:NUM_POSE_FEATURES].reshape(NUM_JOINTS - 1, 9))  # fmt: skip
            feat1[NUM_POSE_FEATURES] = 1.0
            v_posed_t = (feat1 @ self._augmented_posedirs(v_shaped_t)).reshape(3, n)  # (3, N)
        # v' = v + (T - [I|0]) [v; 1]: rotation part in one einsum, then translation and v
        acc = np.einsum("jrn,jn->rn", tb[:3], v_posed_t)  # (3, N)
        acc += tb[3]
        acc += v_posed_t
        verts = np.empty((n, 3), dtype=dt)  # (N, 3): three strided row writes beat acc.T.copy()
        for r in range(3):
            verts[:, r] = acc[r]
        return verts, joints

    def _pose_frame_compiled(self, kernels: Any, p: NDArray, is_rotvecs: bool, v_shaped_t: NDArray,
                             rest_j: NDArray, trans: ArrayLike | None) -> tuple[NDArray, NDArray]:  # fmt: skip
        """pose_frame with the Numba kernels: prep (Rodrigues, chain, feature), one GEMV, skinning."""
        dt = self.dtype
        n = self.num_vertices
        feat1 = np.empty(NUM_POSE_FEATURES + 1, dtype=dt)  # (208,) flatten(R_k - I), then 1
        d = np.empty((1, NUM_JOINTS, 12), dtype=dt)  # (1, 24, 12) G'_k - [I | 0], trans added
        joints = np.empty((NUM_JOINTS, 3), dtype=dt)  # (24, 3)
        t = _ZERO3 if trans is None else np.asarray(trans, dtype=np.float64).reshape(3)
        if is_rotvecs:
            kernels.frame_prep_rotvecs(p.reshape(NUM_JOINTS, 3).astype(np.float64), rest_j, self.parents,
                                       t, feat1, d[0], joints)  # fmt: skip
        else:
            kernels.frame_prep_rotmats(p.astype(np.float64), rest_j, self.parents, t, feat1, d[0],
                                       joints)  # fmt: skip
        if self._posedirs_zero:
            v_posed_t = v_shaped_t  # (3, N)
        else:  # pose blend shapes with the template folded in as the 208th row: (208,) @ (208, 3N)
            v_posed_t = feat1 @ self._augmented_posedirs(v_shaped_t)  # (3N,) = (3, N) vertex-last
        verts = np.empty((1, n, 3), dtype=dt)
        kernels.skin_ell(d, self._ell_idx, self._ell_val, v_posed_t.reshape(1, 3, n), verts, self._zero)
        return verts[0], joints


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
