"""SMPLMotion: retargeted SMPL parameters for a whole trial, and the AMASS-style ``.npz`` layout.

(Owned by the imitator work, issue 4. Fields are the contract other modules rely on.)

The library works Y-up (SMPL and CMU). AMASS files are Z-up: the whole scene is turned by
``Y_TO_Z`` (+90 degrees about X, so ``(x, y, z) -> (x, -z, y)``). Turning a posed SMPL body by a
rotation ``Q`` changes two parameters: the root orientation becomes ``Q @ R_root`` and the
translation becomes ``Q @ (rest_pelvis + trans) - rest_pelvis``, because SMPL rotates the body
about the pelvis rest joint ``J_0(betas)`` before adding ``trans``. So a Z-up conversion needs the
pelvis rest joint of the body that the betas describe; :class:`SMPLMotion` carries it as
``rest_pelvis`` (filled in by the imitator) and ``save`` stores it in the file.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._io import atomic_path, fsync_complete
from .._npz import read_npz
from .._version import __version__
from ..errors import ModelFormatError, UsageError
from ..geometry.rotations import (
    continuous_quats,
    continuous_rotvecs,
    rotmats_to_rotvecs,
    rotvecs_to_rotmats,
)
from ..limits import CMU_FPS, MAX_FPS, MAX_FRAMES, MAX_MOTION_FILE_BYTES
from .families import FAMILIES, NUM_BODY_JOINTS, family_by_joints

__all__ = ["Y_TO_Z", "Z_TO_Y", "SMPLMotion", "load_npz", "up_rotation"]

log = logging.getLogger(__name__)

#: (3, 3) rotation taking Y-up coordinates to Z-up (AMASS): +90 degrees about X, (x, y, z) -> (x, -z, y).
Y_TO_Z: NDArray[np.float64] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: (3, 3) the inverse, Z-up to Y-up.
Z_TO_Y: NDArray[np.float64] = Y_TO_Z.T.copy()

_UPS = ("y", "z")


def up_rotation(from_up: str, to_up: str) -> NDArray[np.float64]:
    """(3, 3) rotation taking coordinates with ``from_up`` as up axis to ``to_up`` ("y" or "z")."""
    for u in (from_up, to_up):
        if u not in _UPS:
            raise ValueError(f"up axis must be 'y' or 'z', got {u!r}")
    if from_up == to_up:
        return np.eye(3)
    return Y_TO_Z.copy() if from_up == "y" else Z_TO_Y.copy()


def rotate_params(
    pose: ArrayLike, trans: ArrayLike, rest_pelvis: ArrayLike, Q: ArrayLike
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Turn a whole SMPL body sequence by the rotation ``Q`` about the world origin.

    pose : (F, 24, 3) rotvecs; trans : (F, 3) metres; rest_pelvis : (3,) metres (J_0(betas));
    Q : (3, 3). Returns (pose', trans') where only the root rotation and trans change:
    ``R_0' = Q R_0`` and ``t' = Q (J_0 + t) - J_0``. The root rotvecs are kept continuous.
    """
    pose = np.asarray(pose, dtype=np.float64)
    trans = np.asarray(trans, dtype=np.float64)
    J0 = np.asarray(rest_pelvis, dtype=np.float64).reshape(3)
    Q = np.asarray(Q, dtype=np.float64)
    glob_root = rotvecs_to_rotmats(pose[:, 0])  # (F, 3, 3)
    new_root = np.einsum("ij,fjk->fik", Q, glob_root)  # (F, 3, 3)
    out = pose.copy()
    out[:, 0] = continuous_rotvecs(rotmats_to_rotvecs(new_root))  # (F, 3)
    new_trans = (J0[None] + trans) @ Q.T - J0[None]  # (F, 3)
    return out.astype(np.float32), new_trans.astype(np.float32)


#: the headings ``--face`` accepts, as unit vectors in the Y-up library frame
FACINGS: dict[str, tuple[float, float, float]] = {
    "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0), "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0),
}  # fmt: skip


