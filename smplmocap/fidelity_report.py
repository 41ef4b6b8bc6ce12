"""How closely a retargeted body follows its capture: the fidelity report and its measures.

- :func:`fidelity`  ``(capture, smpl_motion, model) -> FidelityReport``: per mapped SMPL joint
  the direction error of its bone and the position error of its joint against the capture,
  twists, pelvis facing and placement, flips, the capture's glitches and foot figures
- :func:`limb_twists_from_positions`, :func:`pelvis_facing_errors`  the twist and facing
  measures, from positions only (independent of the axes the alignment used)
- :func:`count_flips`, :func:`count_root_jumps`  axis-angle steps unsafe to interpolate

Everything is measured in the library's Y-up frame, in the capture's own world.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .capture.glitches import find_glitches
from .capture.joint_map import CMU_JOINT_MAP, LIMB_JOINTS, joint_positions
from .capture.mocap import as_capture
from .geometry.kinematics import compose_chain
from .geometry.rotations import angles_deg as _angles_deg
from .geometry.rotations import flip_steps, rotvecs_to_rotmats
from .geometry.rotations import unit_vectors as _unit
from .imitator import Imitator, _finger_points, _model_family
from .retargeting.feet import foot_fidelity
from .retargeting.fingers import finger_direction_errors
from .retargeting.shape import smpl_joints

__all__ = [
    "FidelityReport",
    "JointFidelity",
    "count_flips",
    "count_root_jumps",
    "fidelity",
    "limb_twists_from_positions",
    "pelvis_facing_errors",
]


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
        capture has (:func:`smplmocap.retargeting.fingers.detect_fingers`), whatever the hands got.
    glitches : :class:`~smplmocap.capture.glitches.Glitch` spans of source frames where a bone turns
        faster than a body can (:func:`~smplmocap.capture.glitches.find_glitches`), per bone.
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
    contacts : the capture's foot contacts (:class:`smplmocap.retargeting.contacts.FootContacts`);
    feet_source / feet_body : :class:`smplmocap.retargeting.contacts.FootFigures` at those contacts, of the
        capture's foot bone ends against its own fitted floor, and of the body's lowest foot
        vertex against the floor it stands on (y = 0 unless the capture's is far from it, see
        :func:`smplmocap.retargeting.feet.floor_height`) (penetration, float mm, skate mm/frame); None without feet.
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
        head = (
            f"{'joint':<15}{'bone':<11}{'dir mean':>9}{'dir p95':>9}{'pos mean':>10}{'pos p95':>9}"
        )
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


def fidelity(
    capture: Any,
    smpl_motion: Any,
    model: Any,
    *args: Any,
    joint_map: Mapping[str, str] | None = None,
    scale: float | None = None,
    fk: Any = None,
) -> FidelityReport:
    """Measure how closely ``smpl_motion`` posed on ``model`` follows ``capture``
    (a :class:`~smplmocap.capture.mocap.Capture`, or an ``asf_amc.Motion``). The older form
    ``fidelity(skeleton, motion, smpl_motion, model)`` is accepted too.

    For every mapped SMPL joint k (capture joint b = joint_map[k]) and frame:
    - direction error: angle (degrees) between the posed SMPL bone (joint k to its primary
      child, from the posed joints) and the capture segment's world direction W_b direction_b;
    - position error: distance (mm) between the posed SMPL joint (with trans) and its capture
      point (CMU_JOINT_POSITIONS: where on the capture that joint sits; the root for the
      pelvis).
    Works in the library's Y-up frame (a Z-up ``smpl_motion`` is turned back first).
    - twist (hips, knees, shoulders, elbows, ankles), from the capture's positions only,
      independent of the axes the alignment used: :func:`limb_twists_from_positions`;
    - pelvis facing: :func:`pelvis_facing_errors`.
    joint_map : default the one recorded by the imitator, else CMU_JOINT_MAP.
    fk : the capture's ``FKResult`` at the imitator's scale, if already computed.
    """
    if args:  # fidelity(skeleton, motion, smpl_motion, model)
        capture, smpl_motion, model = smpl_motion, model, args[0]
    capture = as_capture(capture)
    jm = dict(joint_map or smpl_motion.extra.get("joint_map") or CMU_JOINT_MAP)
    if smpl_motion.up != "y":
        smpl_motion = smpl_motion.to_up("y", model=model)
    rig = capture.rig
    positions = None
    if jm != CMU_JOINT_MAP:  # the capture points the automatic map retargeted with
        positions = joint_positions(rig, jm)
    im = Imitator(capture, model, joint_map=jm, scale=scale, joint_positions=positions)
    capture, rig = im.capture, im.rig
    if fk is None or abs(float(fk.scale) - im.scale) > 1e-12:
        fk = im.forward_kinematics(capture)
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
        c = im._bone_child[k]
        dir_err = np.full(pose.shape[0], np.nan)
        if c is not None and b != 0 and rig.lengths[b] > 0:
            smpl_dir = joints[:, c] - joints[:, k]  # (F, 3)
            asf_dir = W[:, b] @ rig.directions[b]  # (F, 3)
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
                bone=rig.names[b],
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
        glitches=find_glitches(capture, fk=fk),
        limb_twist_mean=float(np.mean(np.concatenate(limb_twists)))
        if limb_twists
        else float("nan"),
        limb_twist_max=float(np.max(np.concatenate(limb_twists))) if limb_twists else float("nan"),
        pelvis_facing_mean=float(np.mean(facing)) if facing is not None else float("nan"),
        pelvis_facing_max=float(np.max(facing)) if facing is not None else float("nan"),
        **_placement_fields(joints[:, 0], np.asarray(fk.positions, np.float64)[:, 0]),
        **_finger_fields(capture, model, jm, im.scale, fk, joints, smpl_motion),
        **_feet_fields(rig, fk, jm, model, smpl_motion, pose, beta),
    )


def _finger_fields(capture, model, jm, scale, fk, joints, smpl_motion) -> dict[str, Any]:
    """FidelityReport's hands / fingers (see there): every finger chain of the capture, the
    one-bone chains included, against the posed finger joints."""
    out: dict[str, Any] = {"hands": smpl_motion.extra.get("hands"), "fingers": {}}
    if _model_family(model).name == "smpl":  # no fingers
        return out
    im = Imitator(capture, model, joint_map=jm, scale=scale, hands="capture")
    if not im.finger_chains or joints.shape[1] < len(im.joint_names):
        return out
    fp = _finger_points(im.rig, fk.starts, fk.positions, None)
    errs = finger_direction_errors(im.finger_chains, fp.positions, joints, im.joint_names)
    out["fingers"] = {k: (float(np.mean(v)), float(np.percentile(v, 95))) for k, v in errs.items()}
    return out


def _placement_fields(pelvis: NDArray[np.float64], root: NDArray[np.float64]) -> dict[str, float]:
    """FidelityReport's pelvis_offset_mean / _spread: pelvis (F, 3) and the capture's root
    joint (F, 3), metres, both in the file's world."""
    d = pelvis - root  # (F, 3)
    return {"pelvis_offset_mean": float(np.linalg.norm(d, axis=1).mean()),
            "pelvis_offset_spread": float(np.sqrt(np.sum(np.var(d, axis=0))))}  # fmt: skip


