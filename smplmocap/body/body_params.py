"""The parameters a body model takes, checked and put in the form the forward pass reads.

- :func:`coefficients`  betas, then the SMPL-X expression: (B + E,) shared or (F, B + E), zero-padded;
- :func:`pose_rotmats`  a batch pose (axis-angle or rotation matrices) as (F, J, 3, 3) rotations;
- :func:`frame_pose`    one frame's pose, checked for :meth:`~smplmocap.smpl_model.SMPLModel.pose_frame`;
- :func:`full_pose`     the full (F, J, 3) pose from its parts (body, hands as axis-angle or PCA
  coefficients around the mean or flat hand, jaw, eyes).

Each takes the :class:`~smplmocap.smpl_model.SMPLModel` whose parameters they are (its dtype,
counts, joint layout and hand PCA) and raises ValueError naming what was expected.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .families import FAMILIES
from .lbs import batch_rodrigues

__all__ = ["coefficients", "frame_pose", "full_pose", "padded", "pose_rotmats"]


def padded(model: Any, values: ArrayLike | None, count: int, what: str, frames: int | None) -> NDArray:
    """(count,) or (F, count) coefficients; fewer given are zero-padded, None is all zero."""
    if values is None:
        return np.zeros(count, dtype=model.dtype)
    b = np.asarray(values, dtype=model.dtype)
    if b.ndim not in (1, 2) or b.shape[-1] > count:
        raise ValueError(f"{what} have shape {b.shape}, expected ({count},) or (F, {count})")
    if b.shape[-1] < count:  # fewer given: the rest are zero
        b = np.concatenate([b, np.zeros(b.shape[:-1] + (count - b.shape[-1],), model.dtype)], -1)
    if b.ndim == 2 and frames is not None and b.shape[0] not in (1, frames):
        raise ValueError(f"{what} have {b.shape[0]} frames, pose has {frames}")
    if b.ndim == 2 and b.shape[0] == 1:
        b = b[0]
    return b


def coefficients(model: Any, betas: ArrayLike | None, expression: ArrayLike | None = None,
                 frames: int | None = None) -> NDArray:  # fmt: skip
    """Betas, then the SMPL-X expression: (B + E,) shared or (F, B + E) per frame."""
    b = padded(model, betas, model.num_betas, "betas", frames)
    if model.expr_dirs is None:
        if expression is not None:
            raise ValueError(f"expression given, but this {model._layout.label} model has no "
                             "expression blend shapes (SMPL-X has)")  # fmt: skip
        return b
    e = padded(model, expression, model.num_expression, "expression", frames)
    if b.ndim == 1 and e.ndim == 1:
        return np.concatenate([b, e])
    f = b.shape[0] if b.ndim == 2 else e.shape[0]
    if b.ndim == e.ndim == 2 and b.shape[0] != e.shape[0]:
        raise ValueError(f"betas have {b.shape[0]} frames, expression has {e.shape[0]}")
    return np.concatenate([np.broadcast_to(b, (f, model.num_betas)),
                           np.broadcast_to(e, (f, model.num_expression))], axis=1)  # fmt: skip


def pose_rotmats(model: Any, pose: ArrayLike) -> tuple[NDArray, bool]:
    """(F, J, 3, 3) rotations of the model's dtype from (F, 3J) | (F, J, 3) axis-angle or
    (F, J, 3, 3) rotation matrices, or one frame without F; and whether F was left out."""
    p = np.asarray(pose)
    if p.dtype.kind not in "iuf":
        raise ValueError(f"pose has dtype {p.dtype}, expected numbers")
    single = False
    nj = model.num_joints
    if p.shape == (nj * 3,) or p.shape == (nj, 3) or p.shape == (nj, 3, 3):
        p = p[None]
        single = True
    if p.ndim == 2 and p.shape[1] == nj * 3:
        rotmats = batch_rodrigues(p.reshape(-1, nj, 3), dtype=model.dtype)
    elif p.ndim == 3 and p.shape[1:] == (nj, 3):
        rotmats = batch_rodrigues(p, dtype=model.dtype)
    elif p.ndim == 4 and p.shape[1:] == (nj, 3, 3):
        rotmats = p.astype(model.dtype, copy=False)
    else:
        raise ValueError(
            f"pose has shape {np.shape(pose)}, expected (F, {3 * nj}), (F, {nj}, 3) axis-angle or "
            f"(F, {nj}, 3, 3) rotation matrices (or one frame without F){other_family(model, p.shape)}"
        )
    if not np.all(np.isfinite(rotmats)):
        raise ValueError("pose holds NaN or infinite values")
    return rotmats, single


def frame_pose(model: Any, pose: ArrayLike, betas: ArrayLike | None,
               expression: ArrayLike | None) -> tuple[NDArray, bool, NDArray]:  # fmt: skip
    """One frame's pose (3J,) | (J, 3) axis-angle or (J, 3, 3) rotation matrices, checked: the
    array, whether it is axis-angle, and the frame's coefficients (B + E,)."""
    p = np.asarray(pose)
    nj = model.num_joints
    if p.shape in ((nj * 3,), (nj, 3)):
        is_rotvecs = True
    elif p.shape == (nj, 3, 3):
        is_rotvecs = False
    else:
        raise ValueError(f"pose has shape {p.shape}, expected ({3 * nj},), ({nj}, 3) or ({nj}, 3, 3)"
                         f"{other_family(model, p.shape)}")  # fmt: skip
    if p.dtype.kind not in "iuf":
        raise ValueError(f"pose has dtype {p.dtype}, expected numbers")
    if not np.isfinite(p).all():
        raise ValueError("pose holds NaN or infinite values")
    b = coefficients(model, betas, expression)
    if b.ndim != 1:
        raise ValueError(f"betas have shape {np.shape(betas)}, expected ({model.num_betas},)"
                         if np.ndim(betas) != 1 else
                         f"expression has shape {np.shape(expression)}, expected ({model.num_expression},)")  # fmt: skip
    return p, is_rotvecs, b


