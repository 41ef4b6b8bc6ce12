"""A stored SMPL-family motion made playable on one body model, saying what had to change.

A motion file (ours or AMASS's: SMPL 24 joints, SMPL+H 52, SMPL-X 55) may be played on a model
of its own family or of another one, or on the bundled stand-in body. :func:`match_motion`
gives the motion the viewer, the renderer and the exporters draw:

- joints: the model's own, each taken by name from the motion's pose (the 22 body joints are
  common to every family, SMPL+H and SMPL-X also share both hands); joints the motion lacks
  are zero, except a missing hand, which takes the model's mean hand pose when it has one;
- betas: padded with zeros or truncated to the model's count; on the stand-in body (whose shape
  directions are its own, not SMPL's) only a file made on the stand-in keeps its betas;
- expression (SMPL-X): kept for an SMPL-X model (padded or truncated to its count), else dropped;
- up axis: turned to the library's Y-up about the pelvis rest joint of *this* model for the
  kept betas (and expression, frame by frame), so the body stands up on the floor exactly as
  posing the file's parameters on this model in the file's own frame would place it.

Every change that alters what is shown is a line in ``notes`` (and a logged warning): a model
of another family, dropped joints, cut or padded betas, another gender, a dropped expression.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .families import FAMILIES, NUM_BODY_JOINTS
from .smpl_motion import SMPLMotion, rotate_params, up_rotation

log = logging.getLogger(__name__)

__all__ = ["MatchedMotion", "match_motion"]


@dataclass(frozen=True, repr=False)
class MatchedMotion:
    """motion : the :class:`SMPLMotion` for ``model`` (its joints, its betas count, Y-up);
    model : the body model it is for; notes : what differs from the file, one line each."""

    motion: SMPLMotion
    model: Any
    notes: tuple[str, ...] = ()

    def __repr__(self) -> str:
        return f"MatchedMotion({self.motion!r}, {getattr(self.model, 'name', '?')}, notes={len(self.notes)})"


def _joint_map(src_names: tuple[str, ...], dst_names: tuple[str, ...]) -> NDArray[np.int64]:
    """(J_dst,) index into the source joints of each model joint, -1 where the source has none."""
    where = {n: k for k, n in enumerate(src_names)}
    return np.array([where.get(n, -1) for n in dst_names], dtype=np.int64)


def _parts_missing(model: Any, taken: NDArray[np.int64]) -> list[str]:
    """Names of the model's pose parts ("left_hand", "jaw", ...) none of whose joints were taken."""
    out = []
    for part in model.pose_parts:
        seg = model.segment(part)
        if part not in ("global_orient", "body") and np.all(taken[seg] < 0):
            out.append(part.replace("_", " "))
    return out


def _pose(motion: SMPLMotion, model: Any, label: str) -> tuple[NDArray[np.float32], list[str]]:
    src = motion.family
    idx = _joint_map(src.joint_names, model.joint_names)
    notes: list[str] = []
    if src.name == model.family:
        return motion.pose, notes
    pose = np.zeros((motion.num_frames, model.num_joints, 3), np.float32)
    have = idx >= 0
    pose[:, have] = motion.pose[:, idx[have]]
    hands_mean = getattr(model, "hand_mean", None)
    filled = []
    if hands_mean is not None and "left_hand" in model.pose_parts:
        for side, mean in zip(("left_hand", "right_hand"), hands_mean, strict=True):
            seg = model.segment(side)
            if np.all(idx[seg] < 0):
                pose[:, seg] = np.asarray(mean, np.float32).reshape(-1, 3)
                filled.append(side.replace("_", " "))
    shared = int(have.sum())
    extra = " and both hands" if shared > NUM_BODY_JOINTS else ""
    dropped = [n for n in src.joint_names if n not in set(model.joint_names)]
    what = f"{label}: an {src.label} motion ({src.num_joints} joints) on "
    what += f"the {model.name} ({model.num_joints} joints): playing the {NUM_BODY_JOINTS} body joints{extra}"
    if dropped:
        what += f"; its other {len(dropped)} joints are not shown"
    missing = [p for p in _parts_missing(model, idx) if p not in filled]
    if filled:
        what += f"; the {' and '.join(filled)} take the model's mean hand pose"
    if missing:
        what += f"; the {', '.join(missing)} stay at rest"
    notes.append(what)
    return pose, notes


