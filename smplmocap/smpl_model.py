"""The SMPL family of body models: the immutable model (arrays, loading, batched forward, normals)
and the seed's stateful API.

- :class:`SMPLModel`   the model's arrays, read-only and safe to share across threads, for SMPL
  (24 joints), SMPL+H (52: articulated fingers) and SMPL-X (55: fingers, jaw, eyes, expression
  blend shapes); loading (official ``.pkl`` without chumpy, smplx-style ``.npz``, AMASS's
  ``model.npz``, plain pickles of arrays, or the bundled stand-in body, all through
  :mod:`smplmocap.model_files`), :meth:`SMPLModel.full_pose` (a full pose from its parts, hands
  as axis-angle or PCA coefficients around the mean or flat hand), :meth:`SMPLModel.forward`
  (batched, chunked, threaded) and :meth:`SMPLModel.pose_frame` (one frame, as few calls as
  possible)
- :class:`StatefulSMPL` the seed design's mutable layer (``set_params`` / ``update`` / ``verts`` /
  ``J`` / ``R`` / ``G`` / ``compute_R_G`` / ``do_skinning`` / ``rodrigues``) wrapping a model
- :func:`vertex_normals` area-weighted vertex normals, batched, no ``np.add.at``

The math is :mod:`smplmocap.lbs` (its names are re-exported here); the backend, worker threads and
BLAS thread control are :mod:`smplmocap._parallel`. The forward pass runs the lbs steps on cached
vertex-last copies of the arrays, in chunks of frames, so that long sequences never need
F x N x 3 x 4 temporaries all at once; the optional Numba kernels (:mod:`smplmocap._kernels`)
replace the chain and skinning steps, and are tested against :func:`smplmocap.lbs.lbs`.
"""

from __future__ import annotations

import functools
import math
import os
import pickle
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from . import lbs as _lbs
from ._io import atomic_open
from ._parallel import (
    backend,
    backend_for,
    default_workers,
    kernels_for,
    run_in_parts,
    set_backend,
    single_threaded_blas,
)
from .errors import ModelFormatError
from .families import FAMILIES, BodyFamily, family_by_joints
from .lbs import batch_rodrigues, lbs, pose_feature, rigid_chain, shape_blend
from .model_files import ROOT_PARENT_U32, model_arrays, read_model_dict, safe_load_pickle

