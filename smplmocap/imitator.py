"""The imitator: a capture (:class:`~smplmocap.capture.mocap.Capture`, any format's) as SMPL pose,
translation and body shape. Its joints are segments ("bones" below): Acclaim's bones, a BVH's
joints each reaching its primary child.

Approach:

1. **Joint map.** Every SMPL joint ``k`` turns as one ASF bone ``b = joint_map[k]`` turns.
   :data:`~smplmocap.capture.joint_map.CMU_JOINT_MAP` is the map for CMU skeletons; ``bench/convert.py`` measures the choices for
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
4. **Shape.** ``fit_shape=True`` fits betas to the subject's segment lengths
   (:func:`smplmocap.retargeting.shape.fit_betas`).
5. **Translation.** The SMPL pelvis follows the ASF root rigidly:
   ``pelvis_t = root_t + W_root,t @ root_offset``, where ``root_offset`` (in the root's frame,
   metres) is the least-squares offset that puts the SMPL hips, knees, ankles and feet on the
   captured ones over the whole trial, so the feet reach the captured floor. Then
   ``trans_t = pelvis_t - J_0(beta)``. (:func:`smplmocap.pipeline.retarget_motion` then grounds
   the body on the capture's foot contacts, and with ``fix_feet`` pins them by leg IK:
   :mod:`smplmocap.retargeting.feet`.)

6. **Families.** On SMPL+H (52 joints) and SMPL-X (55) the same happens to the 22 body joints,
   which carry SMPL's names (the map's ``left_hand`` / ``right_hand`` have no joint there:
   :func:`smplmocap.capture.joint_map.for_family`); the wrist's bone points at the middle finger's
   base, where SMPL's hand joint sits, so the capture's hand bone still turns it. The fingers
   follow the capture's finger chains (:mod:`smplmocap.retargeting.fingers`, the same world-rotation
   transfer, after the body: ``hands="auto"`` / ``"capture"``) or take the model's mean hand or
   a flat one (``hands=``), written as full axis-angle (AMASS's convention); jaw and eyes stay
   neutral; the betas are all the model's own.

7. **What the capture says.** The capture's reader tells (:class:`~smplmocap.capture.mocap.Capture`)
   whether its joints have axes (Acclaim: the hinge is the bone's ``rx`` axis; else measured
   from the motion, :func:`capture_hinge_axes`), whether its rest is the T-pose (else
   :meth:`Imitator.rest_frames`), and whether it is an SMPL-family body's own skeleton (names
   SMPL's, no axes, mapped onto themselves: each joint sits where its joint is, and on the
   body's own family the rotations carry over without alignment).

Public: :class:`Imitator`, :func:`capture_hinge_axes`, :func:`capture_rest_statistics`
(:func:`align_frames` and the rest alignment of step 2 live in :mod:`smplmocap.retargeting.alignment`, and
are re-exported here). The shape fit lives in :mod:`smplmocap.retargeting.shape`, the fidelity
report in :mod:`smplmocap.fidelity_report`, the CMU maps in :mod:`smplmocap.capture.joint_map`; their old names
here (``imitator.fidelity``, ``imitator.fit_betas``, ``imitator.CMU_JOINT_MAP`` ...) and
``imitator.load`` / ``imitator.retarget`` (now :mod:`smplmocap.pipeline`'s) still resolve.
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .body.families import NUM_BODY_JOINTS, BodyFamily, family_by_joints
from .body.smpl_motion import SMPLMotion
from .capture.fk import forward_kinematics as capture_fk
from .capture.joint_map import (
    BETA_LIMIT,
    CMU_JOINT_MAP,
    CMU_JOINT_POSITIONS,
    LIMB_JOINTS,
    capture_points,
    for_family,
)
from .capture.mocap import Capture, FKResult, Rig, as_capture, offsets_from_positions
from .errors import NoFramesError, RetargetError
from .geometry.kinematics import chain_positions, relative_from_global
from .geometry.rotations import angles_deg as _angles_deg
from .geometry.rotations import continuous_rotvecs_from_rotmats
from .geometry.rotations import unit_vectors as _unit
from .retargeting.alignment import (
    AIM_JOINTS,
    AIM_LIMIT_DEG,
    INHERIT_JOINTS,
    OFFSET_JOINTS,
    align_frames,
    align_rotmats,
    is_stub,
    rest_directions,
    rest_frames,
    rest_stands,
)
from .retargeting.fingers import detect_fingers, finger_rotvecs
from .retargeting.shape import fit_betas, segment_targets
from .smpl_model import SMPL_JOINT_NAMES, SMPL_PARENTS

__all__ = [
    "BETA_LIMIT",
    "CMU_HINGES",
    "CMU_JOINT_MAP",
    "CMU_JOINT_POSITIONS",
    "HAND_CANDIDATES",
    "LIMB_JOINTS",
    "SPINE_CANDIDATES",
    "Imitator",
    "align_frames",
    "capture_hinge_axes",
    "capture_rest_statistics",
    "own_body_capture",
]

log = logging.getLogger(__name__)

SMPL_NAMES = SMPL_JOINT_NAMES  # (24,) SMPL joint names, file order
SMPL_PARENTS_DEFAULT = SMPL_PARENTS  # (24,) int64, read-only; for models without ``parents``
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


def own_body_capture(capture: Capture, joint_map: Mapping[str, str]) -> bool:
    """Whether ``capture`` is an SMPL-family body's own skeleton: its reader found SMPL's joint
    names and no joint axes (this package's BVH export, in SMPL's rest frame) and the map takes
    every SMPL joint from the capture joint of its own name."""
    jm = dict(joint_map)
    return (not capture.joint_axes and capture.smpl_names and bool(jm)
            and all(k == v for k, v in jm.items()))  # fmt: skip


def _as_rig_capture(source: Any, scale: float | None) -> Capture:
    """A :class:`Capture` (at ``scale`` metres per unit, if given) from a capture, a reader's
    motion (``to_capture``), a :class:`Rig` or a reader's skeleton (``to_rig``: no motion)."""
    if isinstance(source, Rig) or (not isinstance(source, Capture) and hasattr(source, "to_rig")):
        rig = source if isinstance(source, Rig) else source.to_rig(scale=scale)
        capture = Capture(rig, np.zeros((0, rig.num_channels)), 120.0, path=rig.path)
    else:
        capture = as_capture(source)
    return capture.rescaled(scale)


