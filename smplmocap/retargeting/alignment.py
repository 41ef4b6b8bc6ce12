"""Rest alignment: SMPL's rest bone frames turned onto a capture's (step 2 of
:mod:`smplmocap.imitator`).

- :func:`align_frames`   the rotation taking one bone direction (and a twist reference) onto another
- :func:`align_rotmats`  ``align_R`` per SMPL joint for an imitator (limbs exact, hinges on the
  capture's flexion axes, the torso aimed at the capture points, short segments inheriting)
- :func:`rest_frames`    the T-pose frame of every bone in a rest that is no T-pose
- :func:`rest_directions`, :func:`rest_stands`, :func:`is_stub`  what those need of the body
  and of the capture's rest

The functions take the :class:`~smplmocap.imitator.Imitator` whose rig, map and body they align
(its ``rig``, ``model``, ``joint_names``, ``parents``, ``bone_of``, ``point_of``, ``points``,
``hinges``, ``aim``, ``orient``, ``aim_limit``, ``inherit``, ``rest_is_t_pose``,
``capture_hinges``, ``capture_motion``); the imitator's methods of the same names call them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..capture.joint_map import capture_points
from ..capture.mocap import offsets_from_positions
from ..geometry.kinematics import chain_positions
from ..geometry.rotations import angles_deg as _angles_deg
from ..geometry.rotations import rotation_between, rotmats_to_rotvecs, rotvecs_to_rotmats
from ..geometry.rotations import unit_vectors as _unit

__all__ = [
    "AIM_JOINTS",
    "AIM_LIMIT_DEG",
    "INHERIT_JOINTS",
    "OFFSET_JOINTS",
    "REST_AIMED",
    "REST_CARRY_ARM_DEG",
    "REST_CARRY_DEG",
    "T_POSE_DIRS",
    "align_frames",
    "align_rotmats",
    "is_stub",
    "rest_directions",
    "rest_frames",
    "rest_stands",
]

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


# --------------------------------------------------------------------------------------------
# The imitator
# --------------------------------------------------------------------------------------------


def rest_directions(im: Any, betas: ArrayLike | None = None) -> NDArray[np.float64]:
    """(24, 3) SMPL rest bone direction of every joint: towards its primary child (leaves,
    which have none, get their parent's)."""
    names = im.joint_names
    nb = int(im.model.num_betas)
    b = np.zeros(nb) if betas is None else np.asarray(betas, np.float64)
    J = np.asarray(im.model.rest_joints(b), np.float64)
    dirs = np.zeros((len(names), 3))
    for k in range(len(names)):
        c = im._bone_child[k]
        dirs[k] = J[c] - J[k] if c is not None else J[k] - J[im.parents[k]]
    return dirs


def align_rotmats(im: Any, betas: ArrayLike | None = None) -> NDArray[np.float64]:
    """(24, 3, 3) ``align_R`` per SMPL joint: SMPL rest bone frame -> ASF rest bone frame.

    Root and leaves (toes, head, hands): identity, the orientation carries over.
    Limb joints (and every joint not in ``im.aim``): the SMPL bone direction goes exactly
    onto the ASF bone direction, twist fixed by the hinge (CMU_HINGES) or a world axis.
    Joints in ``im.aim`` (spine1, spine3, collars): SMPL's torso proportions differ
    from the subject's, so in the capture's rest pose each such SMPL bone is aimed from
    where the SMPL joint actually lands at its child's capture point (several children,
    like spine3 with the neck and both collars: the least-squares rotation, Kabsch), turned
    at most ``im.aim_limit[name]`` degrees. This puts the shoulders where the capture has
    them instead of carrying the offset down the arms. Joints in ``im.inherit`` (spine2,
    neck) take their parent's alignment; joints in ``im.orient`` keep the identity.

    A rest that is no T-pose (``rest_is_t_pose=False``): every "identity" and "world axis"
    above is replaced by the bone's T-pose frame as seen in that rest
    (:func:`rest_frames`): the root's from its hips and the up axis, every other bone's
    carried from its parent's and turned onto the bone where the rest differs from the
    T-pose; hinges keep the measured axis, or the carried SMPL axis when the limb never
    bends. A rest that is no standing body is not aimed at.
    """
    names = im.joint_names
    nb = int(im.model.num_betas)
    beta = np.zeros(nb) if betas is None else np.asarray(betas, np.float64)
    dirs = rest_directions(im, beta)
    A = np.broadcast_to(np.eye(3), (len(names), 3, 3)).copy()
    Q = A.copy() if im.rest_is_t_pose else rest_frames(im, dirs)
    if not im.rest_is_t_pose:
        A[0] = Q[0]
    rig = im.rig
    for k, b in sorted(im.bone_of.items()):
        direction = rig.directions[b]
        if b == 0 or rig.lengths[b] <= 0 or names[k] in im.orient:
            continue
        if im._bone_child[k] is None:
            # leaves (toes, head, hands: no SMPL child to point at): both T-poses share the
            # world frame (facing +z, palms down), so the orientation carries over
            A[k] = Q[k]
            continue
        hinge = im.hinges.get(names[k])
        if hinge is not None:
            h = np.asarray(hinge, np.float64)
            # Acclaim: the bone's rx axis is its flexion axis; a BVH joint's is measured
            # from the motion (a limb that never bends: SMPL's axis carried into the rest)
            if im.hinge_frame == "axes":
                ref = rig.axes[b][:, 0]
                # the rx axis is the hinge's line, either way along it (endorphin's left
                # limbs point theirs to -x): the sign nearer the SMPL axis, or the SMPL knee
                # would be turned half a turn about its shin
                if float(np.dot(ref, Q[k] @ h)) < 0.0:
                    ref = -ref
            else:
                ref = im.capture_hinges.get(names[k], Q[k] @ h)
            A[k] = align_frames(dirs[k], direction, h, ref)
        else:
            # the smallest turn in the bone's T-pose frame (for a T-pose rest, in the world)
            A[k] = Q[k] @ align_frames(dirs[k], Q[k].T @ direction)
    standing = im.rest_is_t_pose or rest_stands(im)
    aim = [k for k in range(len(names)) if names[k] in im.aim and k in im.bone_of and standing]
    if not aim and not im.inherit:
        return A
    # capture rest pose: every W_b = I, so G_k = A_k; SMPL rest-posed joints X (24, 3)
    J = np.asarray(im.model.rest_joints(beta), np.float64)  # (24, 3)
    P = capture_points(
        im.point_of, im.rig.parents, im._rest_ends, len(im.joint_names)
    )  # (24, 3) capture points
    offsets = offsets_from_positions(J, im.parents)  # (24, 3)
    X = chain_positions(A[None], offsets, im.parents)[0]  # (24, 3), pelvis at J_0
    legs = [names.index(n) for n in OFFSET_JOINTS if n in names and names.index(n) in im.bone_of]
    X0 = P[0] + (np.mean(P[legs] - P[0] - (X[legs] - X[0]), axis=0) if legs else 0.0)
    X = X - X[0] + X0  # (24, 3) pelvis placed as retarget places it
    for k in range(len(names)):  # parents first (SMPL order)
        p = im.parents[k]
        if p >= 0:
            X[k] = X[p] + A[p] @ (J[k] - J[p])
        if names[k] in im.inherit and p >= 0:
            # a short SMPL segment moves with its parent's alignment (in T-pose frames)
            A[k] = Q[k] @ Q[p].T @ A[p]
            continue
        if k not in aim:
            continue
        kids = [c for c in im._children[k] if c in im.point_of]
        if not kids:
            continue
        src = np.stack([J[c] - J[k] for c in kids])  # (K, 3) SMPL rest offsets
        dst = np.stack([P[c] - X[k] for c in kids])  # (K, 3) towards the capture points
        R = align_frames(src[0], dst[0]) if len(kids) == 1 else _kabsch(src, dst)
        limit = im.aim_limit.get(names[k])
        if limit is not None:  # at most `limit` away from the joint's own T-pose orientation
            rv = rotmats_to_rotvecs(Q[k].T @ R)
            ang = float(np.linalg.norm(rv))
            if ang > np.radians(limit):
                R = Q[k] @ rotvecs_to_rotmats(rv * (np.radians(limit) / ang))
        A[k] = R
    return A


def rest_frames(im: Any, dirs: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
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
    names = im.joint_names
    n = len(names)
    dirs = rest_directions(im) if dirs is None else dirs
    Q = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    standing = rest_stands(im)
    rel = {} if standing else im.capture_motion.get("rel", {})
    P = capture_points(im.point_of, im.rig.parents, im._rest_ends, len(im.joint_names))
    lh, rh = (names.index(s) if s in names else -1 for s in ("left_hip", "right_hip"))
    if lh in im.point_of and rh in im.point_of:
        if standing:
            left, up = P[lh] - P[rh], np.array([0.0, 1.0, 0.0])
        else:
            left, up = im.capture_motion.get("left"), im.capture_motion.get("up")
        if up is not None and left is not None:
            Q[0] = align_frames([1.0, 0.0, 0.0], left, [0.0, 1.0, 0.0], up)
    rig = im.rig
    aimed = {names.index(j) for j in REST_AIMED if j in names}
    for k in range(1, n):  # parents first (SMPL order)
        p = int(im.parents[k])
        Q[k] = Q[p]
        b = im.bone_of.get(k)
        if b is None or rig.lengths[b] <= 0:
            continue
        t = np.asarray(T_POSE_DIRS.get(names[k], dirs[k]), np.float64)
        d = rig.directions[b]
        B = rel[k] @ Q[p] if k in rel else Q[p]  # the parent's T-pose frame, carried
        if k in aimed and not is_stub(im, k):  # onto the bone, unrolled: up stays the body's
            Q[k] = align_frames(t, d, [0.0, 1.0, 0.0], (Q[0] if standing else B)[:, 1])
        elif standing and _angles_deg(B @ t, d) <= (
            REST_CARRY_ARM_DEG if names[k] in _ARM_JOINTS else REST_CARRY_DEG
        ):
            Q[k] = B  # the rest is the T-pose's at this bone
        else:  # turned onto the bone by the smallest turn: the twist carries over
            Q[k] = rotation_between(B @ t, d) @ B
    return Q


def is_stub(im: Any, k: int) -> bool:
    """Whether joint k's bone only continues its parent's (a BVH End Site some writers put
    along the incoming bone, bvhio's among them): its direction says nothing."""
    p = int(im.parents[k])
    if k not in im.bone_of or p not in im.bone_of:
        return False
    d, dp = im.rig.directions[im.bone_of[k]], im.rig.directions[im.bone_of[p]]
    return bool(np.linalg.norm(dp) > 0 and _angles_deg(np.asarray(d), np.asarray(dp)) < 1.0)


def rest_stands(im: Any) -> bool:
    """Whether the capture's rest is a standing body: thighs and shins point down."""
    names = im.joint_names
    legs = [
        names.index(n) for n in ("left_hip", "right_hip", "left_knee", "right_knee") if n in names
    ]
    down = [-float(im.rig.directions[im.bone_of[k]][1]) for k in legs if k in im.bone_of]
    return bool(down) and min(down) > 0.7