def heading_deg(facing: ArrayLike) -> NDArray[np.float64]:
    """(...,) degrees about +Y from +z towards +x of horizontal facing vectors (..., 3), Y-up."""
    f = np.asarray(facing, np.float64)
    return np.degrees(np.arctan2(f[..., 0], f[..., 2]))


def yaw_matrix(deg: float) -> NDArray[np.float64]:
    """(3, 3) rotation by ``deg`` about +Y (Y-up): +z turns towards +x for positive angles."""
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True, repr=False)
class SMPLMotion:
    """SMPL parameters for F frames.

    pose : (F, J, 3) float32, radians, parent-relative axis-angle in the family's joint order
        (joint 0 is the global root orientation), continuous over frames. J is 24 (SMPL), 52
        (SMPL+H) or 55 (SMPL-X); see :attr:`family`.
    trans : (F, 3) float32, metres, added to every vertex after skinning (SMPL/smplx ``transl``).
    betas : (B,) float32 shape coefficients (B = model.num_betas).
    fps : frames per second of the capture (default :data:`~smplmocap.asf_amc.CMU_FPS`).
    gender : "neutral", "male", "female" (from the model used).
    up : "y" (SMPL/CMU convention, what the library works in) or "z" (AMASS).
    source_asf, source_amc : file names the motion came from, if any.
    model_name : what body model produced the betas (path, or "standin").
    extra : free-form metadata (not saved).
    expression : (F, E) float32 SMPL-X expression coefficients, or None (neutral face).
    rest_pelvis : (3,) float32 metres or None: the pelvis rest joint J_0(betas) of the body the
        betas were fitted with. Needed (only) to change the up axis, see :meth:`to_up`. One for
        the whole motion: SMPL-X's expressions move only the face, never the pelvis.
    layout : the file layout the motion was read from ("smpl", "smplh" = AMASS SMPL+H G,
        "smplx" = AMASS SMPL-X G), or None when it was not read from a file.
    capture_fps : frames per second of the capture when ``fps`` is a resampled rate, else None.
    """

    pose: NDArray[np.float32]
    trans: NDArray[np.float32]
    betas: NDArray[np.float32]
    fps: float = CMU_FPS
    gender: str = "neutral"
    up: str = "y"
    source_asf: str | None = None
    source_amc: str | None = None
    model_name: str | None = None
    extra: dict = field(default_factory=dict)
    rest_pelvis: NDArray[np.float32] | None = None
    expression: NDArray[np.float32] | None = None
    layout: str | None = None
    capture_fps: float | None = None

    def __post_init__(self) -> None:
        pose = np.asarray(self.pose, dtype=np.float32)
        if pose.ndim == 2 and pose.shape[1] % 3 == 0 and family_by_joints(pose.shape[1] // 3):
            pose = pose.reshape(pose.shape[0], -1, 3)
        if pose.ndim != 3 or pose.shape[2] != 3 or family_by_joints(pose.shape[1]) is None:
            raise ValueError(
                f"pose has shape {pose.shape}, expected (F, J, 3) or (F, 3J) with J = 24 (SMPL), "
                "52 (SMPL+H) or 55 (SMPL-X)"
            )
        trans = np.asarray(self.trans, dtype=np.float32)
        if trans.shape != (pose.shape[0], 3):
            raise ValueError(f"trans has shape {trans.shape}, expected ({pose.shape[0]}, 3)")
        if self.up not in _UPS:
            raise ValueError(f"up must be 'y' or 'z', got {self.up!r}")
        object.__setattr__(self, "pose", pose)
        object.__setattr__(self, "trans", trans)
        object.__setattr__(self, "betas", np.asarray(self.betas, dtype=np.float32).reshape(-1))
        if self.rest_pelvis is not None:
            object.__setattr__(
                self, "rest_pelvis", np.asarray(self.rest_pelvis, dtype=np.float32).reshape(3)
            )
        if self.expression is not None:
            expr = np.asarray(self.expression, dtype=np.float32)
            if expr.ndim != 2 or expr.shape[0] != pose.shape[0]:
                raise ValueError(
                    f"expression has shape {expr.shape}, expected ({pose.shape[0]}, E)"
                )
            if pose.shape[1] != 55:
                raise ValueError("expression is for SMPL-X motions (55 joints)")
            object.__setattr__(self, "expression", expr)

    @property
    def num_frames(self) -> int:
        return int(self.pose.shape[0])

    @property
    def duration(self) -> float:
        """Seconds covered: num_frames / fps."""
        return self.num_frames / float(self.fps)

    @property
    def num_joints(self) -> int:
        """J: 24 (SMPL), 52 (SMPL+H) or 55 (SMPL-X)."""
        return int(self.pose.shape[1])

    @property
    def family(self):
        """The :class:`~smplmocap.body.families.BodyFamily` the pose is laid out for."""
        return family_by_joints(self.num_joints)

    @property
    def poses(self) -> NDArray[np.float32]:
        """(F, 3J) float32: the pose flattened, as AMASS stores it ((F, 72) for SMPL)."""
        return self.pose.reshape(self.num_frames, 3 * self.num_joints)

    def __repr__(self) -> str:
        src = self.source_amc or "?"
        return (
            f"SMPLMotion({self.family.label}, {self.num_frames} frames @ {self.fps:g} Hz, {self.duration:.2f} s, "
            f"betas={self.betas.shape[0]}, gender={self.gender}, up={self.up}, source={src})"
        )

    def as_family(self, family: str) -> SMPLMotion:
        """The same motion laid out for another family: "smpl", "smplh" or "smplx".

        The 22 body joints are common to all three and copied; SMPL+H and SMPL-X share the 30
        hand joints (SMPL+H joints 22..51, SMPL-X 25..54), copied too. Joints the source lacks
        (fingers from SMPL, jaw and eyes from SMPL+H) get the zero (flat, neutral) pose; joints
        the target lacks are dropped, and so is the expression unless the target is SMPL-X.
        """
        if family not in FAMILIES:
            raise ValueError(f"family must be one of {', '.join(FAMILIES)}, got {family!r}")
        src, dst = self.family, FAMILIES[family]
        if dst is src:
            return self
        pose = np.zeros((self.num_frames, dst.num_joints, 3), np.float32)
        pose[:, :NUM_BODY_JOINTS] = self.pose[:, :NUM_BODY_JOINTS]
        if src.name != "smpl" and dst.name != "smpl":
            a, b = src.segment("left_hand").start, dst.segment("left_hand").start
            n = src.segment("right_hand").stop - a  # both hands, left then right
            pose[:, b : b + n] = self.pose[:, a : a + n]
        expression = self.expression if dst.name == "smplx" else None
        return replace(self, pose=pose, expression=expression)

    # ------------------------------------------------------------------ up axis
    def to_up(self, up: str, *, model=None) -> SMPLMotion:
        """The same motion with ``up`` ("y" or "z") as the vertical axis.

        Only the root orientation and ``trans`` change. The pelvis rest joint comes from
        ``self.rest_pelvis`` or, when that is missing, from ``model.rest_joints(self.betas)[0]``.
        Raises ValueError when neither is available.
        """
        if up == self.up:
            return self
        Q = up_rotation(self.up, up)
        pelvis = self._pelvis(model)
        pose, trans = rotate_params(self.pose, self.trans, pelvis, Q)
        return replace(self, pose=pose, trans=trans, up=up, rest_pelvis=pelvis)

    def heading(self, frame: int = 0) -> float:
        """Degrees about +Y from +z of where the body faces in ``frame`` (Y-up): SMPL's rest
        faces +z, so this is the root rotation's image of +z, made horizontal."""
        if self.up != "y":
            raise ValueError("heading: the motion must be Y-up; use to_up('y')")
        R = rotvecs_to_rotmats(np.asarray(self.pose[frame, 0], np.float64)[None])[0]
        return float(heading_deg(R[:, 2]))

    def turned(self, deg: float, about: ArrayLike, *, model=None) -> SMPLMotion:
        """The motion turned by ``deg`` about the vertical line through ``about`` (3,) metres
        (Y-up): every vertex ``v`` goes to ``Q (v - c) + c``. Only the root rotation and
        ``trans`` change (``t' = Q (J_0 + t - c) + c - J_0``)."""
        if self.up != "y":
            raise ValueError("turned: the motion must be Y-up; use to_up('y')")
        Q = yaw_matrix(deg)
        c = np.asarray(about, np.float64).reshape(3)
        pelvis = self._pelvis(model)
        pose, trans = rotate_params(self.pose, self.trans, pelvis, Q)
        trans = (trans.astype(np.float64) + (c - Q @ c)).astype(np.float32)
        return replace(self, pose=pose, trans=trans, rest_pelvis=pelvis)

    def pelvis_positions(self, model=None) -> NDArray[np.float64]:
        """(F, 3) float64 metres: where the pelvis joint is in each frame (``J_0 + trans``)."""
        return np.asarray(self._pelvis(model), np.float64)[None] + np.asarray(self.trans, np.float64)

    def _pelvis(self, model=None) -> NDArray[np.float32]:
        if self.rest_pelvis is not None:
            return self.rest_pelvis
        if model is not None:
            betas = self.betas[: model.num_betas]
            return np.asarray(model.rest_joints(betas)[0], dtype=np.float32)
        raise ValueError(
            "changing the up axis needs the pelvis rest joint: pass model= (the body the betas "
            "belong to) or build the SMPLMotion with rest_pelvis="
        )

    # ------------------------------------------------------------------ files
    def to_npz_dict(self, layout: str | None = None) -> dict[str, np.ndarray]:
        """The arrays :meth:`save` writes (in this motion's own up axis).

        layout : "smpl", "smplh" (AMASS SMPL+H G) or "smplx" (AMASS SMPL-X G); default: this
            motion's family. The pose is laid out for that family first (:meth:`as_family`).

        - smpl: ``poses`` (F, 72) float32, ``trans`` (F, 3) float32, ``betas`` (B,) float32,
          ``gender``, ``mocap_framerate``;
        - smplh: ``poses`` (F, 156) float64, ``trans`` (F, 3) float64, ``betas`` (16,) float64,
          ``dmpls`` (F, 8) zeros, ``gender``, ``mocap_framerate``;
        - smplx: ``poses`` (F, 165) float64 and its parts ``root_orient`` (F, 3), ``pose_body``
          (F, 63), ``pose_jaw`` (F, 3), ``pose_eye`` (F, 6), ``pose_hand`` (F, 90); ``trans``,
          ``betas`` (B,), ``num_betas``, ``gender``, ``surface_model_type`` "smplx",
          ``mocap_frame_rate``, ``mocap_time_length`` (seconds) and ``expression`` (F, E) when
          the motion has one.

        Every layout also keeps the provenance: ``up``, ``source_asf``, ``source_amc``,
        ``model_name``, ``smplmocap_version``, ``rest_pelvis`` (3,) when known, and
        ``capture_framerate`` when ``fps`` is a resampled rate (:attr:`capture_fps`).
        Raises UsageError when the SMPL+H layout cannot hold the betas (more than 16 in use).
        """
        layout = self.family.name if layout is None else layout
        if layout not in FAMILIES:
            raise ValueError(f"layout must be one of {', '.join(FAMILIES)}, got {layout!r}")
        m = self.as_family(layout)
        if layout == "smpl":
            d = {"poses": m.poses.astype(np.float32), "trans": m.trans.astype(np.float32),
                 "betas": m.betas.astype(np.float32), "gender": np.array(m.gender),
                 "mocap_framerate": np.array(float(m.fps))}  # fmt: skip
        elif layout == "smplh":
            f = m.num_frames
            d = {"poses": m.poses.astype(np.float64), "trans": m.trans.astype(np.float64),
                 "betas": _amass_betas(m.betas), "dmpls": np.zeros((f, 8)),
                 "gender": np.array(m.gender), "mocap_framerate": np.array(float(m.fps))}  # fmt: skip
        else:
            d = {"poses": m.poses.astype(np.float64)}
            for key, segments in _POSE_PART_SEGMENTS.items():
                first, last = m.family.segment(segments[0]), m.family.segment(segments[-1])
                d[key] = m.pose[:, first.start : last.stop].reshape(m.num_frames, -1).astype(np.float64)
            d.update(trans=m.trans.astype(np.float64), betas=m.betas.astype(np.float64),
                     num_betas=np.array(m.betas.size), gender=np.array(m.gender),
                     surface_model_type=np.array("smplx"), mocap_frame_rate=np.array(float(m.fps)),
                     mocap_time_length=np.array(m.duration))  # fmt: skip
            if m.expression is not None:
                d["expression"] = m.expression.astype(np.float64)
        d.update(up=np.array(m.up), source_asf=np.array(m.source_asf or ""),
                 source_amc=np.array(m.source_amc or ""), model_name=np.array(m.model_name or ""),
                 smplmocap_version=np.array(__version__))  # fmt: skip
        if m.rest_pelvis is not None:
            d["rest_pelvis"] = m.rest_pelvis.astype(np.float32)
        if m.capture_fps is not None:
            d["capture_framerate"] = np.array(float(m.capture_fps))
        # the root orientation without the once-per-turn jump of axis-angle, for learning code
        d["root_orient_quat"] = continuous_quats(m.pose[:, 0]).astype(np.float32)
        return d

    def save(
        self,
        path: str | os.PathLike[str],
        *,
        up: str | None = None,
        overwrite: bool = False,
        model=None,
        layout: str | None = None,
    ) -> Path:
        """Write an AMASS-style ``.npz`` atomically; returns the path.

        layout : "smpl", "smplh" or "smplx" (default: this motion's family); the keys of each
            are listed in :meth:`to_npz_dict`.
        up : "y" (default: this motion's own axis) or "z" (AMASS), converted on the way out
            (``model`` gives the pelvis rest joint when ``rest_pelvis`` is unknown).
        Every layout also holds ``root_orient_quat`` (F, 4) float32: the root orientation as unit
        quaternions (w, x, y, z), sign-continuous (:func:`~smplmocap.geometry.rotations.continuous_quats`).
        Refuses to replace an existing file unless ``overwrite`` (:class:`OutputExistsError`).
        """
        motion = self.to_up(up, model=model) if up is not None else self
        p = Path(path)
        if p.suffix != ".npz":
            raise ValueError(f"{p}: SMPL motion files are .npz")
        arrays = motion.to_npz_dict(layout)
        with atomic_path(p, overwrite=overwrite) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]
            fsync_complete(fh, p)
        log.info("wrote %s (%d frames, up=%s, layout %s)", p, motion.num_frames, motion.up,
                 layout or motion.family.name)  # fmt: skip
        return p