class Imitator:
    """Retargets the motions of one capture's rig onto one SMPL body model.

    One concern, the retargeting: the rest alignment (:mod:`smplmocap.retargeting.alignment`), the rotation
    transfer and the translation; the shape fit is :mod:`smplmocap.retargeting.shape`'s. Its size (about
    300 lines, over a third of them this docstring and the constructor's options, which are
    resolved together from what the capture says about itself) is that one concern's public
    face; the steps with arithmetic of their own are module functions (``_mapped_bones``,
    ``_body_glob``, ``_translation``, ``_hand_pose``) and modules (alignment, shape, fingers).

    capture : a :class:`~smplmocap.capture.mocap.Capture` (any reader's; an ``asf_amc.Motion``, a
        :class:`~smplmocap.capture.mocap.Rig` or an ``asf_amc.Skeleton`` are taken too);
        model : ``smpl_model.SMPLModel`` of any family (SMPL, SMPL+H, SMPL-X: see the module
        docstring, step 6);
    joint_map : SMPL joint name -> capture joint name (default :data:`CMU_JOINT_MAP`); SMPL
        joints left out keep a zero relative rotation. hinges : SMPL joint -> SMPL flexion axis
        (default :data:`CMU_HINGES`); scale : metres per file length unit (default the capture's).
        hinge_frame : where the capture's flexion axis is: ``"axes"`` its bone's first axis
        (Acclaim ``C_b[:, 0]``); ``"world"`` the SMPL hinge axis itself (a rest pose in SMPL's
        own frame); ``"motion"`` measured from the motion by :func:`capture_hinge_axes`, the
        SMPL axis where the motion does not show it. Default from the capture: ``"axes"`` when
        its joints have axes, ``"world"`` for an SMPL body's own skeleton
        (:func:`own_body_capture`), else ``"motion"``.
        rest_is_t_pose : False for a capture whose rest pose is not SMPL's T-pose (an A-pose,
        arms down, a BVH rebased on a standing frame, bones along their local axes): every
        bone is aligned through its T-pose frame as seen in that rest (:meth:`rest_frames`),
        with what the rest cannot tell taken from the motion (:func:`capture_hinge_axes`,
        :func:`capture_rest_statistics`). Default: what the capture's reader found.
        joint_positions : SMPL joint -> (capture joint, fraction along it), default
        :data:`CMU_JOINT_POSITIONS`; on an SMPL body's own skeleton every joint sits at its
        joint. orient / aim / inherit : joints kept / aimed / inheriting (default: on the body's
        own skeleton of its own family, every mapped joint kept, none aimed or inheriting).
        hands : the fingers of SMPL+H / SMPL-X: ``"auto"`` (captured fingers where the capture
        has them, else the mean hand), ``"capture"``, ``"mean"`` (the model's mean hand) or
        ``"flat"`` (see :data:`HAND_POSES`, :mod:`smplmocap.retargeting.fingers`).
        finger_map : SMPL+H finger joint (``left_index1`` ...) -> capture joint name, or None to
        leave that finger to the mean / flat hand: overrides of the detected finger chains.
    Raises :class:`RetargetError` when the capture lacks joints the map needs.
    """

    def __init__(
        self,
        capture,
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
        hinge_frame: str | None = None,
        rest_is_t_pose: bool | None = None,
        hands: str = "auto",
        finger_map: Mapping[str, str | None] | None = None,
    ) -> None:
        #: the capture retargeted (its rig at this imitator's scale; its channels as given)
        self.capture = _as_rig_capture(capture, scale)
        #: the capture's rig (``skeleton``: the name it had when the imitator read Acclaim)
        self.rig = self.skeleton = self.capture.rig
        self.model = model
        if hands not in HAND_POSES:
            raise ValueError(f"hands must be one of {', '.join(HAND_POSES)}, got {hands!r}")
        self.hands = hands
        #: the map as given (SMPL joint names), recorded in the result
        self.joint_map = dict(joint_map)
        rig_names = self.rig.names
        own = own_body_capture(self.capture, self.joint_map)
        if own:  # each joint sits where its joint is
            joint_positions = {k: (v, 0.0) for k, v in self.joint_map.items()}
            if set(getattr(model, "joint_names", self.joint_map)) <= set(rig_names):
                # this body's own skeleton: the rotations are the body's already, no alignment
                # whatever the fitted shape (another member's rest differs: aligned as usual)
                orient = tuple(self.joint_map) if orient is None else orient
                aim = () if aim is None else aim
                inherit = () if inherit is None else inherit
        if hinge_frame is None:
            hinge_frame = "axes" if self.capture.joint_axes else "world" if own else "motion"
        if rest_is_t_pose is None:
            rest_is_t_pose = self.capture.rest_is_t_pose
        self.hinges = dict(CMU_HINGES if hinges is None else hinges)
        self.aim = tuple(AIM_JOINTS if aim is None else aim)
        self.orient = tuple(orient or ())
        self.aim_limit = dict(AIM_LIMIT_DEG if aim_limit is None else aim_limit)
        self.inherit = tuple(INHERIT_JOINTS if inherit is None else inherit)
        self.scale = float(self.rig.length_scale)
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
        #: the map onto this body's joints (SMPL+H / SMPL-X: without SMPL's two hand joints)
        self.body_joint_map = for_family(self.joint_map, names)
        #: SMPL joint index -> ASF bone index, for mapped joints; and where each mapped SMPL
        #: joint sits on the capture: (bone index, fraction along it)
        self.bone_of, self.point_of = _mapped_bones(
            self.rig, self.body_joint_map, names, joint_positions
        )
        self._rest_ends = self.rig.rest_ends()  # (B, 3) far ends
        self._children = {
            k: [c for c in range(len(names)) if self.parents[c] == k] for k in range(len(names))
        }
        #: joint -> the child its bone points at, or None for a leaf of the body (the SMPL-X
        #: head is one: its jaw and eyes are no bone of the capture's)
        self._bone_child = {k: _bone_child(names, self._children[k], k) for k in range(len(names))}
        # CAPTURED FINGERS, part 1 of 2: the finger chains below the capture's wrists
        # (smplmocap.retargeting.fingers works on the rig's joints as points, see _finger_points)
        #: (side, finger) -> FingerChain the hands are posed from (empty: mean / flat hands)
        self.finger_chains: dict = {}
        self.hand_chains = None
        if self.family.name != "smpl" and hands in ("auto", "capture"):
            # finger_map: model finger joint -> capture joint (or None), from --joint-map
            self.hand_chains = rig_fingers(self.rig, self.body_joint_map, finger_map)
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
        return capture_points(self.point_of, self.rig.parents, ends, len(self.joint_names))

    # ---------------------------------------------------------------------------------- shape
    def segments(self) -> tuple[list[tuple[int, int]], NDArray[np.float64]]:
        """Segments the shape fit matches: SMPL joint pairs and the capture's rest lengths
        (metres; :func:`smplmocap.retargeting.shape.segment_targets`)."""
        return segment_targets(self)

    def fit_betas(self, *, limit: float = BETA_LIMIT, reg: float = 1e-5) -> NDArray[np.float64]:
        """(num_betas,) betas whose rest segment lengths match the skeleton's (see :func:`fit_betas`)."""
        pairs, L = self.segments()
        nb = int(self.model.num_betas)
        J0 = np.asarray(self.model.rest_joints(np.zeros(nb)), np.float64)
        S = np.asarray(self.model.joint_shapedirs, np.float64)[..., :nb]
        return fit_betas(J0, S, pairs, L, reg=reg, limit=limit)

    # ---------------------------------------------------------------------------------- alignment
    def rest_directions(self, betas: ArrayLike | None = None) -> NDArray[np.float64]:
        """(J, 3) SMPL rest bone direction of every joint (:func:`smplmocap.retargeting.alignment.rest_directions`)."""
        return rest_directions(self, betas)

    def align_rotmats(self, betas: ArrayLike | None = None) -> NDArray[np.float64]:
        """(J, 3, 3) ``align_R`` per SMPL joint: SMPL rest bone frame -> the capture's
        (:func:`smplmocap.retargeting.alignment.align_rotmats`)."""
        return align_rotmats(self, betas)

    def rest_frames(self, dirs: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """(J, 3, 3) the T-pose frame of each SMPL joint's capture bone in the capture's rest
        (:func:`smplmocap.retargeting.alignment.rest_frames`)."""
        return rest_frames(self, dirs)

    def _stub(self, k: int) -> bool:
        return is_stub(self, k)

    def _rest_stands(self) -> bool:
        return rest_stands(self)

    # ---------------------------------------------------------------------------------- motion
    def forward_kinematics(self, capture: Any = None) -> FKResult:
        """The ``FKResult`` of ``capture`` (default the imitator's; an ``asf_amc.Motion`` is
        taken too) on this imitator's rig and scale (:func:`smplmocap.capture.fk.forward_kinematics`)."""
        cap = self.capture if capture is None else as_capture(capture).rescaled(self.scale)
        return capture_fk(cap)

    def retarget(
        self,
        capture: Any = None,
        *,
        fps: float | None = None,
        fit_shape: bool = True,
        betas: ArrayLike | None = None,
        fk: FKResult | None = None,
    ) -> SMPLMotion:
        """SMPL parameters that move the body as ``capture`` moves its rig.

        capture : a :class:`~smplmocap.capture.mocap.Capture` of this rig (F frames; default the
            imitator's own; an ``asf_amc.Motion`` is taken too).
        fps : the capture rate recorded in the result (default: ``capture.fps``).
        fk : the capture's ``FKResult`` at this imitator's scale, if already computed.
        fit_shape : fit betas to the rig's segment lengths (else zeros, or ``betas``).
        Returns :class:`SMPLMotion` with pose (F, J, 3) float32 continuous axis-angle,
        trans (F, 3) float32 metres (Y-up), betas (num_betas,), fps, gender, source names.
        """
        cap = self.capture if capture is None else as_capture(capture)
        if fk is None:
            fk = self.forward_kinematics(cap)
        return self.retarget_fk(
            fk,
            fps=fps,
            fit_shape=fit_shape,
            betas=betas,
            source_asf=_name(self.rig.path),
            source_amc=_name(cap.path),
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
        beta = _betas(self, betas, fit_shape)
        W = np.asarray(fk.glob_rotmats, np.float64)  # (F, B, 3, 3)
        F = W.shape[0]
        if F == 0:
            raise NoFramesError("the motion has no frames (rest pose only): nothing to retarget")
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
        glob = _body_glob(self, W, A, nd)  # (F, nd, 3, 3) G_k
        rel = relative_from_global(glob, parents)  # (F, nd, 3, 3) R_k = G_parent^T G_k
        rotvecs = np.zeros((F, nj, 3))  # (F, J, 3): jaw and eyes neutral
        rotvecs[:, :nd] = continuous_rotvecs_from_rotmats(rel)
        _pose_hands(self, rotvecs)
        if self.finger_chains:
            # CAPTURED FINGERS, part 2 of 2: after the body retarget, the captured fingers
            # replace the mean / flat hand, from the capture's world joint positions and
            # rotations and the body's posed wrists
            self._pose_fingers(rotvecs, fk, W, glob[:, 20:22], beta)

        trans, offset, rest_pelvis = _translation(self, fk, glob, beta)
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
            rest_pelvis=rest_pelvis.astype(np.float32),
            extra={"root_offset": offset, "joint_map": dict(self.joint_map), "hands": self.hands_used,
                   "fingers": {f"{s}_{f}": c.names for (s, f), c in self.finger_chains.items()}},
        )

    def hand_pose(self) -> NDArray[np.float64] | None:
        """(30, 3) the finger joints' axis-angle (left hand's 15, then the right's) as
        :attr:`hands` asks, None for SMPL (:func:`_hand_pose`)."""
        return _hand_pose(self)

    def _pose_fingers(
        self,
        rotvecs: NDArray[np.float64],
        fk: Any,
        W: NDArray[np.float64],
        wrists: NDArray[np.float64],
        beta: NDArray[np.float64],
    ) -> None:
        """Write the captured fingers (:func:`smplmocap.retargeting.fingers.finger_rotvecs`) into the finger
        joints of ``rotvecs`` (F, J, 3), in place. W : (F, B, 3, 3) the capture's world
        rotations; wrists : (F, 2, 3, 3) the body's posed wrists (glob of joints 20, 21)."""
        fp = _finger_points(self.rig, fk.starts, fk.positions, W)
        Jall = np.asarray(self.model.rest_joints(beta), np.float64)  # (J, 3)
        # the body's own skeleton (its BVH export): its finger rotations carry over as they are
        own = [k for k, c in self.finger_chains.items() if "left_wrist" in self.orient
               and c.names[: len(c.joints)] == tuple(f"{k[0]}_{k[1]}{i}" for i in (1, 2, 3))[: len(c.joints)]]  # fmt: skip
        rv, got, _ = finger_rotvecs(self.finger_chains, fp.positions, fp.rotations, wrists,
                                    Jall, self.parents, self.joint_names, own=own)  # fmt: skip
        first = self.joint_names.index("left_index1")
        idx = np.flatnonzero(got)
        rotvecs[:, first + idx] = rv[:, idx]

    def asf_joint_positions(self, fk) -> NDArray[np.float64]:
        """(F, 24, 3) metres: the captured position of each mapped SMPL joint (see :meth:`points`)."""
        return self.points(np.asarray(fk.positions, np.float64))

    def __repr__(self) -> str:
        return (
            f"Imitator(rig={self.rig.name or '?'}, model={_model_name(self.model)}, "
            f"mapped={len(self.bone_of)}/{len(self.joint_names)})"
        )


# --------------------------------------------------------------------------------------------
# The imitator's steps (the methods of :class:`Imitator` call these)
# --------------------------------------------------------------------------------------------


def _mapped_bones(
    rig: Rig,
    body_joint_map: Mapping[str, str],
    names: Sequence[str],
    joint_positions: Mapping[str, tuple[str, float]] | None,
) -> tuple[dict[int, int], dict[int, tuple[int, float]]]:
    """(SMPL joint index -> rig bone index for the mapped joints, SMPL joint index -> where it
    sits on the capture: (bone index, fraction along it); default :data:`CMU_JOINT_POSITIONS`,
    a joint it does not place or whose bone the rig lacks at the start of its own bone).
    Raises :class:`RetargetError` naming the bones the map needs and the rig lacks."""
    bone_names = list(rig.names)
    missing = sorted({b for b in body_joint_map.values() if b not in bone_names})
    if missing:
        where = rig.path or rig.name or "skeleton"
        needed = ", ".join(f"{k}<-{v}" for k, v in body_joint_map.items() if v in missing)
        raise RetargetError(
            f"{where}: skeleton lacks bones the joint map needs: {', '.join(missing)} "
            f"(for SMPL {needed}); its bones are {', '.join(bone_names[1:])}. Pass "
            f"joint_map= (SMPL joint -> ASF bone name, see smplmocap.CMU_JOINT_MAP) to map "
            f"this skeleton."
        )
    bone_of = {names.index(k): bone_names.index(v) for k, v in body_joint_map.items()}
    jp = dict(CMU_JOINT_POSITIONS if joint_positions is None else joint_positions)
    point_of: dict[int, tuple[int, float]] = {}
    for k, b in bone_of.items():
        bone_name, frac = jp.get(names[k], (None, 0.0))
        if bone_name in bone_names:
            point_of[k] = (bone_names.index(bone_name), float(frac))
        else:
            point_of[k] = (b, 0.0)
    return bone_of, point_of


def _betas(im: Imitator, betas: ArrayLike | None, fit_shape: bool) -> NDArray[np.float64]:
    """(num_betas,) the body's betas: ``betas`` zero-padded or cut to the model's count, else
    fitted (:meth:`Imitator.fit_betas`) when ``fit_shape``, else zeros."""
    nb = int(im.model.num_betas)
    if betas is not None:
        beta = np.zeros(nb)
        bb = np.asarray(betas, np.float64).reshape(-1)[:nb]
        beta[: len(bb)] = bb
    elif fit_shape:
        beta = im.fit_betas()
    else:
        beta = np.zeros(nb)
    return beta


def _body_glob(
    im: Imitator, W: NDArray[np.float64], A: NDArray[np.float64], nd: int
) -> NDArray[np.float64]:
    """(F, nd, 3, 3) world rotations ``G_k`` of the body's first ``nd`` joints: a mapped joint's
    ``W_b align_R`` (W : (F, B, 3, 3) the capture's world rotations, A : (J, 3, 3)
    :meth:`Imitator.align_rotmats`), an unmapped one its parent's (no relative rotation), an
    unmapped root the identity."""
    glob = np.empty((W.shape[0], nd, 3, 3))
    for k in range(nd):
        if k in im.bone_of:
            glob[:, k] = W[:, im.bone_of[k]] @ A[k]  # (F, 3, 3)  W_b align_R
        elif k == 0:
            glob[:, 0] = np.eye(3)
        else:
            glob[:, k] = glob[:, im.parents[k]]  # unmapped: no relative rotation
    return glob


def _translation(
    im: Imitator, fk: Any, glob: NDArray[np.float64], beta: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(trans (F, 3) metres, the pelvis offset (3,) in the root's frame (:func:`_root_offset`),
    the rest pelvis (3,)) placing the body posed by ``glob`` (F, nd, 3, 3) on the capture's
    root (``fk.positions[:, 0]``) with its legs on the captured ones."""
    nd = glob.shape[1]
    parents = im.parents[:nd]
    J = np.asarray(im.model.rest_joints(beta), np.float64)[:nd]  # (nd, 3)
    offsets = offsets_from_positions(J, parents)  # (nd, 3)
    rel_joints = chain_positions(glob, offsets, parents) - J[0]  # (F, nd, 3) pelvis at 0
    root_pos = np.asarray(fk.positions, np.float64)[:, 0]  # (F, 3)
    offset = _root_offset(im, fk, glob[:, 0], rel_joints)  # (3,) in the root's frame
    pelvis = root_pos + glob[:, 0] @ offset  # (F, 3)
    return pelvis - J[0], offset, J[0]


def _root_offset(
    im: Imitator, fk: Any, glob_root: NDArray[np.float64], rel_joints: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(3,) pelvis offset in the root's frame putting the SMPL leg joints on the captured ones.

    Least squares over frames and OFFSET_JOINTS of |root + W_root o + rel_joint - P_asf|^2:
    o = mean of W_root^T (P_asf - root - rel_joint) (W_root orthonormal).
    """
    names = im.joint_names
    ks = [names.index(n) for n in OFFSET_JOINTS if n in names and names.index(n) in im.bone_of]
    if not ks:
        return np.zeros(3)
    pos = np.asarray(fk.positions, np.float64)  # (F, B, 3) far ends
    target = im.points(pos)[:, ks]  # (F, K, 3)
    d = target - pos[:, None, 0] - rel_joints[:, ks]  # (F, K, 3)
    local = np.einsum("fji,fkj->fki", glob_root, d)  # (F, K, 3)  W_root^T d
    return local.reshape(-1, 3).mean(axis=0)


def _hand_pose(im: Imitator) -> NDArray[np.float64] | None:
    """(30, 3) the finger joints' axis-angle (left hand's 15, then the right's) as
    :attr:`Imitator.hands` asks: the model's mean hand (``"mean"``, as AMASS SMPL+H stores
    hands: full axis-angle with the mean added) or zeros (``"flat"``); None for SMPL (no
    fingers). A model file without a mean hand gets the flat hand, with a warning."""
    if im.family.name == "smpl":
        return None
    out = np.zeros((30, 3))
    mean = getattr(im.model, "hand_mean", None)
    # auto / capture: the mean hand under the fingers the capture does not drive
    wants_mean = im.hands == "mean" or (
        im.hands in ("auto", "capture") and len(im.finger_chains) < 10
    )
    if wants_mean and mean is None:
        log.warning("%s holds no mean hand pose (hands_meanl/r): the hands are flat",
                    _model_name(im.model))  # fmt: skip
    elif wants_mean:
        out[:] = np.concatenate([np.reshape(m, (15, 3)) for m in mean])
    return out


def _pose_hands(im: Imitator, rotvecs: NDArray[np.float64]) -> None:
    """Write :meth:`Imitator.hand_pose` into the finger joints of ``rotvecs`` (F, J, 3), in place."""
    hands = im.hand_pose()
    if hands is None:
        return
    for side, part in zip(("left_hand", "right_hand"), (hands[:15], hands[15:]), strict=True):
        rotvecs[:, im.family.segment(side)] = part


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
    rig = imitator.rig
    out: dict[str, NDArray[np.float64]] = {}
    stands = imitator.rest_is_t_pose or imitator._rest_stands()
    for joints, upper, lower in HINGE_CHAINS:
        ku, kl = names.index(upper), names.index(lower)
        if ku not in imitator.bone_of or kl not in imitator.bone_of:
            continue
        bu, bl = imitator.bone_of[ku], imitator.bone_of[kl]
        du, dl = rig.directions[bu], rig.directions[bl]
        if rig.lengths[bu] <= 0 or rig.lengths[bl] <= 0:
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
    """The body's :class:`~smplmocap.body.families.BodyFamily`, from its joint count."""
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
    """A rig seen as the points :mod:`smplmocap.retargeting.fingers` works on: one point per rig joint at
    its start (a segment rig's fixed branch joints ``a->b`` folded away), plus ``<joint>_end``
    at the segment end of every leaf of some length; each point's rotation is its joint's."""

    names: tuple[str, ...]
    parents: NDArray[np.int64]
    positions: NDArray[np.float64]  # (F, P, 3) metres
    rotations: NDArray[np.float64] | None  # (F, P, 3, 3)
    point_of: dict[int, int]  # rig joint index -> point index


def _finger_points(rig: Rig, starts: ArrayLike, ends: ArrayLike, W: ArrayLike | None) -> _FingerPoints:
    """The :class:`_FingerPoints` of ``rig`` posed: starts / ends (F, J, 3) of its segments,
    W (F, J, 3, 3) its world rotations (None: no rotations, as at rest)."""
    starts = np.asarray(starts, np.float64)
    ends = np.asarray(ends, np.float64)
    sp = np.asarray(rig.parents, np.int64)
    J = len(rig.names)
    has_kids = np.zeros(J, bool)
    has_kids[sp[sp >= 0]] = True
    keep = [j for j in range(J) if "->" not in rig.names[j]]
    point_of = {j: i for i, j in enumerate(keep)}
    names = [rig.names[j] for j in keep]
    par = []
    for j in keep:
        a = int(sp[j])
        while a >= 0 and a not in point_of:
            a = int(sp[a])
        par.append(point_of.get(a, -1))
    leaves = [j for j in keep if not has_kids[j] and rig.lengths[j] > 0]
    names += [f"{rig.names[j]}_end" for j in leaves]
    par += [point_of[j] for j in leaves]
    pos = np.concatenate([starts[:, keep], ends[:, leaves]], axis=1)
    rot = None if W is None else np.asarray(W, np.float64)[:, keep + leaves]
    return _FingerPoints(tuple(names), np.asarray(par, np.int64), pos, rot, point_of)


def rig_fingers(rig: Rig, joint_map: Mapping[str, str], finger_map: Mapping | None = None) -> Any:
    """:class:`smplmocap.retargeting.fingers.HandChains` of a capture's rig whose body joint map is
    ``joint_map`` (its wrists bound the search); ``finger_map`` : overrides, SMPL+H finger
    joint -> capture joint name or None."""
    fp = _finger_points(rig, rig.rest_starts()[None], rig.rest_ends()[None], None)
    names = list(rig.names)
    wrists = {s: fp.point_of[names.index(joint_map[f"{s}_wrist"])] for s in ("left", "right")
              if joint_map.get(f"{s}_wrist") in names}  # fmt: skip
    return detect_fingers(fp.names, fp.parents, fp.positions[0], wrists=wrists,
                          overrides=dict(finger_map or {}))  # fmt: skip


def _hands_used(hands: str, family: str, chains: Mapping) -> str:
    """What the hands got (``SMPLMotion.extra["hands"]``): SMPL's are named as asked (it has no
    fingers), the captured ones "capture" (all ten fingers) or "capture+mean"."""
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


#: old names of what moved out of this module (the shape fit, the fidelity report, the reading
#: and retargeting entry points), resolved on first use so that old import paths keep working
_MOVED = {
    "fit_betas": "shape", "bounded_ridge": "shape", "smpl_joints": "shape", "_ridge": "shape",
    "fidelity": "fidelity_report", "FidelityReport": "fidelity_report",
    "JointFidelity": "fidelity_report",
    "limb_twists_from_positions": "fidelity_report", "pelvis_facing_errors": "fidelity_report",
    "count_flips": "fidelity_report", "count_root_jumps": "fidelity_report",
    "TWIST_LIMBS": "fidelity_report", "TWIST_MIN_BEND_DEG": "fidelity_report",
    "load": "pipeline", "retarget": "pipeline",
}  # fmt: skip


def __getattr__(name: str) -> Any:
    module = _MOVED.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"smplmocap.{module}"), name)
