"""Shared pieces of the exporters: frame selection, resampling, the shaped rest body, up axis.

Only NumPy and SciPy are imported here (core rule); the glTF writer imports pygltflib itself.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frames import frame_indices, parse_frames  # noqa: F401 (re-exported)
from .._io import check_writable
from .._optional import require
from ..body.body_match import match_motion
from ..body.smpl_motion import SMPLMotion
from ..errors import ExportError  # re-exported: the exporters' error
from ..smpl_model import SMPL_JOINT_NAMES

log = logging.getLogger(__name__)

#: rotation taking the library's Y-up coordinates to a Z-up frame: +90 degrees about X,
#: (x, y, z) -> (x, -z, y); the body's up (+Y) becomes +Z, its front (+Z) becomes -Y.
Y_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def up_rotation(up: str) -> NDArray[np.float64]:
    """(3, 3) rotation from the library's Y-up frame to the requested ``up`` ("y" or "z")."""
    up = str(up).lower()
    if up == "y":
        return np.eye(3)
    if up == "z":
        return Y_TO_Z_UP.copy()
    raise ExportError(f"up axis must be 'y' or 'z', got {up!r}")


def output_file(
    path: str | os.PathLike[str], suffix: str, kind: str, *, overwrite: bool = False
) -> Path:
    """Check a single-file export target: name ends in ``suffix`` (e.g. ``".bvh"``), is not a
    folder, and does not exist unless ``overwrite``. ``kind`` names the format in the message."""
    p = Path(path)
    if p.suffix.lower() != suffix:
        raise ExportError(f"{p}: a {kind} file name must end in {suffix}")
    if p.is_dir():
        raise ExportError(f"{p}: is a directory, expected a {suffix} file name")
    check_writable(p, overwrite=overwrite)
    return p


def joint_names(num_joints: int) -> tuple[str, ...]:
    """SMPL's joint names for a 24-joint model, ``joint_K`` otherwise."""
    if num_joints == 24:
        return tuple(SMPL_JOINT_NAMES)
    return tuple(f"joint_{k}" for k in range(num_joints))


def check_motion(motion: Any, model: Any) -> None:
    """Raise :class:`ExportError` unless ``motion.pose`` is (F, J, 3) with J the model's joints."""
    pose = np.asarray(motion.pose)
    trans = np.asarray(motion.trans)
    nj = len(model.parents)
    if pose.ndim != 3 or pose.shape[1:] != (nj, 3) or pose.shape[0] < 1:
        raise ExportError(f"motion pose has shape {pose.shape}, expected (F, {nj}, 3) with F >= 1")
    if trans.shape != (pose.shape[0], 3):
        raise ExportError(f"motion trans has shape {trans.shape}, expected ({pose.shape[0]}, 3)")
    if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(trans))):
        raise ExportError("motion pose/trans contain NaN or infinite values")
    if not (float(motion.fps) > 0 and math.isfinite(float(motion.fps))):
        raise ExportError(f"motion fps must be positive and finite, got {motion.fps!r}")
    betas = getattr(motion, "betas", None)
    nb = getattr(model, "num_betas", None)
    if betas is not None and nb is not None and np.asarray(betas).size > nb:
        raise ExportError(
            f"motion has {np.asarray(betas).size} betas, the body model {nb}: export with the "
            "model the motion was made for (-m MODEL)"
        )


def prepare_motion(
    motion: Any, model: Any, spec: str | slice | None
) -> tuple[Any, NDArray[np.int64]]:
    """Check ``motion`` against ``model``, bring it to the library's Y-up frame and select the
    frames. A stored ``SMPLMotion`` of another layout (another family's joints, more betas than
    the model, Z-up as AMASS) is first fitted to the model by
    :func:`smplmocap.body.body_match.match_motion`, which logs what differs."""
    if isinstance(motion, SMPLMotion) and (
        motion.num_joints != len(model.parents) or motion.up != "y"
        or motion.betas.size > int(getattr(model, "num_betas", motion.betas.size))
    ):  # fmt: skip
        motion = match_motion(motion, model).motion
    check_motion(motion, model)
    if str(getattr(motion, "up", "y")).lower() != "y":
        if not hasattr(motion, "to_up"):
            raise ExportError(f"motion is {motion.up!r}-up and cannot be turned to Y-up")
        motion = motion.to_up("y", model=model)
    return select_motion(motion, spec)


