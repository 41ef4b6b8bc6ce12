"""The SMPL family of body models: the immutable model and the seed's stateful API.

- :class:`SMPLModel`   the model's arrays, read-only and safe to share across threads, for SMPL
  (24 joints), SMPL+H (52: articulated fingers) and SMPL-X (55: fingers, jaw, eyes, expression
  blend shapes); loading (official ``.pkl`` without chumpy, smplx-style ``.npz``, AMASS's
  ``model.npz``, plain pickles of arrays, or the bundled stand-in body, all through
  :mod:`smplmocap.body.model_files`), :meth:`SMPLModel.full_pose` (a full pose from its parts, hands
  as axis-angle or PCA coefficients around the mean or flat hand), :meth:`SMPLModel.forward`
  (batched, chunked, threaded) and :meth:`SMPLModel.pose_frame` (one frame, as few calls as
  possible)
- :class:`StatefulSMPL` the seed design's mutable layer (``set_params`` / ``update`` / ``verts`` /
  ``J`` / ``R`` / ``G`` / ``compute_R_G`` / ``do_skinning`` / ``rodrigues``) wrapping a model
- :func:`vertex_normals` area-weighted vertex normals, batched, no ``np.add.at``

The model is the face of four modules: :mod:`smplmocap.body.model_load` (finding, reading, checking
and writing model files, over :mod:`smplmocap.body.model_files`), :mod:`smplmocap.body.body_params` (the
parameters checked: pose, betas, expression, the full pose from its parts),
:mod:`smplmocap.body.forward` (the forward pass and the arrays it derives, a
:class:`~smplmocap.body.forward.ForwardCache`, a base of the model) and :mod:`smplmocap.body.lbs` (the math; its
names are re-exported here). The backend, worker threads and BLAS thread control are
:mod:`smplmocap.body._parallel`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from .body._parallel import backend, backend_for, set_backend, single_threaded_blas
from .body.body_params import coefficients, frame_pose, full_pose, padded, pose_rotmats
from .body.families import (  # re-exported: SMPL's joints lived here
    FAMILIES,
    NUM_JOINTS,
    SMPL_JOINT_NAMES,
    SMPL_PARENTS,
    BodyFamily,
)
from .body.forward import (  # the private ones re-exported: they lived here
    _PIPELINE_MIN_FRAMES,  # noqa: F401
    _VERTEX_SPLIT_FRAMES,  # noqa: F401
    DEFAULT_CHUNK,
    ForwardCache,
    SMPLOutput,
    _chunks,  # noqa: F401
    _doubling_steps,  # noqa: F401
    _frozen,  # noqa: F401
    _regressed,  # noqa: F401
)
from .body.forward import forward as _forward
from .body.forward import pose_frame as _pose_frame
from .body.lbs import batch_rodrigues, lbs, pose_blend, pose_feature, rigid_chain, shape_blend, skin
from .body.model_files import safe_load_pickle
from .body.model_load import (
    body_layout,
    check_expr_dirs,
    model_dict,
    model_file,
    model_keywords,
    read_model_keywords,
    write_npz,
    write_pkl,
)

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

NUM_POSE_FEATURES = 9 * (NUM_JOINTS - 1)  # 207
#: what :meth:`SMPLModel.load` reads by default: every member of the family
ALL_FAMILIES: tuple[str, ...] = tuple(FAMILIES)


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


class SMPLModel(ForwardCache):
    """A body model of the SMPL family plus the forward pass; immutable, safe to share across threads.

    One class for SMPL (24 joints), SMPL+H (52) and SMPL-X (55): the same arrays and the same
    forward pass (:mod:`smplmocap.body.lbs`), with J, the tree and the pose segments from the file.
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
    vertex-last layouts, built on first use: :class:`~smplmocap.body.forward.ForwardCache`), replaced
    whole, never edited in place. Loading and writing are :mod:`smplmocap.body.model_load`'s, the
    parameters' checks :mod:`smplmocap.body.body_params`'s, the forward pass :mod:`smplmocap.body.forward`'s.
    The seed design's stateful layer is :class:`StatefulSMPL`.

    Its length (over 300 lines) is one concern's public face, not its logic: about 120 lines are
    the docstrings users read (``load``, ``full_pose``, ``forward``, ``pose_frame``), the rest
    the constructor's arrays and methods of a few lines each that call those modules.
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
        self._layout: BodyFamily = body_layout(self.parents, family)
        self.faces = np.ascontiguousarray(faces, dtype=np.int32)
        self.gender = gender
        self.path = path
        self.is_standin = bool(is_standin)
        self._model_name = model_name
        self.num_betas = self.shapedirs.shape[2]
        self.expr_dirs = None if expr_dirs is None else np.ascontiguousarray(expr_dirs, dtype=self.dtype)
        check_expr_dirs(self.expr_dirs, n)
        self.num_expression = 0 if self.expr_dirs is None else self.expr_dirs.shape[2]
        self.hand_components = None if hand_components is None else tuple(
            np.ascontiguousarray(c, dtype=np.float64) for c in hand_components)  # fmt: skip
        self.hand_mean = None if hand_mean is None else tuple(
            np.ascontiguousarray(np.reshape(m, -1), dtype=np.float64) for m in hand_mean)  # fmt: skip
        # the rest joints and their shape directions, which the retarget needs, are built now; the
        # forward pass's vertex-last layouts on first use (forward.ForwardCache)
        self._init_forward_cache()
        self._joint_shapedirs = self._joint_coeffdirs[:, :, : self.num_betas]  # (J, 3, B)
        self._incidence: sp.csr_matrix | None = None
        for arr in (self.v_template, self.shapedirs, self.posedirs, self.J_regressor,
                    self.weights, self.parents, self.faces, self._j_template, self._joint_coeffdirs,
                    self._joint_shapedirs,
                    *(() if self.expr_dirs is None else (self.expr_dirs,)),
                    *(self.hand_components or ()), *(self.hand_mean or ())):  # fmt: skip
            arr.setflags(write=False)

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
        p = model_file(path)
        return cls(**read_model_keywords(p, num_betas=num_betas, num_expression=num_expression,
                                                    families=families), dtype=dtype)  # fmt: skip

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
        return cls(**model_keywords(d, path=path, num_betas=num_betas, num_expression=num_expression,
                                               families=families), dtype=dtype)  # fmt: skip

    def to_dict(self) -> dict[str, Any]:
        """The model as the official keys (kintree_table with -1 root parent in row 0).

        SMPL-X: 10 + 10 or 300 + 100 shape and expression components are written as smplx reads
        them, in one ``shapedirs``; other counts as a separate ``expr_dirs``. SMPL+H / SMPL-X hand
        PCA as ``hands_components{l,r}`` and ``hands_mean{l,r}``.
        """
        return model_dict(self)

    def save_npz(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the smplx-style ``.npz`` (same keys as the official files, no pickled objects)."""
        return write_npz(self, path, overwrite=overwrite)

    def save_pkl(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write a pickle in the official layout without chumpy: plain arrays, J_regressor as a
        scipy csc matrix, kintree_table root parent 4294967295, ``bs_style`` / ``bs_type`` strings."""
        return write_pkl(self, path, overwrite=overwrite)

    # ---- parameters and math entry points ----------------------------------------------------

    @property
    def joint_shapedirs(self) -> NDArray:
        """(J, 3, B): J_regressor applied to shapedirs; rest joints = J(0) + joint_shapedirs . beta."""
        return self._joint_shapedirs

    def _betas(self, betas: ArrayLike | None, frames: int | None = None) -> NDArray:
        return padded(self, betas, self.num_betas, "betas", frames)

    def _coeffs(self, betas: ArrayLike | None, expression: ArrayLike | None = None,
                frames: int | None = None) -> NDArray:  # fmt: skip
        """Betas, then the SMPL-X expression: (B + E,) shared or (F, B + E) per frame."""
        return coefficients(self, betas, expression, frames)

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
        return full_pose(self, frames, hand_mean=hand_mean, pca=pca, **parts)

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
        rotmats, _ = pose_rotmats(self, pose)
        f = rotmats.shape[0]
        b = self._coeffs(betas, expression, f)
        t = np.zeros((f, 3), self.dtype) if trans is None else np.asarray(trans, dtype=self.dtype)
        if t.shape == (3,):
            t = np.broadcast_to(t, (f, 3))
        if t.shape != (f, 3):
            raise ValueError(f"trans has shape {np.shape(trans)}, expected (3,) or ({f}, 3)")
        return _forward(self, rotmats, b, t, chunk)

    __call__ = forward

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
        Tested against :func:`smplmocap.body.lbs.lbs` on the same inputs, both backends.
        """
        p, is_rotvecs, b = frame_pose(self, pose, betas, expression)
        return _pose_frame(self, p, is_rotvecs, b, trans)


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
        v_posed = pose_blend(v_shaped, m.posedirs, pose_feature(rotmats))  # (1, N, 3)
        rel = np.empty((1, nj, 3, 4), dtype=m.dtype)  # G'_k = G_k [I | -J_k], plus trans
        rel[..., :3] = g[..., :3, :3]
        rel[..., 3] = g[..., :3, 3] - (g[..., :3, :3] @ rest_j[None, :, :, None])[..., 0]
        rel[..., 3] += self.trans
        self.verts = skin(m.weights, rel, v_posed)[0]
        return self.verts

    def update(self) -> NDArray:
        """Recompute ``verts`` (N, 3), ``J`` (J, 3) world joints, ``R`` and ``G`` from the state."""
        self.R = batch_rodrigues(self.pose, dtype=self.model.dtype)
        out = self.model.forward(self.R, self.beta, self.trans, expression=self.expression)
        self.verts = out.vertices[0]
        self.J = out.joints[0]
        self.G = out.glob_transforms[0]
        return self.verts