_AMASS_NUM_BETAS = 16  # what AMASS's SMPL+H G files store


def _amass_betas(betas: NDArray[np.float32]) -> NDArray[np.float64]:
    """(16,) float64: ``betas`` padded with zeros (shape components not used) or cut, when the
    ones cut are zero."""
    n = _AMASS_NUM_BETAS
    if betas[n:].any():
        raise UsageError(
            f"the motion uses {betas.size} shape components and the SMPL+H layout stores "
            f"{n}: write it as smplx (which keeps them all), or fit the shape with {n} or fewer"
        )
    out = np.zeros(n)
    out[: min(n, betas.size)] = betas[:n]
    return out


#: what load_npz reads: our own keys and those of AMASS's SMPL, SMPL+H G and SMPL-X G files
_MOTION_KEYS = ("poses", "trans", "betas", "num_betas", "mocap_framerate", "mocap_frame_rate",
                "capture_framerate", "up", "gender", "surface_model_type", "root_orient",
                "pose_body", "pose_hand", "pose_jaw", "pose_eye", "expression", "source_asf",
                "source_amc", "model_name", "rest_pelvis")  # fmt: skip
#: poses columns -> layout: SMPL (24 joints), AMASS SMPL+H G (52), AMASS SMPL-X G (55)
_LAYOUT_BY_COLUMNS = {72: "smpl", 156: "smplh", 165: "smplx"}
#: AMASS SMPL-X G's per-part pose arrays -> the family segments they fill, in order
_POSE_PART_SEGMENTS = {
    "root_orient": ("global_orient",),
    "pose_body": ("body",),
    "pose_jaw": ("jaw",),
    "pose_eye": ("left_eye", "right_eye"),
    "pose_hand": ("left_hand", "right_hand"),
}
_MAX_COEFFS = 400  # betas or expression components: SMPL-X has at most 300 + 100


