"""A stored SMPL-family motion made playable on one body model, saying what had to change.

A motion file (ours or AMASS's: SMPL 24 joints, SMPL+H 52, SMPL-X 55) may be played on a model
of its own family or of another one, or on the bundled stand-in body. :func:`match_motion`
gives the motion the viewer, the renderer and the exporters draw:

- joints: the model's own, from :meth:`SMPLMotion.as_family` (the 22 body joints are common
  to every family, SMPL+H and SMPL-X also share both hands); joints the motion lacks are at
  rest, except the fingers of an SMPL motion, which take the model's mean hand pose if it has one;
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


def _pose(motion: SMPLMotion, model: Any, label: str) -> tuple[NDArray[np.float32], list[str]]:
    """The pose on the model's joints (:meth:`SMPLMotion.as_family`), a missing hand at the
    model's mean hand pose, and the note saying what is played."""
    src, dst = motion.family, FAMILIES[model.family]
    if src is dst:
        return motion.pose, []
    pose = np.array(motion.as_family(dst.name).pose, np.float32)  # (F, J, 3)
    filled = False  # SMPL has no fingers: an SMPL+H / SMPL-X body gets its relaxed mean hand
    if src.name == "smpl" and "left_hand" in model.pose_parts and getattr(model, "hand_mean", None) is not None:
        for side, mean in zip(("left_hand", "right_hand"), model.hand_mean, strict=True):
            pose[:, model.segment(side)] = np.asarray(mean, np.float32).reshape(-1, 3)
        filled = True
    shared = set(src.joint_names) & set(dst.joint_names)
    what = (f"{label}: an {src.label} motion ({src.num_joints} joints) on a {dst.num_joints}-joint "
            f"{model.name}: playing the {NUM_BODY_JOINTS} body joints")  # fmt: skip
    if len(shared) > NUM_BODY_JOINTS:
        what += " and both hands"
    dropped = src.num_joints - len(shared)
    if dropped:
        what += f"; its other {dropped} joints are not shown"
    rest = [p.replace("_", " ") for p in model.pose_parts if p not in ("global_orient", "body")
            and not set(dst.joint_names[model.segment(p)]) & set(src.joint_names)]  # fmt: skip
    if filled:
        what += "; the hands take the model's mean hand pose"
        rest = [p for p in rest if not p.endswith("hand")]
    if rest:
        what += f"; the {', '.join(rest)} stay at rest"
    return pose, [what]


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
    elif b.size < nb:  # exact: the file's shape has no further components (no note)
        log.info("%s: %d betas, the model has %d: the other %d are zero", label, b.size, nb,
                 nb - b.size)  # fmt: skip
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
    known = ("female", "male", "neutral")
    if getattr(model, "is_standin", False) or g == mg or mg not in known or g not in known:
        return []  # nothing to compare (a file's "unknown" or "" gender is no claim)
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
    label = label or motion.extra.get("path") or motion.source_amc or "the motion"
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