def select_motion(motion: Any, spec: str | slice | None) -> tuple[Any, NDArray[np.int64]]:
    """(motion restricted to the selected frames, their indices (K,) in the original motion)."""
    idx = frame_indices(spec, int(np.asarray(motion.pose).shape[0]))
    if idx.size == np.asarray(motion.pose).shape[0]:
        return motion, idx
    more = {}
    if getattr(motion, "expression", None) is not None:  # (F, E) SMPL-X, per frame like the pose
        more["expression"] = np.asarray(motion.expression)[idx]
    return replace(
        motion, pose=np.asarray(motion.pose)[idx], trans=np.asarray(motion.trans)[idx], **more
    ), idx


@dataclass(frozen=True, repr=False)
class RestBody:
    """The model's body for one shape, in its rest (zero) pose: what skinning exporters bind to.

    vertices : (N, 3) float64, metres, Y-up; v_template + shapedirs . betas (shape blend shapes in)
    joints : (J, 3) float64, metres; rest joint positions J_regressor @ vertices
    parents : (J,) int, -1 for the root
    weights : (N, J) float64 skinning weights
    faces : (M, 3) int64
    names : J joint names
    """

    vertices: NDArray[np.float64]
    joints: NDArray[np.float64]
    parents: NDArray[np.int64]
    weights: NDArray[np.float64]
    faces: NDArray[np.int64]
    names: tuple[str, ...]

    def __repr__(self) -> str:
        return f"RestBody({self.vertices.shape[0]} vertices, {self.joints.shape[0]} joints)"


def rest_body(model: Any, betas: Any) -> RestBody:
    """The shaped rest body of ``model`` for ``betas``, from the model's own forward pass.

    With every joint rotation zero the pose blend shapes vanish (R - I = 0) and skinning is the
    identity, so ``model.forward(0, betas).vertices`` is exactly v_template + shapedirs . betas.
    """
    parents = np.asarray(model.parents, dtype=np.int64).reshape(-1)
    nj = parents.shape[0]
    betas = None if betas is None else np.asarray(betas, dtype=np.float64)
    out = model.forward(np.zeros((1, nj, 3)), betas=betas, trans=np.zeros((1, 3)))
    vertices = np.asarray(out.vertices, dtype=np.float64).reshape(-1, 3)  # (N, 3)
    joints = np.asarray(out.joints, dtype=np.float64).reshape(nj, 3)  # (J, 3)
    return RestBody(
        vertices=vertices,
        joints=joints,
        parents=parents,
        weights=np.asarray(model.weights, dtype=np.float64),
        faces=np.asarray(model.faces, dtype=np.int64),
        names=tuple(getattr(model, "joint_names", None) or joint_names(nj)),
    )


def default_name(motion: Any) -> str:
    """A short name for the motion: the AMC file's stem, else ``"motion"``."""
    src = getattr(motion, "source_amc", None)
    return Path(src).stem if src else "motion"


class NoBar:
    """A progress bar that shows nothing: what :func:`progress_bar` gives when progress is off."""

    def update(self, n: int = 1) -> None:
        pass

    def set_description(self, s: str) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(enabled: bool, **options: Any) -> Any:
    """A tqdm bar made with ``options`` (tqdm from the ``export`` extra), or a :class:`NoBar`
    when not ``enabled``."""
    if not enabled:
        return NoBar()
    tqdm = require("tqdm", "export", why="progress bars").tqdm
    return tqdm(**options)
