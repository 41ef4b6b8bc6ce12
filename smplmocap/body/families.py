"""The SMPL family of bodies: which joints each has, and how its pose vector is laid out.

SMPL (24 joints), SMPL+H (52: SMPL's first 22 and 15 finger joints per hand) and SMPL-X (55:
SMPL+H's and a jaw and two eyes) share the same body: joints 0-21 are SMPL's, in SMPL's order,
so a motion of the body joints drives any of them. Names are SMPL's and smplx's own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["FAMILIES", "NUM_BODY_JOINTS", "BodyFamily", "family_by_joints"]

#: joints 0..21, common to SMPL, SMPL+H and SMPL-X
BODY_JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist",
)  # fmt: skip
NUM_BODY_JOINTS = len(BODY_JOINT_NAMES)  # 22


def _hand(side: str) -> tuple[str, ...]:
    return tuple(f"{side}_{finger}{k}" for finger in ("index", "middle", "pinky", "ring", "thumb")
                 for k in (1, 2, 3))  # fmt: skip


HAND_JOINT_NAMES = {"left": _hand("left"), "right": _hand("right")}  # 15 each


@dataclass(frozen=True)
class BodyFamily:
    """One member of the family.

    name : "smpl" | "smplh" | "smplx" (the AMASS / smplx spelling); label : for people
    joint_names : (J,) in file order
    segments : name -> (first joint, joint count) of the parts of the pose vector, in order
    """

    name: str
    label: str
    joint_names: tuple[str, ...]
    segments: tuple[tuple[str, int, int], ...]

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def segment(self, name: str) -> slice:
        """Joint slice of a named part ("body", "left_hand", "jaw", ...) of this family's pose."""
        for n, start, count in self.segments:
            if n == name:
                return slice(start, start + count)
        raise KeyError(f"{self.label} has no {name!r} joints")

    def __repr__(self) -> str:
        return f"BodyFamily({self.label}, {self.num_joints} joints)"


SMPL = BodyFamily(
    "smpl", "SMPL", BODY_JOINT_NAMES + ("left_hand", "right_hand"),
    (("global_orient", 0, 1), ("body", 1, 21), ("hands", 22, 2)),
)  # fmt: skip
SMPLH = BodyFamily(
    "smplh", "SMPL+H", BODY_JOINT_NAMES + HAND_JOINT_NAMES["left"] + HAND_JOINT_NAMES["right"],
    (("global_orient", 0, 1), ("body", 1, 21), ("left_hand", 22, 15), ("right_hand", 37, 15)),
)  # fmt: skip
SMPLX = BodyFamily(
    "smplx", "SMPL-X",
    BODY_JOINT_NAMES + ("jaw", "left_eye_smplhf", "right_eye_smplhf") + HAND_JOINT_NAMES["left"]
    + HAND_JOINT_NAMES["right"],
    (("global_orient", 0, 1), ("body", 1, 21), ("jaw", 22, 1), ("left_eye", 23, 1),
     ("right_eye", 24, 1), ("left_hand", 25, 15), ("right_hand", 40, 15)),
)  # fmt: skip

#: SMPL's 24 joints in file order.
SMPL_JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hand", "right_hand",
)  # fmt: skip

#: Parent of each SMPL joint (-1 for the root, the pelvis). Parents come before children.
SMPL_PARENTS: NDArray[np.int64] = np.array(
    [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21],
    dtype=np.int64,
)
SMPL_PARENTS.setflags(write=False)

NUM_JOINTS = 24  # SMPL's; a model's own count is SMPLModel.num_joints (24, 52 or 55)

FAMILIES = {f.name: f for f in (SMPL, SMPLH, SMPLX)}


def family_by_joints(num_joints: int) -> BodyFamily | None:
    """The family with this many joints (24, 52 or 55), else None."""
    for f in FAMILIES.values():
        if f.num_joints == num_joints:
            return f
    return None
