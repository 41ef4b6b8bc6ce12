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
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._io import atomic_path, fsync_complete
from .asf_amc import CMU_FPS
from .errors import ModelFormatError
from .rotations import continuous_rotvecs, rotmats_to_rotvecs, rotvecs_to_rotmats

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
        betas were fitted with. Needed (only) to change the up axis, see :meth:`to_up`.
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

    def __post_init__(self) -> None:
        from .families import family_by_joints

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
        """The :class:`~smplmocap.families.BodyFamily` the pose is laid out for."""
        from .families import family_by_joints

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
    def to_npz_dict(self) -> dict[str, np.ndarray]:
        """The AMASS-style arrays written by :meth:`save` (in this motion's own up axis)."""
        from . import __version__

        d: dict[str, np.ndarray] = {
            "poses": self.poses.astype(np.float32),
            "trans": self.trans.astype(np.float32),
            "betas": self.betas.astype(np.float32),
            "gender": np.array(self.gender),
            "mocap_framerate": np.array(float(self.fps)),
            "up": np.array(self.up),
            "source_asf": np.array(self.source_asf or ""),
            "source_amc": np.array(self.source_amc or ""),
            "model_name": np.array(self.model_name or ""),
            "smplmocap_version": np.array(__version__),
        }
        if self.rest_pelvis is not None:
            d["rest_pelvis"] = self.rest_pelvis.astype(np.float32)
        from .rotations import continuous_quats

        # the root orientation without the once-per-turn jump of axis-angle, for learning code
        d["root_orient_quat"] = continuous_quats(self.pose[:, 0]).astype(np.float32)
        return d

    def save(
        self,
        path: str | os.PathLike[str],
        *,
        up: str | None = None,
        overwrite: bool = False,
        model=None,
    ) -> Path:
        """Write an AMASS-style ``.npz`` atomically; returns the path.

        Keys: ``poses`` (F, 72) float32, ``trans`` (F, 3) float32 metres, ``betas`` (B,),
        ``gender``, ``mocap_framerate``, ``up``, ``source_asf``, ``source_amc``, ``model_name``,
        ``smplmocap_version``, ``rest_pelvis`` (3,) when known, and ``root_orient_quat`` (F, 4)
        float32: the root orientation as unit quaternions (w, x, y, z), sign-continuous
        (:func:`~smplmocap.rotations.continuous_quats`).
        up : "y" (default: this motion's own axis) or "z" (AMASS), converted on the way out.
        Refuses to replace an existing file unless ``overwrite`` (:class:`OutputExistsError`).
        """
        motion = self.to_up(up, model=model) if up is not None else self
        p = Path(path)
        if p.suffix != ".npz":
            raise ValueError(f"{p}: SMPL motion files are .npz")
        arrays = motion.to_npz_dict()
        with atomic_path(p, overwrite=overwrite) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]
            fsync_complete(fh, p)
        log.info("wrote %s (%d frames, up=%s)", p, motion.num_frames, motion.up)
        return p


_MOTION_KEYS = ("poses", "trans", "betas", "mocap_framerate", "mocap_frame_rate", "up", "gender",
                "source_asf", "source_amc", "model_name", "rest_pelvis")  # fmt: skip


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


def _framerate(data: dict) -> float:
    from .limits import MAX_FPS

    for key in ("mocap_framerate", "mocap_frame_rate"):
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
    return CMU_FPS  # no rate stored: the capture convention


def load_npz(path: str | os.PathLike[str], *, up: str | None = None) -> SMPLMotion:
    """Read an AMASS-style ``.npz`` (ours or AMASS's own) into an :class:`SMPLMotion`.

    Accepts ``mocap_framerate`` and the newer ``mocap_frame_rate``; ``poses`` of (F, 72) (SMPL)
    or (F, 156) / (F, 165) (SMPL-H / SMPL-X: the 22 body joints are kept, the SMPL hand joints
    set to zero). Files without an ``up`` key are taken as AMASS, Z-up.
    up : convert to this up axis on load ("y" or "z"); needs ``rest_pelvis`` in the file.
    Raises FileNotFoundError, or ModelFormatError naming the file and the key for a wrong layout,
    non-finite numbers, or more than :data:`~smplmocap.limits.MAX_FRAMES` frames. Only the keys
    above are read, each header checked before anything is allocated.
    """
    from ._npz import read_npz
    from .limits import MAX_FRAMES, MAX_MOTION_FILE_BYTES

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(
            f"{p}: no such file" if not p.exists() else f"{p}: not a regular file"
        )
    data = read_npz(p, _MOTION_KEYS, error=ModelFormatError, max_bytes=MAX_MOTION_FILE_BYTES)
    try:
        return _motion_from_arrays(data, p, up, MAX_FRAMES)
    except ModelFormatError as exc:
        if str(exc).startswith(str(p)):
            raise
        raise ModelFormatError(f"{p}: {exc}") from None


def _motion_from_arrays(data: dict, p: Path, up: str | None, max_frames: int) -> SMPLMotion:
    for key in ("poses", "trans"):
        if key not in data:
            raise ModelFormatError(
                f"missing array {key!r} (expected AMASS-style keys poses, trans, betas)"
            )
    raw = data["poses"]
    if raw.ndim != 2 or raw.shape[1] % 3 or raw.shape[1] < 72 or raw.shape[0] < 1:
        raise ModelFormatError(f"'poses' has shape {raw.shape}, expected (F, 72)")
    if raw.shape[0] > max_frames:
        raise ModelFormatError(
            f"'poses' has {raw.shape[0]:,} frames, more than the {max_frames:,} allowed"
        )
    poses = _numbers(data, "poses", "(F, 72)")
    if poses.shape[1] == 72:
        pose = poses.reshape(-1, 24, 3)
    else:
        log.warning(
            "%s: poses has %d columns (SMPL-H/X); keeping the 22 body joints", p, poses.shape[1]
        )
        pose = np.zeros((poses.shape[0], 24, 3), np.float32)
        pose[:, :22] = poses[:, :66].reshape(-1, 22, 3)
    trans = _numbers(data, "trans", f"({pose.shape[0]}, 3)")
    if trans.shape != (pose.shape[0], 3):
        raise ModelFormatError(f"'trans' has shape {trans.shape}, expected ({pose.shape[0]}, 3)")
    betas = np.zeros(10, np.float32)
    if "betas" in data:
        betas = _numbers(data, "betas", "(B,)")
        if not (betas.ndim == 1 or (betas.ndim == 2 and betas.shape[0] == 1)) or betas.size > 400:
            raise ModelFormatError(
                f"'betas' has shape {betas.shape}, expected (B,) with B at most 400 "
                "(one shape for the whole motion)"
            )
        betas = betas.reshape(-1)
    fps = _framerate(data)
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
        betas=betas,
        fps=fps,
        gender=_str(data, "gender", "neutral") or "neutral",
        up=file_up,
        source_asf=_str(data, "source_asf") or None,
        source_amc=_str(data, "source_amc") or None,
        model_name=_str(data, "model_name") or None,
        rest_pelvis=rest_pelvis,
    )
    if up is not None:
        motion = motion.to_up(up)
    return motion