__all__ = [
    "NUM_JOINTS",
    "SMPL_JOINT_NAMES",
    "SMPL_PARENTS",
    "SMPLModel",
    "SMPLOutput",
    "StatefulSMPL",
    "backend",
    "backend_for",
    "batch_rodrigues",
    "face_vertex_matrix",
    "lbs",
    "pose_feature",
    "rigid_chain",
    "safe_load_pickle",
    "set_backend",
    "shape_blend",
    "single_threaded_blas",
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

NUM_JOINTS = 24  # SMPL's; a model's own count is SMPLModel.num_joints (24, 52 or 55)
NUM_POSE_FEATURES = 9 * (NUM_JOINTS - 1)  # 207
#: what :meth:`SMPLModel.load` reads by default: every member of the family
ALL_FAMILIES: tuple[str, ...] = tuple(FAMILIES)
#: frames per chunk in :meth:`SMPLModel.forward` (about 40 MB of float32 temporaries per chunk for
#: a 6890-vertex body; larger chunks keep the single-threaded pose-blend GEMMs efficient)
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


class SMPLModel:
    """A body model of the SMPL family plus the forward pass; immutable, safe to share across threads.

    One class for SMPL (24 joints), SMPL+H (52) and SMPL-X (55): the same arrays and the same
    forward pass (:mod:`smplmocap.lbs`), with J, the tree and the pose segments from the file.
    Attributes (names as in the official files):

    v_template : (N, 3) rest template, metres, Y-up
    shapedirs : (N, 3, B) shape blend shapes, B = num_betas
    expr_dirs : (N, 3, E) SMPL-X expression blend shapes (E = num_expression), else None
    posedirs : (N, 3, 9 (J - 1)) pose blend shapes (207 for SMPL, 459 SMPL+H, 486 SMPL-X)
    J_regressor : (J, N) dense joint regressor
    weights : (N, J) skinning weights
    parents : (J,) int, -1 for the root
    faces : (M, 3) int32
    hand_components : SMPL+H / SMPL-X hand PCA, ((K, 45) left, (K, 45) right) rows = components,
        else None; hand_mean : ((45,) left, (45,) right) the mean hand pose, else None
    family ("smpl" | "smplh" | "smplx"), joint_names, num_joints, gender, path, is_standin,
    num_betas, num_expression, dtype

    Use :meth:`load` to build one. The arrays are read-only; the only state is memoisation
    (the shaped template of the last betas, the face incidence matrix, the forward pass's
    vertex-last layouts, built on first use), replaced whole, never edited in place. The seed design's stateful layer is :class:`StatefulSMPL`.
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
        family: str | None = None,
        expr_dirs: ArrayLike | None = None,
        hand_components: tuple[ArrayLike, ArrayLike] | None = None,
        hand_mean: tuple[ArrayLike, ArrayLike] | None = None,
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
        layout = family_by_joints(len(self.parents)) if self.parents.ndim == 1 else None
        if layout is None or self.parents[0] != -1 or np.any(self.parents[1:] < 0) \
                or np.any(self.parents[1:] >= k[1:]):  # fmt: skip
            raise ValueError(f"parents {self.parents.tolist()} are not a tree of 24, 52 or 55 joints "
                             "(SMPL, SMPL+H, SMPL-X) rooted at joint 0 with every parent before its "
                             "children")  # fmt: skip
        if family is not None and family != layout.name:
            raise ValueError(f"family {family!r} does not match the {layout.num_joints} joints of "
                             f"parents ({layout.label})")  # fmt: skip
        self._layout: BodyFamily = layout
        nj = layout.num_joints
        self._num_pose_features = 9 * (nj - 1)
        self.faces = np.ascontiguousarray(faces, dtype=np.int32)
        self.gender = gender
        self.path = path
        self.is_standin = bool(is_standin)
        self._model_name = model_name
        self.num_betas = self.shapedirs.shape[2]
        self.expr_dirs = None if expr_dirs is None else np.ascontiguousarray(expr_dirs, dtype=self.dtype)
        if self.expr_dirs is not None and (self.expr_dirs.ndim != 3 or self.expr_dirs.shape[:2] != (n, 3)):
            raise ValueError(f"expr_dirs have shape {self.expr_dirs.shape}, expected ({n}, 3, E)")
        self.num_expression = 0 if self.expr_dirs is None else self.expr_dirs.shape[2]
        self.hand_components = None if hand_components is None else tuple(
            np.ascontiguousarray(c, dtype=np.float64) for c in hand_components)  # fmt: skip
        self.hand_mean = None if hand_mean is None else tuple(
            np.ascontiguousarray(np.reshape(m, -1), dtype=np.float64) for m in hand_mean)  # fmt: skip
        # what the retarget needs (rest joints and their shape directions) is built now; the
        # vertex-last layouts of the forward pass on first use (see the cached properties below)
        self._j_template, self._joint_coeffdirs = _regressed(
            self.J_regressor, self.v_template, self.shapedirs, self.expr_dirs)  # (J, 3), (J, 3, B + E)
        self._joint_shapedirs = self._joint_coeffdirs[:, :, : self.num_betas]  # (J, 3, B)
        # constants of the single-frame path (pose_frame)
        self._chain_steps = _doubling_steps(self.parents)
        self._eye4 = np.eye(4, dtype=self.dtype)
        self._unit_row = np.array([0.0, 0.0, 0.0, 1.0], dtype=self.dtype)
        self._eye34 = np.zeros((nj, 3, 4), dtype=self.dtype)  # [I | 0] per joint
        self._eye34[:, [0, 1, 2], [0, 1, 2]] = 1.0
        self._zero = self.dtype.type(0)
        self._incidence: sp.csr_matrix | None = None
        self._shape_cache: tuple[bytes, NDArray, NDArray] | None = None
        self._aug_cache: tuple[NDArray, NDArray] | None = None
        self._blend_cache: NDArray | None = None
        for arr in (self.v_template, self.shapedirs, self.posedirs, self.J_regressor,
                    self.weights, self.parents, self.faces, self._j_template, self._joint_coeffdirs,
                    self._joint_shapedirs,
                    *(() if self.expr_dirs is None else (self.expr_dirs,)),
                    *(self.hand_components or ()), *(self.hand_mean or ())):  # fmt: skip
            arr.setflags(write=False)

    # ---- derived layouts of the forward pass, built on first use ------------------------------
    # Vertex-last copies, so that every big step of the forward pass is one GEMM or a contiguous
    # elementwise pass. Reading a model and retargeting onto it needs none of them; each is a
    # copy of a large array (SMPL-X's posedirs alone: 61 MB). Two threads meeting an unbuilt one
    # would both build the same read-only array; forward() builds them before its threads start.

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

    # ---- description -----------------------------------------------------------------------

    @property
    def family(self) -> str:
        """Which body: ``"smpl"`` (24 joints), ``"smplh"`` (52) or ``"smplx"`` (55)."""
        return self._layout.name

    @property
    def joint_names(self) -> tuple[str, ...]:
        """(J,) the joints in file order (smplx's names; the first 22 are SMPL's in every family)."""
        return self._layout.joint_names

    @property
    def num_joints(self) -> int:
        return self._layout.num_joints

    @property
    def pose_parts(self) -> tuple[str, ...]:
        """Names of the parts of this family's pose, in order: the keywords of :meth:`full_pose`."""
        return tuple(name for name, _, _ in self._layout.segments)

    def segment(self, part: str) -> slice:
        """Joint slice of a part of the pose: "global_orient", "body", "left_hand", "jaw", ..."""
        return self._layout.segment(part)

    @property
    def name(self) -> str:
        """Human-readable name; says "stand-in body (not SMPL)" for the bundled body."""
        if self._model_name:
            return self._model_name
        if self.is_standin:
            return "stand-in body (not SMPL)"
        return f"{self._layout.label} {self.gender}"

    @property
    def num_vertices(self) -> int:
        return int(self.v_template.shape[0])

    @property
    def parent(self) -> dict[int, int]:
        """Seed-style {child: parent} dict (the root left out)."""
        return {j: int(p) for j, p in enumerate(self.parents) if p >= 0}

    def __repr__(self) -> str:
        src = self.path or "<memory>"
        more = ""
        if self.family != "smpl":
            more = f"joints={self.num_joints}, "
        expr = f", num_expression={self.num_expression}" if self.expr_dirs is not None else ""
        return (f"SMPLModel(name={self.name!r}, gender={self.gender!r}, vertices={self.num_vertices}, "
                f"{more}num_betas={self.num_betas}{expr}, dtype={self.dtype}, path={src!r})")  # fmt: skip

    # ---- loading -------------------------------------------------------------------------------

    @classmethod
    def load(
        cls,
        path: str | os.PathLike[str] | None = None,
        *,
        num_betas: int | None = 10,
        num_expression: int = 10,
        dtype: Any = np.float32,
        families: tuple[str, ...] = ALL_FAMILIES,
    ) -> SMPLModel:
        """Load a body model of the SMPL family; ``model.family`` says which it is.

        - SMPL: official ``.pkl`` (read without chumpy), smplx-style ``.npz``, a plain pickle of
          arrays;
        - SMPL+H: AMASS's ``smplh/*/model.npz`` (16 betas), the MANO site's chumpy ``.pkl``;
        - SMPL-X: ``SMPLX_*.npz`` / ``.pkl`` with 10 or 300 shape and 10 or 100 expression
          components (after the shape columns of ``shapedirs``, or a separate ``expr_dirs``).

        path : None for the bundled stand-in body (not SMPL).
        num_betas : how many shape components to keep (the first ones; files hold 10, 300 or 16).
            None: the file's own shape space (every component of an SMPL+H or SMPL-X file;
            SMPL's first 10).
        num_expression : SMPL-X expression components to keep (the first ones; ignored otherwise).
        dtype : float32 (default) or float64 arrays.
        families : the members the caller drives, of "smpl", "smplh", "smplx" (default all); a
            file of another is refused by name.

        Raises FileNotFoundError for a missing file and :class:`ModelFormatError` for anything
        that is not a valid model of those families (including refused pickle content).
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
        return cls.from_dict(d, path=str(p), num_betas=num_betas, num_expression=num_expression,
                             dtype=dtype, standin_default=standin_default, families=families)  # fmt: skip

    @classmethod
    def from_dict(
        cls,
        d: dict[str, Any],
        *,
        path: str | None = None,
        num_betas: int | None = 10,
        num_expression: int = 10,
        dtype: Any = np.float32,
        standin_default: bool = False,
        families: tuple[str, ...] = ALL_FAMILIES,
    ) -> SMPLModel:
        """Build a model from a dict with the official keys (validated; see :meth:`load`)."""
        arrays = model_arrays(d, path=path, num_betas=num_betas, num_expression=num_expression,
                              accept=tuple(families))  # fmt: skip
        return cls(**arrays, dtype=dtype)

    def to_dict(self) -> dict[str, Any]:
        """The model as the official keys (kintree_table with -1 root parent in row 0).

        SMPL-X: 10 + 10 or 300 + 100 shape and expression components are written as smplx reads
        them, in one ``shapedirs``; other counts as a separate ``expr_dirs``. SMPL+H / SMPL-X hand
        PCA as ``hands_components{l,r}`` and ``hands_mean{l,r}``.
        """
        kt = np.stack([self.parents, np.arange(self.num_joints)]).astype(np.int64)
        d: dict[str, Any] = {
            "v_template": np.asarray(self.v_template), "shapedirs": np.asarray(self.shapedirs),
            "posedirs": np.asarray(self.posedirs), "J_regressor": np.asarray(self.J_regressor),
            "weights": np.asarray(self.weights), "kintree_table": kt, "f": np.asarray(self.faces),
            "J": self._j_template.copy(), "gender": self.gender,
        }  # fmt: skip
        if self.is_standin:
            d["is_standin"] = True
            d["model_name"] = self.name
        if self.expr_dirs is not None:
            if (self.num_betas, self.num_expression) in ((10, 10), (300, 100)):
                d["shapedirs"] = np.concatenate([self.shapedirs, self.expr_dirs], axis=2)
            else:
                d["expr_dirs"] = np.asarray(self.expr_dirs)
        if self.hand_components is not None:
            for side, c in zip("lr", self.hand_components, strict=True):
                d[f"hands_components{side}"] = np.asarray(c)
        if self.hand_mean is not None:
            for side, m in zip("lr", self.hand_mean, strict=True):
                d[f"hands_mean{side}"] = np.asarray(m)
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
        """(J, 3, B): J_regressor applied to shapedirs; rest joints = J(0) + joint_shapedirs . beta."""
        return self._joint_shapedirs

    def _padded(self, values: ArrayLike | None, count: int, what: str, frames: int | None) -> NDArray:
        """(count,) or (F, count) coefficients; fewer given are zero-padded, None is all zero."""
        if values is None:
            return np.zeros(count, dtype=self.dtype)
        b = np.asarray(values, dtype=self.dtype)
        if b.ndim not in (1, 2) or b.shape[-1] > count:
            raise ValueError(f"{what} have shape {b.shape}, expected ({count},) or (F, {count})")
        if b.shape[-1] < count:  # fewer given: the rest are zero
            b = np.concatenate([b, np.zeros(b.shape[:-1] + (count - b.shape[-1],), self.dtype)], -1)
        if b.ndim == 2 and frames is not None and b.shape[0] not in (1, frames):
            raise ValueError(f"{what} have {b.shape[0]} frames, pose has {frames}")
        if b.ndim == 2 and b.shape[0] == 1:
            b = b[0]
        return b

    def _betas(self, betas: ArrayLike | None, frames: int | None = None) -> NDArray:
        return self._padded(betas, self.num_betas, "betas", frames)

    def _coeffs(self, betas: ArrayLike | None, expression: ArrayLike | None = None,
                frames: int | None = None) -> NDArray:  # fmt: skip
        """Betas, then the SMPL-X expression: (B + E,) shared or (F, B + E) per frame."""
        b = self._betas(betas, frames)
        if self.expr_dirs is None:
            if expression is not None:
                raise ValueError(f"expression given, but this {self._layout.label} model has no "
                                 "expression blend shapes (SMPL-X has)")  # fmt: skip
            return b
        e = self._padded(expression, self.num_expression, "expression", frames)
        if b.ndim == 1 and e.ndim == 1:
            return np.concatenate([b, e])
        f = b.shape[0] if b.ndim == 2 else e.shape[0]
        if b.ndim == e.ndim == 2 and b.shape[0] != e.shape[0]:
            raise ValueError(f"betas have {b.shape[0]} frames, expression has {e.shape[0]}")
        return np.concatenate([np.broadcast_to(b, (f, self.num_betas)),
                               np.broadcast_to(e, (f, self.num_expression))], axis=1)  # fmt: skip

    def rest_joints(self, betas: ArrayLike | None = None, expression: ArrayLike | None = None) -> NDArray:
        """(J, 3) rest-pose joints J_regressor @ (v_template + shapedirs . betas [+ expr_dirs .
        expression]); (F, J, 3) for (F, B) betas or (F, E) expression."""
        return shape_blend(self._j_template, self._joint_coeffdirs, self._coeffs(betas, expression))

    def shaped_vertices(self, betas: ArrayLike | None = None, expression: ArrayLike | None = None) -> NDArray:
        """(N, 3) rest-pose vertices v_template + shapedirs . betas [+ expr_dirs . expression]
        ((F, N, 3) for per-frame coefficients)."""
        c = self._coeffs(betas, expression)
        if self.expr_dirs is None:
            return shape_blend(self.v_template, self.shapedirs, c)
        return np.ascontiguousarray(np.swapaxes(shape_blend(self._v_template_t, self._shapedirs_t, c), -1, -2))

    def _shaped(self, b: NDArray) -> tuple[NDArray, NDArray]:
        """Shared coefficients (B + E,) -> shaped template (3, N) vertex-last and rest joints
        (J, 3); cached."""
        key = b.tobytes()
        if self._shape_cache is not None and self._shape_cache[0] == key:
            return self._shape_cache[1], self._shape_cache[2]
        v_shaped_t = shape_blend(self._v_template_t, self._shapedirs_t, b)  # (3, N)
        joints = _lbs.regress_joints(self.J_regressor, v_shaped_t.T).copy()  # (J, 3)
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

    def _rotmats(self, pose: ArrayLike) -> tuple[NDArray, bool]:
        p = np.asarray(pose)
        if p.dtype.kind not in "iuf":
            raise ValueError(f"pose has dtype {p.dtype}, expected numbers")
        single = False
        nj = self.num_joints
        if p.shape == (nj * 3,) or p.shape == (nj, 3) or p.shape == (nj, 3, 3):
            p = p[None]
            single = True
        if p.ndim == 2 and p.shape[1] == nj * 3:
            rotmats = batch_rodrigues(p.reshape(-1, nj, 3), dtype=self.dtype)
        elif p.ndim == 3 and p.shape[1:] == (nj, 3):
            rotmats = batch_rodrigues(p, dtype=self.dtype)
        elif p.ndim == 4 and p.shape[1:] == (nj, 3, 3):
            rotmats = p.astype(self.dtype, copy=False)
        else:
            raise ValueError(
                f"pose has shape {np.shape(pose)}, expected (F, {3 * nj}), (F, {nj}, 3) axis-angle or "
                f"(F, {nj}, 3, 3) rotation matrices (or one frame without F){self._other_family(p.shape)}"
            )
        if not np.all(np.isfinite(rotmats)):
            raise ValueError("pose holds NaN or infinite values")
        return rotmats, single

    def _other_family(self, shape: tuple[int, ...]) -> str:
        """A hint when a pose has another family's joint count (an SMPL pose for an SMPL-X body)."""
        for other in FAMILIES.values():
            j = other.num_joints
            if other.name != self.family and (shape[-1:] == (3 * j,) or shape[-2:] == (j, 3)
                                               or shape[-3:] == (j, 3, 3)):  # fmt: skip
                return (f"; that is a {j}-joint {other.label} pose and this model is {self._layout.label} "
                        f"with {self.num_joints} joints (build one with full_pose)")  # fmt: skip
        return ""

    def full_pose(
        self,
        frames: int | None = None,
        *,
        hand_mean: str = "mean",
        pca: int | None = None,
        **parts: ArrayLike,
    ) -> NDArray[np.float64]:
        """The full axis-angle pose (F, J, 3) from its parts, for :meth:`forward` / :meth:`pose_frame`.

        parts : one keyword per part of this family's pose (:attr:`pose_parts`), axis-angle
            radians, each (F, K, 3) or (F, 3 K) for its K joints, or without F for one frame;
            parts not given are zero:
            - every family: ``global_orient`` (3,), ``body`` (21 joints);
            - SMPL: ``hands`` (2 joints: left_hand, right_hand);
            - SMPL+H, SMPL-X: ``left_hand``, ``right_hand`` (15 joints each), or with ``pca=K``
              K PCA coefficients each, (F, K) or (K,);
            - SMPL-X: ``jaw``, ``left_eye``, ``right_eye`` (1 joint each).
        hand_mean : ``"mean"`` adds the model's mean hand pose to both hands, as smplx does by
            default (``flat_hand_mean=False``): zero hands are then the relaxed mean hand;
            ``"flat"`` takes the hands as given (``flat_hand_mean=True``; zero = flat open hand).
        pca : None: the hands are axis-angle; K: each hand is K coefficients c and its pose is
            ``c @ hand_components[:K]`` (smplx's ``use_pca=True, num_pca_comps=K``), before the mean.
        frames : F when no part carries it (default 1).
        Returns (F, J, 3) float64, the absolute pose that :meth:`forward` takes (no mean is
        added there).
        """
        if hand_mean not in ("mean", "flat"):
            raise ValueError(f"hand_mean {hand_mean!r} is not 'mean' or 'flat'")
        known = self.pose_parts
        for name in parts:
            if name not in known:
                raise ValueError(f"{self._layout.label} has no pose part {name!r}; its parts are "
                                 f"{', '.join(known)}")  # fmt: skip
        has_hands = "left_hand" in known
        if pca is not None:
            if not has_hands or self.hand_components is None:
                raise ValueError(f"pca={pca}: this {self._layout.label} model holds no hand PCA components")
            k_max = min(c.shape[0] for c in self.hand_components)
            if not 1 <= int(pca) <= k_max:
                raise ValueError(f"pca={pca}: the model has {k_max} hand PCA components")
        if has_hands and hand_mean == "mean" and self.hand_mean is None:
            raise ValueError("this model file holds no mean hand pose (hands_meanl/r): use hand_mean='flat'")
        values: dict[str, tuple[NDArray, bool]] = {}  # name -> (value, has a frame axis)
        lead: set[int] = set()
        for name, value in parts.items():
            if value is None:
                continue
            a = np.asarray(value, dtype=np.float64)
            if a.dtype.kind not in "f" or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} holds NaN or infinite values")
            count = self.segment(name).stop - self.segment(name).start
            if pca is not None and name in ("left_hand", "right_hand"):
                forms = {(int(pca),): False, (None, int(pca)): True}
            else:
                forms = {(count, 3): False, (3 * count,): False, (None, count, 3): True, (None, 3 * count): True}
            for form, framed in forms.items():
                if a.ndim == len(form) and all(e is None or e == s for e, s in zip(form, a.shape)):
                    break
            else:
                want = " or ".join("(" + ", ".join("F" if e is None else str(e) for e in f) + ")" for f in forms)
                raise ValueError(f"{name} has shape {a.shape}, expected {want}")
            if framed:
                lead.add(a.shape[0])
            values[name] = (a, framed)
        if len(lead) > 1:
            raise ValueError(f"the parts have different frame counts: {sorted(lead)}")
        f = lead.pop() if lead else (1 if frames is None else int(frames))
        if frames is not None and f != frames:
            raise ValueError(f"the parts have {f} frames, frames={frames}")
        out = np.zeros((f, self.num_joints, 3))
        for name, (a, framed) in values.items():
            seg = self.segment(name)
            if pca is not None and name in ("left_hand", "right_hand"):
                comps = self.hand_components[0 if name == "left_hand" else 1][: int(pca)]  # (K, 45)
                a = a @ comps  # (F, 45) or (45,)
            out[:, seg] = a.reshape((f if framed else 1, seg.stop - seg.start, 3))
        if has_hands and hand_mean == "mean":
            for side, mean in zip(("left_hand", "right_hand"), self.hand_mean, strict=True):
                out[:, self.segment(side)] += mean.reshape(15, 3)
        return out

    def forward(
        self,
        pose: ArrayLike,
        betas: ArrayLike | None = None,
        trans: ArrayLike | None = None,
        *,
        expression: ArrayLike | None = None,
        chunk: int = DEFAULT_CHUNK,
    ) -> SMPLOutput:
        """Pose the body (paper eqs. 1-9).

        pose : the model's J joints (24 SMPL, 52 SMPL+H, 55 SMPL-X): (F, 3J) | (F, J, 3)
            axis-angle radians | (F, J, 3, 3) rotation matrices; or one frame without F (then the
            output keeps F = 1). The absolute pose: build one from parts, hands as PCA
            coefficients or around the mean hand, with :meth:`full_pose`.
        betas : (B,) shared by every frame, or (F, B); fewer than num_betas are zero-padded.
        trans : (3,) or (F, 3) metres, added to vertices, joints and transforms.
        expression : SMPL-X only: (E,) or (F, E) expression coefficients, zero-padded like betas.
        chunk : frames per chunk (bounds the temporaries; the result arrays hold all frames).
        Returns :class:`SMPLOutput` (vertices (F, N, 3), joints (F, J, 3), glob_transforms (F, J, 4, 4)).

        Batches of ``_PIPELINE_MIN_FRAMES`` frames per core or more (NumPy backend 512, Numba 16)
        run as one pipeline per core (2 by default; ``SMPLMOCAP_THREADS=1`` turns it off), with
        NumPy's OpenBLAS switched to one thread for the call and restored afterwards. Smaller
        batches run in this thread with BLAS's own threads (and, with Numba, the skinning split
        over the cores). With Numba, batches of ``_VERTEX_SPLIT_FRAMES`` frames (32 to 128) run as
        one single-threaded pipeline per core over contiguous vertex ranges instead.
        """
        rotmats, _ = self._rotmats(pose)
        f = rotmats.shape[0]
        b = self._coeffs(betas, expression, f)
        t = np.zeros((f, 3), self.dtype) if trans is None else np.asarray(trans, dtype=self.dtype)
        if t.shape == (3,):
            t = np.broadcast_to(t, (f, 3))
        if t.shape != (f, 3):
            raise ValueError(f"trans has shape {np.shape(trans)}, expected (3,) or ({f}, 3)")
        n = self.num_vertices
        verts = np.empty((f, n, 3), dtype=self.dtype)
        glob = np.empty((f, self.num_joints, 4, 4), dtype=self.dtype)
        shared = b.ndim == 1
        if shared:
            v_shaped_t, rest_j = self._shaped(b)
        else:
            v_shaped_t = rest_j = None
        chunk = max(1, int(chunk))

        def run(lo: int, hi: int, skin_workers: int = 1, vertex_parts: int = 1) -> None:
            for s in _chunks(lo, hi, chunk):
                if shared:
                    vs, rj = v_shaped_t, rest_j
                else:  # the shape is folded into the pose-blend GEMM (_lbs_chunk's coeffs)
                    vs = shape_blend(self._v_template_t, self._shapedirs_t, b[s]) if self._posedirs_zero else None
                    # J_regressor (T + S c) = J(T) + (J_regressor S) c: one small GEMM, not one
                    # (J, N) @ (N, 3) product per frame
                    rj = shape_blend(self._j_template, self._joint_coeffdirs, b[s])  # (Fc, J, 3)
                glob[s] = self._lbs_chunk(rotmats[s], vs, rj, t[s], verts[s], kernels=kernels,
                                          skin_workers=skin_workers, vertex_parts=vertex_parts,
                                          coeffs=None if shared else b[s])  # fmt: skip

        kernels = kernels_for(f)  # the faster backend at this batch size, under "auto"
        self._forward_layouts(kernels is not None)
        workers = default_workers()
        min_frames = _PIPELINE_MIN_FRAMES["numpy" if kernels is None else "numba"]
        if workers > 1 and kernels is not None and _VERTEX_SPLIT_FRAMES[0] <= f <= _VERTEX_SPLIT_FRAMES[1]:
            with single_threaded_blas() as ok:  # one single-threaded pipeline per core by vertices
                run(0, f, vertex_parts=workers if ok else 1, skin_workers=1 if ok else workers)
        elif workers > 1 and f >= min_frames * workers:  # smaller: threaded GEMMs
            if not self._posedirs_zero and shared:  # build the shared caches before the threads
                self._augmented_posedirs(v_shaped_t)
            elif not self._posedirs_zero:
                self._blend_rows()
            with single_threaded_blas() as ok:
                if ok:  # one single-threaded pipeline per core over contiguous frame ranges
                    run_in_parts(run, f, workers)
                else:
                    run(0, f)
        else:  # BLAS threads the GEMMs; the compiled skinning is split over the cores by frames
            run(0, f, skin_workers=workers)
        joints = np.ascontiguousarray(glob[..., :3, 3])  # (F, J, 3)
        return SMPLOutput(vertices=verts, joints=joints, glob_transforms=glob)

    __call__ = forward

    def _lbs_chunk(
        self, rotmats: NDArray, v_shaped_t: NDArray | None, rest_j: NDArray, trans: NDArray,
        out: NDArray, *, kernels: Any, skin_workers: int = 1, vertex_parts: int = 1,
        coeffs: NDArray | None = None,
    ) -> NDArray:
        """One chunk: rotmats (F, J, 3, 3), v_shaped_t (3, N) shared or (F, 3, N), rest_j (J, 3)
        or (F, J, 3), trans (F, 3); writes vertices into out (F, N, 3); returns G (F, J, 4, 4).

        The steps of :func:`smplmocap.lbs.lbs` in the vertex-last layout; with a shared shape the
        pose blend GEMM also adds the template (as a last pose feature equal to 1). With per-frame
        shape coefficients ``coeffs`` (F, B + E) (and pose blend shapes) v_shaped_t is None: one
        GEMM gives ``T + S c + P feat`` from the features ``[feat, c, 1]``. ``kernels`` (the
        Numba module, or None) replaces the skinning step; skin_workers > 1 splits the compiled
        skinning (it releases the GIL) over that many threads by frames; with kernels,
        vertex_parts > 1 instead runs the pose-blend GEMM and the skinning of each of that many
        contiguous vertex ranges on a thread of its own (the caller makes BLAS single-threaded)."""
        f = rotmats.shape[0]
        n = self.num_vertices
        # pose blend shapes from (R - I) of joints 1..J-1, vertex-last: (F, P) @ (P, 3N), P = 9 (J - 1)
        feat1 = aug = None
        if self._posedirs_zero:
            v_posed_t = v_shaped_t
        else:
            pf = self._num_pose_features
            if coeffs is None:  # shared shape: one GEMM with the template as a last row
                aug = self._augmented_posedirs(v_shaped_t)  # (P + 1, 3N)
                feat1 = np.empty((f, pf + 1), dtype=self.dtype)  # (F, P + 1)
                feat1[:, pf] = 1.0
            else:  # per-frame shape: [feat, c, 1] @ [P; S; T]
                aug = self._blend_rows()  # (P + C + 1, 3N)
                feat1 = np.empty((f, aug.shape[0]), dtype=self.dtype)  # (F, P + C + 1)
                feat1[:, pf:-1] = coeffs
                feat1[:, -1] = 1.0
            feat1[:, :pf] = pose_feature(rotmats)  # (F, P)
            # (F, 3, N) = v_shaped + P . feat, here or per vertex range below
            v_posed_t = None if kernels is not None and vertex_parts > 1 else (feat1 @ aug).reshape(f, 3, n)
        glob, rel = rigid_chain(rotmats, rest_j, self.parents)  # (F, J, 4, 4), (F, J, 3, 4)
        # translation folded into every skinning transform (the weights sum to 1)
        glob[..., :3, 3] += trans[:, None, :]
        rel[..., 3] += trans[:, None, :]
        if kernels is None:
            _lbs.skin_vertex_last(self._weights_t, rel, v_posed_t, out)
        else:  # one pass over the vertices with the sparse weights
            d = rel.reshape(f, self.num_joints, 12)  # (F, J, 12) row-major 3 x 4, a view of rel
            d[..., [0, 5, 10]] -= 1.0  # G'_k - [I | 0]
            if vertex_parts > 1:
                run_in_parts(functools.partial(self._blend_skin_vertices, kernels, d, feat1, aug, v_shaped_t, out),
                             n, vertex_parts)  # fmt: skip
                return glob
            vp = v_posed_t if v_posed_t.ndim == 3 else v_posed_t[None]  # (F or 1, 3, N)

            def skin(lo: int, hi: int) -> None:
                kernels.skin_ell(d[lo:hi], self._ell_idx, self._ell_val, vp if len(vp) == 1 else vp[lo:hi],
                                 out[lo:hi], self._zero)  # fmt: skip

            run_in_parts(skin, f, skin_workers)
        return glob

    def _blend_skin_vertices(self, kernels: Any, d: NDArray, feat1: NDArray | None, aug: NDArray | None,
                             v_shaped_t: NDArray | None, out: NDArray, lo: int, hi: int) -> None:  # fmt: skip
        """Pose blend shapes and compiled skinning of vertices lo..hi of every frame: d (F, J, 12)
        as for skin_ell; feat1 (F, R) @ aug (R, 3N) the pose-blend GEMM (None without pose blend
        shapes: v_shaped_t (3, N) or (F, 3, N) is then the posed template); out (F, N, 3)."""
        if feat1 is None:
            vp = v_shaped_t[..., lo:hi]
            vp = vp if vp.ndim == 3 else vp[None]  # (F or 1, 3, n)
        else:
            cols = aug.reshape(aug.shape[0], 3, self.num_vertices)[:, :, lo:hi]  # (R, 3, n)
            vp = np.empty((feat1.shape[0], 3, hi - lo), dtype=self.dtype)
            for c in range(3):
                np.matmul(feat1, cols[:, c], out=vp[:, c])
        kernels.skin_ell(d, self._ell_idx[lo:hi], self._ell_val[lo:hi], vp, out[:, lo:hi], self._zero)

    def vertex_normals(self, vertices: ArrayLike) -> NDArray:
        """Unit vertex normals of posed vertices (N, 3) or (F, N, 3), incidence matrix cached."""
        v = np.asarray(vertices)
        if self._incidence is None or self._incidence.dtype != v.dtype:
            self._incidence = face_vertex_matrix(self.faces, self.num_vertices, dtype=v.dtype)
        return vertex_normals(v, self.faces, incidence=self._incidence)

    def pose_frame(self, pose: ArrayLike, betas: ArrayLike | None = None,
                   trans: ArrayLike | None = None, *, expression: ArrayLike | None = None,
                   ) -> tuple[NDArray, NDArray]:  # fmt: skip
        """Fast single-frame path for viewers: the same math as :meth:`forward` with F = 1 and
        as few calls as possible.

        pose : (3J,) | (J, 3) axis-angle or (J, 3, 3) rotation matrices for the model's J joints
        (SMPL: (72,), (24, 3), (24, 3, 3)); betas (B,); trans (3,); expression (E,), SMPL-X only.
        Returns vertices (N, 3) and joints (J, 3), metres.

        For a 6890-vertex SMPL with dense pose blend shapes most of the time is the (208,) @
        (208, 3N) GEMV over 17 MB of float32 posedirs, which is bound by memory bandwidth. With
        the Numba backend the rest is two compiled calls; with NumPy alone about 40 NumPy calls,
        with the chain composed by pointer doubling (4 batched products for SMPL's 9 levels).
        Tested against :func:`smplmocap.lbs.lbs` on the same inputs, both backends.
        """
        p = np.asarray(pose)
        dt = self.dtype
        nj = self.num_joints
        if p.shape in ((nj * 3,), (nj, 3)):
            is_rotvecs = True
        elif p.shape == (nj, 3, 3):
            is_rotvecs = False
        else:
            raise ValueError(f"pose has shape {p.shape}, expected ({3 * nj},), ({nj}, 3) or ({nj}, 3, 3)"
                             f"{self._other_family(p.shape)}")  # fmt: skip
        if p.dtype.kind not in "iuf":
            raise ValueError(f"pose has dtype {p.dtype}, expected numbers")
        if not np.isfinite(p).all():
            raise ValueError("pose holds NaN or infinite values")
        b = self._coeffs(betas, expression)
        if b.ndim != 1:
            raise ValueError(f"betas have shape {np.shape(betas)}, expected ({self.num_betas},)"
                             if np.ndim(betas) != 1 else
                             f"expression has shape {np.shape(expression)}, expected ({self.num_expression},)")  # fmt: skip
        # the same shape as the last call (a viewer playing one body): posedirs with that template
        # folded in are worth building; a shape that changes every frame (SMPL-X expression)
        # takes the constant [feat, c, 1] @ [P; S; T] rows instead of a new copy per frame
        steady = self._shape_cache is not None and self._shape_cache[0] == b.tobytes()
        v_shaped_t, rest_j = self._shaped(b)  # (3, N), (J, 3): cached per betas
        steady = steady or self._aug_cache is None or self._aug_cache[0] is v_shaped_t
        kernels = kernels_for(1)
        if kernels is not None:
            return self._pose_frame_compiled(kernels, p, is_rotvecs, v_shaped_t, rest_j, trans,
                                             b if not steady else None)  # fmt: skip
        if is_rotvecs:
            rot = batch_rodrigues(p.reshape(nj, 3), dtype=dt)  # (J, 3, 3)
        else:
            rot = p.astype(dt)
        n = self.num_vertices
        # kinematic chain, G'_k = G'_parent S_k with S_k = [R_k | J_k - R_k J_k], by pointer
        # doubling: 4 batched (J + 1, 4, 4) products for SMPL's 9 levels (row J is the identity)
        a = np.empty((nj + 1, 4, 4), dtype=dt)  # (J + 1, 4, 4)
        a[:nj, :3, :3] = rot
        a[:nj, :3, 3] = rest_j - (rot @ rest_j[:, :, None])[..., 0]
        a[:nj, 3] = self._unit_row
        a[nj] = self._eye4
        for anc in self._chain_steps:  # a_k <- a_anc(k) a_k, anc(k) <- anc(anc(k))
            a = a[anc] @ a
        gp = a[:nj]  # (J, 4, 4) G'_k
        joints = (gp[:, :3, :3] @ rest_j[:, :, None])[..., 0] + gp[:, :3, 3]  # (J, 3) G'_k [J_k; 1]
        d = gp[:, :3, :] - self._eye34  # (J, 3, 4) G'_k - [I | 0]
        if trans is not None:
            t = np.asarray(trans, dt).reshape(3)
            d[:, :, 3] += t
            joints += t
        # blended transforms minus [I | 0] per vertex: (12, J) @ (J, N) -> (4, 3, N) [column, row]
        tb = (d.transpose(0, 2, 1).reshape(nj, 12).T @ self._weights_t).reshape(4, 3, n)
        # pose blend shapes (template folded in as the last row): one GEMV -> (3, N)
        if self._posedirs_zero:
            v_posed_t = v_shaped_t
        else:
            pf = self._num_pose_features
            feat1 = np.empty(pf + 1, dtype=dt)  # (P + 1,)
            feat1[:pf] = pose_feature(rot)  # flatten(R_k - I), k = 1..J-1
            feat1[pf] = 1.0
            v_posed_t = self._frame_pose_blend(feat1, v_shaped_t, None if steady else b).reshape(3, n)  # (3, N)
        # v' = v + (T - [I|0]) [v; 1]: rotation part in one einsum, then translation and v
        acc = np.einsum("jrn,jn->rn", tb[:3], v_posed_t)  # (3, N)
        acc += tb[3]
        acc += v_posed_t
        verts = np.empty((n, 3), dtype=dt)  # (N, 3): three strided row writes beat acc.T.copy()
        for r in range(3):
            verts[:, r] = acc[r]
        return verts, joints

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

    def _pose_frame_compiled(self, kernels: Any, p: NDArray, is_rotvecs: bool, v_shaped_t: NDArray,
                             rest_j: NDArray, trans: ArrayLike | None,
                             coeffs: NDArray | None = None) -> tuple[NDArray, NDArray]:  # fmt: skip
        """pose_frame with the Numba kernels: prep (Rodrigues, chain, feature), one GEMV, skinning."""
        dt = self.dtype
        n = self.num_vertices
        nj = self.num_joints
        feat1 = np.empty(self._num_pose_features + 1, dtype=dt)  # (P + 1,) flatten(R_k - I), then 1
        d = np.empty((1, nj, 12), dtype=dt)  # (1, J, 12) G'_k - [I | 0], trans added
        joints = np.empty((nj, 3), dtype=dt)  # (J, 3)
        t = _ZERO3 if trans is None else np.asarray(trans, dtype=np.float64).reshape(3)
        if is_rotvecs:
            kernels.frame_prep_rotvecs(p.reshape(nj, 3).astype(np.float64), rest_j, self.parents,
                                       t, feat1, d[0], joints)  # fmt: skip
        else:
            kernels.frame_prep_rotmats(p.astype(np.float64), rest_j, self.parents, t, feat1, d[0],
                                       joints)  # fmt: skip
        if self._posedirs_zero:
            v_posed_t = v_shaped_t  # (3, N)
        else:  # pose blend shapes with the template folded in as the last row: (P + 1,) @ (P + 1, 3N)
            v_posed_t = self._frame_pose_blend(feat1, v_shaped_t, coeffs)  # (3N,) = (3, N) vertex-last
        verts = np.empty((1, n, 3), dtype=dt)
        kernels.skin_ell(d, self._ell_idx, self._ell_val, v_posed_t.reshape(1, 3, n), verts, self._zero)
        return verts[0], joints



