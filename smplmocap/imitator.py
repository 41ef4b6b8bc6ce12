"""The imitator: an Acclaim skeleton and motion as SMPL pose, translation and body shape.

Approach:

1. **Joint map.** Every SMPL joint ``k`` turns as one ASF bone ``b = joint_map[k]`` turns.
   ``CMU_JOINT_MAP`` is the map for CMU skeletons; ``bench/convert.py`` measures the choices for
   the spine, neck, head and hands (see :data:`SPINE_CANDIDATES`, :data:`HAND_CANDIDATES`).
   Separately, ``CMU_JOINT_POSITIONS`` says where on the capture each SMPL joint sits (a point
   along an ASF bone); the shape fit, the pelvis offset and :func:`fidelity` use it.
2. **Alignment.** In the rest pose each SMPL bone (joint ``k`` to its child) points a little
   differently from its ASF bone. ``align_R[k]`` takes SMPL's rest bone frame onto the ASF rest
   bone frame: the bone direction onto the ASF direction *and* a twist reference onto its ASF
   counterpart. For hips, knees, ankles, shoulders and elbows the reference is the hinge:
   SMPL's flexion axis goes onto the ASF bone's first local axis (``C_b`` column 0, the Acclaim
   ``rx`` axis), so the knees bend forward and the elbows the right way although CMU's arm
   frames are twisted by 30 degrees about the bone. Torso joints are different: SMPL's torso
   proportions and short spine segments differ from the subject's, so spine1 and spine3 are
   aimed at their children's capture points (``AIM_JOINTS``, at most ``AIM_LIMIT_DEG`` away from
   their own rest orientation) and the collars at the shoulders, which puts the shoulders
   where the capture has them; the short SMPL segments spine2 and neck take their parent's
   alignment (``INHERIT_JOINTS``), so the SMPL neck bends as much as the captured neck, not
   the 50-60 degrees that matching its odd rest direction would cost. Leaves (toes, head,
   hands) and the root keep ``align_R = I`` (both rest poses face +z with palms down). A rest
   that is no T-pose replaces each identity by the bone's T-pose frame in that rest
   (:meth:`Imitator.rest_frames`).
3. **World rotations.** ``G_k = W_b @ align_R[k]`` for every frame (W_b from
   ``asf_amc.forward_kinematics``), then parent-relative ``R_k = G_parent(k)^T G_k`` and
   axis-angle, made continuous over frames (:func:`continuous_rotvecs_from_rotmats`). Nothing
   accumulates along the chain: every SMPL limb bone points exactly where its ASF bone points,
   whatever happens upstream.
4. **Shape.** ``fit_shape=True`` fits betas to the subject's segment lengths. Rest joints are
   linear in betas (``J(beta) = J_0 + joint_shapedirs . beta``), so the lengths, linearised about
   the current estimate, give a small regularised least-squares problem with bounds
   ``|beta| <= BETA_LIMIT`` (a few Gauss-Newton steps, exact for that objective).
5. **Translation.** The SMPL pelvis follows the ASF root rigidly:
   ``pelvis_t = root_t + W_root,t @ root_offset``, where ``root_offset`` (in the root's frame,
   metres) is the least-squares offset that puts the SMPL hips, knees, ankles and feet on the
   captured ones over the whole trial, so the feet reach the captured floor. Then
   ``trans_t = pelvis_t - J_0(beta)``. (:func:`retarget` then grounds the body on the
   capture's foot contacts, and with ``fix_feet`` pins them by leg IK: :mod:`smplmocap.feet`.)

6. **Families.** On SMPL+H (52 joints) and SMPL-X (55) the same happens to the 22 body joints,
   which carry SMPL's names (the map's ``left_hand`` / ``right_hand`` have no joint there:
   :func:`smplmocap.joint_map.for_family`); the wrist's bone points at the middle finger's
   base, where SMPL's hand joint sits, so the capture's hand bone still turns it. The fingers
   follow the capture's finger chains (:mod:`smplmocap.fingers`, the same world-rotation
   transfer, after the body: ``hands="auto"`` / ``"capture"``) or take the model's mean hand or
   a flat one (``hands=``), written as full axis-angle (AMASS's convention); jaw and eyes stay neutral; the betas are all the model's own.

Public: :class:`Imitator`, :func:`load`, :func:`retarget`, :func:`fidelity`,
:class:`FidelityReport`, :data:`CMU_JOINT_MAP`, :func:`smpl_joints`.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import RetargetError
from .families import NUM_BODY_JOINTS, BodyFamily, family_by_joints
from .kinematics import chain_positions, compose_chain, relative_from_global
from .mocap import offsets_from_positions
from .rotations import (
    continuous_rotvecs_from_rotmats,
    flip_steps,
    rotation_between,
    rotmats_to_rotvecs,
    rotvecs_to_rotmats,
)
from .smpl_model import SMPL_JOINT_NAMES, SMPL_PARENTS
from .smpl_motion import SMPLMotion

__all__ = [
    "BETA_LIMIT",
    "CMU_HINGES",
    "CMU_JOINT_MAP",
    "HAND_CANDIDATES",
    "SPINE_CANDIDATES",
    "FidelityReport",
    "Imitator",
    "JointFidelity",
    "align_frames",
    "fidelity",
    "fit_betas",
    "load",
    "retarget",
    "smpl_joints",
]

log = logging.getLogger(__name__)

SMPL_NAMES = SMPL_JOINT_NAMES  # (24,) SMPL joint names, file order
SMPL_PARENTS_DEFAULT = SMPL_PARENTS  # (24,) int64, read-only; for models without ``parents``

#: SMPL joint -> the CMU ASF bone whose world rotation drives it.
#: Spine: SMPL spine1/2/3 <- lowerback/upperback/thorax, neck <- lowerneck, head <- head
#: (upperneck folded into the head's relative rotation); hands: wrist <- lhand, hand <-
#: lfingers (thumbs and the lwrist forearm-twist bone are not separate SMPL joints; the forearm
#: twist shows at the SMPL wrist). Measured in bench/convert.py section 3 over the five shared
#: trials: of the candidates this map puts the head nearest its capture point (85 mm; with
#: neck <- upperneck 92 mm) with the head facing where the captured head faces (head <-
#: upperneck: 5.6 degrees off), and keeps the shoulders on the capture (17 mm; a
#: shifted spine map: 33 mm); wrist <- lwrist instead would put the palm 22.7 degrees off
#: (4.3 here).
CMU_JOINT_MAP: dict[str, str] = {
    "pelvis": "root",
    "left_hip": "lfemur",
    "right_hip": "rfemur",
    "spine1": "lowerback",
    "left_knee": "ltibia",
    "right_knee": "rtibia",
    "spine2": "upperback",
    "left_ankle": "lfoot",
    "right_ankle": "rfoot",
    "spine3": "thorax",
    "left_foot": "ltoes",
    "right_foot": "rtoes",
    "neck": "lowerneck",
    "left_collar": "lclavicle",
    "right_collar": "rclavicle",
    "head": "head",
    "left_shoulder": "lhumerus",
    "right_shoulder": "rhumerus",
    "left_elbow": "lradius",
    "right_elbow": "rradius",
    "left_wrist": "lhand",
    "right_wrist": "rhand",
    "left_hand": "lfingers",
    "right_hand": "rfingers",
}

#: SMPL joint -> (ASF bone, fraction along it): where on the capture each SMPL joint sits. Used
#: by the shape fit (segment lengths), the pelvis offset and :func:`fidelity` (position errors);
#: independent of which bone drives the joint's rotation, so rotation maps can be compared.
#: Most SMPL joints sit where their bone starts; SMPL's spine3, neck, head and collars sit
#: partway along the ASF thorax, upperneck, head and clavicle (rest heights: SMPL spine3 ~0.30 m
#: above the pelvis, ASF thorax spans 0.25-0.375 m; SMPL collars sit ~8 cm off the midline,
#: half way along the clavicle).
CMU_JOINT_POSITIONS: dict[str, tuple[str, float]] = {
    "pelvis": ("root", 0.0),
    "left_hip": ("lfemur", 0.0),
    "right_hip": ("rfemur", 0.0),
    "spine1": ("upperback", 0.0),
    "left_knee": ("ltibia", 0.0),
    "right_knee": ("rtibia", 0.0),
    "spine2": ("thorax", 0.0),
    "left_ankle": ("lfoot", 0.0),
    "right_ankle": ("rfoot", 0.0),
    "spine3": ("thorax", 0.5),
    "left_foot": ("ltoes", 0.0),
    "right_foot": ("rtoes", 0.0),
    "neck": ("upperneck", 0.5),
    "left_collar": ("lclavicle", 0.5),
    "right_collar": ("rclavicle", 0.5),
    "head": ("head", 0.5),
    "left_shoulder": ("lhumerus", 0.0),
    "right_shoulder": ("rhumerus", 0.0),
    "left_elbow": ("lradius", 0.0),
    "right_elbow": ("rradius", 0.0),
    "left_wrist": ("lhand", 0.0),
    "right_wrist": ("rhand", 0.0),
    "left_hand": ("lfingers", 0.0),
    "right_hand": ("rfingers", 0.0),
}

#: Candidate spine/neck/head maps measured by bench/convert.py (the first is the default).
SPINE_CANDIDATES: dict[str, dict[str, str]] = {
    "neck<-lowerneck, head<-head": {"spine1": "lowerback", "spine2": "upperback", "spine3": "thorax", "neck": "lowerneck", "head": "head"},
    "neck<-upperneck, head<-head": {"spine1": "lowerback", "spine2": "upperback", "spine3": "thorax", "neck": "upperneck", "head": "head"},
    "neck<-lowerneck, head<-upperneck (seed)": {"spine1": "lowerback", "spine2": "upperback", "spine3": "thorax", "neck": "lowerneck", "head": "upperneck"},
    "shifted: spine1<-upperback ... head<-head": {"spine1": "upperback", "spine2": "thorax", "spine3": "lowerneck", "neck": "upperneck", "head": "head"},
}  # fmt: skip

#: Candidate hand maps measured by bench/convert.py (the first is the default).
HAND_CANDIDATES: dict[str, dict[str, str]] = {
    "wrist<-hand, hand<-fingers": {"left_wrist": "lhand", "right_wrist": "rhand", "left_hand": "lfingers", "right_hand": "rfingers"},
    "wrist<-wrist, hand<-hand": {"left_wrist": "lwrist", "right_wrist": "rwrist", "left_hand": "lhand", "right_hand": "rhand"},
    "wrist<-hand, hand<-thumb": {"left_wrist": "lhand", "right_wrist": "rhand", "left_hand": "lthumb", "right_hand": "rthumb"},
}  # fmt: skip

#: SMPL flexion axes (rest pose, world) of hinge-like joints. For these joints (and their parent
#: limb, so that the hinge sees no twist) ``align_R`` maps this axis onto the ASF bone's first
#: local axis ``C_b[:, 0]`` (Acclaim ``rx``). Knee: +x moves the shin back; left elbow: -y moves
#: the forearm forward (right elbow: +y).
CMU_HINGES: dict[str, tuple[float, float, float]] = {
    "left_hip": (1.0, 0.0, 0.0),
    "right_hip": (1.0, 0.0, 0.0),
    "left_knee": (1.0, 0.0, 0.0),
    "right_knee": (1.0, 0.0, 0.0),
    "left_ankle": (1.0, 0.0, 0.0),
    "right_ankle": (1.0, 0.0, 0.0),
    "left_shoulder": (0.0, -1.0, 0.0),
    "left_elbow": (0.0, -1.0, 0.0),
    "right_shoulder": (0.0, 1.0, 0.0),
    "right_elbow": (0.0, 1.0, 0.0),
}

#: SMPL bones (joint names) whose direction errors make the limb figure of :class:`FidelityReport`.
LIMB_JOINTS: tuple[str, ...] = (
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
)  # fmt: skip

#: Joints whose captured positions set the pelvis offset (legs: keeps the feet on the floor).
OFFSET_JOINTS: tuple[str, ...] = (
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    "left_foot", "right_foot",
)  # fmt: skip

#: Torso joints whose alignment aims at the capture points of their children (see
#: :meth:`Imitator.align_rotmats`); limbs keep exact bone directions.
AIM_JOINTS: tuple[str, ...] = ("spine1", "spine3", "left_collar", "right_collar")

#: Largest turn (degrees) an aimed joint may take away from its own rest orientation.
AIM_LIMIT_DEG: dict[str, float] = {"spine1": 15.0, "spine3": 15.0}

#: Joints that take their parent's alignment (short SMPL segments: spine2, neck).
INHERIT_JOINTS: tuple[str, ...] = ("spine2", "neck")

#: Largest angle (degrees) between a bone's rest direction and its T-pose direction carried by
#: its parent's rest frame for a rest that is no T-pose to count as the T-pose's at that bone
#: (an A-pose's legs, spine and head; not its arms). Rigs' T-poses differ from the ideal by
#: this much (CMU's thighs splay 20 degrees, its neck leans 12); their arms are level, so an
#: arm bone more than :data:`REST_CARRY_ARM_DEG` off is lowered (a 20-degree A-pose).
REST_CARRY_DEG = 30.0
REST_CARRY_ARM_DEG = 10.0
_ARM_JOINTS = tuple(
    f"{side}_{j}" for side in ("left", "right") for j in ("shoulder", "elbow", "wrist", "hand")
)

#: Joints whose T-pose frame is always turned onto their bone in a rest that is no T-pose,
#: unrolled (its up in the plane of the bone and the body's up): a rest taken from a motion
#: frame has the feet at any pitch, and the toes of a T-pose point forward whatever the rig
REST_AIMED: tuple[str, ...] = ("left_foot", "right_foot")

#: Bone directions of the ideal T-pose (SMPL's frame: +y up, +x the body's left, +z forward),
#: where a rest that is no T-pose is turned onto its bones: legs down, torso and head up, toes
#: forward, collars and arms sideways; other joints: SMPL's own rest directions.
T_POSE_DIRS: dict[str, tuple[float, float, float]] = {
    **dict.fromkeys(("left_hip", "right_hip", "left_knee", "right_knee"), (0.0, -1.0, 0.0)),
    **dict.fromkeys(("spine1", "spine2", "spine3", "neck", "head"), (0.0, 1.0, 0.0)),
    **dict.fromkeys(("left_foot", "right_foot"), (0.0, 0.0, 1.0)),
    **{f"{side}_{j}": (sign, 0.0, 0.0) for side, sign in (("left", 1.0), ("right", -1.0))
       for j in ("collar", "shoulder", "elbow", "wrist", "hand")},
}  # fmt: skip

#: Largest |beta| the shape fit may use.
BETA_LIMIT = 3.0

#: Joints with several children: the child whose segment is "the" bone of the joint (the
#: SMPL+H / SMPL-X wrist: the middle finger's base, where SMPL's hand joint points).
_PRIMARY_CHILD = {
    "pelvis": "spine1",
    "spine3": "neck",
    "left_wrist": "left_middle1",
    "right_wrist": "right_middle1",
}

#: how the imitator poses the fingers of SMPL+H and SMPL-X: ``auto`` the captured fingers
#: where the capture has a chain of at least two joints for the finger, the mean hand where it
#: does not; ``capture`` every captured finger (CMU's one-bone fingers and thumbs included);
#: the model's mean hand; flat
HAND_POSES: tuple[str, ...] = ("auto", "capture", "mean", "flat")


# --------------------------------------------------------------------------------------------
# Pure functions
# --------------------------------------------------------------------------------------------


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 1e-12, n, 1.0)


def _frame(direction: NDArray[np.float64], ref: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """(3, 3) orthonormal frame [d, u, d x u] with u = ref made perpendicular to d; None if degenerate."""
    d = _unit(np.asarray(direction, np.float64))
    r = np.asarray(ref, np.float64)
    u = r - np.dot(r, d) * d
    if float(np.linalg.norm(u)) < 0.2 * max(float(np.linalg.norm(r)), 1e-12):
        return None
    u = _unit(u)
    return np.stack([d, u, np.cross(d, u)], axis=1)


def _fallback_ref(direction: NDArray[np.float64]) -> NDArray[np.float64]:
    """The world axis most perpendicular to ``direction``."""
    return np.eye(3)[int(np.argmin(np.abs(_unit(direction))))]


def align_frames(
    smpl_dir: ArrayLike,
    asf_dir: ArrayLike,
    smpl_ref: ArrayLike | None = None,
    asf_ref: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """(3, 3) rotation A with ``A @ smpl_dir ~ asf_dir`` (exactly, as directions) and the twist fixed.

    The twist about the bone is fixed by taking ``smpl_ref`` (made perpendicular to the SMPL
    direction) onto ``asf_ref`` (made perpendicular to the ASF direction). Without references
    (or when one is nearly parallel to its bone) A is the smallest rotation between the two
    directions, which depends on nothing but them (a world axis chosen by the directions'
    smallest components would be chosen by float noise on bones along an axis); directions
    more than a quarter turn apart share the world axis most perpendicular to them instead.
    """
    ds = np.asarray(smpl_dir, np.float64)
    da = np.asarray(asf_dir, np.float64)
    if np.linalg.norm(ds) < 1e-9 or np.linalg.norm(da) < 1e-9:
        return np.eye(3)
    Fs = _frame(ds, np.asarray(smpl_ref, np.float64)) if smpl_ref is not None else None
    Fa = _frame(da, np.asarray(asf_ref, np.float64)) if asf_ref is not None else None
    if Fs is None or Fa is None:
        if np.dot(ds, da) >= 0.0:
            return rotation_between(ds, da)
        # more than a quarter turn apart (a bone the rig points elsewhere): the smallest
        # rotation turns about an axis the two directions barely fix; keep a world axis instead
        ref = _fallback_ref(da)
        if abs(np.dot(_unit(ds), ref)) > 0.95:
            ref = _fallback_ref(ds)
        Fs, Fa = _frame(ds, ref), _frame(da, ref)
        if Fs is None or Fa is None:  # pragma: no cover - needs a pathological pair
            return rotation_between(ds, da)
    return Fa @ Fs.T


def _kabsch(src: NDArray[np.float64], dst: NDArray[np.float64]) -> NDArray[np.float64]:
    """(3, 3) rotation R minimising sum |R src_i - dst_i|^2 (src, dst : (K, 3), K >= 2)."""
    H = src.T @ dst  # (3, 3)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    return Vt.T @ np.diag([1.0, 1.0, d]) @ U.T


def smpl_joints(
    model, pose: ArrayLike, betas: ArrayLike | None = None, trans: ArrayLike | None = None
) -> NDArray[np.float64]:
    """(F, J, 3) posed joint positions (metres) of any family's body, without skinning any vertex.

    Same joints as ``model.forward(pose, betas, trans).joints`` (the kinematic chain of the rest
    joints ``model.rest_joints(betas)``), but cheap enough for long trials.
    pose : (F, J, 3) rotvecs or (F, 3J); trans : (F, 3) or None.
    """
    pose = np.asarray(pose, np.float64)
    pose = pose.reshape(pose.shape[0], -1, 3)
    parents = np.asarray(model.parents)
    J = np.asarray(model.rest_joints(None if betas is None else np.asarray(betas)), np.float64)
    glob = compose_chain(rotvecs_to_rotmats(pose), parents)  # (F, 24, 3, 3)
    pos = chain_positions(glob, offsets_from_positions(J, parents), parents)  # (F, 24, 3)
    if trans is not None:
        pos = pos + np.asarray(trans, np.float64)[:, None, :]
    return pos


def fit_betas(
    rest_joints0: NDArray[np.float64],
    joint_shapedirs: NDArray[np.float64],
    segments: Sequence[tuple[int, int]],
    targets: ArrayLike,
    *,
    weights: ArrayLike | None = None,
    reg: float = 1e-5,
    limit: float = BETA_LIMIT,
    iterations: int = 4,
) -> NDArray[np.float64]:
    """Betas whose rest-joint segment lengths match ``targets`` (regularised, bounded least squares).

    rest_joints0 : (J, 3) joints at beta = 0; joint_shapedirs : (J, 3, B) (J is linear in beta);
    segments : (i, j) joint index pairs; targets : (S,) metres; weights : (S,) or None.
    Minimises sum_s w_s (|J_i(b) - J_j(b)| - L_s)^2 + reg |b|^2 subject to |b_m| <= limit, by
    Gauss-Newton on the lengths (each step a ridge least squares; if a bound is hit, the exact
    bounded solution by scipy lsq_linear, method "bvls"; with more betas than segments, as
    SMPL-X's 300, both in the segments' space: :func:`bounded_ridge`).
    Returns (B,) float64.
    """
    from scipy.optimize import lsq_linear  # type: ignore[import-untyped]

    J0 = np.asarray(rest_joints0, np.float64)
    S = np.asarray(joint_shapedirs, np.float64)
    B = S.shape[-1]
    seg = np.asarray(segments, dtype=np.int64).reshape(-1, 2)
    L = np.asarray(targets, np.float64)
    w = np.sqrt(np.ones(len(L)) if weights is None else np.asarray(weights, np.float64))
    dJ0 = J0[seg[:, 0]] - J0[seg[:, 1]]  # (S, 3)
    dS = S[seg[:, 0]] - S[seg[:, 1]]  # (S, 3, B)
    beta = np.zeros(B)
    sreg = np.sqrt(reg) * np.eye(B)
    for _ in range(iterations):
        d = dJ0 + dS @ beta  # (S, 3) current segment vectors
        u = _unit(d)  # (S, 3)
        # |d(b)| ~ u . (dJ0 + dS b): linear in b
        A = np.einsum("si,sib->sb", u, dS) * w[:, None]  # (S, B)
        y = (L - np.einsum("si,si->s", u, dJ0)) * w  # (S,)
        if B > len(L):  # wide (SMPL-X's 300 betas): solved in the segments' space
            x = bounded_ridge(A, y, reg, limit, x0=beta)  # from the last step's bounds
        else:
            M, rhs = np.vstack([A, sreg]), np.concatenate([y, np.zeros(B)])
            x = np.linalg.lstsq(M, rhs, rcond=None)[0]  # unconstrained ridge solution
            if np.abs(x).max() > limit:  # bounds active: exact bounded least squares
                x = lsq_linear(M, rhs, bounds=(-limit, limit), method="bvls").x
        step = x - beta
        beta = x
        if np.max(np.abs(step)) < 1e-6:
            break
    return beta


def _ridge(A: NDArray[np.float64], y: NDArray[np.float64], reg: float) -> NDArray[np.float64]:
    """argmin |A x - y|^2 + reg |x|^2 for a wide A (S, B), S <= B: ``A^T (A A^T + reg I)^-1 y``."""
    return A.T @ np.linalg.solve(A @ A.T + reg * np.eye(A.shape[0]), y)


def bounded_ridge(
    A: ArrayLike,
    y: ArrayLike,
    reg: float,
    limit: float,
    *,
    x0: ArrayLike | None = None,
    max_steps: int | None = None,
) -> NDArray[np.float64]:
    """argmin |A x - y|^2 + reg |x|^2 subject to |x_m| <= limit, exactly, for a wide A (S, B).

    An active-set method (the bounded variant of Lawson and Hanson's, as BVLS): from x = 0
    (or ``x0``, clipped, its entries at a bound fixed there: a warm start), solve for the free
    variables with the bound ones fixed, step towards that solution as far as the bounds allow
    and fix the variable that reaches one; when the free solution is feasible, free the bound
    variable whose gradient points most inwards, until none does (the KKT conditions). Each solve works in the S-dimensional space of the rows
    (:func:`_ridge`), so 300 betas and 20 segments cost 20 x 20 systems, not 320 x 300 ones.
    Falls back to scipy's ``lsq_linear(method="bvls")`` after ``max_steps`` (default 4 B)
    steps. Returns (B,) float64.
    """
    A = np.asarray(A, np.float64)
    y = np.asarray(y, np.float64)
    B = A.shape[1]
    x = np.zeros(B) if x0 is None else np.clip(np.asarray(x0, np.float64), -limit, limit)
    free = np.abs(x) < limit
    tol = 1e-12 * max(1.0, float(np.abs(A).max()) ** 2 * limit)
    for _ in range(max_steps or 4 * B):
        z = x.copy()
        if free.any():
            z[free] = _ridge(A[:, free], y - A[:, ~free] @ x[~free], reg)
        over = free & (np.abs(z) > limit)
        if over.any():  # step towards z as far as the bounds allow, fix who gets there first
            idx = np.flatnonzero(over)
            bound = np.sign(z[idx]) * limit
            t = (bound - x[idx]) / (z[idx] - x[idx])
            k = int(np.argmin(t))
            x[free] += t[k] * (z[free] - x[free])
            x[idx[k]] = bound[k]
            free[idx[k]] = False
            continue
        x = z
        grad = A.T @ (A @ x - y) + reg * x  # half the gradient
        push = np.where(free, 0.0, grad * np.sign(x))  # > 0: moving inwards lowers the cost
        k = int(np.argmax(push))
        if push[k] <= tol:
            return x
        free[k] = True
    from scipy.optimize import lsq_linear  # type: ignore[import-untyped]

    M = np.vstack([A, np.sqrt(reg) * np.eye(B)])
    return lsq_linear(M, np.concatenate([y, np.zeros(B)]), bounds=(-limit, limit), method="bvls").x


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def load(
    asf: str | os.PathLike[str],
    amc: str | os.PathLike[str] | None = None,
    *,
    scale: float | None = None,
    fps: float | None = None,
    take: str | None = None,
):
    """Read a skeleton and a motion: ``smplmocap.load("07.asf", "07_05.amc") -> Motion``, or
    one BVH or FBX file: ``smplmocap.load("walk.bvh")``, ``smplmocap.load("walk.fbx")``
    (``take``: the FBX animation stack, by name; an ASF alone: its rest pose).

    The returned :class:`smplmocap.asf_amc.Motion` carries its ``.skeleton`` and capture rate
    ``.fps`` (default CMU's 120). See :func:`smplmocap.pipeline.read_motion`.
    """
    from .pipeline import read_motion

    return read_motion(asf, amc, scale=scale, fps=fps, take=take)


# --------------------------------------------------------------------------------------------
# The imitator
# --------------------------------------------------------------------------------------------


class Imitator:
    """Retargets motions of one Acclaim skeleton onto one SMPL body model.

    skeleton : ``asf_amc.Skeleton``; model : ``smpl_model.SMPLModel`` of any family (SMPL,
        SMPL+H, SMPL-X: see the module docstring, step 6);
    joint_map : SMPL joint name -> ASF bone name (default :data:`CMU_JOINT_MAP`); SMPL joints
        left out keep a zero relative rotation. hinges : SMPL joint -> SMPL flexion axis
        (default :data:`CMU_HINGES`); scale : metres per ASF length unit (default the skeleton's).
        hinge_frame : where the capture's flexion axis is: ``"axes"`` its bone's first axis
        (Acclaim ``C_b[:, 0]``); ``"world"`` the SMPL hinge axis itself (a rest pose in SMPL's
        own frame); ``"motion"`` measured from the motion by :func:`capture_hinge_axes` (BVH,
        whose joints have no axes), the SMPL axis where the motion does not show it.
        rest_is_t_pose : False for a capture whose rest pose is not SMPL's T-pose (an A-pose,
        arms down, a BVH rebased on a standing frame, bones along their local axes): every
        bone is aligned through its T-pose frame as seen in that rest (:meth:`rest_frames`),
        with what the rest cannot tell taken from the motion (:func:`capture_hinge_axes`,
        :func:`capture_rest_statistics`).
        hands : the fingers of SMPL+H / SMPL-X: ``"auto"`` (captured fingers where the capture
        has them, else the mean hand), ``"capture"``, ``"mean"`` (the model's mean hand) or
        ``"flat"`` (see :data:`HAND_POSES`, :mod:`smplmocap.fingers`).
        finger_map : SMPL+H finger joint (``left_index1`` ...) -> capture bone name, or None to
        leave that finger to the mean / flat hand: overrides of the detected finger chains.
    Raises :class:`RetargetError` when the skeleton lacks bones the map needs.
    """

    def __init__(
        self,
        skeleton,
        model,
        *,
        joint_map: Mapping[str, str] = CMU_JOINT_MAP,
        hinges: Mapping[str, Sequence[float]] | None = None,
        joint_positions: Mapping[str, tuple[str, float]] | None = None,
        aim: Sequence[str] | None = None,
        orient: Sequence[str] | None = None,
        aim_limit: Mapping[str, float] | None = None,
        inherit: Sequence[str] | None = None,
        scale: float | None = None,
        hinge_frame: str = "axes",
        rest_is_t_pose: bool = True,
        hands: str = "auto",
        finger_map: Mapping[str, str | None] | None = None,
    ) -> None:
        self.skeleton = skeleton
        self.model = model
        if hands not in HAND_POSES:
            raise ValueError(f"hands must be one of {', '.join(HAND_POSES)}, got {hands!r}")
        self.hands = hands
        #: the map as given (SMPL joint names), recorded in the result
        self.joint_map = dict(joint_map)
        self.hinges = dict(CMU_HINGES if hinges is None else hinges)
        self.aim = tuple(AIM_JOINTS if aim is None else aim)
        self.orient = tuple(orient or ())
        self.aim_limit = dict(AIM_LIMIT_DEG if aim_limit is None else aim_limit)
        self.inherit = tuple(INHERIT_JOINTS if inherit is None else inherit)
        self.scale = float(skeleton.scale if scale is None else scale)
        if hinge_frame not in ("axes", "world", "motion"):
            raise ValueError(
                f"hinge_frame must be 'axes', 'world' or 'motion', got {hinge_frame!r}"
            )
        self.hinge_frame = hinge_frame
        self.rest_is_t_pose = bool(rest_is_t_pose)
        #: SMPL joint -> the capture's flexion axis (rest frame), set from the motion
        #: (``hinge_frame="motion"``, in :meth:`retarget_fk`)
        self.capture_hinges: dict[str, NDArray[np.float64]] = {}
        #: what a rest that is no T-pose needs from the motion (set in :meth:`retarget_fk`):
        #: ``"up"`` and ``"left"`` the world's up and the hips' line seen from the root,
        #: ``"rel"`` SMPL joint -> its bone's mean rotation from its parent's frame (see
        #: :func:`capture_rest_statistics`)
        self.capture_motion: dict = {}
        #: the body's member of the SMPL family (its joints: 24, 52 or 55)
        self.family = _model_family(model)
        names = list(self.family.joint_names)
        self.joint_names = names
        self.parents = np.asarray(getattr(model, "parents", SMPL_PARENTS_DEFAULT), dtype=np.int64)
        from .joint_map import for_family

        #: the map onto this body's joints (SMPL+H / SMPL-X: without SMPL's two hand joints)
        self.body_joint_map = for_family(self.joint_map, names)
        bone_names = [b.name for b in skeleton.bones]
        missing = sorted({b for b in self.body_joint_map.values() if b not in bone_names})
        if missing:
            where = getattr(skeleton, "path", None) or getattr(skeleton, "name", "skeleton")
            needed = ", ".join(f"{k}<-{v}" for k, v in self.body_joint_map.items() if v in missing)
            raise RetargetError(
                f"{where}: skeleton lacks bones the joint map needs: {', '.join(missing)} "
                f"(for SMPL {needed}); its bones are {', '.join(bone_names[1:])}. Pass "
                f"joint_map= (SMPL joint -> ASF bone name, see smplmocap.CMU_JOINT_MAP) to map "
                f"this skeleton."
            )
        #: SMPL joint index -> ASF bone index, for mapped joints
        self.bone_of = {names.index(k): bone_names.index(v) for k, v in self.body_joint_map.items()}
        from .asf_amc import rest_positions

        # where each mapped SMPL joint sits on the capture: (bone index, fraction along it)
        jp = dict(CMU_JOINT_POSITIONS if joint_positions is None else joint_positions)
        self.point_of: dict[int, tuple[int, float]] = {}
        for k, b in self.bone_of.items():
            bone_name, frac = jp.get(names[k], (None, 0.0))
            if bone_name in bone_names:
                self.point_of[k] = (bone_names.index(bone_name), float(frac))
            else:
                self.point_of[k] = (b, 0.0)
        self._rest_ends = rest_positions(skeleton, scale=self.scale)  # (B, 3) far ends
        self._children = {
            k: [c for c in range(len(names)) if self.parents[c] == k] for k in range(len(names))
        }
        #: joint -> the child its bone points at, or None for a leaf of the body (the SMPL-X
        #: head is one: its jaw and eyes are no bone of the capture's)
        self._bone_child = {k: _bone_child(names, self._children[k], k) for k in range(len(names))}
        # CAPTURED FINGERS, part 1 of 2 (port note: format-neutral, smplmocap.fingers works on
        # point names / parents / rest positions; on the refactored core pass the Capture's
        # joints and its wrist joints instead of _finger_points' Acclaim bone starts)
        #: (side, finger) -> FingerChain the hands are posed from (empty: mean / flat hands)
        self.finger_chains: dict = {}
        self.hand_chains = None
        if self.family.name != "smpl" and hands in ("auto", "capture"):
            # finger_map: model finger joint -> capture bone (or None), from --joint-map
            self.hand_chains = skeleton_fingers(skeleton, self.body_joint_map, finger_map)
            self.finger_chains = self.hand_chains.usable(
                2 if hands == "auto" else 1, use_shared=hands == "capture"
            )
        #: what the hands got: "capture", "capture+mean" (some fingers captured), "mean", "flat"
        self.hands_used = _hands_used(hands, self.family.name, self.finger_chains)

    def points(self, ends: NDArray[np.float64]) -> NDArray[np.float64]:
        """(..., 24, 3) capture position of every mapped SMPL joint from bone far ends (..., B, 3).

        Point of joint k = start + fraction * (end - start) of its bone (see CMU_JOINT_POSITIONS);
        unmapped joints get NaN.
        """
        ends = np.asarray(ends, np.float64)
        sp = np.asarray(self.skeleton.parents)
        out = np.full(ends.shape[:-2] + (len(self.joint_names), 3), np.nan)
        for k, (b, frac) in self.point_of.items():
            end = ends[..., b, :]
            start = end if b == 0 else ends[..., sp[b], :]
            out[..., k, :] = start + frac * (end - start)
        return out

    # ---------------------------------------------------------------------------------- shape
    def segments(self) -> tuple[list[tuple[int, int]], NDArray[np.float64]]:
        """Segments the shape fit matches: SMPL joint pairs and their ASF rest lengths (metres).

        Each mapped SMPL joint with a mapped parent gives the rest distance between the two
        capture points (CMU_JOINT_POSITIONS), except segments touching the pelvis, the collars or
        the hands (the ASF root sits behind the hips, the clavicles start at the midline, CMU
        hands are short marker segments); the hip width and the shoulder width are added.
        """
        names = self.joint_names
        pairs: list[tuple[int, int]] = []
        for k in self.bone_of:
            p = int(self.parents[k])
            if p < 0 or p not in self.bone_of:
                continue
            if {names[p], names[k]} & {
                "pelvis",
                "left_collar",
                "right_collar",
                "left_hand",
                "right_hand",
            }:
                continue
            pairs.append((k, p))
        for a, c in (("left_hip", "right_hip"), ("left_shoulder", "right_shoulder")):
            if (
                a in names
                and c in names
                and names.index(a) in self.bone_of
                and names.index(c) in self.bone_of
            ):
                pairs.append((names.index(a), names.index(c)))
        P = self.points(self._rest_ends)  # (24, 3)
        L = np.array([np.linalg.norm(P[i] - P[j]) for i, j in pairs])
        keep = L > 1e-6
        return [pr for pr, k in zip(pairs, keep) if k], L[keep]

    def fit_betas(self, *, limit: float = BETA_LIMIT, reg: float = 1e-5) -> NDArray[np.float64]:
        """(num_betas,) betas whose rest segment lengths match the skeleton's (see :func:`fit_betas`)."""
        pairs, L = self.segments()
        nb = int(self.model.num_betas)
        J0 = np.asarray(self.model.rest_joints(np.zeros(nb)), np.float64)
        S = np.asarray(self.model.joint_shapedirs, np.float64)[..., :nb]
        return fit_betas(J0, S, pairs, L, reg=reg, limit=limit)

    # ---------------------------------------------------------------------------------- alignment
    def rest_directions(self, betas: ArrayLike | None = None) -> NDArray[np.float64]:
        """(24, 3) SMPL rest bone direction of every joint: towards its primary child (leaves,
        which have none, get their parent's)."""
        names = self.joint_names
        nb = int(self.model.num_betas)
        b = np.zeros(nb) if betas is None else np.asarray(betas, np.float64)
        J = np.asarray(self.model.rest_joints(b), np.float64)
        dirs = np.zeros((len(names), 3))
        for k in range(len(names)):
            c = self._bone_child[k]
            dirs[k] = J[c] - J[k] if c is not None else J[k] - J[self.parents[k]]
        return dirs

    def align_rotmats(self, betas: ArrayLike | None = None) -> NDArray[np.float64]:
        """(24, 3, 3) ``align_R`` per SMPL joint: SMPL rest bone frame -> ASF rest bone frame.

        Root and leaves (toes, head, hands): identity, the orientation carries over.
        Limb joints (and every joint not in ``self.aim``): the SMPL bone direction goes exactly
        onto the ASF bone direction, twist fixed by the hinge (CMU_HINGES) or a world axis.
        Joints in ``self.aim`` (spine1, spine3, collars): SMPL's torso proportions differ
        from the subject's, so in the capture's rest pose each such SMPL bone is aimed from
        where the SMPL joint actually lands at its child's capture point (several children,
        like spine3 with the neck and both collars: the least-squares rotation, Kabsch), turned
        at most ``self.aim_limit[name]`` degrees. This puts the shoulders where the capture has
        them instead of carrying the offset down the arms. Joints in ``self.inherit`` (spine2,
        neck) take their parent's alignment; joints in ``self.orient`` keep the identity.

        A rest that is no T-pose (``rest_is_t_pose=False``): every "identity" and "world axis"
        above is replaced by the bone's T-pose frame as seen in that rest
        (:meth:`rest_frames`): the root's from its hips and the up axis, every other bone's
        carried from its parent's and turned onto the bone where the rest differs from the
        T-pose; hinges keep the measured axis, or the carried SMPL axis when the limb never
        bends. A rest that is no standing body is not aimed at.
        """
        names = self.joint_names
        nb = int(self.model.num_betas)
        beta = np.zeros(nb) if betas is None else np.asarray(betas, np.float64)
        dirs = self.rest_directions(beta)
        A = np.broadcast_to(np.eye(3), (len(names), 3, 3)).copy()
        Q = A.copy() if self.rest_is_t_pose else self.rest_frames(dirs)
        if not self.rest_is_t_pose:
            A[0] = Q[0]
        bones = self.skeleton.bones
        for k, b in sorted(self.bone_of.items()):
            bone = bones[b]
            if b == 0 or bone.length <= 0 or names[k] in self.orient:
                continue
            if self._bone_child[k] is None:
                # leaves (toes, head, hands: no SMPL child to point at): both T-poses share the
                # world frame (facing +z, palms down), so the orientation carries over
                A[k] = Q[k]
                continue
            hinge = self.hinges.get(names[k])
            if hinge is not None:
                h = np.asarray(hinge, np.float64)
                # Acclaim: the bone's rx axis is its flexion axis; a BVH joint's is measured
                # from the motion (a limb that never bends: SMPL's axis carried into the rest)
                if self.hinge_frame == "axes":
                    ref = bone.C[:, 0]
                    # the rx axis is the hinge's line, either way along it (endorphin's left
                    # limbs point theirs to -x): the sign nearer the SMPL axis, or the SMPL knee
                    # would be turned half a turn about its shin
                    if float(np.dot(ref, Q[k] @ h)) < 0.0:
                        ref = -ref
                else:
                    ref = self.capture_hinges.get(names[k], Q[k] @ h)
                A[k] = align_frames(dirs[k], bone.direction, h, ref)
            else:
                # the smallest turn in the bone's T-pose frame (for a T-pose rest, in the world)
                A[k] = Q[k] @ align_frames(dirs[k], Q[k].T @ np.asarray(bone.direction, np.float64))
        standing = self.rest_is_t_pose or self._rest_stands()
        aim = [
            k for k in range(len(names)) if names[k] in self.aim and k in self.bone_of and standing
        ]
        if not aim and not self.inherit:
            return A
        # capture rest pose: every W_b = I, so G_k = A_k; SMPL rest-posed joints X (24, 3)
        J = np.asarray(self.model.rest_joints(beta), np.float64)  # (24, 3)
        P = self.points(self._rest_ends)  # (24, 3) capture points
        offsets = offsets_from_positions(J, self.parents)  # (24, 3)
        X = chain_positions(A[None], offsets, self.parents)[0]  # (24, 3), pelvis at J_0
        legs = [
            names.index(n) for n in OFFSET_JOINTS if n in names and names.index(n) in self.bone_of
        ]
        X0 = P[0] + (np.mean(P[legs] - P[0] - (X[legs] - X[0]), axis=0) if legs else 0.0)
        X = X - X[0] + X0  # (24, 3) pelvis placed as retarget places it
        for k in range(len(names)):  # parents first (SMPL order)
            p = self.parents[k]
            if p >= 0:
                X[k] = X[p] + A[p] @ (J[k] - J[p])
            if names[k] in self.inherit and p >= 0:
                # a short SMPL segment moves with its parent's alignment (in T-pose frames)
                A[k] = Q[k] @ Q[p].T @ A[p]
                continue
            if k not in aim:
                continue
            kids = [c for c in self._children[k] if c in self.point_of]
            if not kids:
                continue
            src = np.stack([J[c] - J[k] for c in kids])  # (K, 3) SMPL rest offsets
            dst = np.stack([P[c] - X[k] for c in kids])  # (K, 3) towards the capture points
            R = align_frames(src[0], dst[0]) if len(kids) == 1 else _kabsch(src, dst)
            limit = self.aim_limit.get(names[k])
            if limit is not None:  # at most `limit` away from the joint's own T-pose orientation
                rv = rotmats_to_rotvecs(Q[k].T @ R)
                ang = float(np.linalg.norm(rv))
                if ang > np.radians(limit):
                    R = Q[k] @ rotvecs_to_rotmats(rv * (np.radians(limit) / ang))
            A[k] = R
        return A

    def rest_frames(self, dirs: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """(24, 3, 3) ``Q_k``: the T-pose frame of SMPL joint k's capture bone, in the rest frame.

        For a T-pose rest every ``Q_k`` is the identity; an A-pose's arms turn theirs.
        The root's: its left (the hips, right to left) and its up (the world's): at rest when
        the rest is a standing body, else seen from the root averaged over the motion
        (:func:`capture_rest_statistics`). Every other mapped joint, parents first, takes its
        parent's ``Q``; where its bone's rest direction is more than :data:`REST_CARRY_DEG`
        (arms: :data:`REST_CARRY_ARM_DEG`) from its T-pose direction (:data:`T_POSE_DIRS`, else SMPL's ``dirs``) carried by that
        ``Q``, ``Q`` is turned onto the bone by the smallest turn, so the twist carries over
        from the parent (at rest; in a rest that is no standing body, through the bone's mean
        rotation from its parent over the motion). :data:`REST_AIMED` joints are always turned
        onto their bone, unrolled, unless the bone only continues its parent's.
        """
        names = self.joint_names
        n = len(names)
        dirs = self.rest_directions() if dirs is None else dirs
        Q = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        standing = self._rest_stands()
        rel = {} if standing else self.capture_motion.get("rel", {})
        P = self.points(self._rest_ends)
        lh, rh = (names.index(s) if s in names else -1 for s in ("left_hip", "right_hip"))
        if lh in self.point_of and rh in self.point_of:
            if standing:
                left, up = P[lh] - P[rh], np.array([0.0, 1.0, 0.0])
            else:
                left, up = self.capture_motion.get("left"), self.capture_motion.get("up")
            if up is not None and left is not None:
                Q[0] = align_frames([1.0, 0.0, 0.0], left, [0.0, 1.0, 0.0], up)
        bones = self.skeleton.bones
        aimed = {names.index(j) for j in REST_AIMED if j in names}
        for k in range(1, n):  # parents first (SMPL order)
            p = int(self.parents[k])
            Q[k] = Q[p]
            b = self.bone_of.get(k)
            if b is None or bones[b].length <= 0:
                continue
            t = np.asarray(T_POSE_DIRS.get(names[k], dirs[k]), np.float64)
            d = np.asarray(bones[b].direction, np.float64)
            B = rel[k] @ Q[p] if k in rel else Q[p]  # the parent's T-pose frame, carried
            if k in aimed and not self._stub(k):  # onto the bone, unrolled: up stays the body's
                Q[k] = align_frames(t, d, [0.0, 1.0, 0.0], (Q[0] if standing else B)[:, 1])
            elif standing and _angles_deg(B @ t, d) <= (
                REST_CARRY_ARM_DEG if names[k] in _ARM_JOINTS else REST_CARRY_DEG
            ):
                Q[k] = B  # the rest is the T-pose's at this bone
            else:  # turned onto the bone by the smallest turn: the twist carries over
                Q[k] = rotation_between(B @ t, d) @ B
        return Q

    def _stub(self, k: int) -> bool:
        """Whether joint k's bone only continues its parent's (a BVH End Site some writers put
        along the incoming bone, bvhio's among them): its direction says nothing."""
        p = int(self.parents[k])
        if k not in self.bone_of or p not in self.bone_of:
            return False
        bones = self.skeleton.bones
        d, dp = bones[self.bone_of[k]].direction, bones[self.bone_of[p]].direction
        return bool(np.linalg.norm(dp) > 0 and _angles_deg(np.asarray(d), np.asarray(dp)) < 1.0)

    def _rest_stands(self) -> bool:
        """Whether the capture's rest is a standing body: thighs and shins point down."""
        names = self.joint_names
        legs = [
            names.index(n)
            for n in ("left_hip", "right_hip", "left_knee", "right_knee")
            if n in names
        ]
        down = [
            -float(self.skeleton.bones[self.bone_of[k]].direction[1])
            for k in legs
            if k in self.bone_of
        ]
        return bool(down) and min(down) > 0.7

    # ---------------------------------------------------------------------------------- motion
    def retarget(
        self,
        motion,
        *,
        fps: float | None = None,
        fit_shape: bool = True,
        betas: ArrayLike | None = None,
        fk=None,
    ) -> SMPLMotion:
        """SMPL parameters that move the body as ``motion`` moves the skeleton.

        motion : ``asf_amc.Motion`` of this skeleton (F frames).
        fps : the capture rate recorded in the result (default: ``motion.fps``).
        fk : the motion's ``FKResult`` at this imitator's scale, if already computed.
        fit_shape : fit betas to the skeleton's segment lengths (else zeros, or ``betas``).
        Returns :class:`SMPLMotion` with pose (F, J, 3) float32 continuous axis-angle,
        trans (F, 3) float32 metres (Y-up), betas (num_betas,), fps, gender, source names.
        """
        from .asf_amc import forward_kinematics

        if fk is None:
            fk = forward_kinematics(self.skeleton, motion, scale=self.scale)
        return self.retarget_fk(
            fk,
            fps=fps,
            fit_shape=fit_shape,
            betas=betas,
            source_asf=_name(getattr(self.skeleton, "path", None)),
            source_amc=_name(getattr(motion, "path", None)),
        )

    def retarget_fk(
        self,
        fk,
        *,
        fps: float | None = None,
        fit_shape: bool = True,
        betas: ArrayLike | None = None,
        source_asf: str | None = None,
        source_amc: str | None = None,
    ) -> SMPLMotion:
        """As :meth:`retarget`, from an ``FKResult`` (glob_rotmats (F, B, 3, 3), positions (F, B, 3));
        ``fps`` defaults to ``fk.fps``."""
        nb = int(self.model.num_betas)
        if betas is not None:
            beta = np.zeros(nb)
            bb = np.asarray(betas, np.float64).reshape(-1)[:nb]
            beta[: len(bb)] = bb
        elif fit_shape:
            beta = self.fit_betas()
        else:
            beta = np.zeros(nb)
        W = np.asarray(fk.glob_rotmats, np.float64)  # (F, B, 3, 3)
        F = W.shape[0]
        nj = len(self.joint_names)
        if self.hinge_frame == "motion":
            self.capture_hinges = capture_hinge_axes(self, W)
        if not self.rest_is_t_pose:
            self.capture_motion = capture_rest_statistics(self, W, fk.positions)
        A = self.align_rotmats(beta)  # (J, 3, 3)
        # the capture drives SMPL's 24 joints, or the 22 body joints of SMPL+H / SMPL-X (their
        # 0..21 are a tree of their own): fingers, jaw and eyes turn only as posed below
        nd = nj if self.family.name == "smpl" else NUM_BODY_JOINTS
        parents = self.parents[:nd]
        glob = np.empty((F, nd, 3, 3))  # (F, nd, 3, 3) G_k
        for k in range(nd):
            if k in self.bone_of:
                glob[:, k] = W[:, self.bone_of[k]] @ A[k]  # (F, 3, 3)  W_b align_R
            elif k == 0:
                glob[:, 0] = np.eye(3)
            else:
                glob[:, k] = glob[:, self.parents[k]]  # unmapped: no relative rotation
        rel = relative_from_global(glob, parents)  # (F, nd, 3, 3) R_k = G_parent^T G_k
        rotvecs = np.zeros((F, nj, 3))  # (F, J, 3): jaw and eyes neutral
        rotvecs[:, :nd] = continuous_rotvecs_from_rotmats(rel)
        self._pose_hands(rotvecs)
        if self.finger_chains:
            # CAPTURED FINGERS, part 2 of 2: after the body retarget, the captured fingers
            # replace the mean / flat hand (port: needs only the capture's world point
            # positions and rotations and the body's posed wrists, glob[:, 20:22])
            from .fingers import finger_rotvecs

            fp = _finger_points(self.skeleton, fk.positions, W)
            chains = {k: fp.remap(c) for k, c in self.finger_chains.items()}
            Jall = np.asarray(self.model.rest_joints(beta), np.float64)
            # the body's own skeleton (its BVH export): its finger rotations carry over as they are
            own = [k for k, c in chains.items() if "left_wrist" in self.orient
                   and c.names[: len(c.joints)] == tuple(f"{k[0]}_{k[1]}{i}" for i in (1, 2, 3))[: len(c.joints)]]  # fmt: skip
            rv, got, _ = finger_rotvecs(chains, fp.positions, fp.rotations, glob[:, 20:22],
                                        Jall, self.parents, self.joint_names, own=own)  # fmt: skip
            first = self.joint_names.index("left_index1")
            idx = np.flatnonzero(got)
            rotvecs[:, first + idx] = rv[:, idx]

        J = np.asarray(self.model.rest_joints(beta), np.float64)[:nd]  # (nd, 3)
        offsets = offsets_from_positions(J, parents)  # (nd, 3)
        rel_joints = chain_positions(glob, offsets, parents) - J[0]  # (F, nd, 3) pelvis at 0
        root_pos = np.asarray(fk.positions, np.float64)[:, 0]  # (F, 3)
        offset = self._root_offset(fk, glob[:, 0], rel_joints)  # (3,) in the root's frame
        pelvis = root_pos + glob[:, 0] @ offset  # (F, 3)
        trans = pelvis - J[0]  # (F, 3)
        m = self.model
        return SMPLMotion(
            pose=rotvecs.astype(np.float32),
            trans=trans.astype(np.float32),
            betas=beta.astype(np.float32),
            fps=float(fk.fps if fps is None else fps),
            gender=str(getattr(m, "gender", "neutral")),
            up="y",
            source_asf=source_asf,
            source_amc=source_amc,
            model_name=_model_name(m),
            rest_pelvis=J[0].astype(np.float32),
            extra={"root_offset": offset, "joint_map": dict(self.joint_map), "hands": self.hands_used,
                   "fingers": {f"{s}_{f}": c.names for (s, f), c in self.finger_chains.items()}},
        )

    def hand_pose(self) -> NDArray[np.float64] | None:
        """(30, 3) the finger joints' axis-angle (left hand's 15, then the right's) as
        :attr:`hands` asks: the model's mean hand (``"mean"``, as AMASS SMPL+H stores hands:
        full axis-angle with the mean added) or zeros (``"flat"``); None for SMPL (no fingers).
        A model file without a mean hand gets the flat hand, with a warning."""
        if self.family.name == "smpl":
            return None
        out = np.zeros((30, 3))
        mean = getattr(self.model, "hand_mean", None)
        wants_mean = self.hands == "mean" or (self.hands in ("auto", "capture") and len(self.finger_chains) < 10)
        if wants_mean and mean is None:
            log.warning("%s holds no mean hand pose (hands_meanl/r): the hands are flat",
                        _model_name(self.model))  # fmt: skip
        elif wants_mean:
            out[:] = np.concatenate([np.reshape(m, (15, 3)) for m in mean])
        return out

    def _pose_hands(self, rotvecs: NDArray[np.float64]) -> None:
        """Write :meth:`hand_pose` into the finger joints of ``rotvecs`` (F, J, 3), in place."""
        hands = self.hand_pose()
        if hands is None:
            return
        for side, part in zip(("left_hand", "right_hand"), (hands[:15], hands[15:]), strict=True):
            rotvecs[:, self.family.segment(side)] = part

    def _root_offset(
        self, fk, glob_root: NDArray[np.float64], rel_joints: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """(3,) pelvis offset in the root's frame putting the SMPL leg joints on the captured ones.

        Least squares over frames and OFFSET_JOINTS of |root + W_root o + rel_joint - P_asf|^2:
        o = mean of W_root^T (P_asf - root - rel_joint) (W_root orthonormal).
        """
        names = self.joint_names
        ks = [
            names.index(n) for n in OFFSET_JOINTS if n in names and names.index(n) in self.bone_of
        ]
        if not ks:
            return np.zeros(3)
        pos = np.asarray(fk.positions, np.float64)  # (F, B, 3) far ends
        target = self.points(pos)[:, ks]  # (F, K, 3)
        d = target - pos[:, None, 0] - rel_joints[:, ks]  # (F, K, 3)
        local = np.einsum("fji,fkj->fki", glob_root, d)  # (F, K, 3)  W_root^T d
        return local.reshape(-1, 3).mean(axis=0)

    def asf_joint_positions(self, fk) -> NDArray[np.float64]:
        """(F, 24, 3) metres: the captured position of each mapped SMPL joint (see :meth:`points`)."""
        return self.points(np.asarray(fk.positions, np.float64))

    def __repr__(self) -> str:
        return (
            f"Imitator(skeleton={getattr(self.skeleton, 'name', '?')}, model={_model_name(self.model)}, "
            f"mapped={len(self.bone_of)}/{len(self.joint_names)})"
        )


#: limb hinges measured from the motion: (SMPL joints that take the axis, the upper bone's
#: joint, the lower bone's joint); the knee's axis serves hip, knee and ankle (in CMU's ASF
#: femur, tibia and foot share their first axis), the elbow's shoulder and elbow
HINGE_CHAINS: tuple[tuple[tuple[str, ...], str, str], ...] = (
    (("left_hip", "left_knee", "left_ankle"), "left_hip", "left_knee"),
    (("right_hip", "right_knee", "right_ankle"), "right_hip", "right_knee"),
    (("left_shoulder", "left_elbow"), "left_shoulder", "left_elbow"),
    (("right_shoulder", "right_elbow"), "right_shoulder", "right_elbow"),
)

#: least flexion range (degrees, 5th to 95th percentile) for a hinge axis to be measured
HINGE_MIN_RANGE_DEG = 10.0


def capture_hinge_axes(
    imitator: Imitator, glob_rotmats: ArrayLike
) -> dict[str, NDArray[np.float64]]:
    """SMPL joint -> the capture's flexion axis of its limb, in the rest frame, from the motion.

    For knee and elbow the lower bone's direction, seen from the upper bone
    (``d = W_upper^T W_lower d_lower`` over frames), bends in the plane normal to
    ``d_upper x d``; the hinge axis is the axis nearest these normals (weighted by the bend:
    the top eigenvector of their scatter), signed so that bending turns positively about it
    (SMPL's convention: the knee bends back, the elbow forward). A limb whose joint
    bends less than :data:`HINGE_MIN_RANGE_DEG` gives no axis. The axis is the upper bone's; in
    a rest that is no standing body the others' are that axis seen from their own bone,
    averaged over frames.
    glob_rotmats : (F, B, 3, 3) the capture's bone world rotations.
    """
    W = np.asarray(glob_rotmats, np.float64)
    names = imitator.joint_names
    bones = imitator.skeleton.bones
    out: dict[str, NDArray[np.float64]] = {}
    stands = imitator.rest_is_t_pose or imitator._rest_stands()
    for joints, upper, lower in HINGE_CHAINS:
        ku, kl = names.index(upper), names.index(lower)
        if ku not in imitator.bone_of or kl not in imitator.bone_of:
            continue
        bu, bl = imitator.bone_of[ku], imitator.bone_of[kl]
        du = np.asarray(bones[bu].direction, np.float64)
        dl = np.asarray(bones[bl].direction, np.float64)
        if bones[bu].length <= 0 or bones[bl].length <= 0:
            continue
        rel = np.swapaxes(W[:, bu], -1, -2) @ W[:, bl]  # (F, 3, 3)
        d = rel @ dl  # (F, 3) lower bone direction in the upper bone's rest frame
        bend = _angles_deg(np.broadcast_to(du, d.shape), d)
        if d.shape[0] < 3 or np.percentile(bend, 95) - np.percentile(bend, 5) < HINGE_MIN_RANGE_DEG:
            continue
        # the axis nearest every frame's bending-plane normal du x d (weighted by the bend), which
        # for a hinge is the normal of the plane d sweeps; a joint that also turns sideways (a
        # carrying angle, three-channel elbows) keeps the plane it bends in, not a cone's axis
        normals = np.cross(np.broadcast_to(du, d.shape), d)  # (F, 3)
        axis = np.linalg.eigh(normals.T @ normals)[1][:, -1]
        if float(np.sum(normals @ axis)) < 0:
            axis = -axis
        world = W[:, bu] @ axis  # (F, 3) the hinge in the world
        for j in joints:
            kj = names.index(j)
            if kj == ku or kj not in imitator.bone_of or stands:
                out[j] = axis  # a standing rest bends the limb about the hinge: the same axis
            else:  # a rest that is no body: the hinge seen from the bone itself, on average
                own = np.einsum("fji,fj->i", W[:, imitator.bone_of[kj]], world)
                out[j] = _unit(own)
    return out


def capture_rest_statistics(
    imitator: Imitator, glob_rotmats: ArrayLike, positions: ArrayLike | None = None
) -> dict:
    """What the motion says about the rest frames where a rest pose says nothing.

    ``"up"``: (3,) the world's up axis seen from the root's rest frame, averaged over frames
    (a body stands upright on average); ``"left"``: (3,) the hips' line (right to left) seen
    from the root's rest frame, averaged (None without hips or ``positions``, (F, B, 3) the
    bones' far ends); ``"rel"``: SMPL joint index -> (3, 3) the rotation
    nearest the mean of ``W_b^T W_parent`` (from its SMPL parent's bone frame to its own).
    glob_rotmats : (F, B, 3, 3) the capture's bone world rotations.
    """
    W = np.asarray(glob_rotmats, np.float64)
    up = np.einsum("fji,j->fi", W[:, 0], np.array([0.0, 1.0, 0.0])).mean(axis=0)
    names = imitator.joint_names
    left = None
    if positions is not None and all(
        n in names and names.index(n) in imitator.point_of for n in ("left_hip", "right_hip")
    ):
        P = imitator.points(np.asarray(positions, np.float64))  # (F, 24, 3)
        hips = P[:, names.index("left_hip")] - P[:, names.index("right_hip")]
        left = _unit(np.einsum("fji,fj->i", W[:, 0], hips))
    rel: dict[int, NDArray[np.float64]] = {}
    for k, b in imitator.bone_of.items():
        p = int(imitator.parents[k])
        if p < 0 or p not in imitator.bone_of:
            continue
        M = np.mean(np.swapaxes(W[:, b], -1, -2) @ W[:, imitator.bone_of[p]], axis=0)
        U, _, Vt = np.linalg.svd(M)
        rel[k] = U @ np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0]) @ Vt
    return {"up": _unit(up), "left": left, "rel": rel}


def _model_family(model) -> BodyFamily:
    """The body's :class:`~smplmocap.families.BodyFamily`, from its joint count."""
    n = len(np.asarray(getattr(model, "parents", SMPL_PARENTS_DEFAULT)))
    family = family_by_joints(n)
    if family is None:
        raise RetargetError(
            f"the body model has {n} joints; the imitator drives SMPL (24), SMPL+H (52) or "
            "SMPL-X (55)"
        )
    return family


@dataclass(frozen=True, repr=False)
class _FingerPoints:
    """An Acclaim skeleton seen as the points :mod:`smplmocap.fingers` works on: one point per
    bone at its start (connector bones ``a->b`` folded away), plus ``<bone>_end`` at the far end
    of every leaf bone; each point's rotation is its bone's."""

    names: tuple[str, ...]
    parents: NDArray[np.int64]
    positions: NDArray[np.float64]  # (F, P, 3)
    rotations: NDArray[np.float64] | None  # (F, P, 3, 3)
    point_of: dict[int, int]  # bone index -> point index
    bone_names: tuple[str, ...]

    def remap(self, chain):
        """The chain (found on another _FingerPoints of the same skeleton) on these points."""
        return chain  # the same skeleton gives the same points in the same order


def _finger_points(skeleton, ends: ArrayLike, W: ArrayLike | None) -> _FingerPoints:
    ends = np.asarray(ends, np.float64)  # (F, B, 3) far ends
    bones = skeleton.bones
    sp = np.asarray(skeleton.parents, np.int64)
    kids = [[] for _ in bones]
    for b in range(1, len(bones)):
        kids[sp[b]].append(b)
    keep = [b for b in range(len(bones)) if "->" not in bones[b].name]
    point_of = {b: i for i, b in enumerate(keep)}
    names = [bones[b].name for b in keep]
    par, src_pos, src_rot = [], [], []
    for b in keep:
        a = int(sp[b])
        while a >= 0 and a not in point_of:
            a = int(sp[a])
        par.append(point_of.get(a, -1))
        src_pos.append(sp[b] if b != 0 else 0)
        src_rot.append(b)
    for b in keep:
        if not kids[b] and bones[b].length > 0:
            names.append(f"{bones[b].name}_end")
            par.append(point_of[b])
            src_pos.append(-1 - b)  # the bone's own far end
            src_rot.append(b)
    idx = np.array([s if s >= 0 else -1 - s for s in src_pos])
    pos = ends[:, idx]
    rot = None if W is None else np.asarray(W, np.float64)[:, np.array(src_rot)]
    return _FingerPoints(tuple(names), np.asarray(par, np.int64), pos, rot, point_of,
                         tuple(b.name for b in bones))  # fmt: skip


def skeleton_fingers(skeleton, joint_map: Mapping[str, str], finger_map=None):
    """:class:`smplmocap.fingers.HandChains` of an Acclaim skeleton (BVH and FBX captures
    included) whose body joint map is ``joint_map`` (its wrists bound the search)."""
    from .asf_amc import rest_positions
    from .fingers import detect_fingers

    fp = _finger_points(skeleton, rest_positions(skeleton)[None], None)
    names = [b.name for b in skeleton.bones]
    wrists = {s: fp.point_of[names.index(joint_map[f"{s}_wrist"])] for s in ("left", "right")
              if joint_map.get(f"{s}_wrist") in names}  # fmt: skip
    return detect_fingers(fp.names, fp.parents, fp.positions[0], wrists=wrists,
                          overrides=dict(finger_map or {}))  # fmt: skip


def _hands_used(hands: str, family: str, chains: Mapping) -> str | None:
    if family == "smpl":
        return hands if hands in ("mean", "flat") else "mean"
    if hands in ("mean", "flat"):
        return hands
    if not chains:
        return "mean"
    return "capture" if len(chains) == 10 else "capture+mean"


def _bone_child(names: Sequence[str], kids: Sequence[int], k: int) -> int | None:
    """The child joint ``k``'s bone points at (:data:`_PRIMARY_CHILD`, else its first child of
    SMPL's body tree), or None: a leaf of the body (toes, SMPL's hands, the SMPL-X head)."""
    primary = _PRIMARY_CHILD.get(names[k])
    if primary is not None and primary in names:
        return names.index(primary)
    body = [c for c in kids if names[c] in SMPL_NAMES]
    return body[0] if body else None


def _model_name(model) -> str:
    if getattr(model, "is_standin", False):
        return "standin"
    path = getattr(model, "path", None)
    return Path(path).name if path else str(getattr(model, "name", "smpl"))


def _name(path) -> str | None:
    return Path(path).name if path else None


def retarget(
    motion,
    model=None,
    *,
    joint_map: Mapping[str, str] | None = None,
    fps: float | None = None,
    fit_shape: bool = True,
    scale: float | None = None,
    hands: str = "auto",
    ground: bool = True,
    fix_feet: bool = False,
) -> SMPLMotion:
    """``smplmocap.retarget(motion)``: SMPL parameters for a loaded motion (``motion.skeleton``).

    model : an ``SMPLModel`` (SMPL, SMPL+H or SMPL-X), a path to a model file, or None for the
        bundled stand-in body. hands : SMPL+H / SMPL-X fingers, ``"auto"`` (default),
        ``"capture"``, ``"mean"`` or ``"flat"`` (see :data:`HAND_POSES`).
    joint_map : SMPL joint -> bone name; None: chosen automatically
        (:func:`smplmocap.joint_map.auto_joint_map`; on CMU skeletons :data:`CMU_JOINT_MAP`).
    fps : the capture rate (default: ``motion.fps``, CMU's 120 for an AMC).
    ground : feet at the capture's contacts on the floor (one vertical offset);
    fix_feet : also pin each contact by leg IK (:mod:`smplmocap.feet`).
    See :func:`smplmocap.pipeline.retarget_motion` and :meth:`Imitator.retarget`.
    """
    from .pipeline import retarget_motion

    if fps is not None:
        motion = motion.with_fps(fps)
    return retarget_motion(motion, model, joint_map=joint_map, scale=scale, fit_shape=fit_shape,
                           hands=hands, ground=ground, fix_feet=fix_feet)  # fmt: skip


# --------------------------------------------------------------------------------------------
# Fidelity
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointFidelity:
    """Errors of one mapped SMPL joint over a trial.

    direction_* : degrees between the SMPL bone (joint to its primary child; NaN for leaves) and
        its ASF bone, over frames. position_* : mm between the posed SMPL joint and the start of
        its ASF bone. twist_mean / twist_max : degrees about the bone between the SMPL limb's
        flexion axis (:data:`CMU_HINGES`) and the normal of the capture limb's bending plane
        (hips, knees, shoulders, elbows, over frames where the limb bends), or for an ankle
        between the feet's directions about the shin (NaN elsewhere, or for a limb that never
        bends); see :func:`limb_twists_from_positions`.
    """

    joint: str
    bone: str
    direction_mean: float
    direction_p95: float
    direction_max: float
    position_mean: float
    position_p95: float
    position_max: float
    twist_mean: float = float("nan")
    twist_max: float = float("nan")


@dataclass(frozen=True, repr=False)
class FidelityReport:
    """How closely the posed SMPL body follows the capture (see :func:`fidelity`).

    joints : one :class:`JointFidelity` per mapped SMPL joint.
    limb_direction_mean / _p95 / _max : degrees, over LIMB_JOINTS (femur, tibia, foot, humerus,
        radius bones) and all frames. direction_mean : degrees over every mapped non-leaf bone.
    position_mean / _p95 / _max : mm over all mapped joints and frames.
    frames : F; any_nan : NaN found in the SMPL parameters; max_rotvec_step : largest change of
        any joint's axis-angle between neighbouring frames (radians; large where the capture
        itself jumps); flips : non-root (frame, joint) steps where the axis-angle moves more
        than 1 rad while the rotation turns less than 30 degrees (0 = safe to interpolate);
        root_jumps : the same for the root, by design at most one per full turn.
    hands : what the body's fingers got (``smpl_motion.extra["hands"]``: "capture", "mean" ...);
        fingers : ``"left_index"`` ... -> (mean, p95) degrees between each posed finger segment
        (SMPL+H / SMPL-X joint k to k+1) and the capture's finger bone, for every finger chain the
        capture has (:func:`smplmocap.fingers.detect_fingers`), whatever the hands got.
    glitches : :class:`~smplmocap.glitches.Glitch` spans of source frames where a bone turns
        faster than a body can (:func:`~smplmocap.glitches.find_glitches`), per bone.
    limb_twist_mean / _max : degrees, the joints' twists over LIMB_JOINTS (see JointFidelity).
    pelvis_facing_mean / _max : degrees about the up axis between the SMPL hips' line and the
        capture's, over frames: the heading difference, in the file's own world (only turned
        upright), so a trial turned away from its capture (``face=``) shows here.
    pelvis_offset_mean : metres, mean distance between the posed SMPL pelvis joint and the
        capture's root joint, in the file's world; pelvis_offset_spread : metres, how much that
        offset vector moves over time (root of the summed per-axis variances): a constant offset
        is where the two rigs put the joint, a spread is the body drifting from the capture.
    floor_gap_median / _p95 : mm, the body's lowest foot vertex at the capture's contacts above
        the capture's own floor (the plane through its foot contacts, tilt included, under that
        vertex): median (signed) and 95th percentile of its size; NaN without feet or contacts.
    contacts : the capture's foot contacts (:class:`smplmocap.contacts.FootContacts`);
    feet_source / feet_body : :class:`smplmocap.contacts.FootFigures` at those contacts, of the
        capture's foot bone ends against its own fitted floor, and of the body's lowest foot
        vertex against the floor it stands on (y = 0 unless the capture's is far from it, see
        :func:`smplmocap.feet.floor_height`) (penetration, float mm, skate mm/frame); None without feet.
    """

    joints: tuple[JointFidelity, ...]
    limb_direction_mean: float
    limb_direction_p95: float
    limb_direction_max: float
    direction_mean: float
    position_mean: float
    position_p95: float
    position_max: float
    frames: int
    any_nan: bool
    max_rotvec_step: float
    flips: int = 0
    root_jumps: int = 0
    glitches: tuple = ()
    limb_twist_mean: float = float("nan")
    limb_twist_max: float = float("nan")
    pelvis_facing_mean: float = float("nan")
    pelvis_facing_max: float = float("nan")
    contacts: Any = None
    feet_source: Any = None
    feet_body: Any = None
    pelvis_offset_mean: float = float("nan")
    pelvis_offset_spread: float = float("nan")
    floor_gap_median: float = float("nan")
    floor_gap_p95: float = float("nan")
    hands: str | None = None
    fingers: Mapping[str, tuple[float, float]] = None  # type: ignore[assignment]

    def finger_lines(self) -> list[str]:
        """One line per captured finger: its segments' direction error, mean and p95."""
        if not self.fingers:
            return []
        return [f"{k:<13} dir mean {m:6.2f}  p95 {p:6.2f} deg" for k, (m, p) in self.fingers.items()]

    def placement_line(self) -> str:
        """Where the body is against the capture's world, in one line."""
        return (f"placement: pelvis {self.pelvis_offset_mean * 100:.1f} cm from the capture's root "
                f"(spread {self.pelvis_offset_spread * 100:.1f} cm), heading {self.pelvis_facing_mean:.1f} "
                f"deg mean / {self.pelvis_facing_max:.1f} max, floor gap {self.floor_gap_median:.0f} mm "
                f"median / {self.floor_gap_p95:.0f} p95")  # fmt: skip

    def joint(self, name: str) -> JointFidelity:
        for j in self.joints:
            if j.joint == name:
                return j
        raise KeyError(name)

    def table(self) -> str:
        """A plain-text table, one row per joint."""
        head = f"{'joint':<15}{'bone':<11}{'dir mean':>9}{'dir p95':>9}{'pos mean':>10}{'pos p95':>9}"
        rows = [head + f"{'twist':>7}"]
        for j in self.joints:
            twist = "" if np.isnan(j.twist_mean) else f"{j.twist_mean:7.1f}"
            rows.append(
                f"{j.joint:<15}{j.bone:<11}{j.direction_mean:9.2f}{j.direction_p95:9.2f}"
                f"{j.position_mean:10.1f}{j.position_p95:9.1f}{twist}"
            )
        return "\n".join(rows)

    def __repr__(self) -> str:
        return (
            f"FidelityReport({self.frames} frames, limb direction mean {self.limb_direction_mean:.2f} deg "
            f"p95 {self.limb_direction_p95:.2f} deg, position mean {self.position_mean:.1f} mm "
            f"p95 {self.position_p95:.1f} mm, nan={self.any_nan}, flips={self.flips}, "
            f"glitches={len(self.glitches)})"
        )


def _angles_deg(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Angle in degrees between (..., 3) vectors, robust near 0 and 180."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.degrees(np.arctan2(cross, dot))


def fidelity(
    skeleton,
    motion,
    smpl_motion: SMPLMotion,
    model,
    *,
    joint_map: Mapping[str, str] | None = None,
    scale: float | None = None,
) -> FidelityReport:
    """Measure how closely ``smpl_motion`` posed on ``model`` follows ``motion`` of ``skeleton``.

    For every mapped SMPL joint k (bone b = joint_map[k]) and frame:
    - direction error: angle (degrees) between the posed SMPL bone (joint k to its primary
      child, from the posed joints) and the ASF bone's world direction W_b direction_b;
    - position error: distance (mm) between the posed SMPL joint (with trans) and its capture
      point (CMU_JOINT_POSITIONS: where on the ASF skeleton that joint sits; the root for the
      pelvis).
    Works in the library's Y-up frame (a Z-up ``smpl_motion`` is turned back first).
    - twist (hips, knees, shoulders, elbows, ankles), from the capture's positions only,
      independent of the axes the alignment used: :func:`limb_twists_from_positions`;
    - pelvis facing: :func:`pelvis_facing_errors`.
    joint_map : default the one recorded by the imitator, else CMU_JOINT_MAP.
    """
    from .asf_amc import forward_kinematics
    from .glitches import find_glitches

    jm = dict(joint_map or smpl_motion.extra.get("joint_map") or CMU_JOINT_MAP)
    if smpl_motion.up != "y":
        smpl_motion = smpl_motion.to_up("y", model=model)
    positions = None
    if jm != CMU_JOINT_MAP:  # the capture points the automatic map retargeted with
        from .joint_map import joint_positions

        positions = joint_positions(skeleton, jm)
    im = Imitator(skeleton, model, joint_map=jm, scale=scale, joint_positions=positions)
    fk = forward_kinematics(skeleton, motion, scale=im.scale)
    names = im.joint_names
    nb = int(model.num_betas)
    beta = np.zeros(nb)
    bb = np.asarray(smpl_motion.betas, np.float64)[:nb]
    beta[: len(bb)] = bb
    pose = np.asarray(smpl_motion.pose, np.float64)
    joints = smpl_joints(model, pose, beta, smpl_motion.trans)  # (F, 24, 3)
    target = im.asf_joint_positions(fk)  # (F, 24, 3)
    W = np.asarray(fk.glob_rotmats, np.float64)
    smpl_glob = compose_chain(rotvecs_to_rotmats(pose), im.parents)  # (F, 24, 3, 3)
    twists = limb_twists_from_positions(names, joints, smpl_glob, target, im.hinges)
    limb_twists = []
    per: list[JointFidelity] = []
    limb_dirs, all_dirs, all_pos = [], [], []
    for k, b in im.bone_of.items():
        bone = skeleton.bones[b]
        c = im._bone_child[k]
        dir_err = np.full(pose.shape[0], np.nan)
        if c is not None and b != 0 and bone.length > 0:
            smpl_dir = joints[:, c] - joints[:, k]  # (F, 3)
            asf_dir = W[:, b] @ np.asarray(bone.direction, np.float64)  # (F, 3)
            dir_err = _angles_deg(smpl_dir, asf_dir)
            all_dirs.append(dir_err)
            if names[k] in LIMB_JOINTS:
                limb_dirs.append(dir_err)
        twist = twists.get(names[k], np.full(pose.shape[0], np.nan))
        if names[k] in LIMB_JOINTS and np.isfinite(twist).any():
            limb_twists.append(twist[np.isfinite(twist)])
        has_twist = bool(np.isfinite(twist).any())
        pos_err = np.linalg.norm(joints[:, k] - target[:, k], axis=-1) * 1000.0  # (F,) mm
        all_pos.append(pos_err)
        has_dir = bool(np.isfinite(dir_err).any())
        per.append(
            JointFidelity(
                joint=names[k],
                bone=bone.name,
                direction_mean=float(np.mean(dir_err)) if has_dir else float("nan"),
                direction_p95=float(np.percentile(dir_err, 95)) if has_dir else float("nan"),
                direction_max=float(np.max(dir_err)) if has_dir else float("nan"),
                position_mean=float(np.mean(pos_err)),
                position_p95=float(np.percentile(pos_err, 95)),
                position_max=float(np.max(pos_err)),
                twist_mean=float(np.nanmean(twist)) if has_twist else float("nan"),
                twist_max=float(np.nanmax(twist)) if has_twist else float("nan"),
            )
        )
    per.sort(key=lambda j: names.index(j.joint))
    limb = np.concatenate(limb_dirs) if limb_dirs else np.array([np.nan])
    alld = np.concatenate(all_dirs) if all_dirs else np.array([np.nan])
    allp = np.concatenate(all_pos)
    steps = np.linalg.norm(np.diff(pose, axis=0), axis=-1) if pose.shape[0] > 1 else np.zeros(1)
    facing = pelvis_facing_errors(names, joints, target)
    any_nan = bool(
        np.isnan(smpl_motion.pose).any()
        or np.isnan(smpl_motion.trans).any()
        or np.isnan(smpl_motion.betas).any()
    )
    return FidelityReport(
        joints=tuple(per),
        limb_direction_mean=float(np.mean(limb)),
        limb_direction_p95=float(np.percentile(limb, 95)),
        limb_direction_max=float(np.max(limb)),
        direction_mean=float(np.mean(alld)),
        position_mean=float(np.mean(allp)),
        position_p95=float(np.percentile(allp, 95)),
        position_max=float(np.max(allp)),
        frames=int(pose.shape[0]),
        any_nan=any_nan,
        max_rotvec_step=float(np.max(steps)) if steps.size else 0.0,
        flips=count_flips(pose),
        root_jumps=count_root_jumps(pose),
        glitches=find_glitches(skeleton, motion, fk=fk),
        limb_twist_mean=float(np.mean(np.concatenate(limb_twists)))
        if limb_twists
        else float("nan"),
        limb_twist_max=float(np.max(np.concatenate(limb_twists))) if limb_twists else float("nan"),
        pelvis_facing_mean=float(np.mean(facing)) if facing is not None else float("nan"),
        pelvis_facing_max=float(np.max(facing)) if facing is not None else float("nan"),
        **_placement_fields(joints[:, 0], np.asarray(fk.positions, np.float64)[:, 0]),
        **_finger_fields(skeleton, model, jm, im.scale, fk, joints, smpl_motion),
        **_feet_fields(skeleton, fk, jm, model, smpl_motion, pose, beta),
    )


def _finger_fields(skeleton, model, jm, scale, fk, joints, smpl_motion) -> dict[str, Any]:
    """FidelityReport's hands / fingers (see there)."""
    from .fingers import finger_direction_errors

    out: dict[str, Any] = {"hands": smpl_motion.extra.get("hands"), "fingers": {}}
    im = Imitator(skeleton, model, joint_map=jm, scale=scale, hands="capture")
    if not im.finger_chains or joints.shape[1] < len(im.joint_names):
        return out
    fp = _finger_points(skeleton, fk.positions, None)
    errs = finger_direction_errors(im.finger_chains, fp.positions, joints, im.joint_names)
    out["fingers"] = {k: (float(np.mean(v)), float(np.percentile(v, 95))) for k, v in errs.items()}
    return out


def _placement_fields(pelvis: NDArray[np.float64], root: NDArray[np.float64]) -> dict[str, float]:
    """FidelityReport's pelvis_offset_mean / _spread: pelvis (F, 3) and the capture's root
    joint (F, 3), metres, both in the file's world."""
    d = pelvis - root  # (F, 3)
    return {"pelvis_offset_mean": float(np.linalg.norm(d, axis=1).mean()),
            "pelvis_offset_spread": float(np.sqrt(np.sum(np.var(d, axis=0))))}  # fmt: skip


def _feet_fields(skeleton, fk, joint_map, model, smpl_motion, pose, beta) -> dict[str, Any]:
    """FidelityReport's contacts / feet_source / feet_body (empty without foot bones)."""
    from .feet import foot_fidelity

    try:
        contacts, src, body = foot_fidelity(
            skeleton, fk.positions, smpl_motion.fps, joint_map, model, pose, beta, smpl_motion.trans
        )
    except KeyError:
        return {}
    out: dict[str, Any] = {"contacts": contacts, "feet_source": src, "feet_body": body}
    mask = np.asarray(contacts.contact, bool)  # (F, 2) left, right
    if mask.any():
        from .contacts import body_foot_points

        bl, br = body_foot_points(model, pose, beta, smpl_motion.trans)  # (F, K, 3) each
        gaps = []
        for side, pts in enumerate((bl, br)):  # each foot at its own contacts
            low = pts[np.arange(len(pts)), np.argmin(pts[..., 1], axis=1)]  # (F, 3) lowest vertex
            gaps.append((low[:, 1] - contacts.floor_at(low))[mask[:, side]])  # above the plane
        gap = np.concatenate(gaps) * 1000.0
        out.update(floor_gap_median=float(np.median(gap)),
                   floor_gap_p95=float(np.percentile(np.abs(gap), 95)))  # fmt: skip
    return out


#: limbs whose twist :func:`limb_twists_from_positions` measures: (upper, middle, lower) joints;
#: the upper and middle joints take the twist of the plane the three positions span
TWIST_LIMBS: tuple[tuple[str, str, str], ...] = (
    ("left_hip", "left_knee", "left_ankle"),
    ("right_hip", "right_knee", "right_ankle"),
    ("left_shoulder", "left_elbow", "left_wrist"),
    ("right_shoulder", "right_elbow", "right_wrist"),
)

#: least bend (degrees) for a frame's limb plane to say where the capture's hinge is
TWIST_MIN_BEND_DEG = 20.0


def _about(v: NDArray[np.float64], axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """(F, 3) ``v`` made perpendicular to unit ``axis`` (F, 3)."""
    return v - np.sum(v * axis, -1, keepdims=True) * axis


def limb_twists_from_positions(
    names: Sequence[str],
    smpl_joints: NDArray[np.float64],
    smpl_glob: NDArray[np.float64],
    capture_points: NDArray[np.float64],
    hinges: Mapping[str, Sequence[float]],
) -> dict[str, NDArray[np.float64]]:
    """SMPL joint -> (F,) twist in degrees, NaN where unmeasured, from positions only.

    Hips, knees, shoulders, elbows: the capture's hinge is the normal of the plane its
    upper, middle and lower points span, ``(middle - upper) x (lower - middle)`` (the SMPL
    convention: a bending knee turns positively about it), in frames bending at least
    :data:`TWIST_MIN_BEND_DEG`; the twist is the angle about the capture bone between it and
    SMPL's posed flexion axis ``G_k hinge_k``. Ankles: the angle about the capture shin
    between the SMPL foot (ankle to foot joint) and the capture's (ankle to toe point).
    smpl_joints, capture_points : (F, J, 3); smpl_glob : (F, J, 3, 3) SMPL world rotations.
    """
    out: dict[str, NDArray[np.float64]] = {}
    for upper, middle, lower in TWIST_LIMBS:
        if not all(n in names for n in (upper, middle, lower)):
            continue
        u, m, w = (names.index(n) for n in (upper, middle, lower))
        a = capture_points[:, m] - capture_points[:, u]  # (F, 3) upper segment
        b = capture_points[:, w] - capture_points[:, m]  # (F, 3) lower segment
        normal = np.cross(a, b)
        bent = _angles_deg(a, b) >= TWIST_MIN_BEND_DEG
        for k, bone in ((u, a), (m, b)):
            hinge = hinges.get(names[k])
            if hinge is None:
                continue
            axis = _unit(bone)
            s_ax = _about(smpl_glob[:, k] @ np.asarray(hinge, np.float64), axis)
            tw = _angles_deg(s_ax, _about(normal, axis))
            out[names[k]] = np.where(bent & np.isfinite(tw), tw, np.nan)
    for side in ("left", "right"):
        knee, ankle, foot = (f"{side}_{j}" for j in ("knee", "ankle", "foot"))
        if not all(n in names for n in (knee, ankle, foot)):
            continue
        kn, an, ft = (names.index(n) for n in (knee, ankle, foot))
        shin = _unit(capture_points[:, an] - capture_points[:, kn])
        cap = _about(capture_points[:, ft] - capture_points[:, an], shin)
        ours = _about(smpl_joints[:, ft] - smpl_joints[:, an], shin)
        out[ankle] = _angles_deg(ours, cap)
    return out


def pelvis_facing_errors(
    names: Sequence[str], smpl_joints: NDArray[np.float64], capture_points: NDArray[np.float64]
) -> NDArray[np.float64] | None:
    """(F,) degrees about the up axis (+y) between the SMPL hips' line (right to left) and the
    capture's; None without both hips."""
    if "left_hip" not in names or "right_hip" not in names:
        return None
    lh, rh = names.index("left_hip"), names.index("right_hip")
    flat = np.array([1.0, 0.0, 1.0])
    ours = (smpl_joints[:, lh] - smpl_joints[:, rh]) * flat
    cap = (capture_points[:, lh] - capture_points[:, rh]) * flat
    err = _angles_deg(ours, cap)
    return err if np.isfinite(err).all() else None


def count_flips(rotvecs: ArrayLike) -> int:
    """Number of non-root (frame, joint) steps where the axis-angle moves more than 1 rad while
    the rotation turns less than 30 degrees (:func:`~smplmocap.rotations.flip_steps`).
    rotvecs : (F, J, 3), joint 0 the root (whose jumps, at most one per full turn, are
    :func:`count_root_jumps`)."""
    return int(np.count_nonzero(flip_steps(rotvecs)[:, 1:]))


def count_root_jumps(rotvecs: ArrayLike) -> int:
    """The same count for the root (joint 0) of (F, J, 3) axis-angle: a spinning body's root
    jumps once per full turn (see :func:`~smplmocap.rotations.continuous_rotvecs`)."""
    return int(np.count_nonzero(flip_steps(rotvecs)[:, :1]))