def _str(data: dict, key: str, default: str | None = None) -> str | None:
    if key not in data:
        return default
    v = data[key]
    if v.dtype.kind not in "SU" or v.size > 1:
        raise ModelFormatError(f"{key!r} is {v.dtype} {v.shape}, expected one text value")
    v = v.item() if v.shape == () else (v.tolist()[0] if v.size else "")
    if isinstance(v, bytes):
        v = v.decode("utf-8", "replace")
    return str(v)


def _numbers(data: dict, key: str, shape: str) -> NDArray[np.float32]:
    """``data[key]`` as float32, refused (naming the key) unless it holds finite numbers."""
    v = data[key]
    if v.dtype.kind not in "biuf":
        raise ModelFormatError(f"{key!r} holds {v.dtype} values, expected numbers {shape}")
    with np.errstate(over="ignore"):
        out = v.astype(np.float32)
    if not np.isfinite(out).all():
        raise ModelFormatError(f"{key!r} holds NaN, infinite or (for float32) too large values")
    return out


def _framerate(data: dict, keys: tuple[str, ...]) -> float | None:
    """The first of ``keys`` in the file as a frame rate, or None when none is there."""
    for key in keys:
        if key in data:
            v = data[key]
            if v.dtype.kind not in "biuf" or v.size != 1:
                raise ModelFormatError(
                    f"{key!r} is {v.dtype} {v.shape}, expected one number (frames per second)"
                )
            fps = float(v.reshape(-1)[0])
            if not (0 < fps <= MAX_FPS):
                raise ModelFormatError(
                    f"{key!r} is {fps:g}, expected a frame rate above 0 and at most {MAX_FPS:g}"
                )
            return fps
    return None  # no rate stored