def other_family(model: Any, shape: tuple[int, ...]) -> str:
    """A hint when a pose has another family's joint count (an SMPL pose for an SMPL-X body)."""
    for other in FAMILIES.values():
        j = other.num_joints
        if other.name != model.family and (shape[-1:] == (3 * j,) or shape[-2:] == (j, 3)
                                            or shape[-3:] == (j, 3, 3)):  # fmt: skip
            return (f"; that is a {j}-joint {other.label} pose and this model is {model._layout.label} "
                    f"with {model.num_joints} joints (build one with full_pose)")  # fmt: skip
    return ""


def full_pose(model: Any, frames: int | None = None, *, hand_mean: str = "mean", pca: int | None = None,
              **parts: ArrayLike) -> NDArray[np.float64]:  # fmt: skip
    """The full axis-angle pose (F, J, 3) float64 from its parts: see
    :meth:`smplmocap.smpl_model.SMPLModel.full_pose`."""
    if hand_mean not in ("mean", "flat"):
        raise ValueError(f"hand_mean {hand_mean!r} is not 'mean' or 'flat'")
    label = model._layout.label
    known = model.pose_parts
    for name in parts:
        if name not in known:
            raise ValueError(f"{label} has no pose part {name!r}; its parts are {', '.join(known)}")
    has_hands = "left_hand" in known
    if pca is not None:
        if not has_hands or model.hand_components is None:
            raise ValueError(f"pca={pca}: this {label} model holds no hand PCA components")
        k_max = min(c.shape[0] for c in model.hand_components)
        if not 1 <= int(pca) <= k_max:
            raise ValueError(f"pca={pca}: the model has {k_max} hand PCA components")
    if has_hands and hand_mean == "mean" and model.hand_mean is None:
        raise ValueError("this model file holds no mean hand pose (hands_meanl/r): use hand_mean='flat'")
    values = _part_values(model, parts, pca)
    lead = {a.shape[0] for a, framed in values.values() if framed}
    if len(lead) > 1:
        raise ValueError(f"the parts have different frame counts: {sorted(lead)}")
    f = lead.pop() if lead else (1 if frames is None else int(frames))
    if frames is not None and f != frames:
        raise ValueError(f"the parts have {f} frames, frames={frames}")
    out = np.zeros((f, model.num_joints, 3))
    for name, (a, framed) in values.items():
        seg = model.segment(name)
        if pca is not None and name in ("left_hand", "right_hand"):
            comps = model.hand_components[0 if name == "left_hand" else 1][: int(pca)]  # (K, 45)
            a = a @ comps  # (F, 45) or (45,)
        out[:, seg] = a.reshape((f if framed else 1, seg.stop - seg.start, 3))
    if has_hands and hand_mean == "mean":
        for side, mean in zip(("left_hand", "right_hand"), model.hand_mean, strict=True):
            out[:, model.segment(side)] += mean.reshape(15, 3)
    return out


def _part_values(model: Any, parts: dict[str, ArrayLike], pca: int | None) -> dict[str, tuple[NDArray, bool]]:
    """name -> (value as float64, whether it has a frame axis), each checked against the forms
    its part takes: (K, 3), (3K,), (F, K, 3), (F, 3K); a PCA hand (P,) or (F, P)."""
    values: dict[str, tuple[NDArray, bool]] = {}
    for name, value in parts.items():
        if value is None:
            continue
        a = np.asarray(value, dtype=np.float64)
        if a.dtype.kind not in "f" or not np.all(np.isfinite(a)):
            raise ValueError(f"{name} holds NaN or infinite values")
        count = model.segment(name).stop - model.segment(name).start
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
        values[name] = (a, framed)
    return values
