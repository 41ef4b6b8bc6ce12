"""Feet on the floor: grounding a retargeted body on its capture's contacts, and leg IK.

The world-rotation transfer copies the capture's limb directions exactly, but the body's leg
lengths and foot geometry are not the capture's, and a capture floor is seldom exactly level,
so the retargeted feet sink on some steps and float on others. Here, with the capture's foot
contacts (:func:`capture_contacts`, :mod:`smplmocap.retargeting.contacts`):

- :func:`ground` (on by default in :func:`smplmocap.pipeline.retarget_motion`): one vertical
  offset per trial, so that the body's lowest foot vertex at contact sits (median) on the
  floor. Only ``trans`` changes.
- :func:`fix_feet` (``--fix-feet``): first the capture floor's tilt is taken out of the pelvis
  height (``trans`` follows the level floor under the pelvis), then each contact is pinned:
  the ankle's target is where its foot's lowest vertex touches the floor, with the horizontal
  position as captured (the skate stays the capture's), reached by analytic two-bone IK of hip
  and knee (the knee stays in the plane of hip, target and its own position, so it bends the
  way it bent; bone lengths are kept by construction) with the ankle's world rotation kept
  (the foot stays level as captured); where a straight leg cannot reach, the pelvis comes down
  as far as needed. The correction blends in and out over :data:`BLEND_S` seconds around each
  contact; every other frame keeps its pose exactly.
- :func:`place_feet`: both, as the pipeline calls them.

Works on Y-up SMPL motions (what the imitator produces), in the capture's own world (only
turned upright). "The floor" is the capture's: the plane fitted through its foot contacts
(:func:`smplmocap.retargeting.contacts.detect_contacts`), at its height under the contacts' centre
(:func:`floor_height`). It is not snapped to y = 0: a file whose origin is not on its floor
keeps its floor where it is, and the body's soles stand where the capture's feet stand.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import RetargetError
from ..geometry.rotations import rotmats_to_rotvecs
from .contacts import (
    FootContacts,
    FootFigures,
    body_foot_points,
    detect_contacts,
    foot_figures,
    ground_offset,
    posed_feet,
    skeleton_foot_points,
)

__all__ = [
    "BLEND_S",
    "TrialFeet",
    "capture_contacts",
    "fix_feet",
    "floor_height",
    "foot_fidelity",
    "ground",
    "level",
    "place_feet",
    "trial_feet",
    "two_bone_ik",
]

log = logging.getLogger(__name__)

#: seconds over which a contact's IK correction fades in before and out after the contact
BLEND_S = 0.1
#: IK passes (each measures the skinned foot again: its vertices blend a little of the knee)
IK_PASSES = 3
#: share of a leg's full length it may stretch to (a knee locked straight flips easily)
REACH = 0.995

_LEGS = (("left_hip", "left_knee", "left_ankle"), ("right_hip", "right_knee", "right_ankle"))


def floor_height(contacts: FootContacts) -> float:
    """Height (m, Y-up) of the floor the body stands on: the capture's own floor, the plane
    through its foot contacts at their centre (``contacts.floor``), never snapped to y = 0
    (CMU's foot bone ends rest a few centimetres above y = 0, and the body's soles stand
    there with them, so the body keeps the capture's height above its floor). Recorded by
    :func:`ground` and :func:`fix_feet` in ``extra["floor"]``, where the viewer draws it."""
    return float(contacts.floor)


def capture_contacts(
    skeleton, positions: ArrayLike, fps: float, joint_map: Mapping[str, str] | None = None
) -> FootContacts:
    """The capture's foot contacts (Y-up): positions (F, B, 3) bone far ends (``FKResult``),
    joint_map : SMPL joint -> bone (default CMU's). See :func:`smplmocap.retargeting.contacts.detect_contacts`."""
    left, right = skeleton_foot_points(skeleton, positions, joint_map)
    return detect_contacts(left, right, fps, up="y")


def foot_fidelity(skeleton, positions: ArrayLike, fps: float, joint_map, model, pose, betas, trans):
    """(contacts, capture figures, body figures, body feet) of a trial, Y-up: the capture's
    contacts (:func:`capture_contacts`), its foot bone ends against its own floor, the posed
    body's foot vertices against the floor it stands on (:func:`floor_height`; see
    :func:`smplmocap.retargeting.contacts.foot_figures`), and those foot vertices, (left, right), each
    (F, K, 3) metres (:func:`body_foot_points`), so a caller measures them without posing again."""
    contacts = capture_contacts(skeleton, positions, fps, joint_map)
    left, right = skeleton_foot_points(skeleton, positions, joint_map)
    src = foot_figures(left, right, contacts.contact, floor=contacts)
    bl, br = body_foot_points(model, pose, betas, trans)
    body = foot_figures(bl, br, contacts.contact, floor=floor_height(contacts))
    return contacts, src, body, (bl, br)


@dataclass(frozen=True, repr=False)
class TrialFeet:
    """What the viewer shows about a trial's feet.

    contacts : the capture's :class:`FootContacts`; source / body : :class:`FootFigures` of the
    capture's foot bone ends (against its own floor) and of the body's lowest foot vertex
    (against the floor it stands on; None without a body); centres : (F, 2, 3) float32 metres,
    the middle of each foot (body foot vertices, else the capture's foot points), where a
    contact mark goes.
    """

    contacts: FootContacts
    source: FootFigures
    body: FootFigures | None
    centres: NDArray[np.float32]

    def hud_line(self) -> str:
        """One HUD line: the body's figures (else the capture's), with the capture's skate."""
        figs, who = (self.body, "body") if self.body is not None else (self.source, "capture")
        if figs.contact_frames == 0:
            return "feet: no foot contacts found"
        return (f"feet ({who}, at contacts): sink {figs.penetration_mean:.0f}/{figs.penetration_p95:.0f} mm, "
                f"float {figs.float_mean:.0f}/{figs.float_p95:.0f} mm (mean/p95), skate "
                f"{figs.skate_mean:.1f} mm/frame (capture {self.source.skate_mean:.1f})")  # fmt: skip

    def __repr__(self) -> str:
        return f"TrialFeet({self.contacts!r})"


def trial_feet(trial) -> TrialFeet | None:
    """:class:`TrialFeet` of a :class:`smplmocap.pipeline.Trial` (its ``skeleton_positions``
    and, if retargeted, its Y-up body), or None when the trial has no capture feet to measure.
    Reads the trial's data (its capture's skeleton), not the pipeline's properties: the
    pipeline calls this module, never the other way."""
    capture = getattr(trial, "motion", None)
    skeleton = None if capture is None else capture.skeleton
    positions = getattr(trial, "skeleton_positions", None)
    if skeleton is None or positions is None:
        return None
    smpl = getattr(trial, "smpl", None)
    joint_map = None if smpl is None else smpl.extra.get("joint_map")
    try:
        contacts = capture_contacts(skeleton, positions, float(trial.fps), joint_map)
        left, right = skeleton_foot_points(skeleton, positions, joint_map)
    except (KeyError, ValueError) as exc:  # no foot bones in the map; an empty capture
        log.info("no foot contacts: %s", exc)
        return None
    source = foot_figures(left, right, contacts.contact, floor=contacts)
    centres = np.stack([left.mean(axis=1), right.mean(axis=1)], axis=1)
    body = None
    if smpl is not None and smpl.up == "y" and smpl.num_frames == contacts.frames:
        bl, br = body_foot_points(trial.model, smpl.pose, smpl.betas, smpl.trans)
        body = foot_figures(bl, br, contacts.contact, floor=floor_height(contacts))
        centres = np.stack([bl.mean(axis=1), br.mean(axis=1)], axis=1)
    return TrialFeet(contacts, source, body, centres.astype(np.float32))


def _posed(model, smpl):
    """(left, right, joints, rotations) of the posed body (see :func:`smplmocap.retargeting.contacts.posed_feet`)."""
    return posed_feet(model, smpl.pose, smpl.betas, smpl.trans)


def _check(smpl, contacts: FootContacts) -> None:
    if smpl.up != "y":
        raise RetargetError("feet: the motion must be Y-up (as the imitator makes it); use to_up('y')")
    if contacts.frames != smpl.num_frames:
        raise RetargetError(f"feet: {contacts.frames} contact frames for a {smpl.num_frames}-frame motion")


def ground(smpl, model, contacts: FootContacts):
    """``smpl`` moved vertically so that the lowest foot vertex at contact is (median) on the
    floor (:func:`floor_height`).

    Records the offset (metres) in ``extra["ground_offset"]``; no contacts: unchanged (offset 0).
    """
    _check(smpl, contacts)
    left, right, _, _ = _posed(model, smpl)
    dy = ground_offset(left, right, contacts.contact, floor=floor_height(contacts), up="y")
    trans = np.asarray(smpl.trans, np.float64).copy()
    trans[:, 1] += dy
    extra = dict(smpl.extra, ground_offset=float(smpl.extra.get("ground_offset", 0.0)) + dy,
                 floor=floor_height(contacts))
    return replace(smpl, trans=trans.astype(np.float32), extra=extra)


def level(smpl, contacts: FootContacts):
    """``smpl`` with the capture floor's tilt taken out of the pelvis height: the pelvis moves
    down by the floor's rise under it (``contacts.floor_at``) relative to the contacts' centre."""
    _check(smpl, contacts)
    if not np.any(contacts.slope):
        return smpl
    trans = np.asarray(smpl.trans, np.float64).copy()
    pelvis = trans + (0.0 if smpl.rest_pelvis is None else np.asarray(smpl.rest_pelvis, np.float64))
    trans[:, 1] -= contacts.floor_at(pelvis) - contacts.floor
    return replace(smpl, trans=trans.astype(np.float32))


def _blend_weights(contact: NDArray[np.bool_], frames: int) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """(F,) weight and (F,) source frame of each frame's correction: 1 and itself in contact; in
    the ``frames`` before and after a contact, a smooth ramp to 0 and the contact's edge frame."""
    F = contact.shape[0]
    w = contact.astype(np.float64)
    src = np.arange(F)
    if frames <= 0 or not contact.any():
        return w, src
    idx = np.flatnonzero(contact)
    # nearest contact frame of every frame
    pos = np.searchsorted(idx, np.arange(F))
    before = idx[np.clip(pos - 1, 0, len(idx) - 1)]
    after = idx[np.clip(pos, 0, len(idx) - 1)]
    near = np.where(np.abs(np.arange(F) - before) <= np.abs(after - np.arange(F)), before, after)
    dist = np.abs(np.arange(F) - near)
    x = np.clip(1.0 - dist / (frames + 1.0), 0.0, 1.0)
    ramp = x * x * (3 - 2 * x)  # smoothstep: no kink where the correction starts
    w = np.where(contact, 1.0, np.where(dist <= frames, ramp, 0.0))
    return w, np.where(contact, src, near)


def _frames(d: NDArray[np.float64], n: NDArray[np.float64]) -> NDArray[np.float64]:
    """(F, 3, 3) orthonormal frames [d, n', d x n'] (n' = n made perpendicular to d)."""
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    n = n - np.sum(n * d, -1, keepdims=True) * d
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    return np.stack([d, n, np.cross(d, n)], axis=-1)


def two_bone_ik(
    hip: ArrayLike, knee: ArrayLike, ankle: ArrayLike, target: ArrayLike, hinge: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Analytic two-bone IK, (F, 3) points each, metres.

    Returns (knee' (F, 3), R_thigh (F, 3, 3), R_shin (F, 3, 3)): the knee's new position and
    the world rotations turning the thigh (hip to knee) and the shin (knee to ankle) so that the
    ankle reaches ``target`` (or, out of reach, the nearest point on the line from the hip to it). The knee stays on the side of the hip-target
    line it was on (``hinge``, the knee's flexion axis in world, decides when the leg is
    straight); both bone lengths are kept exactly.
    """
    H, K, A, T = (np.asarray(x, np.float64) for x in (hip, knee, ankle, target))
    n_axis = np.asarray(hinge, np.float64)
    l1 = np.linalg.norm(K - H, axis=-1)
    l2 = np.linalg.norm(A - K, axis=-1)
    ht = T - H
    dist = np.linalg.norm(ht, axis=-1)
    e = ht / np.maximum(dist, 1e-12)[:, None]
    d = np.clip(dist, np.abs(l1 - l2) + 1e-6, (l1 + l2) * (1 - 1e-9))
    pole = (K - H) - np.sum((K - H) * e, -1, keepdims=True) * e
    # a straight leg: bend towards the knee's forward, the flexion axis crossed with the leg
    fallback = np.cross(n_axis, e)
    weak = np.linalg.norm(pole, axis=-1) < 1e-3 * np.maximum(l1, 1e-9)
    pole = np.where(weak[:, None], fallback, pole)
    pole = pole / np.maximum(np.linalg.norm(pole, axis=-1, keepdims=True), 1e-12)
    a = (l1**2 - l2**2 + d**2) / (2 * d)
    r = np.sqrt(np.maximum(l1**2 - a**2, 0.0))
    K2 = H + a[:, None] * e + r[:, None] * pole
    T2 = H + d[:, None] * e
    n_old = np.cross(K - H, A - K)
    n_new = np.cross(K2 - H, T2 - K2)
    bent_old = np.linalg.norm(n_old, axis=-1) > 1e-6 * np.maximum(l1 * l2, 1e-12)
    bent_new = np.linalg.norm(n_new, axis=-1) > 1e-6 * np.maximum(l1 * l2, 1e-12)
    n_old = np.where(bent_old[:, None], n_old, n_axis)
    n_new = np.where(bent_new[:, None], n_new, n_axis)
    R1 = _frames(K2 - H, n_new) @ np.swapaxes(_frames(K - H, n_old), -1, -2)
    R2 = _frames(T2 - K2, n_new) @ np.swapaxes(_frames(A - K, n_old), -1, -2)
    return K2, R1, R2


def _nearest_branch(rotvecs: NDArray[np.float64], ref: NDArray[np.float64]) -> NDArray[np.float64]:
    """(..., 3) the 2 pi k equivalent of each rotation vector nearest ``ref`` (..., 3)."""
    th = np.linalg.norm(rotvecs, axis=-1, keepdims=True)
    ax = rotvecs / np.where(th > 1e-12, th, 1.0)
    best, cost = rotvecs, np.linalg.norm(rotvecs - ref, axis=-1)
    for k in (-2, -1, 1, 2):
        cand = ax * (th + 2 * np.pi * k)
        c = np.linalg.norm(cand - ref, axis=-1)
        best = np.where((c < cost)[..., None], cand, best)
        cost = np.minimum(c, cost)
    return best


def _continue_branch(rotvecs: NDArray[np.float64], track: NDArray[np.float64], frames: NDArray[np.intp]) -> NDArray[np.float64]:
    """(T, 3) new rotation vectors of ``frames`` (sorted) on the 2 pi k branch that continues
    ``track`` (F, 3): each nearest the previous frame's new vector (the original's at a run's
    first frame)."""
    out = _nearest_branch(rotvecs, track[frames])
    prev_f, prev = -2, None
    for i, f in enumerate(frames):
        if f == prev_f + 1 and prev is not None:
            out[i] = _nearest_branch(out[i], prev)
        elif f > 0:
            out[i] = _nearest_branch(out[i], track[f - 1])
        prev_f, prev = f, out[i]
    return out


def _pelvis_drop(hip: NDArray, target: NDArray, reach: NDArray) -> NDArray[np.float64]:
    """(F,) metres the hip must come down for a leg of length ``reach`` to reach ``target``
    (0 where it reaches): the smaller root of |target - hip + drop y|^2 = reach^2."""
    v = target - hip
    vy = v[:, 1]
    c = np.sum(v * v, -1) - reach**2
    disc = np.maximum(vy**2 - c, 0.0)
    return np.where(c > 0, np.maximum(-vy - np.sqrt(disc), 0.0), 0.0)


def _spread(x: NDArray[np.float64], frames: int) -> NDArray[np.float64]:
    """(F,) x dilated over ``frames`` with a smooth ramp: max over t' of x(t') ramp(|t - t'|)."""
    out = x.copy()
    for k in range(1, frames + 1):
        u = 1.0 - k / (frames + 1.0)
        r = u * u * (3 - 2 * u)
        out[k:] = np.maximum(out[k:], r * x[:-k])
        out[:-k] = np.maximum(out[:-k], r * x[k:])
    return out


def _pin_pass(smpl, model, contacts: FootContacts, blend: int, names):
    """One IK pass: measure the skinned feet, move each leg so its contacts reach the floor (the
    pelvis coming down where a straight leg cannot reach)."""
    left, right, joints, G = _posed(model, smpl)  # joints (F, J, 3), G (F, J, 3, 3)
    lows = np.stack([left[..., 1].min(axis=1), right[..., 1].min(axis=1)], axis=1)
    lows -= floor_height(contacts)  # (F, 2) above the floor
    F = joints.shape[0]
    pose = np.asarray(smpl.pose, np.float64).copy()
    trans = np.asarray(smpl.trans, np.float64).copy()
    parents = np.asarray(model.parents)
    worst = 0.0
    legs = []
    drop = np.zeros(F)
    for side, (hip, knee, ankle) in enumerate(_LEGS):
        w, src = _blend_weights(contacts.contact[:, side], blend)
        delta = -lows[src, side] * w  # (F,) metres up
        f = np.flatnonzero(np.abs(delta) > 1e-5)
        worst = max(worst, float(np.abs(delta[contacts.contact[:, side]]).max(initial=0.0)))
        h, k, a = names.index(hip), names.index(knee), names.index(ankle)
        T = joints[f, a].copy()
        T[:, 1] += delta[f]
        reach = (np.linalg.norm(joints[f, k] - joints[f, h], axis=-1)
                 + np.linalg.norm(joints[f, a] - joints[f, k], axis=-1)) * REACH  # fmt: skip
        drop[f] = np.maximum(drop[f], _pelvis_drop(joints[f, h], T, reach))
        legs.append((f, h, k, a, T))
    drop = _spread(drop, blend)
    trans[:, 1] -= drop
    joints[..., 1] -= drop[:, None]
    for f, h, k, a, T in legs:
        if f.size == 0:
            continue
        hinge = G[f, k] @ np.array([1.0, 0.0, 0.0])  # SMPL knees flex about their x axis
        _, R1, R2 = two_bone_ik(joints[f, h], joints[f, k], joints[f, a], T, hinge)
        g_hip = R1 @ G[f, h]
        g_knee = R2 @ G[f, k]
        g_par = G[f, parents[h]]
        rel = {
            h: np.swapaxes(g_par, -1, -2) @ g_hip,
            k: np.swapaxes(g_hip, -1, -2) @ g_knee,
            a: np.swapaxes(g_knee, -1, -2) @ G[f, a],  # the foot keeps its world rotation
        }
        for j, R in rel.items():
            pose[f, j] = _continue_branch(rotmats_to_rotvecs(R), pose[:, j], f)
    return replace(smpl, pose=pose.astype(np.float32), trans=trans.astype(np.float32)), worst


def fix_feet(smpl, model, contacts: FootContacts, *, blend_s: float = BLEND_S, passes: int = IK_PASSES):
    """``smpl`` with every contact pinned to the floor by leg IK (see the module doc):
    levelled (:func:`level`), grounded (:func:`ground`), then ``passes`` IK passes. Frames
    farther than ``blend_s`` seconds from every contact of a foot keep that leg's pose."""
    _check(smpl, contacts)
    names = list(getattr(model, "joint_names", ()))
    if any(j not in names for leg in _LEGS for j in leg) or len(names) < 24:
        raise RetargetError("feet: fix_feet needs a body with SMPL's hip, knee and ankle joints")
    smpl = ground(model=model, smpl=level(smpl, contacts), contacts=contacts)
    blend = round(blend_s * smpl.fps)
    for _ in range(passes):
        smpl, worst = _pin_pass(smpl, model, contacts, blend, names)
        if worst < 5e-4:  # within half a millimetre: another pass changes nothing visible
            break
    return replace(smpl, extra=dict(smpl.extra, fix_feet=True, floor=floor_height(contacts)))


def place_feet(smpl, model, contacts: FootContacts, *, ground_feet: bool = True, fix: bool = False):
    """What the pipeline does with the feet: :func:`fix_feet` when ``fix``, else :func:`ground`
    when ``ground_feet``, else ``smpl`` as retargeted."""
    if fix:
        return fix_feet(smpl, model, contacts)
    if ground_feet:
        return ground(smpl, model, contacts)
    return smpl