def _betas(motion: SMPLMotion, model: Any, label: str) -> tuple[NDArray[np.float32], list[str]]:
    nb = int(model.num_betas)
    b = np.asarray(motion.betas, np.float32).reshape(-1)
    out = np.zeros(nb, np.float32)
    notes: list[str] = []
    if getattr(model, "is_standin", False):
        made_on_standin = (motion.model_name or "") in ("standin", model.name)  # imitator: "standin"
        if made_on_standin or not np.any(b):
            out[: min(nb, b.size)] = b[:nb]
            return out, notes
        notes.append(f"{label}: the {b.size} betas are a real body model's shape; the stand-in body "
                     "shows its own mean shape (give the model with -m for the file's shape)")  # fmt: skip
        return out, notes
    out[: min(nb, b.size)] = b[:nb]
    if b.size > nb and np.any(b[nb:]):
        notes.append(f"{label}: {b.size} betas, the model has {nb}: using the first {nb} (the shape "
                     "is approximate)")  # fmt: skip
    elif b.size < nb:
        notes.append(f"{label}: {b.size} betas, the model has {nb}: the other {nb - b.size} are zero")
    if motion.family.name != model.family and np.any(b):
        notes.append(f"{label}: the betas are {motion.family.label}'s shape space, shown on "
                     f"{FAMILIES[model.family].label}: the shape is approximate")  # fmt: skip
    return out, notes


def _expression(motion: SMPLMotion, model: Any, label: str) -> tuple[NDArray[np.float32] | None, list[str]]:
    expr = motion.expression
    if expr is None:
        return None, []
    ne = int(getattr(model, "num_expression", 0) or 0)
    if getattr(model, "expr_dirs", None) is None or ne == 0:
        if not np.any(expr):
            return None, []
        return None, [f"{label}: the face expression is not shown (the {model.name} has none)"]
    out = np.zeros((expr.shape[0], ne), np.float32)
    k = min(ne, expr.shape[1])
    out[:, :k] = expr[:, :k]
    notes = []
    if expr.shape[1] > ne and np.any(expr[:, ne:]):
        notes.append(f"{label}: {expr.shape[1]} expression coefficients, the model has {ne}: using the first {ne}")
    return out, notes


def _gender(motion: SMPLMotion, model: Any, label: str) -> list[str]:
    g = str(motion.gender or "neutral").lower()
    mg = str(getattr(model, "gender", "neutral") or "neutral").lower()
    if getattr(model, "is_standin", False) or g in ("", mg):
        return []
    return [f"{label}: the motion is for a {g} body, the model is {mg}"]


def _to_y_up(motion: SMPLMotion, model: Any) -> SMPLMotion:
    """``motion`` turned to Y-up about this model's pelvis rest joint (per frame with an
    expression, which moves the rest joints too)."""
    if motion.up == "y":
        return motion
    Q = up_rotation(motion.up, "y")
    if motion.expression is not None:
        pelvis = np.asarray(model.rest_joints(motion.betas, motion.expression), np.float64)[..., 0, :]
    else:
        pelvis = np.asarray(model.rest_joints(motion.betas), np.float64)[0]
    pelvis = np.broadcast_to(pelvis, (motion.num_frames, 3))  # (F, 3)
    # rotate_params turns about a fixed pelvis; about the origin (pelvis 0) it gives R' = Q R and
    # Q t, and t' = Q (J0 + t) - J0 adds (Q - I) J0 frame by frame
    pose, trans = rotate_params(motion.pose, motion.trans, np.zeros(3), Q)
    trans = (trans + pelvis @ Q.T - pelvis).astype(np.float32)
    return replace(motion, pose=pose, trans=trans, up="y")


def match_motion(motion: SMPLMotion, model: Any, *, label: str | None = None) -> MatchedMotion:
    """``motion`` made playable on ``model`` (see the module notes); ``label`` (the file name)
    starts each note. Logs each note as a warning."""
    label = label or motion.source_amc or "the motion"
    pose, notes = _pose(motion, model, label)
    betas, more = _betas(motion, model, label)
    notes += more
    expression, more = _expression(motion, model, label)
    notes += more
    notes += _gender(motion, model, label)
    pelvis = np.asarray(model.rest_joints(betas)[0], np.float32)
    matched = replace(motion, pose=pose, betas=betas, expression=expression, rest_pelvis=pelvis)
    matched = replace(_to_y_up(matched, model), rest_pelvis=pelvis)
    for n in notes:
        log.warning("%s", n)
    return MatchedMotion(matched, model, tuple(notes))