def load_npz(path: str | os.PathLike[str], *, up: str | None = None) -> SMPLMotion:
    """Read an AMASS-style ``.npz`` (ours or AMASS's own) into an :class:`SMPLMotion`.

    Layouts (the detected one is :attr:`SMPLMotion.layout`):

    - ``smpl``: ``poses`` (F, 72), 24 joints (what ``convert --layout smpl`` writes);
    - ``smplh``: AMASS SMPL+H G, ``poses`` (F, 156), 52 joints (``dmpls`` is not read);
    - ``smplx``: AMASS SMPL-X G, ``poses`` (F, 165) and/or ``root_orient`` (F, 3), ``pose_body``
      (F, 63), ``pose_hand`` (F, 90), ``pose_jaw`` (F, 3), ``pose_eye`` (F, 6); 55 joints, with
      ``expression`` (F, E) when the file has one. ``poses`` wins when both are present.

    ``surface_model_type`` names the layout when the file has one (it must then agree with
    ``poses``); ``num_betas`` cuts ``betas``. Accepts ``mocap_framerate`` and the newer
    ``mocap_frame_rate``, ``gender`` as text or bytes (0-d arrays, as AMASS stores them). Files
    without an ``up`` key are taken as AMASS, Z-up. Other keys are ignored (never decompressed).
    up : convert to this up axis on load ("y" or "z"); needs ``rest_pelvis`` in the file.
    Raises FileNotFoundError, or ModelFormatError naming the file and the key for a wrong layout,
    non-finite numbers, or more than :data:`~smplmocap.limits.MAX_FRAMES` frames. Each header is
    checked before anything is allocated.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(
            f"{p}: no such file" if not p.exists() else f"{p}: not a regular file"
        )
    data = read_npz(p, _MOTION_KEYS, error=ModelFormatError, max_bytes=MAX_MOTION_FILE_BYTES)
    try:
        return _motion_from_arrays(data, up, MAX_FRAMES)
    except ModelFormatError as exc:
        if str(exc).startswith(str(p)):
            raise
        raise ModelFormatError(f"{p}: {exc}") from None


def _frames(key: str, arr: np.ndarray, max_frames: int, cols: str) -> int:
    """F of a frames-first (F, C) array, refused (naming the key) when empty or too long."""
    if arr.ndim != 2 or arr.shape[0] < 1:
        raise ModelFormatError(f"{key!r} has shape {arr.shape}, expected (F, {cols})")
    if arr.shape[0] > max_frames:
        raise ModelFormatError(
            f"{key!r} has {arr.shape[0]:,} frames, more than the {max_frames:,} allowed"
        )
    return int(arr.shape[0])


def _surface_model_type(data: dict) -> str | None:
    smt = _str(data, "surface_model_type")
    if smt is None or not smt.strip():
        return None
    name = smt.strip().lower()
    if name not in FAMILIES:
        raise ModelFormatError(
            f"'surface_model_type' is {smt!r}, expected one of {', '.join(FAMILIES)}"
        )
    return name


def _pose_and_layout(data: dict, max_frames: int) -> tuple[NDArray[np.float32], str]:
    """(F, J, 3) pose and the layout name, from ``poses`` or AMASS SMPL-X G's per-part arrays."""
    declared = _surface_model_type(data)
    if "poses" in data:
        raw = data["poses"]
        expected = "72) (SMPL), (F, 156) (SMPL+H) or (F, 165) (SMPL-X"
        f = _frames("poses", raw, max_frames, expected)
        layout = _LAYOUT_BY_COLUMNS.get(raw.shape[1])
        if layout is None:
            raise ModelFormatError(f"'poses' has shape {raw.shape}, expected (F, {expected})")
        if declared is not None and declared != layout:
            raise ModelFormatError(
                f"'surface_model_type' is {declared!r} but 'poses' has {raw.shape[1]} columns "
                f"({FAMILIES[layout].label})"
            )
        return _numbers(data, "poses", f"(F, {raw.shape[1]})").reshape(f, -1, 3), layout
    if "root_orient" not in data or "pose_body" not in data:
        raise ModelFormatError(
            "missing array 'poses' (expected AMASS-style keys poses, trans, betas; or "
            "root_orient, pose_body, trans, betas)"
        )
    layout = declared or ("smplx" if "pose_jaw" in data or "pose_eye" in data
                          or "pose_hand" not in data else "smplh")  # fmt: skip
    family = FAMILIES[layout]
    f = _frames("root_orient", data["root_orient"], max_frames, "3")
    pose = np.zeros((f, family.num_joints, 3), np.float32)
    for key, segments in _POSE_PART_SEGMENTS.items():
        if key not in data:
            continue
        try:
            first, last = family.segment(segments[0]), family.segment(segments[-1])
        except KeyError:  # e.g. pose_jaw in an SMPL+H file: that body has no jaw
            log.debug("%s: ignoring %r", family.label, key)
            continue
        cols = 3 * (last.stop - first.start)
        arr = data[key]
        if arr.shape != (f, cols):
            raise ModelFormatError(f"{key!r} has shape {arr.shape}, expected ({f}, {cols})")
        pose[:, first.start : last.stop] = _numbers(data, key, f"({f}, {cols})").reshape(f, -1, 3)
    return pose, layout