def _feet_fields(rig, fk, joint_map, model, smpl_motion, pose, beta) -> dict[str, Any]:
    """FidelityReport's contacts / feet_source / feet_body (empty without foot bones)."""
    try:
        contacts, src, body, (bl, br) = foot_fidelity(
            rig, fk.positions, smpl_motion.fps, joint_map, model, pose, beta, smpl_motion.trans
        )  # bl, br : (F, K, 3) posed foot vertices
    except KeyError:
        return {}
    out: dict[str, Any] = {"contacts": contacts, "feet_source": src, "feet_body": body}
    mask = np.asarray(contacts.contact, bool)  # (F, 2) left, right
    if mask.any():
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
    the rotation turns less than 30 degrees (:func:`~smplmocap.geometry.rotations.flip_steps`).
    rotvecs : (F, J, 3), joint 0 the root (whose jumps, at most one per full turn, are
    :func:`count_root_jumps`)."""
    return int(np.count_nonzero(flip_steps(rotvecs)[:, 1:]))


def count_root_jumps(rotvecs: ArrayLike) -> int:
    """The same count for the root (joint 0) of (F, J, 3) axis-angle: a spinning body's root
    jumps once per full turn (see :func:`~smplmocap.geometry.rotations.continuous_rotvecs`)."""
    return int(np.count_nonzero(flip_steps(rotvecs)[:, :1]))