class StatefulSMPL:
    """The seed design's stateful layer over an immutable :class:`SMPLModel`, for notebooks.

    ``set_params(pose=, beta=, trans=, expression=)`` stores the parameters and recomputes
    ``verts`` (N, 3), ``J`` (J, 3) world joints, ``R`` (J, 3, 3) and ``G`` (J, 4, 4) (translation
    included), for the model's own J joints (24 for SMPL). ``compute_R_G`` / ``do_skinning`` are
    the seed's two halves of the same forward pass. One instance is one body's state, not meant
    for sharing across threads; the model it wraps is. Other attributes (``faces``, ``weights``,
    ``parent``, ``forward``, ...) are the model's.
    """

    def __init__(self, model: SMPLModel) -> None:
        if not isinstance(model, SMPLModel):
            raise TypeError(f"StatefulSMPL wraps an SMPLModel, got {type(model).__name__}")
        self.model = model
        self.pose = np.zeros((model.num_joints, 3), dtype=model.dtype)
        self.beta = np.zeros(model.num_betas, dtype=model.dtype)
        self.trans = np.zeros(3, dtype=model.dtype)
        #: SMPL-X expression coefficients (E,); None for models without expression blend shapes
        self.expression: NDArray | None = (
            None if model.expr_dirs is None else np.zeros(model.num_expression, dtype=model.dtype)
        )
        self.verts: NDArray | None = None
        self.J: NDArray | None = None
        self.R: NDArray | None = None
        self.G: NDArray | None = None

    @classmethod
    def load(cls, path: str | os.PathLike[str] | None = None, **kwargs: Any) -> StatefulSMPL:
        """:meth:`SMPLModel.load` (same arguments), wrapped."""
        return cls(SMPLModel.load(path, **kwargs))

    def __getattr__(self, name: str) -> Any:
        if name == "model":  # not set yet (during unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.model, name)

    def __repr__(self) -> str:
        return f"StatefulSMPL({self.model!r})"

    @staticmethod
    def rodrigues(r: ArrayLike) -> NDArray:
        """Axis-angle (..., 3) -> rotation matrices (..., 3, 3) (seed name; see batch_rodrigues)."""
        return batch_rodrigues(r)

    def set_params(self, pose: ArrayLike | None = None, beta: ArrayLike | None = None,
                   trans: ArrayLike | None = None, expression: ArrayLike | None = None) -> NDArray:  # fmt: skip
        """Set pose (J, 3) / (3J,) (SMPL: (24, 3) / (72,)), beta (num_betas,), trans (3,),
        expression (num_expression,) (SMPL-X) and recompute; returns verts."""
        m = self.model
        dt = m.dtype
        if pose is not None:
            p = np.asarray(pose, dtype=dt)
            if p.size != m.num_joints * 3:
                raise ValueError(f"pose has shape {p.shape}, expected ({m.num_joints}, 3) or ({3 * m.num_joints},)")
            self.pose = p.reshape(m.num_joints, 3).copy()
        if beta is not None:
            self.beta = m._betas(beta).reshape(-1).copy()
        if expression is not None:
            self.expression = m._coeffs(None, expression)[m.num_betas:].copy()
        if trans is not None:
            t = np.asarray(trans, dtype=dt)
            if t.shape != (3,):
                raise ValueError(f"trans has shape {t.shape}, expected (3,)")
            self.trans = t.copy()
        return self.update()

    def compute_R_G(self) -> NDArray:
        """Seed name: rotations R (J, 3, 3) from the pose and world transforms G (J, 4, 4)
        (without the translation)."""
        self.R = batch_rodrigues(self.pose, dtype=self.model.dtype)
        rest_j = self.model.rest_joints(self.beta, self.expression)  # (J, 3)
        glob, _ = rigid_chain(self.R[None], rest_j, self.model.parents)  # (1, J, 4, 4)
        self.G = glob[0]
        return self.G

    def do_skinning(self, G: ArrayLike) -> NDArray:
        """Seed name: apply world transforms G (J, 4, 4) (from :meth:`compute_R_G`) to the shaped,
        pose-blended template; sets and returns ``verts`` (N, 3) (translation ``trans`` added)."""
        m = self.model
        nj = m.num_joints
        g = np.asarray(G, dtype=m.dtype).reshape(1, nj, 4, 4)
        v_shaped = m.shaped_vertices(self.beta, self.expression)  # (N, 3)
        rest_j = m.rest_joints(self.beta, self.expression)  # (J, 3)
        rotmats = batch_rodrigues(self.pose, dtype=m.dtype)[None]  # (1, J, 3, 3) for the blend shapes
        v_posed = _lbs.pose_blend(v_shaped, m.posedirs, pose_feature(rotmats))  # (1, N, 3)
        rel = np.empty((1, nj, 3, 4), dtype=m.dtype)  # G'_k = G_k [I | -J_k], plus trans
        rel[..., :3] = g[..., :3, :3]
        rel[..., 3] = g[..., :3, 3] - (g[..., :3, :3] @ rest_j[None, :, :, None])[..., 0]
        rel[..., 3] += self.trans
        self.verts = _lbs.skin(m.weights, rel, v_posed)[0]
        return self.verts

    def update(self) -> NDArray:
        """Recompute ``verts`` (N, 3), ``J`` (J, 3) world joints, ``R`` and ``G`` from the state."""
        self.R = batch_rodrigues(self.pose, dtype=self.model.dtype)
        out = self.model.forward(self.R, self.beta, self.trans, expression=self.expression)
        self.verts = out.vertices[0]
        self.J = out.joints[0]
        self.G = out.glob_transforms[0]
        return self.verts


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


#: regress over the vertices the regressor touches when they are fewer than this share of all:
#: gathering their rows costs a copy, which pays only when it skips most of the product
_SPARSE_SHARE = 0.5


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