def _betas(data: dict) -> NDArray[np.float32]:
    if "betas" not in data:
        return np.zeros(10, np.float32)
    betas = _numbers(data, "betas", "(B,)")
    if not (betas.ndim == 1 or (betas.ndim == 2 and betas.shape[0] == 1)) or betas.size > _MAX_COEFFS:
        raise ModelFormatError(
            f"'betas' has shape {betas.shape}, expected (B,) with B at most {_MAX_COEFFS} "
            "(one shape for the whole motion)"
        )
    betas = betas.reshape(-1)
    if "num_betas" in data:
        v = data["num_betas"]
        n = float(v.reshape(-1)[0]) if v.dtype.kind in "biuf" and v.size == 1 else math.nan
        if not (0 <= n <= betas.size and n == int(n)):  # NaN fails the first test
            what = f"{n:g}" if v.size == 1 and v.dtype.kind in "biuf" else f"{v.dtype} {v.shape}"
            raise ModelFormatError(
                f"'num_betas' is {what}, expected one whole number at most the {betas.size} "
                "betas stored"
            )
        betas = betas[: int(n)]
    return betas


def _expression(data: dict, frames: int, layout: str) -> NDArray[np.float32] | None:
    if "expression" not in data:
        return None
    if layout != "smplx":
        log.debug("ignoring 'expression' of a %s motion", layout)
        return None
    expr = _numbers(data, "expression", f"({frames}, E)")
    if expr.ndim != 2 or expr.shape[0] != frames or not 1 <= expr.shape[1] <= _MAX_COEFFS:
        raise ModelFormatError(
            f"'expression' has shape {expr.shape}, expected ({frames}, E) with E at most {_MAX_COEFFS}"
        )
    return expr


def _motion_from_arrays(data: dict, up: str | None, max_frames: int) -> SMPLMotion:
    if "trans" not in data:
        raise ModelFormatError("missing array 'trans' (expected AMASS-style keys poses, trans, betas)")
    pose, layout = _pose_and_layout(data, max_frames)
    f = pose.shape[0]
    trans = _numbers(data, "trans", f"({f}, 3)")
    if trans.shape != (f, 3):
        raise ModelFormatError(f"'trans' has shape {trans.shape}, expected ({f}, 3)")
    file_up = _str(data, "up", "z") or "z"
    if file_up not in _UPS:
        raise ModelFormatError(f"'up' is {file_up!r}, expected 'y' or 'z'")
    rest_pelvis = None
    if "rest_pelvis" in data:
        rest_pelvis = _numbers(data, "rest_pelvis", "(3,)")
        if rest_pelvis.size != 3:
            raise ModelFormatError(
                f"'rest_pelvis' has shape {rest_pelvis.shape}, expected 3 numbers (metres)"
            )
    motion = SMPLMotion(
        pose=pose,
        trans=trans,
        betas=_betas(data),
        # no rate stored: the CMU capture convention
        fps=_framerate(data, ("mocap_framerate", "mocap_frame_rate")) or CMU_FPS,
        gender=(_str(data, "gender", "neutral") or "neutral").strip().lower(),
        up=file_up,
        source_asf=_str(data, "source_asf") or None,
        source_amc=_str(data, "source_amc") or None,
        model_name=_str(data, "model_name") or None,
        rest_pelvis=rest_pelvis,
        expression=_expression(data, f, layout),
        layout=layout,
        capture_fps=_framerate(data, ("capture_framerate",)),
    )
    if up is not None:
        motion = motion.to_up(up)
    return motion
